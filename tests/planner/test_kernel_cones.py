"""The kernels' per-region cone tables (``RegionArrays.cones``, ``refine._region_tables``)
against the numpy code's per-contact cones: the verification at arc lengths
(``geometry.verified_epsilon_at``) and the contact search (``refine.search_contacts``) give the
numpy results bit for bit, on a bundled sample's regions and on regions without error bins."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers.kernels import sample_config, with_kernels

from graspd.config import Config
from graspd.plan import Plan, SceneObject
from graspd.planner import kernels, refine
from graspd.planner.geometry import RegionArrays, region_arrays, verified_epsilon_at
from graspd.planner.pipeline import plan_image

pytest.importorskip("numba")


def _sample(name: str) -> tuple[Plan, Config]:
    image, cfg = sample_config(name, Config())
    cfg = with_kernels(cfg, "numpy")
    return plan_image(image, cfg), cfg


def _regions(plan: Plan, bins: bool = True) -> RegionArrays:
    """The first object's regions stacked; without their error bins when not ``bins``."""
    mine = [r for r in plan.regions if r.object == plan.objects[0].id]
    if not bins:
        mine = [dataclasses.replace(r, normal_error_deg=(), offset_mm=()) for r in mine]
    return region_arrays(mine)


def _setup(name: str, bins: bool, seed: int
           ) -> tuple[RegionArrays, SceneObject, Config, np.random.Generator]:
    """A sample's first object, its regions stacked, its configuration and a generator."""
    plan, cfg = _sample(name)
    return _regions(plan, bins), plan.objects[0], cfg, np.random.default_rng(seed)


def _grasps(g: RegionArrays, n: int, count: int, rng: np.random.Generator
            ) -> tuple[np.ndarray, np.ndarray]:
    """Random grasps on distinct regions, arc lengths a little beyond the regions' ends too
    (the bin lookup's clamping)."""
    idx = np.array([rng.choice(len(g.length), n, replace=False) for _ in range(count)])
    u = rng.uniform(-0.1, 1.1, idx.shape) * g.length[idx]
    return idx, u


def test_looked_up_cones_are_the_per_contact_cones() -> None:
    plan, cfg = _sample("ponce")
    rng = np.random.default_rng(3)
    closed = 0
    for bins in (True, False):
        g = _regions(plan, bins)
        idx, u = _grasps(g, 3, 500, rng)
        beta_deg, tol_deg = cfg.planner.beta_deg, cfg.planner.normal_tolerance_deg
        for tolerance_deg in (tol_deg, tol_deg + 11.0):  # and cones closed by the bound
            robust, cos, tan = g.cones(beta_deg, tolerance_deg)
            want = np.minimum(np.maximum(
                beta_deg - g.normal_error_at(idx, u) - tolerance_deg, 0.0), 89.0)
            at = g.error_bin(idx, u)
            np.testing.assert_array_equal(robust[idx, at], want)
            np.testing.assert_array_equal(cos[idx, at], np.cos(np.radians(want)))
            np.testing.assert_array_equal(tan[idx, at], np.tan(np.radians(want)))
            assert g.cones(beta_deg, tolerance_deg)[0] is robust  # once per object
            closed += np.count_nonzero(want == 0)
    assert 0 < closed < 3000  # the premise: closed cones and open ones


@pytest.mark.parametrize("bins", [True, False])
def test_verification_at_arc_lengths_is_bit_for_bit_the_numpy_one(bins: bool) -> None:
    g, obj, cfg, rng = _setup("nut", bins, seed=4)
    for n, with_focus, given in ((2, False, False), (3, True, True), (3, False, False),
                                 (3, True, False)):
        idx, u = _grasps(g, n, 3000, rng)
        contacts = (g.start[idx] + u[..., None] * g.direction[idx]
                    + rng.normal(0.0, 0.01, (*idx.shape, 2))) if given else None
        focus = (g.start[idx].mean(axis=1) + rng.normal(0.0, 3.0, (len(idx), 2))
                 if with_focus else None)
        want_c, want = verified_epsilon_at(g, idx, u, obj, cfg.planner, contacts, focus)
        assert 0.002 < np.mean(want > 0) < 0.95  # the premise: both verdicts occur
        with kernels.scope("numba"):
            got_c, got = verified_epsilon_at(g, idx, u, obj, cfg.planner, contacts, focus)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got_c, want_c)
    with kernels.scope("numba"):  # no grasps
        c, e = verified_epsilon_at(g, np.zeros((0, 2), dtype=np.intp), np.zeros((0, 2)), obj,
                                   cfg.planner)
    assert c.shape == (0, 2, 2) and e.shape == (0,)


@pytest.mark.parametrize("bins", [True, False])
def test_contact_search_on_the_tables_is_bit_for_bit_the_numpy_one(bins: bool) -> None:
    g, obj, cfg, rng = _setup("rabbit", bins, seed=5)
    for n in (2, 3):
        idx, _ = _grasps(g, n, 60, rng)
        length = g.length[idx]
        lo = rng.uniform(0.0, 0.4, idx.shape) * length
        hi = lo + rng.uniform(0.0, 0.6, idx.shape) * length
        want = refine.search_contacts(idx, lo, hi, g, obj, cfg.planner)
        assert 0 < np.count_nonzero(want[1] > 0) < len(idx)  # the premise: found and not
        with kernels.scope("numba"):
            got = refine.search_contacts(idx, lo, hi, g, obj, cfg.planner)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])


@pytest.mark.parametrize("n", [2, 3])
def test_refinement_adopts_what_the_numpy_refinement_adopts(n: int) -> None:
    g, obj, cfg, rng = _setup("scissors", True, seed=6)
    idx, u = _grasps(g, n, 200, rng)
    focus = g.start[idx].mean(axis=1) if n == 3 else None
    contacts, eps = verified_epsilon_at(g, idx, u, obj, cfg.planner, focus=focus)
    rows = rng.permutation(len(idx))[:120]  # some, in no order
    want = refine.refine(contacts, eps, idx, rows, g, obj, cfg.planner, focus)
    moved = np.any(want[0] != contacts, axis=(1, 2))
    assert 0 < np.count_nonzero(moved) < len(rows)  # the premise: some won, some did not
    assert not moved[np.setdiff1d(np.arange(len(idx)), rows)].any()
    with kernels.scope("numba"):
        got = refine.refine(contacts, eps, idx, rows, g, obj, cfg.planner, focus)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_the_compiled_tables_are_the_numpy_tables() -> None:
    rng = np.random.default_rng(7)
    rows = 30
    shapes = ((16, 16), (16, None), (0, None), (16, 0), (8, 16), (1, 1))
    closed = opened = 0
    for bins, offset_bins in shapes:
        error = rng.uniform(0.0, 14.0, (rows, bins))
        error[rng.random(error.shape) < 0.2] = 0.0  # ties with the neighbours
        offset = None if offset_bins is None else rng.uniform(0.0, 1.0, (rows, offset_bins))
        z = np.zeros((rows, 2))
        # two instances: the tables are cached per instance
        want, got = (RegionArrays(z, z, z, z, np.ones(rows), error, offset) for _ in range(2))
        want_cones = want.cones(15.0, 1.5)
        with kernels.scope("numba"):
            got_cones = got.cones(15.0, 1.5)
            assert got.offset_table is got.offset_table  # computed once
        np.testing.assert_array_equal(got.error_table, want.error_table)
        np.testing.assert_array_equal(got.offset_table, want.offset_table)
        for x, y in zip(got_cones, want_cones, strict=True):
            np.testing.assert_array_equal(x, y)
        assert want.error_table.shape == (rows, max(bins, 1))
        closed += np.count_nonzero(want_cones[0] == 0)
        opened += np.count_nonzero(want_cones[0] > 0)
    assert closed > 0 and opened > 0  # the premise: both clamps of the half-angle
