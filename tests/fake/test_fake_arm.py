"""The fake arm in the fake world: exact arrival, the short way round, deadlines, stop."""

from __future__ import annotations

import asyncio

import pytest

from graspd.fake.arm import FakeArm
from graspd.fake.world import World
from graspd.protocol.arm import ArmError, ArmTimeoutError, Pose, angle_diff_deg


def fast_arm(world: World) -> FakeArm:
    return FakeArm(world, speed_mm_s=2000.0, turn_speed_deg_s=3600.0, tick_s=0.002)


async def test_fake_arm_arrives_exactly_and_carries_the_palm() -> None:
    world = World()
    arm = fast_arm(world)
    await arm.move_to(Pose(100.0, -50.0, 120.0, 90.0), deadline_s=1.0)
    p = world.palm
    assert (p.x_mm, p.y_mm, p.z_mm, p.theta_deg) == (100.0, -50.0, 120.0, 90.0)
    assert await arm.pose() == Pose(100.0, -50.0, 120.0, 90.0)


async def test_fake_arm_turns_the_short_way() -> None:
    world = World()
    arm = fast_arm(world)
    await arm.move_to(Pose(0.0, 0.0, 0.0, 170.0), 1.0)
    seen: list[float] = []
    real_set = world.set_palm

    def spy(x: float, y: float, t: float, z: float | None = None) -> None:
        seen.append(t)
        real_set(x, y, t, z)

    world.set_palm = spy  # type: ignore[method-assign,assignment]
    await arm.move_to(Pose(0.0, 0.0, 0.0, -170.0), 1.0)
    # Through 180, not back through 0: every intermediate angle is beyond 170 (mod 360).
    assert all(abs(angle_diff_deg(t, 180.0)) <= 10.0 + 1e-9 for t in seen)
    assert angle_diff_deg(seen[-1], -170.0) == pytest.approx(0.0)


async def test_fake_arm_deadline_stops_short() -> None:
    world = World()
    arm = FakeArm(world, speed_mm_s=100.0, tick_s=0.005)
    with pytest.raises(ArmTimeoutError, match=r"within 0\.05 s"):
        await arm.move_to(Pose(1000.0, 0.0, 0.0), deadline_s=0.05)
    assert 0.0 < world.palm.x_mm < 1000.0


async def test_fake_arm_stop_fails_the_move() -> None:
    world = World()
    arm = FakeArm(world, speed_mm_s=100.0, tick_s=0.005)
    move = asyncio.create_task(arm.move_to(Pose(1000.0, 0.0, 0.0), 10.0))
    await asyncio.sleep(0.05)
    await arm.stop()
    with pytest.raises(ArmError, match="stopped"):
        await move
    x = world.palm.x_mm
    await asyncio.sleep(0.03)
    assert world.palm.x_mm == x
