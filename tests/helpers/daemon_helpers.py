"""Shared helpers of the daemon, server, executor and ctl tests."""

from __future__ import annotations

import asyncio
import contextlib
import shutil
import sys
import tempfile
from collections.abc import AsyncIterator, Iterator
from pathlib import Path
from typing import Any

from graspd import logs
from graspd.config import Config, load_config
from graspd.daemon.service import Service
from graspd.drivers.api import (
    FINGERS,
    CloseParams,
    FingerResult,
    Hand,
    Motor,
    StopReason,
)
from graspd.drivers.factory import FakeRig, make_fake
from graspd.errors import CommunicationError
from graspd.fake.world import FingerPress, GripState, World
from graspd.kinematics import LinkModel
from graspd.rpc.client import RpcClient


@contextlib.contextmanager
def short_tmpdir() -> Iterator[Path]:
    """A short directory for Unix sockets (paths must stay under 108 bytes)."""
    d = Path(tempfile.mkdtemp(prefix="gd", dir="/tmp"))
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


class GeometricHand(Hand):
    """A small fake Hand for executor tests: fingers stop where the world's material is.

    Not the protocol fake (that is graspd.fake.hand_sim behind the real drivers): this one
    only answers the Hand API from geometry, so executor tests do not depend on a driver.
    Contact: the finger closes from its present extension until ``World.first_contact``;
    strain is ``CONTACT_STRAIN`` for a finger that still touches its object, 0 otherwise.
    ``unplug_in`` makes the named call raise CommunicationError (the hand unplugged);
    ``close_delay_s`` makes a close take that long (room to send an E-stop).
    """

    CONTACT_STRAIN = 1000
    FULL_SCALE = 4095

    def __init__(self, world: World, link: LinkModel | None = None) -> None:
        self.model = "bh8-280"
        self.world = world
        self.links = link or LinkModel()
        self.positions = {m: 0.0 for m in (*FINGERS, Motor.SPREAD)}
        self.contacts: dict[Motor, int] = {}  # finger -> world object index
        self.calls: list[str] = []
        self.stops = 0
        self.unplug_in: str | None = None
        self.close_delay_s = 0.0
        self.connected = False
        self.holding = False
        world.bind_grip(self._grip)

    def _grip(self) -> GripState:
        return GripState(self.positions[Motor.SPREAD], tuple(
            FingerPress(int(m), i, self.CONTACT_STRAIN / self.FULL_SCALE)
            for m, i in self.contacts.items()))

    def _call(self, name: str) -> None:
        self.calls.append(name)
        if self.unplug_in == name:
            self.connected = False
            raise CommunicationError(f"hand: link lost during {name}")
        if not self.connected and name not in ("connect", "disconnect", "stop"):
            raise CommunicationError("hand: not connected")

    async def connect(self) -> None:
        self._call("connect")
        self.connected = True

    async def initialize(self, deadline_s: float) -> None:
        self._call("initialize")
        self.positions = {m: 0.0 for m in self.positions}
        self.contacts.clear()

    async def disconnect(self) -> None:
        self._call("disconnect")
        self.connected = False

    async def preshape(self, spread_deg: float, finger_deg: Any, deadline_s: float) -> None:
        self._call("preshape")
        self.positions[Motor.SPREAD] = spread_deg
        for m, deg in finger_deg.items():
            self.positions[m] = deg

    async def close_until_contact(self, params: CloseParams) -> dict[Motor, FingerResult]:
        self._call("close")
        if self.close_delay_s:
            await asyncio.sleep(self.close_delay_s)
        out = {}
        spread = self.positions[Motor.SPREAD]
        for m in params.velocity_deg_s:
            start = self.links.extension_mm(self.positions[m])
            c = self.world.first_contact(int(m), spread, start, self.links.min_extension_mm)
            if c is None:
                self.positions[m] = self.links.monotone_max_deg
                out[m] = FingerResult(m, StopReason.LIMIT, self.positions[m], 0)
            else:
                self.positions[m] = self.links.inner_deg(c.extension_mm)
                self.contacts[m] = c.object_index
                out[m] = FingerResult(m, StopReason.CONTACT, self.positions[m],
                                      self.CONTACT_STRAIN)
        return out

    async def open(self, deadline_s: float) -> None:
        self._call("open")
        for m in FINGERS:
            self.positions[m] = 0.0
        self.contacts.clear()

    async def stop(self) -> None:
        self._call("stop")
        self.stops += 1
        self.holding = False

    async def hold(self, enable: bool) -> None:
        self._call("hold")
        self.holding = enable

    async def read_positions(self) -> dict[Motor, float]:
        self._call("read_positions")
        return dict(self.positions)

    async def read_strain(self) -> dict[Motor, int]:
        self._call("read_strain")
        strain = {}
        for m in FINGERS:
            strain[m] = self.CONTACT_STRAIN if self._still_touching(m) else 0
        return strain

    def _still_touching(self, m: Motor) -> bool:
        if m not in self.contacts:
            return False
        ext = self.links.extension_mm(self.positions[m])
        c = self.world.first_contact(int(m), self.positions[Motor.SPREAD], ext + 0.5, ext - 0.5)
        return c is not None

    async def read_temperature(self) -> float:
        self._call("read_temperature")
        return 30.0

    async def get_property(self, motor: Motor | None, name: str) -> int:
        self._call("get_property")
        return 42

    async def set_property(self, motor: Motor | None, name: str, value: int) -> None:
        self._call("set_property")


def oracle_plan(image: Any, cfg: Any) -> Any:
    """The real pipeline's vision, and for each object one configuration known to hold it.

    For a convex object symmetric about its centroid (the ``rectangle`` sample): the palm over
    the centroid, wrist along the major axis, spread 0; the thumb meets one end and F1, F2 the
    other end, all at extension = half the length. Independent of the planner's hand stage, so
    daemon tests do not move with its tuning; the world then decides what really happens.
    """
    import math

    import numpy as np

    from graspd.plan import Configuration
    from graspd.planner.pipeline import plan_image

    plan = plan_image(image, cfg)
    configs: list[Configuration] = []
    for obj in plan.objects:
        c = np.array(obj.centroid_mm)
        t = math.radians(obj.axis_deg)
        u, v = np.array([math.cos(t), math.sin(t)]), np.array([-math.sin(t), math.cos(t)])
        half = float(np.max((obj.contours[0].points_mm - c) @ u))
        contacts = np.array([c + half * u + 25 * v, c + half * u - 25 * v, c - half * u])
        configs.append(Configuration(
            object=obj.id, source="triplet", index=0, thumb=2, spread_deg=0.0,
            extensions_mm=(half, half, half), wrist_x_mm=float(c[0]), wrist_y_mm=float(c[1]),
            theta_deg=obj.axis_deg, contacts_mm=contacts, focus_mm=c, FL=0.0, FE=0.0, CD=0.0,
            Q=0.0, rank=len(configs) + 1))
    plan.configurations = configs
    return plan


def daemon_overrides(socket_path: Path, model: str) -> dict[str, Any]:
    """A fast all-fake daemon: rectangle sample, fake hand at 25x, a quick arm."""
    return {
        "daemon.socket": str(socket_path), "hand.model": model, "hand.fake": True,
        "hand.sim.speed": 25.0, "hand.serial.baud": 115200,
        "hand.can.wake_time_s": 0.1,  # the BH8-280 driver waits 1 s for the pucks by default
        "scene.sample": "rectangle", "camera.source": "scene",
        "camera.rate_hz": 20.0, "arm.kind": "fake", "arm.speed_mm_s": 3000.0,
        "arm.turn_speed_deg_s": 3600.0, "arm.tick_s": 0.005, "executor.settle_s": 0.05,
        "executor.health_interval_s": 0.2, "daemon.require_hand_at_start": True,
        "daemon.planner_worker": "thread",  # no spawn per test; the systemd test uses one
    }


_RIGS: dict[int, FakeRig] = {}


def recording_hand_factory(cfg: Config, world: World | None) -> Hand:
    """The daemon's fake hand, remembered so that a test can reach its sim and fake."""
    rig = make_fake(cfg.hand, world)
    _RIGS[id(rig.hand)] = rig
    return rig.hand


def rig_of(svc: Service) -> FakeRig:
    """The fake behind the hand of a daemon started by :func:`daemon`."""
    return _RIGS[id(svc.hand)]


@contextlib.asynccontextmanager
async def daemon(model: str, **extra: Any) -> AsyncIterator[tuple[Service, RpcClient]]:
    """An all-fake daemon in this event loop (its log on the process's stderr, not stdout)."""
    logs.setup("info", json_lines=True, stream=sys.__stderr__)
    with short_tmpdir() as d:
        cfg = load_config(None, {**daemon_overrides(d / "g.sock", model), **extra})
        svc = Service(cfg, plan_function=oracle_plan, hand_factory=recording_hand_factory)
        task = asyncio.create_task(svc.run())
        try:
            async with asyncio.timeout(15.0):
                while svc.executor.state.value in ("DISCONNECTED", "INITIALIZING") \
                        or not svc.socket.exists():
                    if task.done():
                        task.result()
                    await asyncio.sleep(0.02)
            client = await RpcClient.connect(svc.socket)
            try:
                yield svc, client
            finally:
                await client.close()
        finally:
            svc.request_stop()
            assert await asyncio.wait_for(task, 15.0) == 0


async def action_notes(client: RpcClient, action: int, timeout_s: float = 20.0
                       ) -> list[dict[str, Any]]:
    notes = []
    async with asyncio.timeout(timeout_s):
        while True:
            n = await client.notification()
            p = n["params"]
            if n["method"] == "action" and p.get("action") == action:
                notes.append(p)
                if p.get("event") == "done":
                    return notes


async def wait_state(client: RpcClient, state: str, timeout_s: float = 20.0) -> dict[str, Any]:
    async with asyncio.timeout(timeout_s):
        while True:
            n = await client.notification()
            if n["method"] == "state" and n["params"]["state"] == state:
                return dict(n["params"])
