"""The whole daemon in-process: socket -> plan -> execute on the fake hand through the real driver.

Planning uses the real vision and a known-good configuration (``oracle_plan``), so these tests
check the daemon, executor, drivers and fake world, not the planner's tuning.
"""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from helpers.daemon_helpers import (
    action_notes,
    daemon,
    daemon_overrides,
    oracle_plan,
    rig_of,
    short_tmpdir,
    wait_state,
)

from graspd.cli.ctl import main as ctl_main
from graspd.config import load_config
from graspd.daemon.service import Service
from graspd.fake.world import World, WorldObject
from graspd.rpc.client import RemoteError, RpcClient
from graspd.rpc.jsonrpc import Code

GRASP_STEPS = ["PRESHAPING", "APPROACHING", "CLOSING", "HOLDING", "LIFTING"]


@pytest.mark.pty
@pytest.mark.slow
@pytest.mark.parametrize("model", ["bh8-262", "bh8-280"])
async def test_full_grasp_over_the_socket(model: str) -> None:
    # 10x, not the helpers' 25x: the physical fake must keep up with its clock while three
    # fingers press, or their CMD=C frames reach it simulated milliseconds apart and the first
    # fingers push the object (the per-finger error checked below).
    async with daemon(model, **{"hand.sim.speed": 10.0}) as (svc, c):
        assert c.hello["proto_major"] == 1 and c.hello["hand"] == model
        status = await c.call("status")
        assert status["state"] == "IDLE" and status["fake"] is True
        plan = await c.call("plan")
        configs = plan["plan"]["configurations"]
        assert plan["frame_id"] >= 1 and len(configs) == 1
        await c.call("subscribe", {"topics": ["state"]})
        started = await c.call("execute", {"rank": 1, "frame_id": plan["frame_id"]})
        assert started["state"] == "PRESHAPING"
        notes = await action_notes(c, started["action"])
        assert [p["state"] for p in notes] == [*GRASP_STEPS, "HELD"]
        done = notes[-1]
        assert done["verdict"] == "held", done["reason"]
        closing = next(s for s in done["steps"] if s["state"] == "CLOSING")
        fingers = closing["detail"]["fingers"]
        assert set(fingers) == {"F1", "F2", "F3"}
        for f in fingers.values():
            assert abs(f["error_mm"]) < 5.0 and f["reason"] in ("contact", "stall"), fingers
        assert svc.world is not None and svc.world.objects[0].z_mm > 0  # lifted for real
        release = await c.call("open")
        notes = await action_notes(c, release["action"])
        assert [p["state"] for p in notes] == ["RELEASING", "IDLE"]
        assert notes[-1]["verdict"] == "released"
        assert svc.world.objects[0].z_mm == 0.0
        assert (await c.call("status"))["state"] == "IDLE"


@pytest.mark.slow
async def test_estop_during_the_close_latches_until_reset() -> None:
    async with daemon("bh8-280", **{"hand.sim.speed": 2.0}) as (svc, c):
        await c.call("plan")
        await c.call("subscribe", {"topics": ["state"]})
        started = await c.call("execute", {})
        await wait_state(c, "CLOSING")
        other = await RpcClient.connect(svc.socket)  # E-stop comes from another peer
        try:
            r = await other.call("estop")
            assert r["state"] == "ESTOP" and "in CLOSING" in r["reason"]
            notes = await action_notes(c, started["action"])
            assert notes[-1]["verdict"] == "aborted"
            sim = rig_of(svc).sim
            assert sim.all_stopped()
            with pytest.raises(RemoteError) as e:
                await c.call("execute", {})
            assert e.value.code == Code.ESTOP_LATCHED
            with pytest.raises(RemoteError) as e:
                await c.call("open")
            assert e.value.code == Code.ESTOP_LATCHED
            r = await other.call("reset")
            assert r["state"] == "IDLE"
        finally:
            await other.close()


@pytest.mark.pty
@pytest.mark.slow
@pytest.mark.parametrize("model", ["bh8-262", "bh8-280"])
async def test_hand_unplugged_during_the_close(model: str) -> None:
    # The hand is gone at exit, so the final stop fails and the daemon exits 1 saying so.
    async with daemon(model, exit_code=1,
                      **{"hand.sim.speed": 2.0, "hand.exchange_timeout_s": 0.2}) as (svc, c):
        await c.call("plan")
        await c.call("subscribe", {"topics": ["state"]})
        started = await c.call("execute", {})
        await wait_state(c, "CLOSING")
        fake = rig_of(svc).fake
        await asyncio.to_thread(fake.stop if model == "bh8-262" else fake.close)
        fault = await wait_state(c, "FAULT")
        assert "CLOSING" in fault["reason"]
        notes = await action_notes(c, started["action"])
        assert notes[-1]["verdict"] == "failed"
        with pytest.raises(RemoteError) as e:
            await c.call("execute", {})
        assert e.value.code == Code.HAND_FAULT
        status = await c.call("status")
        assert status["state"] == "FAULT"
        # The daemon still serves; a reset tries the hand again and, with it gone, stays FAULT.
        r = await c.call("reset")
        assert r["state"] == "FAULT"


def shift_the_object(world: World, dx_mm: float) -> WorldObject:
    """Move the world's only object by ``dx_mm`` along x (after planning); returns it as it was."""
    (obj,) = world.objects
    world.clear_objects()
    shift = np.array([dx_mm, 0.0])
    world.add_object(WorldObject(obj.name, obj.outer + shift, tuple(h + shift for h in obj.holes)))
    return obj


@pytest.mark.pty
async def test_object_not_where_the_plan_said() -> None:
    """Bolted to the table (no physics), an object 20 mm off is where the fingers find it."""
    async with daemon("bh8-262", **{"scene.physics": False}) as (svc, c):
        await c.call("plan")
        assert svc.world is not None
        shift_the_object(svc.world, 20.0)
        started = await c.call("execute", {"rank": 1})
        notes = await action_notes(c, started["action"])
        done = notes[-1]
        assert done["verdict"] == "failed"
        assert "contacts do not match the plan" in done["reason"]
        assert [p["state"] for p in notes][-3:] == ["CLOSING", "RELEASING", "IDLE"]
        sim = rig_of(svc).sim
        assert all(sim.position_deg(m) < 1.0 for m in (1, 2, 3))  # opened again
        assert (await c.call("status"))["state"] == "IDLE"


@pytest.mark.pty
async def test_on_the_physical_table_the_first_finger_pushes_it_back_into_the_grip() -> None:
    """The same 20 mm error on the physical table: the rectangle slides back under the
    closing fingers, which find it within tolerance and lift it."""
    async with daemon("bh8-262") as (svc, c):
        await c.call("plan")
        assert svc.world is not None and svc.world.physical
        obj = shift_the_object(svc.world, 20.0)
        started = await c.call("execute", {"rank": 1})
        done = (await action_notes(c, started["action"]))[-1]
        assert done["verdict"] == "held", done
        (moved,) = svc.world.objects
        travel = (moved.outer.mean(axis=0) - obj.outer.mean(axis=0))[0]
        assert travel < 20.0 - 5.0  # pushed at least 5 mm back toward the planned place


@pytest.mark.pty
async def test_the_camera_gone_is_a_reported_fault(tmp_path: Path) -> None:
    for i in range(2):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.full((120, 160), 200, np.uint8))
    extra = {"camera.source": "replay", "camera.replay": str(tmp_path),
             "camera.replay_loop": False, "camera.frame_timeout_s": 0.3}
    async with daemon("bh8-262", **extra) as (_, c):
        async with asyncio.timeout(5.0):
            while not (await c.call("status"))["camera"]["fault"]:
                await asyncio.sleep(0.05)
        with pytest.raises(RemoteError) as e:
            await c.call("plan")
        assert e.value.code == Code.CAMERA_FAULT and "ended after 2 images" in e.value.message
        with pytest.raises(RemoteError) as e:
            await c.call("execute", {})
        assert e.value.code == Code.NO_PLAN
        status = await c.call("status")
        assert status["state"] == "IDLE" and "ended" in status["camera"]["fault"]


@pytest.mark.pty
async def test_plan_for_one_object_and_bad_requests() -> None:
    async with daemon("bh8-262") as (_, c):
        full = await c.call("plan")
        obj = full["plan"]["objects"][0]
        x, y = obj["centroid_px"]
        near = await c.call("plan", {"near_px": [x + 3, y - 2], "fresh": False})
        assert near["object"] == obj["id"] and near["frame_id"] == full["frame_id"]
        cases: list[tuple[dict[str, Any], int]] = [
            ({"object": 7}, Code.NO_PLAN),
            ({"near_px": [1, 2, 3]}, Code.INVALID_PARAMS),
            ({"object": 0, "near_px": [1, 2]}, Code.INVALID_PARAMS)]
        for params, code in cases:
            with pytest.raises(RemoteError) as e:
                await c.call("plan", params)
            assert e.value.code == code
        cases = [({"rank": 9}, Code.NO_PLAN), ({"frame_id": 999}, Code.NO_PLAN),
                 ({"rank": "1"}, Code.INVALID_PARAMS)]
        for params, code in cases:
            with pytest.raises(RemoteError) as e:
                await c.call("execute", params)
            assert e.value.code == code
        assert (await c.call("hand.get", {"name": "TSTOP", "motor": 1}))["value"] >= 0
        with pytest.raises(RemoteError) as e:
            await c.call("hand.get", {"name": "TSTOP", "motor": 9})
        assert e.value.code == Code.INVALID_PARAMS
        await c.call("hand.set", {"name": "TSTOP", "motor": 1, "value": 60})
        assert (await c.call("hand.get", {"name": "TSTOP", "motor": 1}))["value"] == 60


@pytest.mark.pty
async def test_continuous_planning_publishes_plans_of_new_frames() -> None:
    async with daemon("bh8-262", **{"daemon.planning": "continuous",
                                    "daemon.plan_interval_s": 0.0}) as (_, c):
        await c.call("subscribe", {"topics": ["plan"]})
        frames: list[int] = []
        async with asyncio.timeout(10.0):
            while len(frames) < 3:
                n = await c.notification()
                if n["method"] == "plan":
                    assert n["params"]["configurations"] == 1
                    frames.append(n["params"]["frame_id"])
        assert frames == sorted(set(frames))  # each plan on a newer frame
        latest = await c.call("plan")  # continuous: the latest plan, no new computation
        assert latest["frame_id"] >= frames[-1]


@pytest.mark.pty
async def test_a_grasp_with_the_external_arm_controller() -> None:
    from graspd.fake.arm import FakeArm
    from graspd.fake.arm_controller import ArmControllerServer

    with short_tmpdir() as d:
        cfg = load_config(None, {**daemon_overrides(d / "g.sock", "bh8-262"),
                                 "arm.kind": "external",
                                 "arm.external_address": f"unix:{d / 'arm.sock'}"})
        svc = Service(cfg, plan_function=oracle_plan)
        assert svc.world is not None
        ctl = ArmControllerServer(FakeArm(svc.world, 3000.0, 3600.0, 0.005), d / "arm.sock")
        await ctl.start()
        task = asyncio.create_task(svc.run())
        try:
            async with asyncio.timeout(15.0):
                while svc.executor.state.value != "IDLE" or not svc.socket.exists():
                    assert not task.done()
                    await asyncio.sleep(0.02)
            c = await RpcClient.connect(svc.socket)
            await c.call("plan")
            started = await c.call("execute", {})
            notes = await action_notes(c, started["action"])
            assert notes[-1]["verdict"] == "held", notes[-1]["reason"]
            moves = [r for r in ctl.requests if r.get("op") == "move"]
            assert [m["pose"]["z_mm"] for m in moves][-3:] == [150.0, 40.0, 100.0]
            await ctl.fault("protective stop")  # the arm faults while holding
            fault = await c.call("status")
            async with asyncio.timeout(5.0):
                while fault["state"] != "FAULT":
                    await asyncio.sleep(0.05)
                    fault = await c.call("status")
            assert "arm lost while HELD" in fault["reason"]
            await c.close()
        finally:
            svc.request_stop()
            # The faulted controller refuses the final stop: the daemon exits 1, saying so.
            assert await asyncio.wait_for(task, 15.0) == 1
            await ctl.close()


@pytest.mark.pty
@pytest.mark.slow
async def test_a_camera_that_goes_silent_is_announced_to_subscribers() -> None:
    async with daemon("bh8-262", **{"camera.frame_timeout_s": 0.3}) as (svc, c):
        await c.call("subscribe", {"topics": ["state"]})
        await asyncio.to_thread(svc.frames.stop)  # the grabber is gone: no new frames
        async with asyncio.timeout(5.0):
            while True:
                n = await c.notification()
                if n["method"] == "state" and n["params"].get("camera"):
                    break
        assert n["params"]["state"] == "IDLE"
        assert n["params"]["camera"].startswith("scene rectangle: no new frame for")
        with pytest.raises(RemoteError) as e:
            await c.call("plan")
        assert e.value.code == Code.CAMERA_FAULT


@pytest.mark.pty
async def test_each_grasp_is_a_row_of_the_log_and_history_serves_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "h.sqlite3"
    async with daemon("bh8-262", **{"history.path": str(db)}) as (svc, c):
        await c.call("plan")
        started = await c.call("execute", {"rank": 1})
        done = (await action_notes(c, started["action"]))[-1]
        h = await c.call("history", {"last": 5})
        code = await asyncio.to_thread(ctl_main, ["--socket", str(svc.socket), "history",
                                                  "--last", "3"])
    assert code == 0
    printed = capsys.readouterr().out
    assert printed.startswith("1 executions: 1 held") and "rectangle" in printed
    assert h["path"] == str(db) and h["summary"]["executions"] == 1
    (row,) = h["rows"]
    assert row["source"] == "daemon" and row["object"] == "rectangle"
    assert row["verdict"] == done["verdict"] == "held"
    assert row["rank"] == 1 and set(row["timings"]) >= {"CLOSING", "LIFTING"}
    assert len(row["actual_contacts"]) == 3 and row["mu"] == 0.5
    assert all(c["normal_n"] > 0 for c in row["actual_contacts"])
    assert row["pose_error"] == {"x_mm": 0.0, "y_mm": 0.0, "theta_deg": 0.0}
