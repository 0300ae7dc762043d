"""The compiled row tables and built solutions (``rows_kernel``) against the numpy code
(``tripods.tripod_rows``, ``TripodEvaluator``'s tables, ``BarrettHand._build``): every array
bit for bit, on the calls every bundled sample's planning makes (with and without the
friction-cone bound) and on random rows; and that planning uses them only inside a kernels
scope."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from helpers.kernels import sample_config, spy_on, with_kernels
from test_hand_search import _random_rows

from graspd.config import Config
from graspd.planner import kernels
from graspd.planner.hands import barrett, tripods
from graspd.planner.hands.base import GraspSet, Reason
from graspd.planner.hands.tripods import TripodEvaluator, TripodRows, tripod_rows
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES, load_sample

pytest.importorskip("numba")

from graspd.planner.hands import rows_kernel


def assert_same(got: Any, want: Any, fields: list[str]) -> None:
    """Every field the same: arrays with the same dtype, shape and bits (-0.0 is not 0.0)."""
    for name in fields:
        g, w = getattr(got, name), getattr(want, name)
        if isinstance(w, np.ndarray):
            assert g.dtype == w.dtype and g.shape == w.shape, name
            assert np.ascontiguousarray(g).tobytes() == np.ascontiguousarray(w).tobytes(), name
        else:
            assert g == w, name


ROW_FIELDS = [f.name for f in dataclasses.fields(TripodRows)]
GRASP_FIELDS = [f.name for f in dataclasses.fields(GraspSet)]
TABLES = ["_slack_rows", "_q_rows", "_prune_rows"]


def rows_both(*args: Any, **kwargs: Any) -> TripodRows:
    want = tripod_rows(*args, **kwargs)
    with kernels.scope("numba"):
        got = tripod_rows(*args, **kwargs)
    assert_same(got, want, ROW_FIELDS)
    return want


def evaluator_both(rows: TripodRows, bounds: tripods.HandBounds) -> None:
    want = TripodEvaluator(rows, bounds)
    with kernels.scope("numba"):
        got = TripodEvaluator(rows, bounds)
    assert_same(got, want, TABLES)


def build_both(hand: barrett.BarrettHand, *args: Any) -> GraspSet:
    want = hand._build(*args)
    with kernels.scope("numba"):
        got = hand._build(*args)
    assert_same(got, want, GRASP_FIELDS)
    return want


def _sample_calls(cones: bool) -> list[tuple[str, tuple[Any, ...], dict[str, Any]]]:
    """The arguments of every tripod_rows, TripodEvaluator and _build call of planning each
    bundled sample (numpy, keeping all configurations, as ``graspd plan --all``)."""
    cfg = Config()
    cfg = with_kernels(dataclasses.replace(cfg, hand_model=dataclasses.replace(
        cfg.hand_model, forces_in_cones=cones)), "numpy")
    calls: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []
    real_rows, real_build = tripods.tripod_rows, barrett.BarrettHand._build
    real_ev = tripods.TripodEvaluator

    def rows(*args: Any, **kwargs: Any) -> TripodRows:
        calls.append(("rows", args, kwargs))
        return real_rows(*args, **kwargs)

    def ev(rows: TripodRows, bounds: tripods.HandBounds) -> TripodEvaluator:
        calls.append(("ev", (rows, bounds), {}))
        return real_ev(rows, bounds)

    def build(self: barrett.BarrettHand, *args: Any) -> GraspSet:
        calls.append(("build", (self, *args), {}))
        return real_build(self, *args)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(barrett, "tripod_rows", rows)
        mp.setattr(barrett, "TripodEvaluator", ev)
        mp.setattr(barrett.BarrettHand, "_build", build)
        for name in SAMPLES:
            image, mm_per_px = load_sample(name)
            cal = dataclasses.replace(cfg.calibration, mm_per_px=mm_per_px, homography=[])
            plan_image(image, dataclasses.replace(cfg, calibration=cal), keep_all=True)
    return calls


@pytest.mark.parametrize("cones", [True, False])
def test_rows_tables_and_builds_are_bit_for_bit_on_every_sample(cones: bool) -> None:
    calls = _sample_calls(cones)
    kinds = [k for k, _, _ in calls]
    assert kinds.count("rows") >= len(SAMPLES) and kinds.count("build") >= len(SAMPLES)
    assert any(k.get("thumbs") is not None for _, _, k in calls)  # the face tripods' rows
    n_grasps = n_iso = 0
    for kind, args, kwargs in calls:
        if kind == "rows":
            rows_both(*args, **kwargs)
        elif kind == "ev":
            evaluator_both(*args)
        else:
            g = build_both(*args)
            n_grasps += len(g)
            n_iso += int(np.isfinite(args[4]).sum())
    assert n_grasps > 1000 and n_iso > 0  # the premise: many, isosceles ones among them


@pytest.mark.parametrize(("seed", "cones"), [(3, True), (4, False)])
def test_rows_and_tables_are_bit_for_bit_on_random_rows(seed: int, cones: bool) -> None:
    hand, scene, trips = _random_rows(seed, 120, cones)
    triplets = list(enumerate(trips))
    rows = rows_both(triplets, scene, hand.eta_mm)
    assert (rows.cone_cos is not None) == cones
    evaluator_both(rows, hand.bounds)
    # One thumb per triplet or all three, desired pushes overridden where not nan, some zero.
    rng = np.random.default_rng(seed)
    thumbs = rng.integers(-1, 3, len(trips))
    desired = rng.normal(size=(len(trips), 3, 2))
    desired[rng.random(desired.shape) < 0.3] = np.nan
    desired[:5] = 0.0
    rows = rows_both(triplets, scene, hand.eta_mm, thumbs=thumbs, desired=desired)
    assert 0 < rows.size < 3 * len(trips) and (rows.delta_on == 0).any()  # the premise
    evaluator_both(rows, hand.bounds)
    hand_b, scene_b, trips_b = _random_rows(seed, 10, cones, focus_on=1)  # zero pushes
    evaluator_both(rows_both(list(enumerate(trips_b)), scene_b, hand_b.eta_mm), hand_b.bounds)


@pytest.mark.parametrize("infeasible", [True, False])
def test_builds_are_bit_for_bit_on_random_rows(infeasible: bool) -> None:
    hand, scene, trips = _random_rows(5, 120, True)
    triplets = list(enumerate(trips))
    rows = tripod_rows(triplets, scene, hand.eta_mm)
    rng = np.random.default_rng(6)
    P = rows.size
    theta = rng.uniform(-math.pi, math.pi, P)
    spread = np.where(rng.random(P) < 0.3, rng.uniform(0, math.pi, P), np.nan)
    spread[:4] = 0.0  # isosceles at zero spread: infinite extensions, dropped
    mid = (rows.ca + rows.cb) / 2 - rows.c3
    theta[4:8] = np.arctan2(mid[4:8, 1], mid[4:8, 0])  # at a pole: sin phi ~ 0
    reasons: list[str | None] = [None if rng.random() < 0.5 else Reason.CONE
                                 for _ in range(P)]
    reasons[:8] = [None] * 8
    feasible = np.array([r is None for r in reasons])
    # The reasons are only read for the infeasible solutions (None: every one built feasible).
    g = build_both(hand, triplets, rows, theta, spread, feasible,
                   reasons if infeasible else None, infeasible)
    assert 0 < len(g) < (P if infeasible else reasons.count(None))  # the premise: some dropped
    assert (~g.feasible).any() == infeasible and (g.spread_deg == 0).sum() == 0
    assert build_both(hand, [], tripod_rows([], scene, hand.eta_mm), np.zeros(0), np.zeros(0),
                      np.zeros(0, dtype=bool), [], infeasible).object.size == 0


def test_einsum_of_two_vectors_accumulates_from_zero() -> None:
    # The kernel's (0 + a0 b0) + a1 b1: the same bits as einsum, signed zeros included.
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(2000, 2)), rng.normal(size=(2000, 2))
    a[:4] = [[-0.0, -0.0], [1.0, -0.0], [-0.0, 1.0], [0.0, 0.0]]
    b[:4] = [[1.0, 1.0], [-0.0, 1.0], [1.0, -0.0], [-1.0, -1.0]]
    want = np.einsum("mk,mk->m", a, b)
    got = (0.0 + a[:, 0] * b[:, 0]) + a[:, 1] * b[:, 1]
    assert got.tobytes() == want.tobytes()
    assert (a[:4, 0] * b[:4, 0] + a[:4, 1] * b[:4, 1]).tobytes() != want[:4].tobytes()


def test_planning_uses_the_kernels_only_inside_a_kernels_scope(
        monkeypatch: pytest.MonkeyPatch) -> None:
    used: list[str] = []
    for name in ("tripod_rows", "evaluator_rows", "built_tripods"):
        spy_on(monkeypatch, rows_kernel, name, used, lambda args, name=name: name)
    image, cfg = sample_config("nut", Config())
    plan_image(image, with_kernels(cfg, "numpy"))
    assert used == []
    plan_image(image, with_kernels(cfg, "numba"))
    assert set(used) == {"tripod_rows", "evaluator_rows", "built_tripods"}
