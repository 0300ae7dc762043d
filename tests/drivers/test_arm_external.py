"""The external-arm protocol against the reference controller (over the fake arm)."""

from __future__ import annotations

import asyncio
import json

import pytest
from helpers.daemon_helpers import short_tmpdir

from graspd.drivers.arm import ArmError, ExternalArm, Pose, parse_address
from graspd.fake.arm import FakeArm
from graspd.fake.arm_controller import ArmControllerServer
from graspd.fake.world import World


def fast_arm(world: World) -> FakeArm:
    return FakeArm(world, speed_mm_s=2000.0, turn_speed_deg_s=3600.0, tick_s=0.002)


async def test_external_arm_over_the_reference_controller() -> None:
    with short_tmpdir() as d:
        world = World()
        ctl = ArmControllerServer(fast_arm(world), d / "arm.sock", name="test-wam")
        await ctl.start()
        arm = ExternalArm(f"unix:{d / 'arm.sock'}", reply_allowance_s=1.0)
        await arm.connect()
        assert arm.controller["name"] == "test-wam"
        await arm.move_to(Pose(10.0, 20.0, 30.0, 45.0), 1.0)
        assert (world.palm.x_mm, world.palm.y_mm, world.palm.z_mm) == (10.0, 20.0, 30.0)
        assert await arm.pose() == Pose(10.0, 20.0, 30.0, 45.0)
        move = ctl.requests[0]
        assert move["op"] == "move" and move["deadline_s"] == 1.0
        assert move["pose"] == {"x_mm": 10.0, "y_mm": 20.0, "z_mm": 30.0, "theta_deg": 45.0}
        await arm.close()
        await ctl.close()


async def test_external_arm_reports_controller_faults_and_refusals() -> None:
    with short_tmpdir() as d:
        world = World()
        slow = FakeArm(world, speed_mm_s=50.0, tick_s=0.005)
        ctl = ArmControllerServer(slow, d / "arm.sock")
        await ctl.start()
        arm = ExternalArm(f"unix:{d / 'arm.sock'}", reply_allowance_s=0.5)
        await arm.connect()
        # The controller's own deadline fails the move and says why.
        with pytest.raises(ArmError, match="move refused: arm: move did not finish"):
            await arm.move_to(Pose(1000.0, 0.0, 0.0), deadline_s=0.05)
        move = asyncio.create_task(arm.move_to(Pose(0.0, 0.0, 0.0), deadline_s=5.0))
        async with asyncio.timeout(5.0):  # the controller has the move: it faults mid-move
            while sum(r.get("op") == "move" for r in ctl.requests) < 2:
                await asyncio.sleep(0.005)
        await ctl.fault("protective stop")
        with pytest.raises(ArmError, match="controller fault: protective stop"):
            await move
        with pytest.raises(ArmError, match="protective stop"):  # latched until reconnect
            await arm.pose()
        await arm.close()
        async with asyncio.timeout(2.0):
            while ctl.connected:  # the controller notices the close
                await asyncio.sleep(0.005)
        await arm.connect()
        assert isinstance(await arm.pose(), Pose)
        await arm.close()
        await ctl.close()


async def test_external_arm_refuses_a_wrong_peer() -> None:
    with short_tmpdir() as d:
        async def impostor(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
            w.write(json.dumps({"hello": "graspd-arm", "version": 99}).encode() + b"\n")
            await w.drain()

        srv = await asyncio.start_unix_server(impostor, path=str(d / "x.sock"))
        with pytest.raises(ArmError, match="version 99"):
            await ExternalArm(f"unix:{d / 'x.sock'}").connect()
        srv.close()
        with pytest.raises(ArmError, match="cannot reach"):
            await ExternalArm(f"unix:{d / 'none.sock'}").connect()


def test_addresses() -> None:
    assert parse_address("unix:/run/graspd/arm.sock") == ("unix", "/run/graspd/arm.sock")
    assert parse_address("tcp:127.0.0.1:5555") == ("tcp", ("127.0.0.1", 5555))
    assert parse_address("tcp:[::1]:80") == ("tcp", ("::1", 80))
    for bad in ("udp:1:2", "tcp:host", "tcp:host:0", "unix:", "nothing"):
        with pytest.raises(ArmError, match="is not unix:PATH or tcp:HOST:PORT"):
            parse_address(bad)
