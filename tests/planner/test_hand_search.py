"""The batched wrist search: its solvers, the exact windows and bounds, the fused evaluator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.shapes import edge_regions, make_object, regular_polygon, triplet_on

from graspd.config import Config
from graspd.plan import Triplet
from graspd.planner.hands import BarrettHand, GraspSet, Scene
from graspd.planner.hands.barrett import solve_tripod
from graspd.planner.hands.tripods import TripodEvaluator, orientation_runs, tripod_rows
from graspd.planner.optimize import minimise_feasible


def test_constrained_minimum_on_a_boundary_and_inside() -> None:
    # f = (t - c)^2 with t > 0.5 feasible: the minimum is the boundary for c = 0.3 (to the
    # root precision, on its feasible side) and c itself for c = 0.8.
    centre = np.array([0.3, 0.8])
    res = minimise_feasible(lambda i, t: (t - 0.5)[:, None],
                            lambda i, t: (t - centre[i]) ** 2, 2, 0.0, 1.0, 0.1, periodic=False)
    assert res.found.all()
    assert 0.5 < res.t[0] < 0.5 + 1e-10
    assert res.t[1] == pytest.approx(0.8, abs=1e-7)


def test_a_bulge_between_grid_points_is_rescued() -> None:
    # One slack is positive only within 0.004 of 0.315, between two samples of a 0.1 grid.
    res = minimise_feasible(lambda i, t: (0.002 - np.abs(t - 0.315))[:, None],
                            lambda i, t: t, 1, 0.0, 1.0, 0.1, periodic=False)
    assert res.found[0]
    assert res.t[0] == pytest.approx(0.313, abs=1e-9)  # the bulge's lower end minimises f


def test_periodic_search_wraps_around() -> None:
    # Feasible near t = pi (both sides of the wrap), minimum of f = cos at t = pi.
    res = minimise_feasible(lambda i, t: (np.cos(t - math.pi) - 0.9)[:, None],
                            lambda i, t: np.cos(t), 1, -math.pi, math.pi, 0.3, periodic=True)
    assert res.found[0]
    assert abs(math.remainder(res.t[0] - math.pi, 2 * math.pi)) < 1e-6


def _random_rows(seed: int, n: int, cones: bool, focus_on: int | None = None,
                 outline: np.ndarray | None = None) -> tuple[BarrettHand, Scene, list[Triplet]]:
    """Triplets of contacts on three random faces of ``outline`` (a regular 9-gon)."""
    rng = np.random.default_rng(seed)
    hand = BarrettHand(Config().barrett)
    obj = make_object(regular_polygon(9, 90.0) if outline is None else outline)
    regions = edge_regions(obj)
    trips = []
    for _ in range(n):
        faces = sorted(int(f) for f in rng.choice(len(regions), 3, replace=False))
        chosen = (regions[faces[0]], regions[faces[1]], regions[faces[2]])
        contacts = np.stack([r.start_mm + rng.uniform(0.1, 0.9) * (r.end_mm - r.start_mm)
                             for r in chosen])
        focus = (contacts.mean(axis=0) + rng.normal(0, 5, 2) if focus_on is None
                 else contacts[focus_on])  # on a contact: that contact's desired push is zero
        trips.append(triplet_on(obj, chosen, contacts, focus))
    scene = Scene({r.id: r for r in regions}, {0: obj}, 15.0, forces_in_cones=cones)
    return hand, scene, trips


def _dense_feasible(hand: BarrettHand, scene: Scene, trips: list[Triplet], theta: np.ndarray
                    ) -> np.ndarray:
    """(P, T) feasibility by the kinematics' own definition (solve_tripod, the bounds, each
    push within beta of its normal), row order as tripod_rows."""
    cfg = hand.cfg
    out = []
    for t in trips:
        c = np.asarray(t.contacts_mm)
        normals = np.array([scene.regions[r].normal for r in t.regions])
        for j in range(3):
            ia, ib = (i for i in range(3) if i != j)
            n = theta.size
            tp = solve_tripod(np.repeat(c[j:j + 1], n, 0), np.repeat(c[ia:ia + 1], n, 0),
                              np.repeat(c[ib:ib + 1], n, 0), theta, hand.w)
            with np.errstate(invalid="ignore"):
                ok = ((tp.side_mm > 0) & (tp.phi > hand.phi_lo) & (tp.phi < hand.phi_hi)
                      & np.all((tp.d > cfg.extension_min_mm) & (tp.d < cfg.extension_max_mm),
                               axis=1))
            if scene.forces_in_cones:
                src = np.stack([np.where(tp.a_is_f1, ia, ib), np.where(tp.a_is_f1, ib, ia),
                                np.full(n, j)], axis=1)
                push = -tp.closing()
                cos = np.einsum("mfk,mfk->mf", push, normals[src])
                ok &= np.all(cos > math.cos(math.radians(scene.beta_deg)), axis=1)
            out.append(ok)
    return np.array(out)


@pytest.mark.slow
@pytest.mark.parametrize("cones", [True, False])
def test_windows_and_pruning_never_drop_a_feasible_orientation(cones: bool) -> None:
    hand, scene, trips = _random_rows(7, 40, cones)
    rows = tripod_rows(list(enumerate(trips)), scene, hand.eta_mm)
    step = math.radians(hand.cfg.theta_step_deg)
    runs, _ = orientation_runs(rows, hand.bounds, step)
    theta = np.linspace(-math.pi, math.pi, 36001)
    feasible = _dense_feasible(hand, scene, trips, theta)
    assert feasible.any(axis=1).sum() >= 5  # the premise: there is something to keep
    ev = TripodEvaluator(rows, hand.bounds)
    for p in np.nonzero(feasible.any(axis=1))[0]:
        t = theta[feasible[p]]
        mine = np.nonzero(runs.problem == p)[0]
        covered = np.zeros(t.size, dtype=bool)
        for r in mine:
            lo, hi = runs.win_lo[r], runs.win_hi[r]
            if not np.isfinite(lo):  # a whole-circle run
                covered[:] = True
                continue
            rel = np.mod(t - lo, 2 * math.pi)
            covered |= rel <= hi - lo
            # No feasible orientation lies in a dead or pruned cell of the run.
            seg = slice(runs.start[r], runs.stop[r])
            ts, te = runs.t[seg], runs.t_eval[seg]
            ids = np.full(ts.size - 1, p)
            S0, _ = ev(ids, te[:-1], False)
            S1, _ = ev(ids, te[1:], False)
            with np.errstate(invalid="ignore", divide="ignore"):
                dead = runs.dead[seg][:-1] | ev.prune(ids, te[:-1], te[1:], np.diff(ts), S0, S1)
            for a, b in zip(ts[:-1][dead], ts[1:][dead], strict=True):
                inside = (np.mod(t - a, 2 * math.pi) < b - a) & (np.mod(t - a, 2 * math.pi) > 0)
                assert not inside.any()
        assert covered.all()


@pytest.mark.parametrize(("cones", "focus_on"), [(True, None), (False, None), (False, 0),
                                                 (False, 1), (False, 2)])
def test_fused_evaluator_matches_the_kinematics(cones: bool, focus_on: int | None) -> None:
    hand, scene, trips = _random_rows(3, 20, cones, focus_on)
    rows = tripod_rows(list(enumerate(trips)), scene, hand.eta_mm)
    ev = TripodEvaluator(rows, hand.bounds)
    rng = np.random.default_rng(1)
    ids = rng.integers(0, rows.size, 4000)
    theta = rng.uniform(-math.pi, math.pi, ids.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        S, f = ev(ids, theta, True)
        tp = solve_tripod(rows.c3[ids], rows.ca[ids], rows.cb[ids], theta, hand.w)
        ref = hand._slack_matrix(tp, rows, ids).T
        q = hand._score(rows, ids, tp)
    ref = np.where(np.isfinite(ref), ref, -np.inf)
    np.testing.assert_allclose(S, ref, rtol=1e-9, atol=1e-9)
    ok = np.all(ref > 0, axis=0)
    assert ok.sum() >= (1 if cones else 50)
    np.testing.assert_allclose(f[ok], q[ok], rtol=1e-9)
    assert np.all(np.isinf(f[~ok]))


def test_grasp_set_columns_round_trip() -> None:
    hand, scene, trips = _random_rows(5, 12, False)
    grasps, _ = hand.from_triplets(list(enumerate(trips)), scene)
    assert isinstance(grasps, GraspSet) and len(grasps) > 0
    listed = list(grasps)
    again = GraspSet.of(listed)
    for a, b in zip(listed, again, strict=True):
        assert (a.source, a.index, a.thumb, a.feasible, a.reason, a.finger_regions) == (
            b.source, b.index, b.thumb, b.feasible, b.reason, b.finger_regions)
        np.testing.assert_array_equal(a.contacts_mm, b.contacts_mm)
    picked = grasps.take(np.array([len(grasps) - 1, 0]))
    assert picked[0].index == listed[-1].index and picked[1].thumb == listed[0].thumb
    joined = GraspSet.join([picked, grasps[:1]])
    assert len(joined) == 3 and joined[2].index == listed[0].index
    with pytest.raises(IndexError):
        grasps[len(grasps)]
