"""The controller side of the arm protocol (``docs/arm-protocol.md``), serving any :class:`Arm`.

A reference for whoever writes the ROS node or WAM program, and what the tests run
:class:`~graspd.drivers.arm.ExternalArm` against (over a
:class:`~graspd.fake.arm.FakeArm`). One client at a time is served; a second one is told
so and closed.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from graspd.protocol.arm import ARM_PROTOCOL_VERSION, Arm, ArmError, Pose

Send = Callable[[dict[str, Any]], None]


class ArmControllerServer:
    """Serve ``arm`` on a Unix socket: hello, then move / stop / pose requests."""

    def __init__(self, arm: Arm, path: str | Path, name: str = "reference") -> None:
        self.arm = arm
        self.path = Path(path)
        self.name = name
        self.requests: list[dict[str, Any]] = []
        self._server: asyncio.Server | None = None
        self._busy = False
        self._move: asyncio.Task[None] | None = None
        self._writers: set[asyncio.StreamWriter] = set()

    @property
    def connected(self) -> bool:
        """A client is being served."""
        return self._busy

    async def start(self) -> None:
        self._server = await asyncio.start_unix_server(self._serve, path=str(self.path))

    async def close(self) -> None:
        if self._move is not None:
            self._move.cancel()
        for w in list(self._writers):
            w.close()
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    async def fault(self, error: str) -> None:
        """Tell the client the arm faulted (what a controller does on a protective stop)."""
        await self.arm.stop()
        for w in list(self._writers):
            w.write(json.dumps({"event": "fault", "error": error}).encode() + b"\n")

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self._busy:
            writer.write(b'{"event":"fault","error":"another client is connected"}\n')
            writer.close()
            return
        self._busy = True
        self._writers.add(writer)
        send = _sender(writer)
        send({"hello": "graspd-arm", "version": ARM_PROTOCOL_VERSION, "name": self.name})
        try:
            while line := await reader.readline():
                try:
                    msg = json.loads(line)
                except ValueError:
                    send({"id": None, "ok": False, "error": "not JSON"})
                    continue
                if not isinstance(msg, dict):
                    send({"id": None, "ok": False, "error": "expected an object"})
                    continue
                self.requests.append(msg)
                await self._handle(msg, send)
        except (OSError, ConnectionError):
            pass
        finally:
            if self._move is not None:
                self._move.cancel()
            with contextlib.suppress(ArmError):
                await self.arm.stop()
            self._writers.discard(writer)
            self._busy = False
            writer.close()

    async def _handle(self, msg: dict[str, Any], send: Send) -> None:
        rid, op = msg.get("id"), msg.get("op")
        if op == "pose":
            pose = await self.arm.pose()
            send({"id": rid, "ok": True, "pose": pose.to_json()})
        elif op == "stop":
            await self.arm.stop()
            send({"id": rid, "ok": True})
        elif op == "move":
            if self._move is not None and not self._move.done():
                send({"id": rid, "ok": False, "error": "busy: a move is in progress"})
                return
            try:
                pose = Pose.from_json(msg.get("pose"))
                deadline = float(msg.get("deadline_s", 10.0))
            except (ArmError, TypeError, ValueError) as err:
                send({"id": rid, "ok": False, "error": str(err)})
                return
            self._move = asyncio.create_task(self._run_move(rid, pose, deadline, send))
        else:
            send({"id": rid, "ok": False, "error": f"unknown op {op!r}"})

    async def _run_move(self, rid: Any, pose: Pose, deadline_s: float, send: Send) -> None:
        try:
            await self.arm.move_to(pose, deadline_s)
        except ArmError as err:
            send({"id": rid, "ok": False, "error": str(err)})
            return
        send({"id": rid, "ok": True, "pose": (await self.arm.pose()).to_json()})


def _sender(writer: asyncio.StreamWriter) -> Send:
    def send(obj: dict[str, Any]) -> None:
        if not writer.is_closing():
            writer.write(json.dumps(obj).encode() + b"\n")
    return send
