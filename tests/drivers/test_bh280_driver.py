"""CanHand against the fake pucks over python-can virtual (and slcan on a pty): the full grasp
cycle, the checks of initialisation, and every CAN fault of the fault plan."""

from __future__ import annotations

import asyncio
import sys
import threading
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass

import can
import pytest

from graspd.config import HandCanConfig, HandConfig
from graspd.drivers.api import FINGERS, CloseParams, Motor, StopReason
from graspd.drivers.bh280 import CanHand
from graspd.drivers.bh280_link import check_ids
from graspd.drivers.factory import can_hand
from graspd.errors import (
    CommunicationError,
    HandFaultError,
    HandTimeoutError,
    InputError,
    ProtocolError,
)
from graspd.fake.bh280 import VirtualFake
from graspd.fake.clock import ScaledClock
from graspd.fake.faults import FaultPlan
from graspd.fake.hand_sim import HandSim
from graspd.fake.slcan_pty import serve_slcan_pty
from graspd.fake.world import World, sample_object
from graspd.kinematics import LinkModel
from graspd.protocol import bh280 as codec

WAKE_S = 0.05
CONTACT_DEG = LinkModel().inner_deg(100.0)  # the box's ends are at extension 100 mm at spread 0
CT_DEG = 195000 / (4096 * 125 / 360)  # pyHand's close target, in degrees
THRESHOLD = 1000  # strain counts (of 4095)


def config(exchange_timeout_s: float = 0.15, **can: object) -> HandConfig:
    """A BH8-280 config with fast waits; ``can`` are ``[hand.can]`` keys."""
    fast: dict[str, object] = dict(wake_time_s=WAKE_S, wake_window_s=0.5, wake_spacing_s=0.001,
                                   poll_interval_s=0.005)
    fast.update(can)
    return HandConfig(model="bh8-280", exchange_timeout_s=exchange_timeout_s,
                      can=HandCanConfig(**fast))  # type: ignore[arg-type]


@dataclass
class Rig:
    sim: HandSim
    fake: VirtualFake
    hand: CanHand

    def inject(self, kind: str, offset: int) -> None:
        """Arm fault ``kind`` (e.g. ``drop``, ``delay_ms=400``) ``offset`` host frames ahead."""
        self.fake.pucks.faults = FaultPlan.parse(f"{kind}@{self.fake.pucks.exchanges + offset}")


def make_sim(world: World | None = None, faults: FaultPlan | None = None) -> HandSim:
    return HandSim("bh8-280", clock=ScaledClock(10.0), world=world, faults=faults)


@pytest.fixture
async def rig_factory() -> AsyncIterator[Callable[..., Rig]]:
    made: list[Rig] = []

    def make(world: World | None = None, faults: str = "", **cfg: object) -> Rig:
        plan = FaultPlan.parse(faults)
        sim = make_sim(world, plan)
        fake = VirtualFake(sim, plan, wake_time_s=WAKE_S)
        rig = Rig(sim, fake, can_hand(config(**cfg), fake.open_bus))
        made.append(rig)
        return rig

    yield make
    for rig in made:
        await rig.hand.disconnect()
        rig.fake.close()


async def ready(make: Callable[..., Rig], **kw: object) -> Rig:
    rig = make(**kw)
    await rig.hand.connect()
    await rig.hand.initialize(5.0)
    return rig


def box_world() -> World:
    return World([sample_object("box")])


async def until(condition: Callable[[], bool], timeout_s: float = 5.0) -> None:
    """Poll ``condition`` (bounded: a test that waits forever is a hung CI job)."""
    async with asyncio.timeout(timeout_s):
        while not condition():
            await asyncio.sleep(0.005)


CLOSE = CloseParams({m: 60.0 for m in FINGERS}, THRESHOLD, 50, 5.0)


async def grasp_cycle(hand: CanHand, sim: HandSim | None) -> None:
    """init -> preshape -> close until contact on the box -> open; ``sim`` checked if given."""
    await hand.initialize(5.0)
    assert all(v == pytest.approx(0.0, abs=0.01) for v in (await hand.read_positions()).values())
    await hand.preshape(0.0, {m: 20.0 for m in FINGERS}, 5.0)
    pos = await hand.read_positions()
    assert [round(pos[m], 1) for m in FINGERS] == [20.0, 20.0, 20.0]
    results = await hand.close_until_contact(CLOSE)
    for m in FINGERS:
        r = results[m]
        assert r.reason is StopReason.CONTACT
        assert r.strain > THRESHOLD
        assert CONTACT_DEG <= r.position_deg <= CONTACT_DEG + 2.0  # at most the full squeeze
        assert sim is None or sim.snapshot().motor(m).contact_object == 0
    strain = await hand.read_strain()
    assert set(strain) == set(FINGERS) and all(s > THRESHOLD for s in strain.values())
    await hand.open(5.0)
    pos = await hand.read_positions()
    assert all(pos[m] == pytest.approx(0.0, abs=0.01) for m in FINGERS)
    assert sim is None or sim.all_stopped()


async def test_full_cycle_on_virtual_bus(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory(world=box_world())
    await rig.hand.connect()
    await grasp_cycle(rig.hand, rig.sim)
    # the HSG/TSTOP/MV the close wrote are restored
    assert [rig.sim.get(m, "HSG") for m in FINGERS] == [0, 0, 0]
    assert [rig.sim.get(m, "MV") for m in FINGERS] == [200, 200, 200]
    assert [rig.sim.get(m, "TSTOP") for m in FINGERS] == [50, 50, 50]


def slcan_hand(path: str, **cfg: object) -> CanHand:
    """CanHand on python-can's slcan interface at ``path`` (no 2 s wait after opening)."""
    return can_hand(config(**cfg), lambda: can.Bus(interface="slcan", channel=path,
                                                   bitrate=1000000, sleep_after_open=0))


async def cycle_and_disconnect(hand: CanHand, sim: HandSim | None) -> None:
    await hand.connect()
    try:
        await grasp_cycle(hand, sim)
    finally:
        await hand.disconnect()


@pytest.mark.pty
@pytest.mark.slow
async def test_full_cycle_over_slcan_pty() -> None:
    sim = make_sim(box_world())
    path, stop = serve_slcan_pty(sim, None, wake_time_s=WAKE_S)
    try:
        await cycle_and_disconnect(slcan_hand(path, exchange_timeout_s=0.3), sim)
    finally:
        stop()


@pytest.mark.slow
@pytest.mark.subprocess
async def test_full_cycle_against_the_fake_hand_process() -> None:
    """``graspd fake-hand --model bh8-280`` in its own process; python-can slcan on its pty."""
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "graspd", "fake-hand", "--model", "bh8-280", "--object", "box",
        "--speed", "10", stdout=asyncio.subprocess.PIPE)
    try:
        assert proc.stdout is not None
        path = (await asyncio.wait_for(proc.stdout.readline(), 60.0)).decode().strip()
        await cycle_and_disconnect(
            slcan_hand(path, wake_time_s=1.0, wake_window_s=2.0,
                       exchange_timeout_s=0.5), None)  # the process's pucks wake in 1 s
    finally:
        if proc.returncode is None:
            proc.terminate()
        try:
            await asyncio.wait_for(proc.wait(), 10.0)
        except TimeoutError:  # never leave the fake behind
            proc.kill()
            await proc.wait()
    assert proc.returncode == 0  # a clean exit on SIGTERM


async def test_host_id_6(rig_factory: Callable[..., Rig]) -> None:
    rig = await ready(rig_factory, host_id=6)
    assert await rig.hand.get_property(Motor.F3, "CTS") == 4096


async def test_close_without_object_reaches_limit(rig_factory: Callable[..., Rig]) -> None:
    rig = await ready(rig_factory)
    results = await rig.hand.close_until_contact(
        CloseParams({Motor.F1: 120.0, Motor.F3: 120.0}, THRESHOLD, 50, 5.0))
    assert set(results) == {Motor.F1, Motor.F3}
    for r in results.values():
        assert r.reason is StopReason.LIMIT and r.strain == 0
        assert r.position_deg == pytest.approx(CT_DEG, abs=0.01)
    assert rig.sim.get(2, "P") == 0  # F2 was not asked to move


async def test_stall_fault_classified_as_stall(rig_factory: Callable[..., Rig]) -> None:
    rig = await ready(rig_factory, world=box_world(), faults="stall=2@30deg")
    results = await rig.hand.close_until_contact(CLOSE)
    assert results[Motor.F2].reason is StopReason.STALL
    assert results[Motor.F2].position_deg == pytest.approx(30.0, abs=0.1)
    assert results[Motor.F1].reason is StopReason.CONTACT
    assert results[Motor.F3].reason is StopReason.CONTACT


async def test_preshape_that_stalls_is_a_fault(rig_factory: Callable[..., Rig]) -> None:
    rig = await ready(rig_factory, faults="stall=1@30deg")
    with pytest.raises(HandFaultError, match=r"F1 stopped at 30\.0 deg"):
        await rig.hand.preshape(90.0, {Motor.F1: 60.0, Motor.F2: 60.0}, 5.0)
    assert rig.sim.all_stopped()


async def test_preshape_rejects_out_of_range_and_moves_nothing(
        rig_factory: Callable[..., Rig]) -> None:
    rig = await ready(rig_factory)
    await rig.hand.preshape(45.0, {}, 5.0)
    before = rig.sim.snapshot()
    with pytest.raises(InputError, match="outside its range"):
        await rig.hand.preshape(10.0, {Motor.F1: 170.0}, 5.0)
    with pytest.raises(InputError, match=r"for fingers F1\.\.F3 only"):
        await rig.hand.close_until_contact(CloseParams({Motor.SPREAD: 10.0}, 0, 50, 1.0))
    with pytest.raises(InputError, match=r"tstop_ms must be 1\.\.32767"):
        await rig.hand.close_until_contact(CloseParams({Motor.F1: 10.0}, 0, 0, 1.0))
    after = rig.sim.snapshot()
    assert [m.p for m in after.motors] == [m.p for m in before.motors]
    assert after.motor(4).mode == codec.Mode.PID  # the spread still holds (HOLD = 1)


async def test_motion_deadline_stops_the_hand(rig_factory: Callable[..., Rig]) -> None:
    rig = await ready(rig_factory)
    with pytest.raises(HandTimeoutError, match="still moving at the deadline"):
        await rig.hand.close_until_contact(CloseParams({m: 5.0 for m in FINGERS}, 0, 50, 0.05))
    assert rig.sim.all_stopped()
    assert [rig.sim.get(m, "HSG") for m in FINGERS] == [0, 0, 0]


async def test_stop_and_hold(rig_factory: Callable[..., Rig]) -> None:
    rig = await ready(rig_factory)
    await rig.hand.hold(True)
    assert [rig.sim.mode(m) for m in FINGERS] == [codec.Mode.PID] * 3
    assert [rig.sim.get(m, "HOLD") for m in FINGERS] == [1, 1, 1]
    await rig.hand.hold(False)
    assert [rig.sim.mode(m) for m in FINGERS] == [codec.Mode.IDLE] * 3
    await rig.hand.set_property(Motor.F1, "MV", 10)
    rig.sim.command([1, 2, 3], "C")
    assert not rig.sim.all_stopped()
    await rig.hand.stop()
    assert rig.sim.all_stopped()
    assert [rig.sim.mode(m) for m in (1, 2, 3, 4)] == [0, 0, 0, 0]


async def test_stop_reaches_the_pucks_while_a_close_runs(rig_factory: Callable[..., Rig]) -> None:
    rig = await ready(rig_factory)
    task = asyncio.create_task(rig.hand.close_until_contact(
        CloseParams({m: 10.0 for m in FINGERS}, 0, 50, 5.0)))
    await until(lambda: any(rig.sim.is_moving(m) for m in FINGERS))
    await rig.hand.stop()
    results = await task
    assert rig.sim.all_stopped()
    assert all(r.reason is StopReason.STALL and r.position_deg < CT_DEG
               for r in results.values())


async def test_properties_by_name(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory()
    await rig.hand.connect()
    # before initialisation the pucks are asleep: the Monitor table answers
    assert await rig.hand.get_property(Motor.F2, "STAT") == codec.Stat.RESET
    assert await rig.hand.get_property(Motor.F2, "LOCK") == 0
    with pytest.raises(ProtocolError, match="no property 'TSTOP' in the monitor table"):
        await rig.hand.get_property(Motor.F2, "TSTOP")
    with pytest.raises(HandFaultError, match="not initialized"):
        await rig.hand.read_positions()
    await rig.hand.initialize(5.0)
    assert await rig.hand.get_property(Motor.F1, "VERS") >= 175
    assert await rig.hand.get_property(Motor.F1, "ROLE") == codec.Role.BHAND | 0x0800
    assert await rig.hand.get_property(Motor.SPREAD, "CT") == 35950
    assert await rig.hand.get_property(Motor.F1, "IVEL") == -75  # sign-extended 16-bit
    await rig.hand.set_property(Motor.F3, "DP", 123456)
    assert rig.sim.get(3, "DP") == 123456
    await rig.hand.set_property(None, "TSTOP", 77)
    assert [rig.sim.get(m, "TSTOP") for m in (1, 2, 3, 4)] == [77] * 4
    await rig.hand.set_property(Motor.F2, "M", 45000)  # a SET: no reply to wait for
    await until(lambda: rig.sim.get(2, "P") == 45000 and not rig.sim.is_moving(2))
    assert await rig.hand.get_property(Motor.F2, "P") == 45000
    assert 20.0 <= await rig.hand.read_temperature() < 65.0
    with pytest.raises(ProtocolError, match="1048576 does not fit a 16-bit property"):
        await rig.hand.set_property(Motor.F1, "TSTOP", 1 << 20)
    assert rig.sim.get(1, "TSTOP") == 77  # unchanged
    with pytest.raises(ProtocolError, match="no property 'NOSUCH'"):
        await rig.hand.get_property(Motor.F1, "NOSUCH")
    with pytest.raises(HandFaultError, match="name a motor"):
        await rig.hand.get_property(None, "TEMP")


async def test_from_config_opens_the_configured_interface() -> None:
    sim = make_sim()
    fake = VirtualFake(sim, wake_time_s=WAKE_S)
    hand = can_hand(config(interface="virtual", channel=fake.channel))
    try:
        await hand.connect()
        await hand.initialize(5.0)
        assert hand.vers == {11: 175, 12: 175, 13: 175, 14: 175}
        assert hand.ipnm[11] == 20000
    finally:
        await hand.disconnect()
        fake.close()
    with pytest.raises(CommunicationError, match="host_id 12"):
        await can_hand(config(host_id=12), fake.open_bus).connect()
    bad = can_hand(config(interface="no-such-interface"))
    with pytest.raises(CommunicationError, match="cannot open"):
        await bad.connect()
    with pytest.raises(CommunicationError, match="not connected"):
        await bad.stop()


async def test_foreign_traffic_is_filtered(rig_factory: Callable[..., Rig]) -> None:
    """Safety broadcasts, WAM puck replies, F/T frames, host frames to the WAM (as a shared or
    looped-back bus shows them) and an unasked-for reply from a hand puck, all on the bus
    during the whole cycle."""
    rig = rig_factory(world=box_world())
    noise = rig.fake.open_bus()
    done = threading.Event()

    def chatter() -> None:
        frames = [(0x540, b"\x00\x00"), (0x466, b"\x88\x00\x05\x00"), (0x463, b"\x80\x00\x01"),
                  (0x50A, bytes(6)), (0x50B, bytes(6)), (0x001, b"\x05"), (0x404, b"\x08"),
                  (0x566, b"\x83\x00\x0b\x00")]  # F1 "replies" ID: nobody asked
        while not done.wait(0.002):
            for can_id, data in frames:
                noise.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    t = threading.Thread(target=chatter, daemon=True)
    t.start()
    try:
        await rig.hand.connect()
        await grasp_cycle(rig.hand, rig.sim)
    finally:
        done.set()
        t.join()
        noise.shutdown()


# -- initialisation checks ---------------------------------------------------------------------


async def test_wake_up_sequence(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory()
    await rig.hand.connect()
    assert all(rig.fake.pucks.stat(p) == codec.Stat.RESET for p in codec.HAND_PUCKS)
    await rig.hand.initialize(5.0)
    assert all(rig.fake.pucks.stat(p) == codec.Stat.READY for p in codec.HAND_PUCKS)
    exchanges = rig.fake.pucks.exchanges
    await rig.hand.initialize(5.0)  # already awake: no second wake-up, HI again
    assert rig.fake.pucks.exchanges > exchanges
    assert rig.hand.initialized


@pytest.mark.parametrize(("prop", "value", "message"), [
    ("ROLE", 3, "not BHAND"), ("VERS", 131, "VERS 131"), ("CTS", 0, "CTS 0")])
async def test_identity_checks(rig_factory: Callable[..., Rig], prop: str, value: int,
                               message: str) -> None:
    rig = rig_factory()
    rig.sim.set(3, prop, value)
    await rig.hand.connect()
    with pytest.raises(HandFaultError, match=message):
        await rig.hand.initialize(5.0)
    assert not rig.hand.initialized
    assert rig.sim.all_stopped()


def test_property_id_check() -> None:
    check_ids({p: codec.MOTOR_TABLE for p in codec.HAND_PUCKS})
    check_ids({11: codec.MOTOR_TABLE, 12: codec.MOTOR_TABLE_NO_TACT})
    odd = codec.PropertyTable.build("odd", ["VERS", "HOLD", "CMD", "MODE", "P", None, "T", "SG"])
    with pytest.raises(HandFaultError, match="HOLD"):
        check_ids({11: codec.MOTOR_TABLE, 12: odd})
    with pytest.raises(HandFaultError, match="HOLD"):
        check_ids({11: codec.MOTOR_TABLE, 12: codec.MONITOR_TABLE})


async def test_over_temperature_at_start(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory()
    rig.sim.force_overtemp()
    await rig.hand.connect()
    with pytest.raises(HandFaultError, match="over temperature"):
        await rig.hand.initialize(5.0)


# -- faults of the fault plan ------------------------------------------------------------------


async def test_nowake_puck(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory(faults="nowake=13")
    await rig.hand.connect()
    with pytest.raises(HandFaultError, match="puck 13 did not wake"):
        await rig.hand.initialize(5.0)
    assert rig.sim.all_stopped()


FAULTS = [
    ("drop", HandTimeoutError, "no reply from puck"),
    ("delay_ms=400", HandTimeoutError, "no reply from puck"),
    ("garbage", ProtocolError, "length 5"),
    ("errorframe", CommunicationError, "bus error"),
    ("busoff", CommunicationError, "bus-off"),
    ("unplug", HandTimeoutError, "no reply from puck"),
    ("overtemp", HandFaultError, "over temperature"),
]


@pytest.mark.parametrize(("kind", "error", "message"), FAULTS)
@pytest.mark.parametrize("offset", [1, 20])
async def test_fault_during_close(rig_factory: Callable[..., Rig], kind: str,
                                  error: type[Exception], message: str, offset: int) -> None:
    """Offset 1 hits the first frame of the close (a GET TEMP), 20 one of the MODE polls
    while the fingers move."""
    rig = await ready(rig_factory, world=box_world())
    rig.inject(kind, offset)
    slow = CloseParams({m: 10.0 for m in FINGERS}, THRESHOLD, 50, 5.0)
    with pytest.raises(error, match=message):
        await rig.hand.close_until_contact(slow)
    assert rig.sim.all_stopped()


@pytest.mark.parametrize(("kind", "error", "message"), FAULTS)
async def test_fault_during_initialize(rig_factory: Callable[..., Rig], kind: str,
                                       error: type[Exception], message: str) -> None:
    rig = rig_factory(faults=f"{kind}@2")  # the second GET STAT
    await rig.hand.connect()
    with pytest.raises(error, match=message):
        await rig.hand.initialize(5.0)
    assert not rig.hand.initialized
    assert rig.sim.all_stopped()


async def test_link_is_usable_after_a_late_reply(rig_factory: Callable[..., Rig]) -> None:
    """A reply delayed past the exchange timeout is a timeout; it does not pose as the answer
    to the next request, and nothing was retried."""
    rig = await ready(rig_factory)
    rig.inject("delay_ms=300", 1)
    with pytest.raises(HandTimeoutError, match="no reply from puck 11"):
        await rig.hand.get_property(Motor.F1, "TSTOP")
    # Usually the late TSTOP reply lands before the next GET (a stale frame to drop); on a
    # slow machine it lands during it (a wrong answer to refuse): both must give MV 200.
    await asyncio.sleep(0.35)
    assert await rig.hand.get_property(Motor.F1, "MV") == 200
    assert await rig.hand.get_property(Motor.F1, "TSTOP") == 50


async def test_not_connected(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory()
    with pytest.raises(CommunicationError, match="not connected"):
        await rig.hand.read_positions()
    await rig.hand.connect()
    await rig.hand.disconnect()
    with pytest.raises(CommunicationError, match="not connected"):
        await rig.hand.get_property(Motor.F1, "STAT")


@pytest.mark.pty
async def test_slcan_adapter_unplugged_is_a_communication_error() -> None:
    sim = make_sim()
    path, stop = serve_slcan_pty(sim, None, wake_time_s=WAKE_S)
    hand = slcan_hand(path, exchange_timeout_s=0.3)
    try:
        await hand.connect()
        await hand.initialize(5.0)
        stop()  # the adapter's pty goes away
        with pytest.raises(CommunicationError):
            await hand.read_positions()
    finally:
        stop()
        await hand.disconnect()


async def test_garbage_after_a_set_is_noticed(rig_factory: Callable[..., Rig]) -> None:
    """Garbage that arrives where no reply is due (after a SET) still raises at the next
    exchange instead of being dropped with the stale frames."""
    rig = await ready(rig_factory)
    rig.inject("garbage", 1)
    with pytest.raises(ProtocolError, match="length 5"):  # garbage "answers" the SET
        await rig.hand.set_property(Motor.F1, "MV", 100)
    assert rig.sim.get(1, "MV") == 100
    assert await rig.hand.get_property(Motor.F1, "MV") == 100  # the link is usable again
    rig.inject("garbage", 1)
    rig.sim.command([1, 2, 3], "C")
    with pytest.raises(ProtocolError, match="length 5"):
        await rig.hand.stop()  # the garbage follows its CMD=T; MODE=0 still goes out
    assert rig.sim.all_stopped()


async def test_cancelled_motion_leaves_the_hand_stopped(rig_factory: Callable[..., Rig]) -> None:
    rig = await ready(rig_factory)
    task = asyncio.create_task(rig.hand.close_until_contact(
        CloseParams({m: 10.0 for m in FINGERS}, 0, 50, 5.0)))
    await until(lambda: any(rig.sim.is_moving(m) for m in FINGERS))
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert rig.sim.all_stopped()
    assert [rig.sim.get(m, "HSG") for m in FINGERS] == [0, 0, 0]
