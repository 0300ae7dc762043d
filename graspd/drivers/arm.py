"""The arm that carries the hand: the interface, and the external-controller adapter.

The executor only says where the palm should be (:class:`Pose`, table frame: palm centre in
mm, wrist angle in degrees from +x toward +y, palm height above the table in mm) and waits for
the arm to get there within a deadline. It never assumes which arm it is on:

* :class:`~graspd.fake.arm.FakeArm` moves the palm of the fake world at a set
  linear and angular speed, one pose update per tick, so held objects travel with it.
* :class:`ExternalArm` talks to an arm controller (a ROS node, a WAM program) over the small
  JSON-lines protocol of ``docs/arm-protocol.md``; :mod:`graspd.fake.arm_controller` is the other
  side.

Every move has a deadline; ``stop`` halts at once and fails the move in progress. The
interface, :class:`Pose` and the errors are defined in :mod:`graspd.protocol.arm` (both ends
share them) and re-exported here for the host side.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from typing import Any

from graspd.protocol.arm import ARM_PROTOCOL_VERSION, Arm, ArmError, ArmTimeoutError, Pose
from graspd.rpc.jsonlines import JsonLinesPeer, LinkLost

__all__ = ["Arm", "ArmError", "ArmTimeoutError", "ExternalArm", "Pose", "parse_address"]

def parse_address(address: str) -> tuple[str, str | tuple[str, int]]:
    """``unix:PATH`` or ``tcp:HOST:PORT`` as ("unix", path) or ("tcp", (host, port))."""
    kind, _, rest = address.partition(":")
    if kind == "unix" and rest:
        return "unix", rest
    if kind == "tcp":
        host, _, port = rest.rpartition(":")
        if host and port.isdigit() and 0 < int(port) < 65536:
            return "tcp", (host.strip("[]"), int(port))
    raise ArmError(f"arm: address {address!r} is not unix:PATH or tcp:HOST:PORT")


class ExternalArm(Arm):
    """The client side of ``docs/arm-protocol.md``: moves are requests, replies come when done."""

    def __init__(self, address: str, reply_allowance_s: float = 2.0,
                 max_line_bytes: int = 65536) -> None:
        self.address = address
        self.reply_allowance_s = reply_allowance_s
        self.max_line_bytes = max_line_bytes
        self.controller: dict[str, Any] = {}
        self._peer: JsonLinesPeer | None = None
        self._fault: str | None = None

    async def connect(self) -> None:
        kind, where = parse_address(self.address)
        try:
            async with asyncio.timeout(self.reply_allowance_s):
                if kind == "unix":
                    assert isinstance(where, str)
                    r, w = await asyncio.open_unix_connection(where, limit=self.max_line_bytes)
                else:
                    assert isinstance(where, tuple)
                    r, w = await asyncio.open_connection(*where, limit=self.max_line_bytes)
                hello = json.loads(await r.readline())
        except TimeoutError:
            raise ArmTimeoutError(f"arm: no hello from {self.address}") from None
        except (OSError, ValueError) as err:
            raise ArmError(f"arm: cannot reach controller at {self.address}: {err}") from err
        if not isinstance(hello, dict) or hello.get("hello") != "graspd-arm":
            w.close()
            raise ArmError(f"arm: {self.address} is not a graspd arm controller")
        if hello.get("version") != ARM_PROTOCOL_VERSION:
            w.close()
            raise ArmError(f"arm: controller speaks version {hello.get('version')!r}, "
                           f"we speak {ARM_PROTOCOL_VERSION}")
        self.controller = hello
        self._fault = None
        self._peer = JsonLinesPeer(r, w, self._on_message, name="arm")

    async def close(self) -> None:
        peer, self._peer = self._peer, None
        if peer is not None:
            if not self._fault:
                with contextlib.suppress(ArmError, LinkLost, TimeoutError):
                    await peer.request({"op": "stop"}, self.reply_allowance_s)
            await peer.close()

    async def move_to(self, pose: Pose, deadline_s: float) -> None:
        try:
            await self._request({"op": "move", "pose": pose.to_json(), "deadline_s": deadline_s},
                                deadline_s + self.reply_allowance_s)
        except ArmTimeoutError:
            with contextlib.suppress(ArmError):
                await self.stop()
            raise

    async def stop(self) -> None:
        await self._request({"op": "stop"}, self.reply_allowance_s)

    async def pose(self) -> Pose:
        reply = await self._request({"op": "pose"}, self.reply_allowance_s)
        return Pose.from_json(reply.get("pose"))

    async def _request(self, body: dict[str, Any], timeout_s: float) -> dict[str, Any]:
        if self._peer is None:
            raise ArmError("arm: not connected to the controller")
        if self._fault:
            raise ArmError(f"arm: {self._fault}")
        try:
            reply = await self._peer.request(body, timeout_s)
        except TimeoutError:
            raise ArmTimeoutError(
                f"arm: no reply to {body['op']} within {timeout_s:g} s") from None
        except LinkLost as err:
            raise ArmError(f"arm: {err}") from None
        if not reply.get("ok"):
            raise ArmError(f"arm: {body['op']} refused: {reply.get('error', 'no reason given')}")
        return reply

    def _on_message(self, msg: dict[str, Any]) -> None:
        if msg.get("event") == "fault":
            self._fault = f"controller fault: {msg.get('error', 'unspecified')}"
        elif "_closed" in msg:
            self._fault = self._fault or f"link to the controller lost: {msg['_closed']}"
        else:
            return
        if self._peer is not None:
            self._peer.fail_all(self._fault)
