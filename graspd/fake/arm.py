"""The fake arm: moves the fake world's palm at a set linear and angular speed."""

from __future__ import annotations

import asyncio
import contextlib
import math

from graspd.fake.world import World
from graspd.protocol.arm import Arm, ArmError, ArmTimeoutError, Pose, angle_diff_deg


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
