"""The compiled reachability stage (reachability_kernel) against the numpy stage: the same
reason for every grasp and the same clearances bit for bit, on the grasps the bundled samples
reach (both hand kinds) and on random grasps among random obstacles; and when it is used."""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Any

import numpy as np
import pytest
from helpers.kernels import sample_config, spy_on, with_kernels
from helpers.shapes import make_object, ngon

from graspd.config import Config
from graspd.plan import SceneObject
from graspd.planner import configure, kernels
from graspd.planner.hands import GraspSet, Reason, TipShape
from graspd.planner.hands.base import RegionTable
from graspd.planner.pipeline import plan_image
from graspd.planner.reachability import (
    Obstacles,
    finger_paths,
    inside_material,
    reachability,
    sweep_clearance,
)
from graspd.samples import SAMPLES

pytest.importorskip("numba")

from graspd.planner import reachability_kernel

DISC = TipShape(radius_mm=8.0)  # the Barrett Hand's fingertip
PAD = TipShape(radius_mm=5.0, half_width_mm=10.0)  # the parallel jaw's


def assert_same_stage(grasps: GraspSet, table: RegionTable, tip: TipShape, clearance_mm: float,
                      margin_mm: float, obs: Obstacles) -> list[str | None]:
    """The kernel's reasons are the numpy ones, and its clearances and inside tests on these
    grasps' footprints are the numpy ones bit for bit; returns the reasons."""
    want = reachability(grasps, table, tip, clearance_mm, margin_mm, obs)
    with kernels.scope("numba"):
        got = reachability(grasps, table, tip, clearance_mm, margin_mm, obs)
    assert got == want
    fp = finger_paths(grasps, table, tip, clearance_mm, margin_mm)
    start, end, side = (np.ascontiguousarray(x.reshape(-1, 2)) for x in (fp.start, fp.end,
                                                                          fp.side))
    for to in (start, end):  # the preshape footprints, then the closing sweeps
        a = sweep_clearance(start, to, side, tip.half_width_mm, tip.radius_mm, obs)
        b = reachability_kernel.sweep_clearance(start, to, side, tip.half_width_mm,
                                                tip.radius_mm, obs.edges, obs.lo, obs.hi)
        assert a.tobytes() == b.tobytes()
    assert np.array_equal(inside_material(start, obs), reachability_kernel.inside_material(
        start, obs.edges, obs.group_lo, obs.group_hi, obs.starts))
    return want


@pytest.mark.parametrize("kind", ["barrett", "parallel_jaw"])
def test_every_samples_grasps_reach_the_same(kind: str,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    caught: list[tuple[Any, ...]] = []
    real = configure.reachability

    def spy(*args: Any) -> list[str | None]:
        caught.append(args)
        return real(*args)

    monkeypatch.setattr(configure, "reachability", spy)
    cfg = Config()
    cfg = dataclasses.replace(cfg, hand_model=dataclasses.replace(cfg.hand_model, kind=kind))
    seen: Counter[str | None] = Counter()
    for name in SAMPLES:
        image, scfg = sample_config(name, cfg)
        caught.clear()
        plan_image(image, with_kernels(scfg, "numpy"))
        if not caught:  # no feasible grasp: the stage is skipped
            continue
        (grasps, table, tip, clearance_mm, margin_mm, obs), = caught
        assert tip.half_width_mm == (0 if kind == "barrett" else 10.0)
        seen.update(assert_same_stage(grasps, table, tip, clearance_mm, margin_mm, obs))
    # The premise: the samples reach grasps and reject some.
    if kind == "barrett":
        assert seen[None] > 100 and seen[Reason.PRESHAPE] > 10 and seen[Reason.CLOSING] > 2
    else:
        assert seen[None] >= 4 and seen[Reason.PRESHAPE] >= 1


def random_objects(rng: np.random.Generator) -> list[SceneObject]:
    """Star-shaped objects (some with a hole), and specks (1-3 mm triangles) that a pad's
    sweep can swallow whole."""
    objects = []
    for i in range(4):
        n = int(rng.integers(5, 40))
        angle = np.sort(rng.uniform(0, 2 * np.pi, n))
        radius = rng.uniform(15, 45, n)
        centre = rng.uniform(50, 250, 2)
        outer = centre + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        holes = (ngon(6, 6.0, (float(centre[0]), float(centre[1]))),) if i % 2 else ()
        objects.append(make_object(outer, holes, object_id=i, first_contour_id=2 * i))
    for i in range(60):
        objects.append(make_object(ngon(3, float(rng.uniform(0.5, 1.5)),
                                        tuple(rng.uniform(0, 300, 2).tolist())),
                                   object_id=10 + i, first_contour_id=100 + i))
    return objects


def random_grasps(rng: np.random.Generator, objects: list[SceneObject], B: int, F: int
                  ) -> tuple[GraspSet, RegionTable]:
    """Grasps with contacts on the objects' outer contours, closing from outside mostly (from
    the object's centre, give or take 60 degrees; one in three anywhere), or bunched anywhere
    (fingertips that overlap), and one row of nan."""
    rings = [np.asarray(o.contours[0].points_mm) for o in objects[:4]]
    contacts = np.empty((B, F, 2))
    angle = rng.uniform(0, 2 * np.pi, (B, F))
    for b in range(B):
        k = int(rng.integers(len(rings)))
        for f in range(F):
            contacts[b, f] = rings[k][int(rng.integers(len(rings[k])))]
            if rng.random() < 2 / 3:
                out = contacts[b, f] - objects[k].centroid_mm
                angle[b, f] = np.arctan2(out[1], out[0]) + rng.uniform(-1, 1) * np.pi / 3
        if b % 5 == 0:  # bunched, anywhere
            contacts[b] = rng.uniform(0, 300, 2) + rng.normal(0, 4, (F, 2))
    contacts[-1, 0] = np.nan
    closing = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    # Each finger's own region, its normal within 70 degrees of the push (one in ten anywhere:
    # a push along or away from the surface, the touching distance's 1e-6 floor).
    spread = np.where(rng.random((B, F)) < 0.1, np.pi, np.radians(70))
    normal_angle = (angle + np.pi + rng.uniform(-1, 1, (B, F)) * spread).reshape(-1)
    R = B * F
    ids = np.arange(100, 100 + 2 * R, 2)
    table = RegionTable(ids=ids, start_mm=np.zeros((R, 2)), end_mm=np.zeros((R, 2)),
                        normal=np.stack([np.cos(normal_angle), np.sin(normal_angle)], axis=1),
                        length_mm=np.ones(R))
    regions = ids.reshape(B, F)
    z, f0 = np.zeros(B, dtype=np.intp), np.zeros(B)
    grasps = GraspSet(object=z, pair=np.full(B, F == 2), source_index=np.arange(B), thumb=z,
                      spread_deg=f0, theta_deg=f0, extensions_mm=np.zeros((B, F)),
                      wrist_mm=np.zeros((B, 2)), contacts_mm=contacts, closing=closing,
                      focus_mm=np.zeros((B, 2)), finger_regions=regions,
                      finger_source=np.tile(np.arange(F), (B, 1)),
                      feasible=np.ones(B, dtype=bool), reason=(None,) * B)
    return grasps, table


def swallowed_edges(grasps: GraspSet, table: RegionTable, tip: TipShape, clearance_mm: float,
                    margin_mm: float, obs: Obstacles) -> int:
    """How many (closing sweep, edge) pairs have the edge wholly inside the sweep's
    parallelogram (the branch where no side comes near the edge)."""
    fp = finger_paths(grasps, table, tip, clearance_mm, margin_mm)
    start, end, side = (x.reshape(-1, 2) for x in (fp.start, fp.end, fp.side))
    o = start - tip.half_width_mm * side
    a, b = end - start, 2 * tip.half_width_mm * side
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    inside = np.ones((len(start), len(obs.edges)), dtype=bool)
    for p in (obs.edges[:, 0], obs.edges[:, 1]):
        rel = p[None] - o[:, None]
        alpha = (rel[..., 0] * b[:, None, 1] - rel[..., 1] * b[:, None, 0]) / det[:, None]
        beta = (a[:, None, 0] * rel[..., 1] - a[:, None, 1] * rel[..., 0]) / det[:, None]
        inside &= (alpha > 0) & (alpha < 1) & (beta > 0) & (beta < 1)
    return int(inside.sum())


@pytest.mark.parametrize(("seed", "tip", "fingers"),
                         [(1, DISC, 3), (2, DISC, 2), (3, PAD, 2), (4, PAD, 3)])
def test_random_grasps_among_random_obstacles_reach_the_same(seed: int, tip: TipShape,
                                                            fingers: int) -> None:
    rng = np.random.default_rng(seed)
    objects = random_objects(rng)
    obs = Obstacles.of(objects)
    assert len(obs.starts) == len(objects) + 1
    grasps, table = random_grasps(rng, objects, 600, fingers)
    with np.errstate(invalid="ignore"):
        seen = Counter(assert_same_stage(grasps, table, tip, 20.0, 1.0, obs))
        # No material at all: every sweep clear, only the fingertips can collide.
        empty = Obstacles.of([])
        assert set(assert_same_stage(grasps, table, tip, 20.0, 1.0, empty)) == {None,
                                                                                Reason.TIPS}
        if tip.half_width_mm > 0:  # the premise of the pad's inside branch
            assert swallowed_edges(grasps, table, tip, 20.0, 1.0, obs) > 0
    # The premise: every outcome occurs.
    assert min(seen[r] for r in (None, Reason.PRESHAPE, Reason.CLOSING, Reason.TIPS)) >= 5, seen


def test_the_kernel_runs_only_inside_a_kernels_scope(monkeypatch: pytest.MonkeyPatch) -> None:
    used: list[int] = []
    spy_on(monkeypatch, reachability_kernel, "reach", used)
    rng = np.random.default_rng(5)
    objects = random_objects(rng)
    grasps, table = random_grasps(rng, objects, 20, 3)
    with np.errstate(invalid="ignore"):
        want = reachability(grasps, table, DISC, 20.0, 1.0, Obstacles.of(objects))
    assert used == []
    image, cfg = sample_config("triangle", Config())
    plan_image(image, with_kernels(cfg, "numpy"))
    assert used == []
    plan_image(image, with_kernels(cfg, "numba"))
    assert used == [3]  # the triangle's three tripods
    with kernels.scope("numba"):
        assert reachability(grasps, table, DISC, 20.0, 1.0, Obstacles.of(objects)) == want
    assert used == [3, 20]
