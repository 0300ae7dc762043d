"""Quality criteria FL, FE, CD and Q (DESIGN section 4) on hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.shapes import edge_regions, make_object, pair_on, regular_polygon

from graspd.plan import Triplet
from graspd.planner.quality import Norms, criteria, desired_directions


def test_norms_follow_the_paper() -> None:
    obj = make_object(np.array([[0, 0], [120, 0], [120, 60], [0, 60]], float))
    n = Norms.of(15.0, 101.0, obj)
    assert n.fl_rad2 == pytest.approx(3 * math.radians(7.5) ** 2)
    assert n.fe_mm2 == pytest.approx(101.0**2)
    # Equivalent ellipse of a w x h rectangle: semi-axes w/sqrt(3), h/sqrt(3).
    assert n.cd_mm == pytest.approx((120 + 60) / 2 / math.sqrt(3))


def test_criteria_on_known_values() -> None:
    push = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    tilt = math.radians(10)
    desired = np.array([[math.cos(tilt), math.sin(tilt)], [0.0, 1.0], [-1.0, 0.0]])
    fl, fe, cd = criteria(push, desired, np.array([90.0, 100.0, 120.0]), np.array([3.0, 4.0]),
                          np.array([0.0, 0.0]))
    assert fl == pytest.approx(tilt**2)
    assert fe == pytest.approx(10**2 + 30**2 + 20**2)
    assert cd == pytest.approx(5.0)  # CD is the focus-centroid distance: 0 when they coincide
    _, _, cd0 = criteria(push, desired, np.array([1.0, 1.0, 1.0]), np.array([7.0, -2.0]),
                         np.array([7.0, -2.0]))
    assert cd0 == 0.0
    obj = make_object(regular_polygon(6, 50.0))
    n = Norms.of(15.0, 101.0, obj)
    assert n.q(fl, fe, cd) == pytest.approx(fl / n.fl_rad2 + fe / n.fe_mm2 + cd / n.cd_mm)


def test_desired_directions() -> None:
    trip = Triplet(0, (0, 1, 2), np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]),
                   np.array([2.0, 2.0]), 1.0)
    d = desired_directions(trip)
    np.testing.assert_allclose(d[0], [math.sqrt(0.5), math.sqrt(0.5)])
    np.testing.assert_allclose(d[1], np.array([-8.0, 2.0]) / math.hypot(8, 2))
    obj = make_object(np.array([[0, 0], [50, 0], [50, 40], [0, 40]], float))
    r = edge_regions(obj)
    p = pair_on(obj, r[0], r[2])
    np.testing.assert_allclose(desired_directions(p), [[0, 1], [0, -1]], atol=1e-12)
