"""The fake world: fingertip sweeps against known geometry, holding and lifting rules."""

import math

import numpy as np
import pytest

from graspd.fake.world import (
    FingerPress,
    GripState,
    HandGeometry,
    PalmPose,
    World,
    WorldObject,
    sample_object,
    sweep_contact,
)


def _square(cx: float, cy: float, half: float) -> np.ndarray:
    return np.array([[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half],
                     [cx - half, cy + half]])


def test_sweep_meets_a_face_square_on() -> None:
    obj = WorldObject("sq", _square(0, 0, 40))
    # disc r = 5 centred at (s, 0) moving from s = 150 toward 0: touches x = 40 at s = 45
    s = sweep_contact(obj, np.array([0.0, 0.0]), np.array([1.0, 0.0]), 5.0, 150.0, 0.0)
    assert s == pytest.approx(45.0)


def test_sweep_meets_a_corner_first() -> None:
    obj = WorldObject("sq", _square(0, 0, 40))
    # centre line y = 43 passes 3 mm above the top edge (y = 40): the disc (r = 5) first
    # touches the corner (40, 40) at x = 40 + sqrt(25 - 9) = 44.
    s = sweep_contact(obj, np.array([0.0, 43.0]), np.array([1.0, 0.0]), 5.0, 150.0, -150.0)
    assert s == pytest.approx(44.0)


def test_sweep_misses() -> None:
    obj = WorldObject("sq", _square(0, 0, 40))
    assert sweep_contact(obj, np.array([0.0, 46.0]), np.array([1.0, 0.0]), 5.0, 150, -150) is None


def test_sweep_starting_in_material_touches_at_once() -> None:
    obj = WorldObject("sq", _square(0, 0, 40))
    assert sweep_contact(obj, np.zeros(2), np.array([1.0, 0.0]), 5.0, 10.0, 0.0) == 10.0


def test_sweep_inside_a_hole_meets_the_hole_boundary() -> None:
    nut = WorldObject("ring", _square(0, 0, 60), (_square(0, 0, 20)[::-1],))
    # centre = s * (-1, 0) with s falling from 0: it moves toward +x and its disc (r = 5)
    # meets the hole's right wall x = 20 when the centre is at x = 15, i.e. s = -15
    s = sweep_contact(nut, np.zeros(2), np.array([-1.0, 0.0]), 5.0, 0.0, -100.0)
    assert s == pytest.approx(-15.0)


def test_three_fingers_meet_the_box_at_extension_100() -> None:
    w = World([sample_object("box")], geometry=HandGeometry(fingertip_radius_mm=8.0))
    for finger in (1, 2, 3):
        hit = w.first_contact(finger, 0.0, 157.0, 0.0)
        assert hit is not None and hit.object_index == 0
        assert hit.extension_mm == pytest.approx(100.0)


def test_finger_lines_follow_design_section_4() -> None:
    w = World(palm=PalmPose(10.0, 20.0, 90.0))
    pivot1, k1 = w.finger_line(1, 30.0)
    pivot2, k2 = w.finger_line(2, 30.0)
    pivot3, k3 = w.finger_line(3, 30.0)
    # u = (0, 1), v = (-1, 0)
    assert pivot1 == pytest.approx([10 - 25, 20]) and pivot2 == pytest.approx([10 + 25, 20])
    assert pivot3 == pytest.approx([10, 20]) and k3 == pytest.approx([0, -1])
    assert k1 == pytest.approx([math.cos(math.radians(120)), math.sin(math.radians(120))])
    assert k2 == pytest.approx([math.cos(math.radians(60)), math.sin(math.radians(60))])


def test_objects_out_of_reach_are_not_touched() -> None:
    w = World([sample_object("box")], palm=PalmPose(z_mm=200.0))
    assert not w.approached
    assert w.first_contact(1, 0.0, 157.0, 0.0) is None
    w.set_palm(0.0, 0.0, 0.0, 30.0)
    assert w.approached and w.first_contact(1, 0.0, 157.0, 0.0) is not None


def _world_with_grip(presses: tuple[FingerPress, ...], spread_deg: float = 0.0) -> World:
    w = World([sample_object("box")])
    w.bind_grip(lambda: GripState(spread_deg, presses))
    return w


def test_thumb_against_a_finger_holds_and_lifts() -> None:
    w = _world_with_grip((FingerPress(1, 0, 0.3), FingerPress(3, 0, 0.3)))
    assert w.lift(50.0) == (0,)
    assert w.objects[0].z_mm == 50.0 and w.palm.z_mm == 50.0


def test_two_fingers_on_the_same_side_do_not_hold() -> None:
    w = _world_with_grip((FingerPress(1, 0, 0.9), FingerPress(2, 0, 0.9)), spread_deg=0.0)
    assert w.lift(50.0) == ()
    assert w.objects[0].z_mm == 0.0


def test_f1_against_f2_holds_at_wide_spread() -> None:
    w = _world_with_grip((FingerPress(1, 0, 0.5), FingerPress(2, 0, 0.5)), spread_deg=90.0)
    assert w.lift(10.0) == (0,)


def test_weak_strain_drops_the_object() -> None:
    presses = [FingerPress(1, 0, 0.5), FingerPress(3, 0, 0.5)]
    w = World([sample_object("box")], hold_strain_frac=0.1)
    w.bind_grip(lambda: GripState(0.0, tuple(presses)))
    w.lift(40.0)
    assert w.objects[0].z_mm == 40.0
    presses[1] = FingerPress(3, 0, 0.05)  # the thumb lets go
    assert w.objects[0].z_mm == 0.0  # reading the objects settles the drop


def test_held_object_moves_rigidly_with_the_palm() -> None:
    w = _world_with_grip((FingerPress(1, 0, 0.5), FingerPress(3, 0, 0.5)))
    before = w.objects[0].outer.copy()
    w.set_palm(100.0, 0.0, 90.0, 20.0)
    after = w.objects[0].outer
    # rotate 90 deg about the old palm centre (0, 0), then shift by (100, 0)
    expected = np.stack([-before[:, 1] + 100.0, before[:, 0]], axis=1)
    assert after == pytest.approx(expected)
    assert w.objects[0].z_mm == 20.0


def test_sample_outlines_follow_the_plan_orientation_convention() -> None:
    for name in ("box", "bar", "disc", "nut"):
        obj = sample_object(name)
        x, y = obj.outer[:, 0], obj.outer[:, 1]
        assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
        for hole in obj.holes:
            hx, hy = hole[:, 0], hole[:, 1]
            assert np.sum(hx * np.roll(hy, -1) - np.roll(hx, -1) * hy) < 0
    with pytest.raises(ValueError, match="unknown sample"):
        sample_object("teapot")
