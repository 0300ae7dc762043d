"""The executor state machine against a geometric fake hand, the fake arm and the world."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest
from helpers.daemon_helpers import GeometricHand

from graspd.config import ArmConfig, ExecutorConfig, HandConfig
from graspd.daemon.executor import Executor, Refusal, Refused, State, Target
from graspd.drivers.api import Motor
from graspd.fake.arm import FakeArm
from graspd.fake.world import World, sample_object
from graspd.plan import Configuration

BOX_AT = (300.0, 200.0)
# The box is 200 x 80 mm along x: palm over its centre at theta 0 and spread 0, the thumb
# meets the end at x = 200 and F1/F2 the end at x = 400, each at extension 100 mm.
PLANNED_MM = 100.0


def box_configuration(x: float = BOX_AT[0], y: float = BOX_AT[1], ext: float = PLANNED_MM,
                      **kw: Any) -> Configuration:
    contacts = np.array([[x + ext, y + 25], [x + ext, y - 25], [x - ext, y]])
    return Configuration(object=0, source="triplet", index=0, thumb=2, spread_deg=0.0,
                         extensions_mm=(ext, ext, ext), wrist_x_mm=x, wrist_y_mm=y,
                         theta_deg=0.0, contacts_mm=contacts, focus_mm=np.array([x, y]),
                         FL=0.0, FE=0.0, CD=0.0, Q=0.0, **kw)


class Rig:
    def __init__(self, world: World | None = None, **cfg: Any) -> None:
        self.world = world or World([sample_object("box", *BOX_AT)])
        self.hand = GeometricHand(self.world)
        self.arm = FakeArm(self.world, speed_mm_s=5000.0, turn_speed_deg_s=5000.0,
                           tick_s=0.002)
        self.events: list[tuple[str, dict[str, Any]]] = []
        self.ex = Executor(self.hand, self.arm,
                           ExecutorConfig(**{"settle_s": 0.0, "step_deadline_s": 2.0, **cfg}),
                           ArmConfig(home_mm=[0.0, 0.0, 250.0]),
                           HandConfig(model="bh8-280", init_deadline_s=1.0),
                           listener=lambda topic, p: self.events.append((topic, p)))

    def states(self) -> list[str]:
        return [p["state"] for t, p in self.events if t == "state"]

    def action_events(self) -> list[tuple[str, str]]:
        return [(p["event"], p["state"]) for t, p in self.events if t == "action"]

    async def until(self, *states: State, timeout_s: float = 3.0) -> None:
        async with asyncio.timeout(timeout_s):
            while self.ex.state not in states:
                await asyncio.sleep(0.002)

    async def finished(self) -> None:
        async with asyncio.timeout(3.0):
            while self.ex.action is not None and not self.ex.action.done:
                await asyncio.sleep(0.002)


async def started(**cfg: Any) -> Rig:
    rig = Rig(**cfg)
    assert await rig.ex.start()
    assert rig.ex.state is State.IDLE
    return rig


async def test_full_grasp_lifts_the_box_and_releases_it() -> None:
    rig = await started()
    action = rig.ex.execute(Target(box_configuration(), rank=0, frame_id=7))
    await rig.finished()
    assert action.verdict == "held", action.reason
    assert rig.ex.state is State.HELD
    assert rig.states() == ["INITIALIZING", "IDLE", "PRESHAPING", "APPROACHING", "CLOSING",
                            "HOLDING", "LIFTING", "HELD"]
    assert rig.action_events() == [("step", "PRESHAPING"), ("step", "APPROACHING"),
                                   ("step", "CLOSING"), ("step", "HOLDING"), ("step", "LIFTING"),
                                   ("done", "HELD")]
    fingers = action.steps[2].detail["fingers"]
    for name in ("F1", "F2", "F3"):
        assert fingers[name]["extension_mm"] == pytest.approx(PLANNED_MM, abs=0.05)
        assert fingers[name]["reason"] == "contact"
    box = rig.world.objects[0]
    assert box.z_mm == pytest.approx(60.0)  # lifted by lift_mm with the palm
    release = rig.ex.release()
    await rig.finished()
    assert release.verdict == "released"
    assert rig.ex.state is State.IDLE
    assert rig.world.objects[0].z_mm == 0.0
    assert rig.world.palm.z_mm == pytest.approx(250.0)  # back home


async def test_object_not_where_planned_fails_and_opens() -> None:
    rig = await started()
    rig.world.clear_objects()
    rig.world.add_object(sample_object("box", BOX_AT[0] + 30.0, BOX_AT[1]))
    action = rig.ex.execute(Target(box_configuration(), rank=0))
    await rig.finished()
    assert action.verdict == "failed"
    assert "contacts do not match the plan" in (action.reason or "")
    assert "F3 stopped at 70.0 mm, planned 100.0 mm" in (action.reason or "")
    assert rig.ex.state is State.IDLE
    assert rig.states()[-2:] == ["RELEASING", "IDLE"]
    assert rig.hand.calls.count("open") == 1
    assert rig.world.objects[0].z_mm == 0.0


async def test_no_object_at_all_is_a_miss() -> None:
    rig = await started()
    rig.world.clear_objects()
    action = rig.ex.execute(Target(box_configuration(), rank=3))
    await rig.finished()
    assert action.verdict == "failed"
    assert "F1 closed to its limit without contact" in (action.reason or "")


async def test_a_grip_that_does_not_hold_is_dropped() -> None:
    world = World([sample_object("box", *BOX_AT)], hold_strain_frac=0.9)
    rig = Rig(world)
    assert await rig.ex.start()
    action = rig.ex.execute(Target(box_configuration(), rank=0))
    await rig.finished()
    assert action.verdict == "dropped"
    assert "strain fell to 0" in (action.reason or "")
    assert rig.ex.state is State.IDLE


async def test_estop_during_the_close_latches() -> None:
    rig = await started()
    rig.hand.close_delay_s = 1.0
    action = rig.ex.execute(Target(box_configuration(), rank=0))
    await rig.until(State.CLOSING)
    async with asyncio.timeout(3.0):  # the hand's (1 s long) close has begun
        while "close" not in rig.hand.calls:
            await asyncio.sleep(0.002)
    stops = rig.hand.stops
    await rig.ex.estop("test")
    assert rig.ex.state is State.ESTOP
    assert rig.hand.stops == stops + 1
    assert action.verdict == "aborted"
    assert "E-stop in CLOSING" in (action.reason or "")
    for attempt in (lambda: rig.ex.execute(Target(box_configuration(), rank=0)),
                    rig.ex.release):
        with pytest.raises(Refused) as e:
            attempt()
        assert e.value.why is Refusal.ESTOP
    await asyncio.sleep(0.05)
    assert rig.ex.state is State.ESTOP  # nothing unlatches it by itself
    assert await rig.ex.reset()
    assert rig.ex.state is State.IDLE
    assert "close" not in rig.hand.calls[rig.hand.calls.index("stop"):]


async def test_hand_unplugged_during_close_faults_and_does_not_resume() -> None:
    rig = await started()
    rig.hand.unplug_in = "close"
    action = rig.ex.execute(Target(box_configuration(), rank=0))
    await rig.finished()
    assert rig.ex.state is State.FAULT
    assert action.verdict == "failed"
    assert "link lost during close" in (rig.ex.reason or "")
    assert rig.hand.calls[-1] == "stop"
    with pytest.raises(Refused) as e:
        rig.ex.execute(Target(box_configuration(), rank=0))
    assert e.value.why is Refusal.STATE
    rig.hand.unplug_in = None
    mark = len(rig.hand.calls)
    assert await rig.ex.reset()
    await asyncio.sleep(0.05)
    assert rig.ex.state is State.IDLE
    assert rig.hand.calls[mark:] == ["disconnect", "connect", "initialize"]


async def test_a_missed_step_deadline_is_a_fault() -> None:
    rig = await started(step_deadline_s=0.2)
    rig.hand.close_delay_s = 1.0
    rig.ex.execute(Target(box_configuration(), rank=0))
    await rig.until(State.FAULT)
    assert "CLOSING did not finish within 0.2 s" in (rig.ex.reason or "")
    assert rig.hand.calls[-1] == "stop"


async def test_stop_while_holding_is_a_fault_and_busy_requests_are_refused() -> None:
    rig = await started()
    rig.hand.close_delay_s = 0.3
    rig.ex.execute(Target(box_configuration(), rank=0))
    with pytest.raises(Refused) as e:
        rig.ex.execute(Target(box_configuration(), rank=1))
    assert e.value.why is Refusal.BUSY
    with pytest.raises(Refused):
        await rig.ex.set_property(Motor.F1, "TSTOP", 50)
    await rig.until(State.CLOSING)
    await rig.ex.stop("test")
    assert rig.ex.state is State.FAULT
    assert "stopped by test in CLOSING" in (rig.ex.reason or "")


async def test_unexecutable_configurations_are_refused_before_moving() -> None:
    rig = await started()
    calls = len(rig.hand.calls)
    for bad, word in [(box_configuration(reachable=False, reason="F2 crosses the object"),
                       "not reachable: F2 crosses"),
                      (box_configuration(hand="parallel_jaw"), "parallel_jaw"),
                      (box_configuration(ext=300.0), "outside the finger's")]:
        with pytest.raises(Refused) as e:
            rig.ex.execute(Target(bad, rank=4))
        assert e.value.why is Refusal.TARGET and word in str(e.value)
    assert rig.ex.state is State.IDLE and len(rig.hand.calls) == calls


async def test_health_check_notices_a_lost_hand_while_idle() -> None:
    rig = await started()
    rig.hand.unplug_in = "read_temperature"
    await rig.ex.check_health()
    assert rig.ex.state is State.FAULT
    assert "hand lost while IDLE" in (rig.ex.reason or "")


async def test_estop_during_initialisation_wins() -> None:
    rig = Rig()
    initialising = asyncio.Event()

    async def slow_init(deadline_s: float) -> None:
        initialising.set()
        await asyncio.sleep(0.5)

    rig.hand.initialize = slow_init  # type: ignore[method-assign]
    start = asyncio.create_task(rig.ex.start())
    await asyncio.wait_for(initialising.wait(), 5.0)  # the hand is in its (slow) HI
    await rig.ex.estop("test")
    assert not await start
    assert rig.ex.state is State.ESTOP
