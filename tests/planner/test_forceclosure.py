"""The exact force-closure checker: known grasps, invariances, and agreement with scipy."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from graspd.planner import forceclosure as fc
from graspd.planner.geometry import focus_closure, pair_closure

MU = math.tan(math.radians(15.0))
CENTER = np.zeros(2)


def unit(deg: float) -> list[float]:
    return [math.cos(math.radians(deg)), math.sin(math.radians(deg))]


def eps1(contacts: Sequence[Sequence[float]], normals: Sequence[Sequence[float]],
         mu: float = MU, center: np.ndarray = CENTER, scale: float = 10.0) -> float:
    return float(fc.epsilon(np.array([contacts], float), np.array([normals], float), mu,
                            center, scale)[0])


def test_antipodal_pair_is_force_closure() -> None:
    assert eps1([[-10, 0], [10, 0]], [unit(0), unit(180)]) > 0


def test_pair_off_the_grasp_line_is_not() -> None:
    # Opposed normals, but the contacts are 45 degrees off the line between them (> beta).
    assert eps1([[-10, -10], [10, 10]], [unit(0), unit(180)]) < 0


def test_pair_within_the_cones_is_and_outside_is_not() -> None:
    # The grasp line is tilted by atan(2/20) = 5.7 degrees: inside 15-degree cones only.
    c = [[-10, -1], [10, 1]]
    assert eps1(c, [unit(0), unit(180)]) > 0
    assert eps1(c, [unit(0), unit(180)], mu=math.tan(math.radians(5.0))) < 0


def test_frictionless_pair_is_never_force_closure() -> None:
    assert eps1([[-10, 0], [10, 0]], [unit(0), unit(180)], mu=0.0) <= 0


def test_expansion_pair_is_force_closure() -> None:
    # Inside a hole: each contact pushes outward, away from the other.
    assert eps1([[-10, 0], [10, 0]], [unit(180), unit(0)]) > 0


def test_same_side_normals_are_not() -> None:
    assert eps1([[-10, 0], [10, 0]], [unit(90), unit(90)]) <= 0  # a flat hull: exactly 0


def test_tripod_at_120_degrees_is_and_three_parallel_are_not() -> None:
    contacts = [[10 * math.cos(a), 10 * math.sin(a)] for a in np.radians([0, 120, 240])]
    inward = [unit(180), unit(300), unit(60)]
    assert eps1(contacts, inward) > 0
    assert eps1(contacts, [unit(90)] * 3) <= 0


def test_frictionless_tripod_is_not_force_closure() -> None:
    # Three frictionless contacts can never resist every planar wrench (four are needed).
    contacts = [[10 * math.cos(a), 10 * math.sin(a)] for a in np.radians([0, 120, 240])]
    assert eps1(contacts, [unit(180), unit(300), unit(60)], mu=0.0) <= 0


def test_known_epsilon_of_an_antipodal_pair() -> None:
    # The four primitive wrenches written out by hand (cone edges (cos b, +-sin b) at x = -r,
    # their mirror images at x = +r, torques about the origin over s); qhull measures them.
    r, s = 10.0, 10.0
    b = math.radians(15.0)
    pts = np.array([[math.cos(b), math.sin(b), -r * math.sin(b) / s],
                    [math.cos(b), -math.sin(b), r * math.sin(b) / s],
                    [-math.cos(b), -math.sin(b), -r * math.sin(b) / s],
                    [-math.cos(b), math.sin(b), r * math.sin(b) / s]])
    hull = ConvexHull(pts)
    expected = float(np.min(-hull.equations[:, 3]))
    assert eps1([[-r, 0], [r, 0]], [unit(0), unit(180)], scale=s) == pytest.approx(expected)


def random_grasps(rng: np.random.Generator, n: int, count: int) -> tuple[np.ndarray, ...]:
    """Contacts spread round a circle with roughly inward normals: many are force closure,
    many are not."""
    ang = (rng.uniform(0, 2 * np.pi, (count, 1)) + 2 * np.pi * np.arange(n) / n
           + rng.normal(0, 0.5, (count, n)))
    radius = rng.uniform(5, 20, (count, n))
    contacts = np.stack([radius * np.cos(ang), radius * np.sin(ang)], axis=-1)
    tilt = ang + np.pi + rng.normal(0, 0.4, (count, n))
    normals = np.stack([np.cos(tilt), np.sin(tilt)], axis=-1)
    return contacts + rng.normal(0, 3, (count, 1, 2)), normals


def lp_force_closure(w: np.ndarray) -> bool:
    """Origin strictly inside conv(w): a strictly positive convex combination is zero and w
    spans R^3 (maximise the smallest weight t)."""
    m = len(w)
    if np.linalg.matrix_rank(w, tol=1e-9) < 3:
        return False
    c = np.zeros(m + 1)
    c[-1] = -1.0  # maximise t
    a_eq = np.zeros((4, m + 1))
    a_eq[:3, :m] = w.T
    a_eq[3, :m] = 1.0
    a_ub = np.hstack([-np.eye(m), np.ones((m, 1))])  # t - lambda_i <= 0
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(m), A_eq=a_eq, b_eq=[0, 0, 0, 1],
                  bounds=[(0, None)] * m + [(None, None)], method="highs")
    if res.status == 2:  # infeasible: the origin is not even in the hull
        return False
    assert res.status == 0
    return bool(-res.fun > 1e-9)


@pytest.mark.parametrize("n", [2, 3, 4])
def test_agrees_with_scipy_hull_and_linprog(n: int) -> None:
    rng = np.random.default_rng(n)
    contacts, normals = random_grasps(rng, n, 150)
    center = rng.normal(0, 2, (150, 2))
    w = fc.contact_wrenches(contacts, normals, MU, center, 12.0)
    eps = fc.hull_epsilon(w)
    closed = 0
    for b in range(len(w)):
        verdict = lp_force_closure(w[b])
        assert (eps[b] > fc.MIN_EPSILON) == verdict, b
        closed += verdict
        hull = ConvexHull(w[b])
        # Signed distance of the origin to the nearest facet (qhull: normal . x + d <= 0).
        assert eps[b] == pytest.approx(float(np.min(-hull.equations[:, 3])), abs=1e-9)
    assert 10 < closed < 140  # both verdicts exercised


def test_invariant_under_rigid_motion() -> None:
    rng = np.random.default_rng(7)
    contacts, normals = random_grasps(rng, 3, 200)
    center = np.array([1.0, -2.0])
    e0 = fc.epsilon(contacts, normals, MU, center, 15.0)
    th = 0.7
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    shift = np.array([40.0, -13.0])
    e1 = fc.epsilon(contacts @ rot.T + shift, normals @ rot.T, MU, center @ rot.T + shift, 15.0)
    np.testing.assert_allclose(e1, e0, atol=1e-12)
    # Scaling the grasp and the torque scale together changes nothing either.
    e2 = fc.epsilon(contacts * 3.0, normals, MU, center * 3.0, 45.0)
    np.testing.assert_allclose(e2, e0, atol=1e-12)


def test_per_contact_friction_narrows_only_that_cone() -> None:
    c = np.array([[[-10.0, -1.0], [10.0, 1.0]]])
    n = np.array([[unit(0), unit(180)]])
    wide = math.tan(math.radians(15.0))
    narrow = math.tan(math.radians(4.0))
    assert fc.epsilon(c, n, np.array([[wide, wide]]), CENTER, 10.0)[0] > 0
    assert fc.epsilon(c, n, np.array([[wide, narrow]]), CENTER, 10.0)[0] < 0


def test_nguyen_pair_test_is_exact() -> None:
    rng = np.random.default_rng(11)
    contacts, normals = random_grasps(rng, 2, 400)
    half = rng.uniform(2, 25, (400, 2))
    exact = fc.is_force_closure(contacts, normals, np.tan(np.radians(half)), CENTER, 10.0)
    np.testing.assert_array_equal(pair_closure(contacts, normals, half), exact)
    assert 20 < exact.sum() < 380


def test_focus_certificate_implies_force_closure() -> None:
    rng = np.random.default_rng(12)
    contacts, normals = random_grasps(rng, 3, 600)
    focus = rng.normal(0, 4, (600, 2))
    half = np.full((600, 3), 20.0)
    certified = focus_closure(contacts, normals, focus, half)
    exact = fc.is_force_closure(contacts, normals, math.tan(math.radians(20.0)), CENTER, 10.0)
    assert certified.sum() > 5
    assert np.all(exact[certified])


def test_degenerate_batches() -> None:
    assert fc.epsilon(np.zeros((0, 3, 2)), np.zeros((0, 3, 2)) + 1, MU, CENTER, 1.0).shape == (0,)
    # Two contacts at one point: no torque about it can be resisted.
    assert eps1([[0, 0], [0, 0]], [unit(0), unit(180)]) <= 0
