"""The simulated hand on the physical table: strain is the link force, lifting is friction."""

from __future__ import annotations

import pytest

from graspd.fake.clock import ManualClock
from graspd.fake.hand_sim import HandSim
from graspd.fake.physical_world import PhysicalWorld
from graspd.fake.physics import G_MM_S2, PhysicsParams
from graspd.fake.world import PalmPose, sample_object


def closed_on_box(params: PhysicsParams) -> tuple[HandSim, ManualClock, PhysicalWorld]:
    """The hand at spread 0 over the 200 x 80 mm box (its ends at extension 100 mm), closed
    with HSG 60 (of 255), then held (HOLD = 1)."""
    world = PhysicalWorld([sample_object("box")], PalmPose(0.0, 0.0, 0.0, 40.0),
                          params=params)
    clock = ManualClock()
    sim = HandSim("bh8-262", clock=clock, world=world)
    for m in (1, 2, 3):
        sim.set(m, "HSG", 60)
        sim.set(m, "HOLD", 1)
    sim.command([1, 2, 3], "C")
    for _ in range(5000):
        clock.advance(0.001)
        if sim.all_stopped():
            break
    clock.advance(0.3)  # settle
    return sim, clock, world


def lift(world: PhysicalWorld, sim: HandSim, clock: ManualClock, dz_mm: float = 60.0) -> None:
    p = world.palm
    for i in range(1, 31):
        world.set_palm(p.x_mm, p.y_mm, p.theta_deg, p.z_mm + dz_mm * i / 30)
        clock.advance(0.01)
        sim.snapshot()


def test_the_gauge_reads_the_link_force_and_the_box_is_carried() -> None:
    params = PhysicsParams()
    sim, clock, world = closed_on_box(params)
    for m in (1, 2, 3):
        assert sim.stop_reason(m) == "strain"
        tip = world.tip(m)
        assert tip.object_index == 0 and tip.force_n > 0.0
        assert sim.get(m, "SG") == round(255 * min(1.0, tip.force_n / params.full_scale_n))
    # In-plane equilibrium on the table: the thumb balances F1 + F2 (table friction is small).
    forces = {m: world.tip(m).force_n for m in (1, 2, 3)}
    friction_n = params.mu_table * world.mass_kg(0) * G_MM_S2 / 1000.0
    assert abs(forces[3] - forces[1] - forces[2]) <= friction_n + 1e-6
    lift(world, sim, clock)
    assert world.held_objects() == (0,)
    assert world.objects[0].z_mm == pytest.approx(60.0, abs=0.5)
    assert all(sim.get(m, "SG") > 25 for m in (1, 2, 3))  # still pressing, up in the air


def test_a_heavy_box_slips_out_of_a_light_grip() -> None:
    """Steel-like density (7.8 t/m^3): 5 kg, 49 N. Squeezed with a few newtons per finger, the
    friction cannot carry it: the palm rises without it, the fingertips leave its height and
    the gauges fall to rest."""
    params = PhysicsParams(density_kg_m3=7800.0)
    sim, clock, world = closed_on_box(params)
    assert world.mass_kg(0) == pytest.approx(200 * 80 * 40 * 7800e-9)
    lift(world, sim, clock)
    assert world.held_objects() == ()
    assert world.objects[0].z_mm == 0.0
    assert not world.last_lift[0].holds
    assert all(sim.get(m, "SG") == 0 for m in (1, 2, 3))


def test_objects_replaced_while_the_hand_is_up_are_met_where_they_now_are() -> None:
    """Clearing and re-adding objects (as a test or an operator might) with the palm above
    everything, then lowering it: the fingertips are placed on the new lines, none inside
    the box; the thumb closing alone meets the box at its new place and pushes it along +x
    (toward the palm centre) until F1 and F2, still open, stop it."""
    world = PhysicalWorld([sample_object("box")], PalmPose(0.0, 0.0, 0.0, 250.0))
    clock = ManualClock()
    sim = HandSim("bh8-262", clock=clock, world=world)
    clock.advance(0.1)
    sim.snapshot()
    world.clear_objects()
    world.add_object(sample_object("box", 10.0))  # its ends now at x = -90 and 110
    clock.advance(0.1)
    assert world.tip(3).object_index == -1
    world.set_palm(0.0, 0.0, 0.0, 40.0)
    sim.set(3, "HSG", 60)
    sim.command([3], "C")
    for _ in range(5000):
        clock.advance(0.001)
        if sim.all_stopped():
            break
    assert sim.stop_reason(3) == "strain" and world.tip(3).object_index == 0
    x, y = world.com_mm(0)
    assert x > 10.0 + 20.0 and y == pytest.approx(0.0, abs=0.5)


def _squeeze(world: PhysicalWorld, steps_s: tuple[float, ...]) -> list[tuple[float, ...]]:
    """Advance the squeezed box by each step in turn (commands unchanged); the contact normal
    forces after each."""
    ext = dict(world._commands)  # as commanded: the link keeps pulling as it does
    out = []
    for i, dt in enumerate(steps_s):  # a nm more or less each time, so the engine does step
        nudge_mm = 1e-6 if i % 2 else -1e-6
        world.advance(dt, 0.0, {m: e + nudge_mm for m, e in ext.items()})
        out.append(tuple(c.normal_n for c in sorted(world.contacts(), key=lambda c: c.finger)))
    return out


def test_contact_forces_survive_a_change_of_step() -> None:
    """Chipmunk warm-starts a step with the last one's impulses scaled by the ratio of the
    steps but clamps the unscaled sums: with the hand's 1-4 ms steps fed to it as they came,
    the force read after a 4 ms and a 2 ms step was twice the link force, and a 4 ms step
    after a 1 ms one threw the fingertips off the box. Resting on the box, contact force is
    the link force."""
    sim, _, world = closed_on_box(PhysicsParams())
    sim.snapshot()
    link = [world.tip(m).force_n for m in (1, 2, 3)]
    for forces in _squeeze(world, (0.004, 0.004, 0.002, 0.002, 0.004, 0.001, 0.004, 0.001,
                                   0.001, 0.004)):
        assert forces == pytest.approx(link, rel=0.1)


def test_a_float_leftover_of_time_waits_for_the_next_step() -> None:
    """The hand's clock can leave a stretch of ~1e-14 s. Integrated alone, its impulses read as
    1e5-1e12 N, and the next 4 ms step, warm-started with them scaled by 4e5, blew the
    fingers off the box; the engine owes it to the next stretch."""
    sim, _, world = closed_on_box(PhysicsParams())
    sim.snapshot()
    link = [world.tip(m).force_n for m in (1, 2, 3)]
    for forces in _squeeze(world, (0.004, 2.5e-14, 0.004, 1e-8, 0.004, 1e-5, 0.002, 0.002)):
        assert forces == pytest.approx(link, rel=0.1)


def test_the_engine_steps_whole_steps_and_owes_the_rest() -> None:
    params = PhysicsParams()
    world = PhysicalWorld([sample_object("box")], PalmPose(0.0, 0.0, 0.0, 40.0), params=params)
    phys = world._phys
    h = params.engine_step_s
    phys.step(0.4 * h)
    assert phys.time_s == 0.0  # nothing integrated yet
    phys.step(0.4 * h)
    assert phys.time_s == 0.0
    phys.step(0.4 * h)  # 1.2 steps owed: one is taken
    assert phys.time_s == pytest.approx(h)
    phys.step(2.9 * h)  # 0.2 + 2.9 = 3.1: three more
    assert phys.time_s == pytest.approx(4 * h)
