"""Faults at several points of a grasp: the FAULT reason names the real cause, motors stop.

The geometric hand is told to fail at one named call (a dropped reply, a hang past the step
deadline, an unplug, or a temperature over ``hand.max_temp_c``); the executor must stop the
hand and the arm and say what failed: the driver's message (which command, which device),
not a step deadline's.
"""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
from helpers.daemon_helpers import GeometricHand
from helpers.grasp_targets import BOX_AT, box_configuration

from graspd.config import ArmConfig, ExecutorConfig, HandConfig
from graspd.daemon.executor import Executor, State, Target
from graspd.daemon.telemetry import HandTelemetry
from graspd.drivers.api import CloseParams, FingerResult, Motor
from graspd.errors import CommunicationError, HandTimeoutError
from graspd.fake.arm import FakeArm
from graspd.fake.world import World, sample_object

DROPPED = "BH8-262: no reply to 'C' within 0.50 s"


class FaultyHand(GeometricHand):
    """Fails call ``fail_in`` ("name:n", the n-th) as ``how``: drop, hang, unplug; or runs hot."""

    def __init__(self, world: World, fail_in: str, how: str) -> None:
        super().__init__(world)
        self.model = "bh8-262"
        self.fail_in, self.how = fail_in, how
        self.hot = False
        self.seen: dict[str, int] = {}
        self.temperatures_read = 0

    async def _maybe_fail(self, name: str) -> None:
        self.seen[name] = self.seen.get(name, 0) + 1
        if f"{name}:{self.seen[name]}" != self.fail_in:
            return
        if self.how == "hot":
            self.hot = True
            return
        if self.how == "drop":
            raise HandTimeoutError(DROPPED.replace("'C'", repr(_COMMAND[name])))
        if self.how == "unplug":
            raise CommunicationError(f"BH8-262 on /dev/ttyUSB0: unplugged during {name}")
        await asyncio.sleep(3600)  # hang: only the step deadline ends it

    async def preshape(self, spread_deg: float, finger_deg: Any, deadline_s: float) -> None:
        await self._maybe_fail("preshape")
        await super().preshape(spread_deg, finger_deg, deadline_s)

    async def close_until_contact(self, params: CloseParams) -> dict[Motor, FingerResult]:
        await self._maybe_fail("close")
        return await super().close_until_contact(params)

    async def hold(self, enable: bool) -> None:
        await self._maybe_fail("hold")
        await super().hold(enable)

    async def read_strain(self) -> dict[Motor, int]:
        await self._maybe_fail("read_strain")
        return await super().read_strain()

    async def read_temperature(self) -> float:
        self._call("read_temperature")
        self.temperatures_read += 1
        return 80.0 if self.hot else 30.0


_COMMAND = {"preshape": "M", "close": "C", "hold": "FSET HSG", "read_strain": "FGET SG"}


async def run_to_fault(fail_in: str, how: str) -> tuple[Executor, FaultyHand, FakeArm]:
    world = World([sample_object("box", *BOX_AT)])
    hand = FaultyHand(world, fail_in, how)
    arm = FakeArm(world, speed_mm_s=5000.0, turn_speed_deg_s=5000.0, tick_s=0.002)
    ex = Executor(hand, arm, ExecutorConfig(settle_s=0.0, step_deadline_s=0.5),
                  ArmConfig(home_mm=[0.0, 0.0, 250.0]),
                  HandConfig(model="bh8-262", init_deadline_s=1.0, max_temp_c=65.0))
    assert await ex.start()
    action = ex.execute(Target(box_configuration(), rank=0))
    async with asyncio.timeout(10.0):
        while not action.done:
            await asyncio.sleep(0.002)
    return ex, hand, arm


@pytest.mark.parametrize(("fail_in", "state"), [("preshape:1", "PRESHAPING"),
                                                ("close:1", "CLOSING"), ("hold:1", "HOLDING"),
                                                ("read_strain:2", "LIFTING")])
async def test_a_dropped_reply_faults_with_the_command_that_got_no_reply(
        fail_in: str, state: str) -> None:
    ex, hand, _ = await run_to_fault(fail_in, "drop")
    assert ex.state is State.FAULT
    command = _COMMAND[fail_in.split(":")[0]]
    assert ex.reason == f"{state}: BH8-262: no reply to {command!r} within 0.50 s"
    assert hand.stops >= 1
    assert ex.action is not None and ex.action.verdict == "failed"


@pytest.mark.parametrize(("fail_in", "state"), [("preshape:1", "PRESHAPING"),
                                                ("close:1", "CLOSING")])
async def test_a_hang_past_the_step_deadline_says_which_step(fail_in: str, state: str) -> None:
    ex, hand, _ = await run_to_fault(fail_in, "hang")
    assert ex.reason == f"{state}: {state} did not finish within 0.5 s"
    assert hand.stops >= 1


@pytest.mark.parametrize(("fail_in", "state"), [("close:1", "CLOSING"), ("hold:1", "HOLDING")])
async def test_an_unplug_names_the_device(fail_in: str, state: str) -> None:
    ex, hand, _ = await run_to_fault(fail_in, "unplug")
    assert ex.reason == f"{state}: BH8-262 on /dev/ttyUSB0: unplugged during {fail_in[:-2]}"
    assert hand.stops >= 1


@pytest.mark.parametrize(("hot_from", "state"), [("preshape:1", "PRESHAPING"),
                                                 ("close:1", "CLOSING"),
                                                 ("read_strain:2", "LIFTING")])
async def test_an_overheating_hand_faults_instead_of_holding(hot_from: str, state: str) -> None:
    ex, hand, _ = await run_to_fault(hot_from, "hot")
    assert ex.state is State.FAULT
    assert ex.reason == (f"{state}: bh8-262: over temperature, 80.0 C "
                         "(hand.max_temp_c = 65 C)")
    assert ex.action is not None and ex.action.verdict == "failed"
    assert hand.stops >= 1


async def test_the_health_check_faults_a_hot_idle_hand() -> None:
    world = World([sample_object("box", *BOX_AT)])
    hand = FaultyHand(world, "", "hot")
    arm = FakeArm(world, speed_mm_s=5000.0, turn_speed_deg_s=5000.0, tick_s=0.002)
    ex = Executor(hand, arm, ExecutorConfig(), ArmConfig(home_mm=[0.0, 0.0, 250.0]),
                  HandConfig(model="bh8-262", init_deadline_s=1.0, max_temp_c=65.0))
    assert await ex.start()
    await ex.check_health()
    assert ex.state is State.IDLE
    hand.hot = True
    await ex.check_health()
    assert ex.state is State.FAULT
    assert ex.reason == ("hand fault while IDLE: bh8-262: over temperature, 80.0 C "
                         "(hand.max_temp_c = 65 C)")


async def _idle_executor(health_interval_s: float) -> tuple[FaultyHand, Executor]:
    """A started executor (IDLE) over a hand that counts its temperature reads."""
    world = World([sample_object("box", *BOX_AT)])
    hand = FaultyHand(world, "", "hot")
    arm = FakeArm(world, speed_mm_s=5000.0, turn_speed_deg_s=5000.0, tick_s=0.002)
    ex = Executor(hand, arm, ExecutorConfig(health_interval_s=health_interval_s),
                  ArmConfig(home_mm=[0.0, 0.0, 250.0]),
                  HandConfig(model="bh8-262", init_deadline_s=1.0))
    assert await ex.start()
    return hand, ex


async def test_property_reads_cannot_starve_the_health_check() -> None:
    hand, ex = await _idle_executor(health_interval_s=1e-9)
    before = hand.temperatures_read
    for _ in range(5):  # a 1 ns interval: every read finds the health check overdue
        await ex.get_property(Motor.F1, "P")
    assert hand.temperatures_read - before == 5


async def test_a_zero_health_interval_means_never_even_for_property_reads() -> None:
    hand, ex = await _idle_executor(health_interval_s=0.0)
    before = hand.temperatures_read
    await ex.get_property(Motor.F1, "P")
    assert hand.temperatures_read == before


async def test_a_reading_that_runs_an_overdue_health_check_asks_the_temperature_once() -> None:
    hand, ex = await _idle_executor(health_interval_s=1e-9)
    telemetry = HandTelemetry(ex, lambda r: None, lambda: 1, rate_hz=10.0,
                              strain_full_scale=255)
    before = hand.temperatures_read
    reading = await telemetry.reading()
    assert not reading["stale"] and reading["temperature_c"] == {"hand": 30.0}
    assert hand.temperatures_read - before == 1  # the health check's read serves the reading
