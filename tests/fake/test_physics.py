"""The pymunk table against exact truth: force closure, statics of lifting, Coulomb pushing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspd.fake.motion import SimParams
from graspd.fake.physics import (
    G_MM_S2,
    ContactForce,
    FingerLine,
    PhysicsParams,
    PhysicsWorld,
    friction_radius_mm,
    lift_check,
    polygon_mass_properties,
    simplified_ring,
)
from graspd.planner.forceclosure import is_force_closure
from graspd.planner.geometry import point_segment_distance

MU = 0.5  # finger-object friction of these tests (beta = 26.57 deg)


def rect(w: float, h: float, cx: float = 0.0, cy: float = 0.0) -> np.ndarray:
    return np.array([[cx - w / 2, cy - h / 2], [cx + w / 2, cy - h / 2],
                     [cx + w / 2, cy + h / 2], [cx - w / 2, cy + h / 2]])


def line_through(contact: tuple[float, float], push: tuple[float, float],
                 extension_mm: float = 120.0) -> FingerLine:
    """The closing line whose contact at ``extension_mm`` is ``contact``, pushing along ``push``
    (toward the pivot)."""
    px, py = push
    n = math.hypot(px, py)
    k = (-px / n, -py / n)
    return FingerLine((contact[0] - extension_mm * k[0], contact[1] - extension_mm * k[1]), k)


def squeeze_and_lift(world: PhysicsWorld, lines: dict[int, FingerLine], force_n: float = 6.0,
                     speed_mm_s: float = 20.0, settle_s: float = 0.5) -> tuple[bool, float]:
    """Close every finger from 10 mm outside its contact until its link presses with
    ``force_n`` (then the motor stops there), lift, let it settle; (held, object travel mm)."""
    dt = SimParams().near_step_s  # the hand's steps near objects
    command = {}
    for f, line in lines.items():
        world.place_finger(f, line, 130.0)
        command[f] = 130.0
    stopped: set[int] = set()
    for _ in range(int(3.0 / dt)):
        for f in lines:
            if f not in stopped and world.tip(f).force_n >= force_n:
                stopped.add(f)
            if f not in stopped:
                command[f] -= speed_mm_s * dt
            world.command(f, command[f], dt)
        world.step(dt)
        if len(stopped) == len(lines):
            break
    before = np.array(world.com_mm(0))
    world.set_lifted(0, True)
    for _ in range(int(settle_s / dt)):
        for f in lines:
            world.command(f, command[f], dt)
        world.step(dt)
    travel = float(np.linalg.norm(np.array(world.com_mm(0)) - before))
    return world.lift_verdict(0).holds and travel < 2.0, travel


def test_mass_properties_of_a_nut_are_the_exact_integrals() -> None:
    outer = rect(100, 60)
    hole = rect(20, 20, 20, 0)[::-1]
    area, c, polar = polygon_mass_properties((outer, hole))
    assert area == pytest.approx(6000 - 400)
    assert c == pytest.approx([-20 * 400 / 5600, 0.0])
    j_outer = 6000 * (100**2 + 60**2) / 12 + 6000 * c[0] ** 2
    j_hole = 400 * (20**2 + 20**2) / 12 + 400 * (20 - c[0]) ** 2
    assert polar == pytest.approx(j_outer - j_hole)
    world = PhysicsWorld(PhysicsParams(density_kg_m3=1000.0, height_mm=10.0))
    world.add_object(outer, (hole,))
    assert world.mass_kg(0) == pytest.approx(5600 * 10 * 1e-6)


def test_friction_radius_of_a_disc_is_two_thirds_of_its_radius() -> None:
    a = np.linspace(0, 2 * math.pi, 360, endpoint=False)
    disc = np.stack([50 * np.cos(a), 50 * np.sin(a)], axis=1)
    assert friction_radius_mm((disc,), np.zeros(2), 0.5) == pytest.approx(100 / 3, rel=2e-3)


def test_one_early_finger_pushes_the_box_by_travel_minus_friction_over_stiffness() -> None:
    """Steady Coulomb sliding: the link force equals mu_table m g, so the tip lags the motor
    by that over the stiffness, and the box has moved by the motor's travel past the touch
    less that lag. Pushing through the centre of mass: no rotation."""
    params = PhysicsParams()
    world = PhysicsWorld(params, fingers=(1,))
    world.add_object(rect(200, 80))
    line = FingerLine((-300.0, 0.0), (1.0, 0.0))  # contact at x = -300 + d, pushes to -x
    world.place_finger(1, line, 410.0)
    dt, speed = SimParams().near_step_s, 10.0
    d = 410.0
    for _ in range(int(2.0 / dt)):  # 20 mm of travel: touch at d = 400, then 10 mm of pushing
        d -= speed * dt
        world.command(1, d, dt)
        world.step(dt)
    friction_n = params.mu_table * world.mass_kg(0) * G_MM_S2 / 1000.0
    lag_mm = friction_n / params.stiffness_n_per_mm
    travel_mm = 400.0 - d
    x, y = world.com_mm(0)
    assert x == pytest.approx(-(travel_mm - lag_mm), abs=0.05)
    assert y == pytest.approx(0.0, abs=1e-6)
    assert world.angle_deg(0) == pytest.approx(0.0, abs=1e-6)
    assert world.tip(1).force_n == pytest.approx(friction_n, rel=0.02)
    (contact,) = world.finger_contacts(1)
    assert contact.normal == pytest.approx((-1.0, 0.0), abs=1e-6)
    assert contact.normal_n == pytest.approx(friction_n, rel=0.02)


def test_a_centred_antipodal_squeeze_on_a_box_holds() -> None:
    world = PhysicsWorld(PhysicsParams(mu_finger=MU), fingers=(1, 3))
    world.add_object(rect(200, 80))
    lines = {1: line_through((-100.0, 0.0), (1.0, 0.0)), 3: line_through((100.0, 0.0),
                                                                          (-1.0, 0.0))}
    held, travel = squeeze_and_lift(world, lines)
    assert held, world.lift_verdict(0)
    assert travel < 0.5


@pytest.mark.parametrize("half_angle_deg", [0.0, 10.0, 20.0, 33.0, 40.0, 55.0])
def test_contacts_hold_exactly_when_they_are_in_force_closure(half_angle_deg: float) -> None:
    """A wedge (trapezoid) squeezed across its slanted faces, both fingers on one horizontal
    line at the height of its centre of mass: force closure iff the faces' half-angle is
    inside the friction cone (26.57 deg at mu 0.5). Outside it the wedge cannot turn into a
    better grip; lifted, it squirts out or the lift check refuses it: never held, however hard
    the squeeze (20 N, five times the weight)."""
    t = math.tan(math.radians(half_angle_deg))
    wedge = np.array([[-80.0, 40.0], [80.0, 40.0], [80.0 - 80.0 * t, -40.0],
                      [-80.0 + 80.0 * t, -40.0]])[::-1]  # counter-clockwise (shoelace > 0)
    _, com, _ = polygon_mass_properties((wedge,))
    y = float(com[1])
    x = 80.0 - (40.0 - y) * t  # the right face at that height
    normal_right = (-math.cos(math.radians(half_angle_deg)), math.sin(math.radians(
        half_angle_deg)))
    normal_left = (-normal_right[0], normal_right[1])
    p1, p2 = (-x, y), (x, y)
    fc = bool(is_force_closure(np.array([[p1, p2]]), np.array([[normal_left, normal_right]]),
                               MU, com[None, :], 50.0)[0])
    assert fc == (half_angle_deg < math.degrees(math.atan(MU)))
    world = PhysicsWorld(PhysicsParams(mu_finger=MU), fingers=(1, 2))
    world.add_object(wedge)
    held, _ = squeeze_and_lift(world, {1: line_through(p1, (1.0, 0.0)),
                                       2: line_through(p2, (-1.0, 0.0))}, force_n=20.0)
    assert held == fc, world.lift_verdict(0)


def test_a_tripod_far_off_the_centre_of_mass_of_a_heavy_bar_drops() -> None:
    """Statics: the three vertical friction forces must balance the bar's moment about the
    contacts; 250 mm off the centre of mass a 1.2 kg steel-like bar needs more than the
    friction of a 12 N squeeze can give. The same grip at the centre holds it."""
    params = PhysicsParams(mu_finger=MU, density_kg_m3=7800.0, height_mm=10.0)
    results = {}
    for name, x0 in (("centre", 0.0), ("end", 250.0)):
        world = PhysicsWorld(params)
        world.add_object(rect(600, 25))
        lines = {1: line_through((x0 - 25.0, -12.5), (0.0, 1.0)),
                 2: line_through((x0 + 25.0, -12.5), (0.0, 1.0)),
                 3: line_through((x0, 12.5), (0.0, -1.0))}
        held, _ = squeeze_and_lift(world, lines, force_n=12.0)
        results[name] = (held, world.lift_verdict(0))
    assert world.mass_kg(0) == pytest.approx(600 * 25 * 10 * 7800e-9)
    assert results["centre"][0], results["centre"][1]
    assert not results["end"][0]
    assert "friction cannot carry" in results["end"][1].reason


def contact(point: tuple[float, float], normal_n: float, tangential_n: float = 0.0
            ) -> ContactForce:
    return ContactForce(1, 0, point, (1.0, 0.0), normal_n, tangential_n)


def test_lift_check_tripod_shares_follow_the_lever_rule() -> None:
    # COM at the origin; contacts at (-10, 0), (10, 0), (0, 10): shares from statics.
    cs = [contact((-10.0, 0.0), 10.0), contact((10.0, 0.0), 10.0), contact((0.0, 10.0), 10.0)]
    v = lift_check(cs, (0.0, 0.0), 3.0, 0.5)
    assert v.holds
    assert v.vertical_n == pytest.approx((1.5, 1.5, 0.0), abs=1e-9)
    # Move the COM to (0, 5): the third contact carries half.
    v = lift_check(cs, (0.0, 5.0), 3.0, 0.5)
    assert v.vertical_n == pytest.approx((0.75, 0.75, 1.5), abs=1e-9)
    # In-plane friction uses the cone: T = mu N leaves nothing for the weight.
    cs[2] = contact((0.0, 10.0), 10.0, 5.0)
    assert not lift_check(cs, (0.0, 5.0), 3.0, 0.5).holds


def test_lift_check_two_contacts_leave_the_tilt_to_the_pads() -> None:
    cs = [contact((-10.0, 0.0), 10.0), contact((10.0, 0.0), 10.0)]
    v = lift_check(cs, (2.0, 0.0), 4.0, 0.5)
    assert v.holds and v.vertical_n == pytest.approx((1.6, 2.4))  # the lever rule
    # 3 mm off the line: 12 N mm of tilt; the pads have 5 mm x (5 - 1.6 + 5 - 2.4) = 30 N mm.
    assert lift_check(cs, (2.0, 3.0), 4.0, 0.5, patch_mm=5.0).holds
    v = lift_check(cs, (2.0, 8.0), 4.0, 0.5, patch_mm=1.0)  # 32 N mm > 6 N mm
    assert not v.holds and "off the line" in v.reason
    assert not lift_check(cs, (9.0, 0.0), 8.0, 0.5).holds  # 7.6 N needed at one contact
    assert not lift_check([], (0.0, 0.0), 1.0, 0.5).holds


def test_a_densely_traced_square_keeps_its_four_corners() -> None:
    t = np.linspace(0.0, 1.0, 50, endpoint=False)[:, None]
    corners = np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 30.0], [0.0, 30.0]])
    ring = np.concatenate([a + t * (b - a) for a, b in zip(corners, np.roll(corners, -1, 0),
                                                             strict=True)])
    np.testing.assert_array_equal(simplified_ring(ring, 0.01), corners)


def test_a_simplified_circle_stays_within_the_tolerance_of_every_traced_vertex() -> None:
    a = np.linspace(0.0, 2 * np.pi, 1000, endpoint=False)
    ring = 50.0 * np.stack([np.cos(a), np.sin(a)], axis=1)
    out = simplified_ring(ring, 0.01)
    assert 40 < len(out) < 300  # a chord of 50 mm radius within 0.01 mm spans ~2 mm
    kept = [int(np.flatnonzero((ring == p).all(axis=1))[0]) for p in out]
    assert kept == sorted(kept)  # the ring's own vertices, in order
    segs = np.stack([out, np.roll(out, -1, 0)], axis=1)  # (M, 2 ends, 2)
    d = point_segment_distance(ring[:, None, :], segs[None, :, 0], segs[None, :, 1]).min(axis=1)
    assert d.max() <= 0.01 + 1e-12
