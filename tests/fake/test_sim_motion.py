"""HandSim motion, termination, strain, breakaway, HOLD/MODE and temperature, on a manual clock."""

import math

import pytest

from graspd.fake.clock import ManualClock, ScaledClock
from graspd.fake.faults import FaultPlan
from graspd.fake.hand_sim import ERR_OVERTEMP, HandSim, SimFault
from graspd.fake.motion import SimParams
from graspd.fake.world import World, sample_object
from graspd.kinematics import LinkModel
from graspd.protocol.bh280 import Mode


def run_until_stopped(sim: HandSim, clock: ManualClock, limit_s: float = 30.0,
                      dt: float = 0.001) -> float:
    t = 0.0
    while not sim.all_stopped():
        clock.advance(dt)
        t += dt
        assert t < limit_s, "the sim never stopped"
    return t


def make(model: str = "bh8-262", world: World | None = None, **kw: object
         ) -> tuple[HandSim, ManualClock]:
    clock = ManualClock()
    return HandSim(model, clock=clock, world=world, **kw), clock  # type: ignore[arg-type]


def test_trapezoid_takes_distance_over_speed_plus_speed_over_accel() -> None:
    sim, clock = make()
    sim.command([1], "M", 5000)
    # MCV 100 = 10000 counts/s, ACCEL 4 = 400000 counts/s^2: 0.5 s + 0.025 s
    clock.advance(0.520)
    assert sim.is_moving(1) and sim.mode(1) == Mode.TRAPEZOIDAL
    clock.advance(0.010)
    assert not sim.is_moving(1)
    assert sim.get(1, "P") == 5000
    assert sim.stop_reason(1) == "goal" and not sim.ended_outside_mpe(1)


def test_close_and_open_go_to_ct_and_ot() -> None:
    sim, clock = make()
    sim.set(2, "CT", 9000)
    sim.command([2], "C")
    run_until_stopped(sim, clock)
    assert sim.get(2, "P") == 9000
    sim.set(2, "OT", 1000)
    sim.command([2], "O")
    run_until_stopped(sim, clock)
    assert sim.get(2, "P") == 1000


def test_steps_use_ds_or_the_argument() -> None:
    sim, clock = make()
    sim.command([3], "IC")
    run_until_stopped(sim, clock)
    assert sim.get(3, "P") == sim.get(3, "DS")
    sim.command([3], "IO", 1000)
    run_until_stopped(sim, clock)
    assert sim.get(3, "P") == sim.get(3, "DS") - 1000


def test_hi_drives_open_and_zeroes_fingers_then_spread() -> None:
    sim, clock = make(params=SimParams(start_deg=(10.0, 20.0, 30.0, 40.0)))
    snap = sim.snapshot()
    assert [m.p for m in snap.motors] == [0, 0, 0, 0]  # encoders read 0 at power-up
    assert snap.motor(3).inner_deg == pytest.approx(30.0)
    sim.command([1, 2, 3, 4], "HI")
    clock.advance(0.1)
    assert sim.get(4, "P") == 0 and sim.is_moving(4)  # spread waits for the fingers
    run_until_stopped(sim, clock)
    snap = sim.snapshot()
    assert [m.p for m in snap.motors] == [0, 0, 0, 0]
    assert [m.inner_deg for m in snap.motors] == [0.0, 0.0, 0.0, 0.0]


def test_terminate_stops_at_once_and_switches_off() -> None:
    sim, clock = make()
    sim.command([1], "C")
    clock.advance(0.3)
    p = sim.get(1, "P")
    sim.command([1], "T")
    clock.advance(1.0)
    assert sim.get(1, "P") == p and sim.mode(1) == Mode.IDLE
    assert sim.stop_reason(1) == "terminated"


def test_injected_stall_stops_after_tstop_without_strain() -> None:
    sim, clock = make(faults=FaultPlan.parse("stall=2@40deg"))
    sim.set(2, "TSTOP", 200)
    sim.command([2], "C")
    # 40 deg = 5000 counts: 0.5 s + 25 ms ramp, then 200 ms of stall
    clock.advance(0.52 + 0.19)
    assert sim.is_moving(2)
    clock.advance(0.03)
    assert not sim.is_moving(2)
    assert sim.get(2, "P") == 5000 and sim.get(2, "SG") == 0
    assert sim.stop_reason(2) == "stall" and sim.ended_outside_mpe(2)


def test_tstop_zero_never_ends_a_stall_on_the_280() -> None:
    sim, clock = make("bh8-280")
    sim.set(1, "TSTOP", 0)
    sim.set(1, "V", -50)
    sim.set_mode(1, Mode.VELOCITY)  # drives open against the stop at P = 0
    clock.advance(5.0)
    assert sim.mode(1) == Mode.VELOCITY and sim.is_moving(1)
    assert sim.get(1, "P") == 0
    assert not sim.wait_until_stopped([1], timeout_s=0.01)


def box_sim(model: str = "bh8-262", **kw: object) -> tuple[HandSim, ManualClock, float]:
    world = World([sample_object("box")])
    sim, clock = make(model, world=world, **kw)
    contact_deg = LinkModel().inner_deg(100.0)  # the box's ends are at extension 100 mm
    return sim, clock, contact_deg


def test_closing_onto_the_box_stops_on_strain_at_the_contact_angle() -> None:
    sim, clock, contact_deg = box_sim()
    for m in (1, 2, 3):
        sim.set(m, "HSG", 60)
    sim.command([1, 2, 3], "C")
    run_until_stopped(sim, clock)
    for m in (1, 2, 3):
        assert sim.stop_reason(m) == "strain" and sim.ended_outside_mpe(m)
        sg = sim.get(m, "SG")
        assert 60 < sg < 70
        # strain rises linearly over squeeze_full_deg = 2 deg past the contact
        squeeze_deg = sim.position_deg(m) - contact_deg
        assert squeeze_deg == pytest.approx(sg / 255 * 2.0, abs=0.02)


def test_strain_scale_of_the_280_is_4095() -> None:
    sim, clock, contact_deg = box_sim("bh8-280")
    sim.set(1, "HSG", 2000)
    sim.command([1], "C")
    run_until_stopped(sim, clock)
    # MV 200 counts/ms is 0.14 deg per 1 ms step: SG overshoots by at most one step's squeeze
    assert 2000 < sim.get(1, "SG") < 2000 + 0.141 / 2.0 * 4095
    assert sim.snapshot().motor(1).inner_deg == pytest.approx(contact_deg + 1.0, abs=0.15)


def test_breakaway_when_the_gauge_check_is_disabled() -> None:
    sim, clock, contact_deg = box_sim()
    sim.command([1], "C")  # HSG 256: no strain stop
    run_until_stopped(sim, clock)
    assert sim.get(1, "BD") == 1
    bp = sim.get(1, "BP")
    inner_bp_deg = contact_deg + 0.8 * 2.0  # breakaway at 80 % of full strain
    assert bp / 125 == pytest.approx(inner_bp_deg, abs=0.1)  # one 1 ms step at 80 deg/s
    snap = sim.snapshot().motor(1)
    assert snap.inner_deg == pytest.approx(bp / 125, abs=1e-9)  # the inner link stayed
    # the outer link ran on to its 48 deg stop at 93.75 counts per outer degree
    assert snap.p - bp == pytest.approx((48.0 - bp / 125 / 3) * 93.75, abs=1.0)
    assert sim.stop_reason(1) == "stall"
    sim.command([1], "O")  # O clears BD/BP and the clutch re-engages on the way
    run_until_stopped(sim, clock)
    assert sim.get(1, "BD") == 0 and sim.get(1, "P") == 0


def test_hold_selects_mode_3_or_0_when_done() -> None:
    sim, clock = make("bh8-280")
    sim.set(4, "M", 1000)
    sim.set(1, "M", 1000)
    assert sim.mode(1) == Mode.TRAPEZOIDAL and sim.mode(4) == Mode.TRAPEZOIDAL
    run_until_stopped(sim, clock)
    assert sim.mode(1) == Mode.IDLE  # fingers HOLD 0 (pyHand default)
    assert sim.mode(4) == Mode.PID  # spread HOLD 1


def test_mode_5_moves_to_e_and_mode_3_follows_p() -> None:
    sim, clock = make("bh8-280")
    sim.set(2, "E", 20000)
    sim.set_mode(2, 5)
    run_until_stopped(sim, clock)
    assert sim.get(2, "P") == 20000
    sim.set_mode(2, Mode.PID)
    sim.set(2, "P", 25000)
    clock.advance(1.0)
    assert sim.get(2, "P") == 25000 and sim.mode(2) == Mode.PID and not sim.is_moving(2)


def test_velocity_mode_moves_at_v_counts_per_ms() -> None:
    sim, clock = make("bh8-280")
    sim.set(3, "V", 10)  # 10 counts/ms, ACCEL 200 Q8.8 -> 0.78 counts/ms^2: 12.8 ms ramp
    sim.set_mode(3, Mode.VELOCITY)
    clock.advance(1.0128)
    assert sim.get(3, "P") == pytest.approx(10 * (1012.8 - 12.8 / 2), abs=15)
    assert sim.get(3, "V") == 10


def test_over_temperature_stops_and_refuses_motion_until_cooled() -> None:
    sim, clock = make()
    sim.command([1], "C")
    clock.advance(0.1)
    sim.force_overtemp()
    assert sim.overtemp and not sim.is_moving(1) and sim.stop_reason(1) == "overtemp"
    with pytest.raises(SimFault) as info:
        sim.command([1], "C")
    assert info.value.code == ERR_OVERTEMP
    sim.command([1], "T")  # always accepted
    assert sim.get(1, "S") != 0
    clock.advance(3600.0)
    assert not sim.overtemp and sim.get(1, "S") == 0
    sim.command([1], "O")


def test_squeezing_with_hold_heats_the_hand() -> None:
    for hold, warmer in ((1, True), (0, False)):
        sim, clock, _ = box_sim()
        for m in (1, 2, 3):
            sim.set(m, "HSG", 200)
            sim.set(m, "HOLD", hold)
        sim.command([1, 2, 3], "C")
        run_until_stopped(sim, clock)
        t0 = sim.get_global("TEMP")
        clock.advance(120.0)
        assert (sim.get_global("TEMP") > t0 + 20) is warmer  # tenths of a degree


def test_lifting_holds_the_squeezed_box_and_opening_drops_it() -> None:
    sim, clock, _ = box_sim()
    world = sim.world
    assert world is not None
    for m in (1, 2, 3):
        sim.set(m, "HSG", 60)
    sim.command([1, 2, 3], "C")
    run_until_stopped(sim, clock)
    assert world.lift(80.0) == (0,)
    assert world.objects[0].z_mm == 80.0
    assert sim.get(1, "SG") > 60  # still squeezing the lifted box
    sim.command([1, 2, 3], "O")
    run_until_stopped(sim, clock)
    assert world.objects[0].z_mm == 0.0
    assert all(sim.get(m, "SG") == 0 for m in (1, 2, 3))


def test_properties_unknown_and_out_of_range() -> None:
    sim, _ = make()
    with pytest.raises(KeyError, match="NOPE"):
        sim.get(1, "NOPE")
    with pytest.raises(ValueError, match=r"MCV = 5 outside 16\.\.4080"):
        sim.set(1, "MCV", 5)  # the 262's MCV range (reference section 1.7)
    with pytest.raises(ValueError, match=r"motor must be 1\.\.4, not 5"):
        sim.get(5, "P")
    assert sim.read_only("P") and not sim.read_only("MCV")
    assert "JP" not in sim.names(1) and "BS" in sim.names(1)
    sim.define("LOCK", 0)
    assert sim.get(2, "LOCK") == 0


def test_wait_until_stopped_on_a_fast_clock() -> None:
    sim = HandSim("bh8-262", clock=ScaledClock(50.0))
    sim.command([1, 2, 3, 4], "C")
    assert sim.wait_until_stopped([1, 2, 3, 4], timeout_s=5.0)
    assert [sim.get(m, "P") for m in (1, 2, 3, 4)] == [17800, 17800, 17800, 3150]
    assert math.isclose(sim.position_deg(4), 180.0)


def test_contact_is_resolved_finely_however_rarely_the_sim_is_read() -> None:
    # one read after a long gap must give the same stop as reading every millisecond
    sims = []
    for dt in (0.001, 0.25, 3.0):
        sim, clock, contact_deg = box_sim()
        for m in (1, 2, 3):
            sim.set(m, "HSG", 60)
        sim.command([1, 2, 3], "C")
        run_until_stopped(sim, clock, dt=dt)
        sims.append(sim.position_deg(1))
        assert sim.position_deg(1) - contact_deg == pytest.approx(61 / 255 * 2.0, abs=0.1)
    assert max(sims) - min(sims) < 0.1
