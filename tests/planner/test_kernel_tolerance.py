"""The compiled positioning-tolerance search against the numpy one: the same tolerances, bit
for bit, on the grasps the bundled samples plan (both hands) and on random grasps on regular
polygons; its first failing samples against a check of every sample."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from helpers.kernels import spy_on
from helpers.shapes import edge_regions, make_object, regular_polygon

from graspd.config import load_config
from graspd.plan import Region, SceneObject
from graspd.planner import kernels, tolerance
from graspd.planner.forceclosure import MIN_EPSILON, epsilon
from graspd.planner.hands import Grasp
from graspd.planner.hands.base import GraspSet, RegionTable
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES, load_sample

pytest.importorskip("numba")

from graspd.planner import tolerance_kernel

Args = tuple[Any, ...]


def assert_bitwise(got: np.ndarray, want: np.ndarray) -> None:
    assert got.shape == want.shape and got.dtype == want.dtype == np.float64
    np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))


def both(args: Args) -> tuple[np.ndarray, np.ndarray]:
    """``_tolerance`` on the numpy path and with the kernels on."""
    want = tolerance._tolerance(*args)
    with kernels.scope("numba"):
        got = tolerance._tolerance(*args)
    return got, want


def sample_calls(kind: str) -> list[Args]:
    """The arguments of every ``_tolerance`` call while planning each bundled sample."""
    cfg = load_config(overrides={"hand_model.kind": kind, "planner.kernels": "numpy"})
    calls: list[Args] = []
    real = tolerance._tolerance

    def spy(*args: Any) -> np.ndarray:
        calls.append(args)
        return real(*args)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tolerance, "_tolerance", spy)
        for name in SAMPLES:
            image, mm_per_px = load_sample(name)
            cal = dataclasses.replace(cfg.calibration, mm_per_px=mm_per_px, homography=[])
            plan_image(image, dataclasses.replace(cfg, calibration=cal))
    return calls


@pytest.mark.parametrize(("kind", "least"), [("barrett", 150), ("parallel_jaw", 5)])
def test_every_sample_gets_the_same_tolerances(kind: str, least: int) -> None:
    calls = sample_calls(kind)
    tols = []
    for args in calls:
        got, want = both(args)
        assert_bitwise(got, want)
        tols.append(want)
    every = np.concatenate(tols)
    assert every.size >= least  # the premise: the samples' grasps
    assert (every > 0).any()
    if kind == "barrett":
        assert (every == 0).any()


# Random grasps on regular polygons.


def random_scene(rng: np.random.Generator) -> tuple[dict[int, SceneObject], dict[int, Region]]:
    objects: dict[int, SceneObject] = {}
    regions: list[Region] = []
    for o in range(int(rng.integers(1, 4))):
        poly = regular_polygon(int(rng.integers(3, 9)), float(rng.uniform(15, 60)),
                               (float(rng.uniform(0, 300)), float(rng.uniform(0, 300))),
                               float(rng.uniform(0, 360)))
        objects[o] = make_object(poly, object_id=o, first_contour_id=o)
        regions += edge_regions(objects[o], first_id=len(regions))
    return objects, {r.id: r for r in regions}


def random_grasps(rng: np.random.Generator, objects: dict[int, SceneObject],
                  regions: dict[int, Region], count: int, fingers: int) -> GraspSet:
    """Fingers on faces spread round the polygon (often force closure) or on any faces, at
    ends or inside, closing near the inward normal (now and then along the face)."""
    faces: dict[int, list[Region]] = {}
    for r in regions.values():
        faces.setdefault(r.object, []).append(r)
    out = []
    for i in range(count):
        o = int(rng.integers(len(objects)))
        rs = faces[o]
        if rng.uniform() < 0.6:
            k0 = int(rng.integers(len(rs)))
            picked = [rs[(k0 + q * len(rs) // fingers) % len(rs)] for q in range(fingers)]
        else:
            picked = [rs[int(k)] for k in rng.choice(len(rs), fingers, replace=len(rs) < fingers)]
        contacts, closing = [], []
        for r in picked:
            u = rng.choice([0.0, 1.0, rng.uniform()], p=[0.05, 0.05, 0.9])
            contacts.append(r.start_mm + u * (r.end_mm - r.start_mm))
            a = math.pi / 2 if rng.uniform() < 0.03 else rng.normal(0.0, 0.4)
            c, s = math.cos(a), math.sin(a)
            closing.append([-(c * r.normal[0] - s * r.normal[1]),
                            -(s * r.normal[0] + c * r.normal[1])])
        at = np.array(contacts)
        out.append(Grasp(object=o, source="pair" if fingers == 2 else "triplet", index=i,
                         thumb=0, spread_deg=0.0, extensions_mm=np.full(fingers, 30.0),
                         wrist_mm=at.mean(axis=0), theta_deg=0.0, contacts_mm=at,
                         closing=np.array(closing), focus_mm=at.mean(axis=0),
                         finger_regions=tuple(r.id for r in picked),
                         finger_source=tuple(range(fingers))))
    return GraspSet.of(out)


def kernel_inputs(g: GraspSet, table: RegionTable, objects: dict[int, SceneObject],
                  beta_deg: float, directions: int, max_mm: float, resolution_mm: float
                  ) -> Args:
    """The arrays ``_tolerance`` hands the kernel."""
    rows = table.rows(g.finger_regions)
    ang = 2 * math.pi * np.arange(directions) / directions
    arrays = (g.contacts_mm, g.closing, table.start_mm[rows], table.end_mm[rows],
              table.length_mm[rows], table.normal[rows],
              np.array([objects[int(o)].centroid_mm for o in g.object]),
              np.array([max(float(np.mean(objects[int(o)].semi_axes_mm)), 1e-9)
                        for o in g.object]))
    return (*(np.ascontiguousarray(a, dtype=float) for a in arrays),
            math.tan(math.radians(beta_deg)), np.stack([np.cos(ang), np.sin(ang)], axis=1),
            max_mm, resolution_mm)


def every_sample_checked(args: Args) -> tuple[np.ndarray, np.ndarray]:
    """Independent truth: each direction's first sample (of 7 up to its landing limit) that
    is not force closure, with every sample checked (-1: none), and the landing limits."""
    contacts, closing, starts, ends, lengths, normals, centre, scale, mu, dirs, max_mm, _ = args

    def cross(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return np.asarray(p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0])

    t = (ends - starts) / np.where(lengths > 0, lengths, 1.0)[..., None]
    den = cross(t, closing)
    parallel = np.abs(den) < 1e-12
    den = np.where(parallel, 1.0, den)
    lam0 = cross(contacts - starts, closing) / den
    rate = cross(dirs[None, :, None, :], closing[:, None]) / den[:, None]  # (B, D, F)
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(rate > 0, (lengths - lam0)[:, None] / rate,
                        np.where(rate < 0, lam0[:, None] / -rate, np.inf))
    on = (lam0 >= 0) & (lam0 <= lengths) & ~parallel
    m_land = np.minimum(np.where(on[:, None], np.maximum(room, 0.0), 0.0).min(axis=-1), max_mm)
    B, D, F = rate.shape
    m = m_land[..., None] * (np.arange(7) / 6)  # (B, D, 7)
    hit = (starts[:, None, None] + (lam0[:, None, None] + m[..., None] * rate[:, :, None])
           [..., None] * t[:, None, None])  # (B, D, 7, F, 2)
    n = B * D * 7
    e = epsilon(hit.reshape(n, F, 2), np.broadcast_to(normals[:, None, None], hit.shape)
                .reshape(n, F, 2), mu,
                np.broadcast_to(centre[:, None, None], (B, D, 7, 2)).reshape(n, 2),
                np.broadcast_to(scale[:, None, None], (B, D, 7)).reshape(n))
    bad = (e <= MIN_EPSILON).reshape(B, D, 7)
    return np.where(bad.any(axis=-1), np.argmax(bad, axis=-1), -1), m_land


def test_random_grasps_get_the_same_tolerances_and_first_failures() -> None:
    seen = {"at 0": 0, "between": 0, "none": 0, "bisected": 0, "coupled": 0}
    batches = {"small": 0, "large": 0}  # B * D up to _SMALL_BATCH: a speculative first round
    for seed in range(80):
        rng = np.random.default_rng(seed)
        objects, regions = random_scene(rng)
        table = RegionTable.of(regions)
        fingers = int(rng.integers(2, 4))
        g = random_grasps(rng, objects, regions, int(rng.choice([1, 5, 15, 40])), fingers)
        directions = int(rng.choice([4, 7, 16]))
        max_mm, res_mm = float(rng.choice([5.0, 30.0, 200.0])), float(rng.choice([0.01, 0.3]))
        args = (g, table, objects, float(rng.uniform(5, 30)), directions, max_mm, res_mm)
        got, want = both(args)
        assert_bitwise(got, want)
        inputs = kernel_inputs(*args)
        tol, first = tolerance_kernel.tolerances(*inputs)
        assert_bitwise(tol, want)
        truth, m_land = every_sample_checked(inputs)
        np.testing.assert_array_equal(first, truth)
        batches["small" if len(g) * directions <= tolerance._SMALL_BATCH else "large"] += 1
        seen["at 0"] += int((first == 0).sum())
        seen["between"] += int((first > 0).sum())
        seen["none"] += int((first < 0).sum())
        # Bisected: a direction whose failure may come before every direction's bound.
        j = np.maximum(first, 0)
        lo, hi = m_land * (np.maximum(j - 1, 0) / 6), m_land * (j / 6)
        bound = np.where(first < 0, m_land, np.where(first == 0, 0.0, hi)).min(axis=1)
        bisected = (first > 0) & (lo < bound[:, None])
        seen["bisected"] += int(bisected.sum())
        # Coupled: a bisected bracket narrower than the group's widest by a step or more, so
        # the steps from its own width would end elsewhere.
        width = (hi - lo).max(initial=0.0)
        own = np.ceil(np.log2(np.maximum(hi - lo, res_mm) / res_mm))
        seen["coupled"] += int((bisected & (own < math.ceil(math.log2(
            max(width, res_mm) / res_mm)))).sum())
    assert min(seen.values()) >= 20, seen  # the premise: every outcome, many times
    assert min(batches.values()) >= 10, batches


def test_mixed_finger_counts_and_the_numpy_path_outside_a_scope(
        monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(7)
    objects, regions = random_scene(rng)
    grasps = [*random_grasps(rng, objects, regions, 20, 2),
              *random_grasps(rng, objects, regions, 20, 3)]
    grasps = [grasps[int(i)] for i in rng.permutation(len(grasps))]
    calls: list[int] = []
    spy_on(monkeypatch, tolerance_kernel, "tolerances", calls)
    want = tolerance.positioning_tolerance(grasps, regions, objects, 15.0, 16, 30.0, 0.01)
    assert calls == []
    with kernels.scope("numba"):
        got = tolerance.positioning_tolerance(grasps, regions, objects, 15.0, 16, 30.0, 0.01)
    assert sorted(calls) == [20, 20]  # one call per finger count
    assert_bitwise(got, want)
    assert 0 < np.count_nonzero(want) < len(want)  # the premise: both kinds of tolerance

