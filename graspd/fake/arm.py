"""The fake arm: moves the fake world's palm at a set linear and angular speed."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from graspd.fake.world import World
from graspd.protocol.arm import Arm, ArmError, ArmTimeoutError, Pose, angle_diff_deg


@dataclass(frozen=True)
class PoseError:
    """Where the palm really goes relative to where it is sent (table frame: mm, degrees)."""

    x_mm: float = 0.0
    y_mm: float = 0.0
    theta_deg: float = 0.0

    def to_json(self) -> dict[str, float]:
        return {"x_mm": round(self.x_mm, 4), "y_mm": round(self.y_mm, 4),
                "theta_deg": round(self.theta_deg, 4)}


def seeded_error(seed: int | Sequence[int], sigma_mm: float, sigma_deg: float,
                 fixed_mm: Sequence[float] = (0.0, 0.0), fixed_deg: float = 0.0) -> PoseError:
    """A positioning error: ``fixed_mm`` / ``fixed_deg`` plus one draw seeded by ``seed`` of
    x, y (sd ``sigma_mm``) and then the angle (sd ``sigma_deg``); a zero sd draws nothing."""
    rng = np.random.default_rng(seed)
    dx, dy = (float(v) for v in (rng.normal(0.0, sigma_mm, 2) if sigma_mm > 0 else (0.0, 0.0)))
    dt = float(rng.normal(0.0, sigma_deg)) if sigma_deg > 0 else 0.0
    fx, fy = [*fixed_mm, 0.0, 0.0][:2]
    return PoseError(fx + dx, fy + dy, fixed_deg + dt)


class FakeArm(Arm):
    """Moves the fake world's palm in straight lines at a set speed.

    Position and wrist angle are interpolated together so both arrive at once; each tick
    calls ``World.set_palm``, which carries held objects along. A move that would take longer
    than its deadline runs until the deadline and stops there (ArmTimeoutError).
    """

    def __init__(self, world: World, speed_mm_s: float = 250.0, turn_speed_deg_s: float = 180.0,
                 tick_s: float = 0.02, error: PoseError | None = None) -> None:
        self.world = world
        self.error = error or PoseError()  # the arm does not know it: pose() is the command
        self.speed_mm_s = speed_mm_s
        self.turn_speed_deg_s = turn_speed_deg_s
        self.tick_s = tick_s
        self.moves = 0
        self._stopped = asyncio.Event()

    async def connect(self) -> None:
        return None

    async def close(self) -> None:
        await self.stop()

    async def pose(self) -> Pose:
        p, e = self.world.palm, self.error
        return Pose(p.x_mm - e.x_mm, p.y_mm - e.y_mm, p.z_mm, p.theta_deg - e.theta_deg)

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
            # (Within a nanosecond is there: on a simulated clock time only moves by waits.)
            f = 1.0 if elapsed >= duration - 1e-9 else elapsed / duration
            e = self.error
            self.world.set_palm(start.x_mm + f * (pose.x_mm - start.x_mm) + e.x_mm,
                                start.y_mm + f * (pose.y_mm - start.y_mm) + e.y_mm,
                                start.theta_deg + f * turn + e.theta_deg,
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
