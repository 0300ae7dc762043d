"""The compiled sample runs and rejection reasons (``tripods_kernel``) against the numpy code
(``tripods.orientation_runs``, ``tripods.diagnose``): bit for bit, on the rows every bundled
sample's planning gives them (with and without the friction-cone bound) and on random rows
that reach every branch; and that planning uses them only inside a kernels scope."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from typing import Any

import numpy as np
import pytest
from helpers.shapes import rectangle
from test_hand_search import _random_rows

from graspd.config import Config
from graspd.planner.hands import barrett, tripods
from graspd.planner.hands.base import Reason
from graspd.planner.hands.tripods import HandBounds, TripodEvaluator, TripodRows, tripod_rows
from graspd.planner.optimize import Segments
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES, load_sample

pytest.importorskip("numba")

from graspd.planner.hands import tripods_kernel

FIELDS = [f.name for f in dataclasses.fields(Segments)]


def assert_same_segments(got: Segments, want: Segments) -> None:
    """Every field with the same dtype, shape and bits (-0.0 is not 0.0)."""
    for name in FIELDS:
        g, w = getattr(got, name), getattr(want, name)
        assert g.dtype == w.dtype and g.shape == w.shape, name
        assert g.tobytes() == w.tobytes(), name


def runs_both(rows: TripodRows, bounds: HandBounds, step: float) -> Segments:
    """The kernel's runs, checked against numpy's; returns them."""
    want, h = tripods.orientation_runs(rows, bounds, step)
    got, h_got = tripods_kernel.orientation_runs(rows, bounds, step)
    assert h_got == h
    assert_same_segments(got, want)
    return want


def diagnose_both(ev: TripodEvaluator, ids: np.ndarray, step: float) -> list[str]:
    """The kernel's reasons and orientations (both ``where``), checked against numpy's;
    returns the reasons."""
    for where in (False, True):
        with np.errstate(divide="ignore", invalid="ignore"):
            want_t, want_r = tripods._diagnose(ev, ids, step, where)
            got_t, got_r = tripods_kernel.diagnose(ev, ids, step, where)
        assert got_r == want_r
        assert got_t.tobytes() == want_t.tobytes()
    return want_r


def _sample_calls(cones: bool) -> list[tuple[str, tuple[Any, ...]]]:
    """The arguments of every orientation_runs and diagnose call of planning each bundled
    sample (numpy, keeping all configurations, as ``graspd plan --all``)."""
    cfg = Config()
    cfg = dataclasses.replace(cfg, hand_model=dataclasses.replace(cfg.hand_model,
                                                                   forces_in_cones=cones))
    calls: list[tuple[str, tuple[Any, ...]]] = []

    def runs(rows: TripodRows, bounds: HandBounds, step: float) -> tuple[Segments, float]:
        calls.append(("runs", (rows, bounds, step)))
        return tripods.orientation_runs(rows, bounds, step)

    def diagnose(ev: TripodEvaluator, ids: np.ndarray, step: float, where: bool = True
                 ) -> tuple[np.ndarray, list[str]]:
        calls.append(("diagnose", (ev, ids.copy(), step)))
        return tripods.diagnose(ev, ids, step, where)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(barrett, "orientation_runs", runs)
        mp.setattr(barrett, "diagnose", diagnose)
        for name in SAMPLES:
            image, mm_per_px = load_sample(name)
            cal = dataclasses.replace(cfg.calibration, mm_per_px=mm_per_px, homography=[])
            plan_image(image, dataclasses.replace(cfg, calibration=cal), keep_all=True)
    return calls


@pytest.fixture(scope="module")
def sample_calls() -> dict[bool, list[tuple[str, tuple[Any, ...]]]]:
    return {cones: _sample_calls(cones) for cones in (True, False)}


@pytest.mark.parametrize("cones", [True, False])
def test_runs_kernel_is_bit_for_bit_on_every_sample(
        sample_calls: dict[bool, list[tuple[str, tuple[Any, ...]]]], cones: bool) -> None:
    segs = [runs_both(*args) for kind, args in sample_calls[cones] if kind == "runs"]
    assert len(segs) >= len(SAMPLES) - 2  # the premise: nearly every sample searches
    assert sum(s.t.size for s in segs) > 1000 and sum(int(s.dead.sum()) for s in segs) > 100


@pytest.mark.parametrize("cones", [True, False])
def test_diagnose_kernel_is_bit_for_bit_on_every_sample(
        sample_calls: dict[bool, list[tuple[str, tuple[Any, ...]]]], cones: bool) -> None:
    reasons: Counter[str] = Counter()
    for kind, (ev, ids, step) in sample_calls[cones]:
        if kind == "diagnose":
            reasons.update(diagnose_both(ev, ids, step))
    assert reasons[Reason.SAME_SIDE] and reasons[Reason.EXTENSION_LOW]  # the premise
    assert bool(reasons[Reason.CONE]) == cones


@pytest.mark.parametrize(("seed", "cones"), [(3, True), (4, False), (5, True), (6, False)])
def test_both_kernels_are_bit_for_bit_on_random_rows(seed: int, cones: bool) -> None:
    hand, scene, trips = _random_rows(seed, 150, cones)
    rows = tripod_rows(list(enumerate(trips)), scene, hand.eta_mm)
    step = math.radians(hand.cfg.theta_step_deg)
    seg = runs_both(rows, hand.bounds, step)
    assert seg.problem.size > 100 and seg.dead.any()  # the premise: runs, some cells dead
    reasons = Counter(diagnose_both(TripodEvaluator(rows, hand.bounds), np.arange(rows.size),
                                    3 * step))
    assert reasons[Reason.EXTENSION_LOW] and reasons[Reason.EXTENSION_HIGH]
    assert reasons[Reason.CONE]  # the orientation from the cone slack (or the first reach)
    # A narrow spread range: some rows' reach fails on the spread first.
    narrow = dataclasses.replace(hand.bounds, phi_lo=math.radians(60), phi_hi=math.radians(70))
    reasons = Counter(diagnose_both(TripodEvaluator(rows, narrow), np.arange(rows.size),
                                    3 * step))
    assert reasons[Reason.SPREAD]


def test_whole_circle_runs_are_bit_for_bit() -> None:
    # No cone bound, on a long bar: a thumb on a long side between fingers at the ends sees
    # both finger arcs nearly whole, so its runs are the whole circle.
    hand, scene, trips = _random_rows(2, 60, False, outline=rectangle(2000.0, 40.0))
    rows = tripod_rows(list(enumerate(trips)), scene, hand.eta_mm)
    seg = runs_both(rows, hand.bounds, math.radians(hand.cfg.theta_step_deg))
    assert seg.periodic.any() and not seg.periodic.all()  # the premise: both kinds of run
    assert np.isinf(seg.win_lo[seg.periodic]).all()


def test_a_closest_reach_without_a_solve_is_judged_by_numpy() -> None:
    # Contact a infinitely far along x: wherever the contacts lie on opposite sides every
    # reach slack is nan, so the reach came closest at the first grid point (theta = -pi),
    # where they lie on one side: numpy solves there afresh.
    hand, scene, trips = _random_rows(3, 4, True)
    rows = tripod_rows(list(enumerate(trips)), scene, hand.eta_mm)
    rel = rows.rel.copy()
    rel[:, 0] = [math.inf, 0.0, -1.0, -1.0]
    rax, ray, rbx, rby = rel
    g8 = np.ascontiguousarray(np.stack([ray, rby, rax, rbx, -rax, -rbx, ray, rby]))
    rows = dataclasses.replace(rows, rel=rel, g8=g8)
    ev = TripodEvaluator(rows, hand.bounds)
    ids = np.arange(rows.size)
    step = 3 * math.radians(hand.cfg.theta_step_deg)
    N = max(3, math.ceil(2 * math.pi / step))
    with np.errstate(divide="ignore", invalid="ignore"):
        sp, cp = tripods_kernel.diagnose_spreads(rel, ids, N)
        _, _, fresh = tripods_kernel.diagnose_kernel(
            rel, np.ascontiguousarray(rows.alpha), tripods_kernel.bounds_array(ev), ids, N, sp,
            cp, np.arctan2(sp, cp), True)
    assert fresh.tolist() == [0] + [-1] * (rows.size - 1)  # the premise
    assert diagnose_both(ev, ids, step)[0] == Reason.SPREAD  # every slack -inf: the first


def test_run_order_is_numpys_stable_argsort() -> None:
    # Five runs' keys (run k's about 8 k), grid samples first, then pole samples, with ties
    # within a run and, when the runs overlap, across them.
    rng = np.random.default_rng(5)
    n_grid, n_pole = np.array([4, 0, 5, 3, 2]), np.array([3, 2, 0, 4, 1])
    grid = [8.0 * k + np.sort(rng.integers(0, 6, n)) / 8.0 for k, n in enumerate(n_grid)]
    pole = [8.0 * k + rng.integers(0, 6, n) / 8.0 for k, n in enumerate(n_pole)]
    pole_at = n_grid.sum() + np.concatenate([[0], np.cumsum(n_pole)])
    cases = {"sorted grids": (grid, pole),
             "an unsorted grid": ([g[::-1] for g in grid], pole),
             "overlapping runs": ([g - 6.0 * k for k, g in enumerate(grid)],
                                  [p - 6.0 * k for k, p in enumerate(pole)])}
    for name, (g, p) in cases.items():
        key = np.concatenate(g + p)
        np.testing.assert_array_equal(tripods_kernel._run_order(key, n_grid, pole_at),
                                      np.argsort(key, kind="stable"), err_msg=name)


def test_npmod_is_numpys_floored_float_modulo() -> None:
    rng = np.random.default_rng(8)
    two_pi = 2 * math.pi
    a = np.concatenate([rng.uniform(-30, 30, 20000), rng.uniform(-1e-9, 1e-9, 100),
                        np.arange(-6, 7) * two_pi, [0.0, -0.0, two_pi, 2 * two_pi,
                                                    -two_pi, math.inf, -math.inf, math.nan]])
    for b in (two_pi, math.pi, -two_pi):
        got = np.array([tripods_kernel._npmod(x, b) for x in a])
        with np.errstate(invalid="ignore"):
            assert got.tobytes() == np.mod(a, b).tobytes()


def test_planning_uses_the_kernels_only_inside_a_kernels_scope(
        monkeypatch: pytest.MonkeyPatch) -> None:
    used: list[str] = []
    real_runs, real_diagnose = tripods_kernel.orientation_runs, tripods_kernel.diagnose

    def runs(*args: Any) -> tuple[Segments, float]:
        used.append("runs")
        return real_runs(*args)

    def diagnose(*args: Any) -> tuple[np.ndarray, list[str]]:
        used.append("diagnose")
        return real_diagnose(*args)

    monkeypatch.setattr(tripods_kernel, "orientation_runs", runs)
    monkeypatch.setattr(tripods_kernel, "diagnose", diagnose)
    cfg = Config()
    image, mm_per_px = load_sample("nut")
    cfg = dataclasses.replace(cfg, calibration=dataclasses.replace(
        cfg.calibration, mm_per_px=mm_per_px, homography=[]))
    plan_image(image, dataclasses.replace(cfg, planner=dataclasses.replace(cfg.planner,
                                                                           kernels="numpy")))
    assert used == []
    plan_image(image, dataclasses.replace(cfg, planner=dataclasses.replace(cfg.planner,
                                                                           kernels="numba")))
    assert used == ["runs", "diagnose"]
