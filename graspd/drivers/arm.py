"""The arm that carries the hand: one interface, a fake arm, and an external-controller adapter.

The executor only says where the palm should be (:class:`Pose`, table frame: palm centre in
mm, wrist angle in degrees from +x toward +y, palm height above the table in mm) and waits for
the arm to get there within a deadline. It never assumes which arm it is on:

* :class:`FakeArm` moves the palm of the fake :class:`~graspd.fake.world.World` at a set
  linear and angular speed, one pose update per tick, so held objects travel with it.
* :class:`ExternalArm` talks to an arm controller (a ROS node, a WAM program) over the small
  JSON-lines protocol of ``docs/arm-protocol.md``; :mod:`graspd.fake.arm_controller` is the other
  side.

Every move has a deadline; ``stop`` halts at once and fails the move in progress.
"""

from __future__ import annotations

import abc
import asyncio
import contextlib
import json
import math
from dataclasses import dataclass
from typing import Any

from graspd.config import ArmConfig
from graspd.errors import ArmError, ArmTimeoutError
from graspd.fake.world import World
from graspd.rpc.jsonlines import JsonLinesPeer, LinkLost

ARM_PROTOCOL_VERSION = 1


@dataclass(frozen=True)
class Pose:
    """Palm pose in the table frame: centre (mm), wrist angle (deg), height above the table."""

    x_mm: float
    y_mm: float
    z_mm: float
    theta_deg: float = 0.0

    def to_json(self) -> dict[str, float]:
        return {"x_mm": self.x_mm, "y_mm": self.y_mm, "z_mm": self.z_mm,
                "theta_deg": self.theta_deg}

    @classmethod
    def from_json(cls, obj: Any) -> Pose:
        """Parse ``{"x_mm", "y_mm", "z_mm", "theta_deg"}``; ArmError naming what is wrong."""
        if not isinstance(obj, dict):
            raise ArmError(f"arm: pose must be an object, not {obj!r}")
        values = []
        for key in ("x_mm", "y_mm", "z_mm", "theta_deg"):
            v = obj.get(key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ArmError(f"arm: pose.{key} must be a finite number, not {v!r}")
            values.append(float(v))
        return cls(*values)

    def with_(self, **changes: float) -> Pose:
        d = self.to_json()
        d.update(changes)
        return Pose(d["x_mm"], d["y_mm"], d["z_mm"], d["theta_deg"])


def angle_diff_deg(a: float, b: float) -> float:
    """b - a wrapped to [-180, 180)."""
    return (b - a + 180.0) % 360.0 - 180.0


class Arm(abc.ABC):
    """What the executor needs of an arm."""

    @abc.abstractmethod
    async def connect(self) -> None:
        """Reach the arm (no motion)."""

    @abc.abstractmethod
    async def close(self) -> None:
        """Stop any motion and let go of the link."""

    @abc.abstractmethod
    async def move_to(self, pose: Pose, deadline_s: float) -> None:
        """Move the palm to ``pose``; return when there; ArmTimeoutError past ``deadline_s``."""

    @abc.abstractmethod
    async def stop(self) -> None:
        """Halt at once; the move in progress fails. Safe to call at any time."""

    @abc.abstractmethod
    async def pose(self) -> Pose:
        """Where the palm is now."""


class FakeArm(Arm):
    """Moves the fake world's palm in straight lines at a set speed.

    Position and wrist angle are interpolated together so both arrive at once; each tick
    calls ``World.set_palm``, which carries held objects along. A move that would take longer
    than its deadline runs until the deadline and stops there (ArmTimeoutError).
    """

    def __init__(self, world: World, speed_mm_s: float = 250.0, turn_speed_deg_s: float = 180.0,
                 tick_s: float = 0.02) -> None:
        self.world = world
        self.speed_mm_s = speed_mm_s
        self.turn_speed_deg_s = turn_speed_deg_s
        self.tick_s = tick_s
        self.moves = 0
        self._stopped = asyncio.Event()

    @classmethod
    def from_config(cls, world: World, cfg: ArmConfig) -> FakeArm:
        return cls(world, cfg.speed_mm_s, cfg.turn_speed_deg_s, cfg.tick_s)

    async def connect(self) -> None:
        return None

    async def close(self) -> None:
        await self.stop()

    async def pose(self) -> Pose:
        p = self.world.palm
        return Pose(p.x_mm, p.y_mm, p.z_mm, p.theta_deg)

    async def stop(self) -> None:
        self._stopped.set()

    async def move_to(self, pose: Pose, deadline_s: float) -> None:
        self._stopped = asyncio.Event()
        stopped = self._stopped
        start = await self.pose()
        dist = math.dist((start.x_mm, start.y_mm, start.z_mm), (pose.x_mm, pose.y_mm, pose.z_mm))
        turn = angle_diff_deg(start.theta_deg, pose.theta_deg)
        duration = max(dist / self.speed_mm_s, abs(turn) / self.turn_speed_deg_s)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        self.moves += 1
        while True:
            elapsed = loop.time() - t0
            f = 1.0 if duration <= 0 else min(1.0, elapsed / duration)
            self.world.set_palm(start.x_mm + f * (pose.x_mm - start.x_mm),
                                start.y_mm + f * (pose.y_mm - start.y_mm),
                                start.theta_deg + f * turn,
                                start.z_mm + f * (pose.z_mm - start.z_mm))
            if f >= 1.0:
                return
            if elapsed >= deadline_s:
                raise ArmTimeoutError(
                    f"arm: move did not finish within {deadline_s:g} s "
                    f"(needs {duration:.2f} s at {self.speed_mm_s:g} mm/s)")
            if stopped.is_set():
                raise ArmError("arm: stopped during a move")
            wait = min(self.tick_s, duration - elapsed, deadline_s - elapsed)
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(max(wait, 0.0)):
                    await stopped.wait()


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

    @classmethod
    def from_config(cls, cfg: ArmConfig) -> ExternalArm:
        return cls(cfg.external_address, cfg.external_timeout_s)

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


def make_arm(cfg: ArmConfig, world: World | None) -> Arm:
    """The arm the config names; the fake one needs the fake world."""
    if cfg.kind == "external":
        return ExternalArm.from_config(cfg)
    if world is None:
        raise ArmError("arm: the fake arm needs the fake world (hand.fake = true)")
    return FakeArm.from_config(world, cfg)
