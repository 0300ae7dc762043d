"""SerialHand against the fake BH8-262 over a real pty: full cycle, faults, stop, baud."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from dataclasses import dataclass

import pytest

from graspd.drivers.api import FINGERS, CloseParams, Motor, StopReason
from graspd.drivers.bh262 import SerialHand
from graspd.errors import (
    CommunicationError,
    HandFaultError,
    HandTimeoutError,
    InputError,
    ProtocolError,
)
from graspd.fake.bh262 import Fake262, Fake262Options
from graspd.fake.clock import ScaledClock
from graspd.fake.faults import FaultPlan
from graspd.fake.hand_sim import HandSim
from graspd.fake.world import World, sample_object
from graspd.kinematics import LinkModel

pytestmark = pytest.mark.pty

FAST_BAUD = 115200


@dataclass
class Rig:
    sim: HandSim
    fake: Fake262
    hand: SerialHand

    def inject(self, spec_at_next: str, offset: int = 1) -> None:
        """Arm a fault for the exchange ``offset`` after the ones seen so far."""
        n = self.fake.exchanges + offset
        self.fake.faults = FaultPlan.parse(spec_at_next.replace("N", str(n)))


@contextlib.asynccontextmanager
async def rig(*, world: World | None = None, faults: str = "", echo_cr: bool = True,
              baud: int = FAST_BAUD, speed: float = 20.0,
              exchange_timeout_s: float = 0.3) -> AsyncIterator[Rig]:
    plan = FaultPlan.parse(faults)
    sim = HandSim("bh8-262", clock=ScaledClock(speed), world=world, faults=plan)
    fake = Fake262(sim, plan, Fake262Options(baud=baud, echo_cr=echo_cr))
    path = fake.open_pty()
    hand = SerialHand(path, baud=baud, exchange_timeout_s=exchange_timeout_s,
                      resync_quiet_s=0.02, stop_timeout_s=0.5)
    try:
        await hand.connect()
        yield Rig(sim, fake, hand)
    finally:
        with contextlib.suppress(Exception):
            await hand.disconnect()
        fake.stop()


CLOSE = CloseParams({m: 40.0 for m in FINGERS}, strain_threshold=60, tstop_ms=50,
                    deadline_s=3.0)


@pytest.mark.parametrize("echo_cr", [True, False])
async def test_full_cycle_on_a_box(echo_cr: bool) -> None:
    links = LinkModel()
    async with rig(world=World([sample_object("box")]), echo_cr=echo_cr) as r:
        await r.hand.initialize(5.0)
        await r.hand.preshape_mm(0.0, {m: 140.0 for m in FINGERS}, 5.0)
        pos = await r.hand.read_positions()
        for m in FINGERS:
            assert links.extension_mm(pos[m]) == pytest.approx(140.0, abs=0.1)
        result = await r.hand.close_until_contact(CLOSE)
        for m in FINGERS:
            assert result[m].reason is StopReason.CONTACT
            assert result[m].strain > 60
            # the box's ends are 100 mm from each pivot along the closing lines
            assert links.extension_mm(result[m].position_deg) == pytest.approx(100.0, abs=2.0)
        await r.hand.open(5.0)
        pos = await r.hand.read_positions()
        assert all(pos[m] == 0.0 for m in FINGERS)
        assert 20.0 < await r.hand.read_temperature() < 40.0
        assert r.sim.all_stopped()


async def test_nothing_to_touch_reaches_the_limit_and_a_jammed_finger_stalls() -> None:
    async with rig(faults="stall=2@40deg") as r:
        await r.hand.initialize(5.0)
        result = await r.hand.close_until_contact(CLOSE)
        assert result[Motor.F1].reason is StopReason.LIMIT
        assert result[Motor.F3].reason is StopReason.LIMIT
        assert result[Motor.F1].position_deg == pytest.approx(142.4)
        assert result[Motor.F2].reason is StopReason.STALL
        assert result[Motor.F2].position_deg == pytest.approx(40.0)
        assert result[Motor.F2].strain == 0
        assert r.sim.all_stopped()


async def test_blocked_preshape_is_a_hand_fault() -> None:
    async with rig(faults="stall=1@20deg") as r:
        await r.hand.initialize(5.0)
        with pytest.raises(HandFaultError, match="ERR 16"):
            await r.hand.preshape(0.0, {Motor.F1: 30.0}, 5.0)
        assert r.sim.all_stopped()
        assert (await r.hand.read_positions())[Motor.F1] == pytest.approx(20.0)


async def test_properties_and_hold() -> None:
    async with rig() as r:
        await r.hand.set_property(Motor.F2, "MCV", 77)
        assert await r.hand.get_property(Motor.F2, "MCV") == 77
        assert r.sim.get(2, "MCV") == 77
        assert await r.hand.get_property(None, "BAUD") == 96
        with pytest.raises(HandFaultError, match="refused '1FSET MCV 5': ERR"):
            await r.hand.set_property(Motor.F1, "MCV", 5)  # below 16: the hand refuses
        with pytest.raises(HandFaultError, match="refused '1FSET P 5': ERR"):
            await r.hand.set_property(Motor.F1, "P", 5)  # read-only
        with pytest.raises(InputError, match="bad property name 'bad name'"):
            await r.hand.get_property(Motor.F1, "bad name")
        assert r.sim.get(1, "MCV") == 100  # the refused writes changed nothing
        await r.hand.hold(True)
        assert all(r.sim.get(m, "HOLD") == 1 and r.sim.mode(m) == 3 for m in FINGERS)
        await r.hand.hold(False)
        assert all(r.sim.mode(m) == 0 for m in FINGERS)
        assert (await r.hand.read_strain()) == {Motor.F1: 0, Motor.F2: 0, Motor.F3: 0}


async def test_bad_close_parameters_change_nothing() -> None:
    async with rig() as r:
        with pytest.raises(InputError, match="velocity 5000 deg/s outside"):
            await r.hand.close_until_contact(CloseParams({Motor.F1: 5000.0}, 60, 50, 1.0))
        with pytest.raises(InputError, match="for fingers only"):
            await r.hand.close_until_contact(CloseParams({Motor.SPREAD: 40.0}, 60, 50, 1.0))
        with pytest.raises(InputError, match="strain threshold 300 outside"):
            await r.hand.close_until_contact(CloseParams({Motor.F1: 40.0}, 300, 50, 1.0))
        assert r.sim.get(1, "MCV") == 100 and r.sim.get(1, "HSG") == 256


# ---- faults: each is a typed error within its deadline, and the hand is left stopped --------

@pytest.mark.slow
async def test_dropped_reply_times_out_and_stops_the_hand() -> None:
    async with rig(world=World([sample_object("box")])) as r:
        await r.hand.initialize(5.0)
        r.inject("drop@N", offset=2)  # the close command after its FSET
        with pytest.raises(HandTimeoutError, match="close"):
            await r.hand.close_until_contact(
                CloseParams({m: 25.6 for m in FINGERS}, 60, 50, 1.0))
        assert r.sim.all_stopped()
        assert all(r.sim.stop_reason(m) in ("strain", "terminated") for m in FINGERS)
        await r.hand.read_positions()  # the line resynchronises on the next exchange


@pytest.mark.slow
async def test_dropped_reply_during_motion_terminates_the_move() -> None:
    async with rig(speed=1.0) as r:
        await r.hand.preshape(0.0, {m: 80.0 for m in FINGERS}, 5.0)  # ~1 s of motion
        r.inject("drop@N")
        with pytest.raises(HandTimeoutError, match="open"):
            # opening takes ~1 s: the 0.1 s deadline and the T after it come long before
            await r.hand.open(0.1)
        assert r.sim.all_stopped()
        for m in FINGERS:  # T stopped every finger part-way
            assert r.sim.stop_reason(m) == "terminated"
            assert 0.0 < r.sim.position_deg(m) < 80.0


@pytest.mark.slow
async def test_delayed_reply_beyond_the_deadline_times_out() -> None:
    async with rig() as r:
        r.inject("delay_ms=900@N")
        with pytest.raises(HandTimeoutError, match="FGET P"):
            await r.hand.read_positions()
        assert r.sim.all_stopped()
        # a delay within the 0.3 s deadline is fine
        r.inject("delay_ms=30@N", offset=2)  # +1 is the resync CR before it
        assert (await r.hand.read_positions())[Motor.F1] == 0.0


async def test_garbage_is_a_protocol_error() -> None:
    async with rig() as r:
        r.inject("garbage@N")
        with pytest.raises(ProtocolError, match="bad reply to '123FGET SG'"):
            await r.hand.read_strain()
        assert r.sim.all_stopped()
        assert await r.hand.read_strain() == {Motor.F1: 0, Motor.F2: 0, Motor.F3: 0}


async def test_unplug_mid_command_is_a_communication_error() -> None:
    async with rig(world=World([sample_object("box")])) as r:
        await r.hand.initialize(5.0)
        r.inject("unplug@N", offset=2)
        with pytest.raises(CommunicationError):
            await r.hand.close_until_contact(CLOSE)
        # nobody can send T now: the hand finishes its move by the termination rules
        assert r.sim.wait_until_stopped([1, 2, 3, 4], timeout_s=5.0)
        with pytest.raises(CommunicationError):
            await r.hand.read_positions()
        assert not r.hand.connected


async def test_over_temperature_is_a_hand_fault() -> None:
    async with rig() as r:
        await r.hand.initialize(5.0)
        r.inject("overtemp@N", offset=2)
        with pytest.raises(HandFaultError, match="over temperature"):
            await r.hand.close_until_contact(CLOSE)
        assert r.sim.all_stopped() and r.sim.overtemp
        assert await r.hand.read_temperature() > 65.0


async def test_no_hand_on_the_line_is_a_timeout_at_connect() -> None:
    sim = HandSim("bh8-262")
    fake = Fake262(sim, options=Fake262Options(baud=FAST_BAUD))
    path = fake.open_pty()
    try:
        hand = SerialHand(path, baud=9600, exchange_timeout_s=0.2)  # wrong rate: no answer
        with pytest.raises(HandTimeoutError, match="no prompt"):
            await hand.connect()
        assert not hand.connected
    finally:
        fake.stop()
    with pytest.raises(CommunicationError, match="cannot open"):
        await SerialHand("/dev/does-not-exist", exchange_timeout_s=0.2).connect()


async def test_stop_during_a_blocking_close_terminates_it() -> None:
    async with rig(speed=1.0, exchange_timeout_s=0.5) as r:
        task = asyncio.create_task(r.hand.close_until_contact(
            CloseParams({m: 20.0 for m in FINGERS}, 60, 50, 10.0)))
        async with asyncio.timeout(5.0):
            while not r.sim.is_moving(1):
                await asyncio.sleep(0.01)
        await r.hand.stop()
        result = await asyncio.wait_for(task, 5.0)
        assert r.sim.all_stopped()
        assert all(r.sim.stop_reason(m) == "terminated" for m in FINGERS)
        assert all(result[m].reason is StopReason.STALL for m in FINGERS)
        await r.hand.stop()  # and the line is usable again
        assert r.sim.all_stopped()


async def test_baud_change_and_a_slow_line() -> None:
    async with rig(baud=FAST_BAUD) as r:
        r.hand.baud_switch_wait_s = 0.05
        await r.hand.set_property(None, "BAUD", 96)
        assert r.fake.baud == 9600 and r.hand.baud == 9600
        # one exchange at the default 9600 baud, paced at ~1 ms per byte
        assert await r.hand.read_positions() == {m: 0.0 for m in Motor}
        assert r.sim.get_global("BAUD") == 96
