"""The Barrett Hand's compiled pair path (barrett_kernel) against the numpy one: the virtual
finger's grasps bit for bit, the same reasons in the same order and the same rejection counts,
on the squeeze pairs every bundled sample reaches and on random pairs that reach every reason;
the face tripods' spread search bit for bit (spreads, Q, the reach verdicts and the worst
bound, so the same reasons), on every sample's grids and on random grids that reach every
reason; and when they are used."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from typing import Any

import numpy as np
import pytest
from helpers.kernels import sample_config, spy_on, with_kernels

from graspd.config import BarrettConfig, Config
from graspd.plan import Pair, PairKind, Region
from graspd.planner import kernels
from graspd.planner.hands import GraspSet, Reason, barrett
from graspd.planner.hands.barrett import BarrettHand
from graspd.planner.hands.base import Scene
from graspd.planner.hands.tripods import TripodRows
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES

pytest.importorskip("numba")

from graspd.planner.hands import barrett_kernel

VFArgs = tuple[list[tuple[int, Pair]], int, Scene, bool]


def assert_same_grasps(a: GraspSet, b: GraspSet) -> None:
    for f in dataclasses.fields(GraspSet):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert (x.dtype, x.shape) == (y.dtype, y.shape), f.name
            assert x.tobytes() == y.tobytes(), f.name
        else:
            assert x == y, f.name


def assert_same_virtual(hand: BarrettHand, args: VFArgs) -> Counter[str | None]:
    """Kernel and numpy agree on ``_virtual_finger(*args)``, with and without the infeasible
    grasps; returns the reasons of every grasp with a geometry."""
    sq, n_pairs, scene, _ = args
    reasons: Counter[str | None] = Counter()
    for infeasible in (True, False):
        want, rej_want = hand._virtual_finger(sq, n_pairs, scene, infeasible)
        with kernels.scope("numba"):
            got, rej_got = hand._virtual_finger(sq, n_pairs, scene, infeasible)
        assert_same_grasps(got, want)
        assert list(rej_got.items()) == list(rej_want.items())  # same counts, same order
        if infeasible:
            reasons.update(want.reason)
    return reasons


def test_every_samples_pairs_get_the_same_grasps(monkeypatch: pytest.MonkeyPatch) -> None:
    caught: list[tuple[BarrettHand, VFArgs]] = []
    real = BarrettHand._virtual_finger

    def spy(self: BarrettHand, *args: Any) -> tuple[GraspSet, Counter[str]]:
        caught.append((self, args))
        return real(self, *args)

    monkeypatch.setattr(BarrettHand, "_virtual_finger", spy)
    for name in SAMPLES:
        image, cfg = sample_config(name, Config())
        plan_image(image, with_kernels(cfg, "numpy"))
    monkeypatch.setattr(BarrettHand, "_virtual_finger", real)
    assert len(caught) == len(SAMPLES)
    pairs = sum(len(args[0]) for _, args in caught)
    assert pairs >= 50  # the premise: the samples have squeeze pairs to compare
    for hand, args in caught:
        assert_same_virtual(hand, args)


def _region(rid: int, mid: np.ndarray, direction: np.ndarray, length: float,
            normal: np.ndarray) -> Region:
    half = direction * length / 2
    return Region(rid, 0, 0, mid - half, mid + half, normal, length)


def _random_scene(rng: np.random.Generator, B: int, forces_in_cones: bool
                  ) -> tuple[list[tuple[int, Pair]], Scene]:
    """B squeeze pairs, each on two regions of its own through its contacts: random lengths
    (some too short for a fingertip), directions (some exactly along the grasp line, which the
    finger lines never meet) and normals (some beta off the push to 5e-10 rad: the cone's edge)."""
    regions: dict[int, Region] = {}
    pairs: list[tuple[int, Pair]] = []
    beta = math.radians(15.0)
    for b in range(B):
        axis = rng.choice(4)
        if axis == 0:  # along x: u exactly (1, 0), the normal exactly beta off -u
            c0 = np.array([0.0, 0.0])
            c1 = np.array([rng.uniform(20, 350), 0.0])
        else:
            c0 = rng.uniform(-200, 200, 2)
            c1 = c0 + rng.uniform(-250, 250, 2)
        u = (c1 - c0) / np.linalg.norm(c1 - c0)
        rids = (2 * b + 7, 2 * b + 8)
        for k, (c, toward) in enumerate(((c0, u), (c1, -u))):
            kind = rng.choice(5)
            if kind == 0:  # parallel to the grasp line
                direction = u.copy()
            else:
                t = rng.normal(0, 0.3) + math.pi / 2
                direction = np.array([u[0] * math.cos(t) - u[1] * math.sin(t),
                                      u[0] * math.sin(t) + u[1] * math.cos(t)])
            if axis == 0:
                direction = np.array([0.0, 1.0])
                # On the edge, just outside and just inside it (within the kernel's doubt).
                a = rng.choice([beta, beta + 5e-10, beta - 5e-10]) * rng.choice([-1, 1])
                normal = np.array([toward[0] * math.cos(a), math.sin(a)])
            elif rng.random() < 0.6:
                a = rng.normal(0, 0.3)
                normal = np.array([toward[0] * math.cos(a) - toward[1] * math.sin(a),
                                   toward[0] * math.sin(a) + toward[1] * math.cos(a)])
            else:
                a = rng.uniform(0, 2 * math.pi)
                normal = np.array([math.cos(a), math.sin(a)])
            length = rng.choice([rng.uniform(5, 40), rng.uniform(60, 200), 66.0])
            regions[rids[k]] = _region(rids[k], c + rng.normal(0, 3, 2) * direction, direction,
                                       float(length), normal)
        pairs.append((b, Pair(0, rids, np.stack([c0, c1]), PairKind.SQUEEZE, 0.1)))
    return pairs, Scene(regions, {}, 15.0, forces_in_cones=forces_in_cones)


@pytest.mark.parametrize("spread_min_deg", [0.0, 5.0])
def test_random_pairs_reach_every_reason_the_same(spread_min_deg: float) -> None:
    kernels.load()
    rng = np.random.default_rng(5)
    hand = BarrettHand(BarrettConfig(extension_min_mm=30.0, extension_max_mm=140.0,
                                     spread_min_deg=spread_min_deg))
    seen: Counter[str | None] = Counter()
    unsure: Counter[str | None] = Counter()
    for trial in range(60):
        pairs, scene = _random_scene(rng, int(rng.integers(1, 12)), trial % 3 != 0)
        seen.update(assert_same_virtual(hand, (pairs, len(pairs) + trial % 2, scene, True)))
        unsure.update(_unsure_grasps(hand, pairs, scene))
    if spread_min_deg:
        assert set(seen) == {Reason.NO_ROOM, Reason.SPREAD}  # the premise
    else:
        assert set(seen) == {None, Reason.NO_ROOM, Reason.EXTENSION_LOW,
                             Reason.EXTENSION_HIGH, Reason.CONE}  # the premise
        # Some verdicts were numpy's (a push on the cone's edge), both ways.
        assert set(unsure) == {None, Reason.CONE}


def _unsure_grasps(hand: BarrettHand, pairs: list[tuple[int, Pair]], scene: Scene
                   ) -> Counter[str | None]:
    """The (numpy's) reasons of the grasps whose cone verdict the kernel leaves to numpy."""
    c = np.array([p.contacts_mm for _, p in pairs], dtype=float).reshape(-1, 2, 2)
    regs = np.array([p.regions for _, p in pairs], dtype=np.intp).reshape(-1, 2)
    tab, cfg = scene.table, hand.cfg
    _, code, *_ = barrett_kernel.virtual_finger(
        c, regs, tab.ids, tab.start_mm, tab.end_mm, tab.normal, tab.length_mm, hand.w,
        cfg.fingertip_radius_mm, 1e-9, hand.phi_lo, hand.phi_hi, cfg.extension_min_mm,
        cfg.extension_max_mm, scene.forces_in_cones, math.radians(scene.beta_deg))
    grasps, _ = hand._virtual_finger(pairs, len(pairs), scene, True)
    reason = dict(zip(zip(grasps.source_index.tolist(), grasps.thumb.tolist(), strict=True),
                      grasps.reason, strict=True))
    return Counter(reason[(r // 2, r % 2)]
                   for r in np.nonzero(code == barrett_kernel.UNSURE)[0].tolist())


def test_numpy_outside_a_kernels_scope(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    for name in ("virtual_finger", "virtual_grasps", "face_geometry", "face_choose"):
        spy_on(monkeypatch, barrett_kernel, name, calls, lambda args, name=name: name)
    rng = np.random.default_rng(1)
    pairs, scene = _random_scene(rng, 4, True)
    rows = _random_rows(rng, 3, True)
    grid = np.tile(np.linspace(0.1, 3.0, 9), (3, 1))
    hand = BarrettHand(BarrettConfig())
    hand._virtual_finger(pairs, len(pairs), scene, True)
    hand._face_grid(rows, np.zeros(3), grid)
    assert calls == []
    with kernels.scope("numba"):
        hand._virtual_finger(pairs, len(pairs), scene, True)
        hand._face_grid(rows, np.zeros(3), grid)
    assert calls == ["virtual_finger", "virtual_grasps", "face_geometry", "face_choose"]


# -- the face tripods' spread search (_face_grid) ---------------------------------------------

GridArgs = tuple[TripodRows, np.ndarray, np.ndarray]


def assert_same_grid(hand: BarrettHand, args: GridArgs) -> tuple[Any, ...]:
    """Kernel and numpy agree bit for bit on ``_face_grid(*args)``; returns numpy's result."""
    want = hand._face_grid(*args)
    with kernels.scope("numba"):
        got = hand._face_grid(*args)
    for x, y in zip(got, want, strict=True):
        assert (x.dtype, x.shape) == (y.dtype, y.shape)
        assert x.tobytes() == y.tobytes()
    return want


def test_every_samples_face_tripods_get_the_same_spreads(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    caught: list[tuple[BarrettHand, GridArgs]] = []
    faces: list[tuple[BarrettHand, tuple[Any, ...]]] = []
    real, real_faces = BarrettHand._face_grid, BarrettHand._faces

    def spy(self: BarrettHand, *args: Any) -> Any:
        caught.append((self, args))
        return real(self, *args)

    def spy_faces(self: BarrettHand, *args: Any) -> Any:
        faces.append((self, args))
        return real_faces(self, *args)

    monkeypatch.setattr(BarrettHand, "_face_grid", spy)
    monkeypatch.setattr(BarrettHand, "_faces", spy_faces)
    for name in SAMPLES:
        image, cfg = sample_config(name, Config())
        plan_image(image, with_kernels(cfg, "numpy"))
    monkeypatch.setattr(BarrettHand, "_face_grid", real)
    monkeypatch.setattr(BarrettHand, "_faces", real_faces)
    assert len(caught) == 3 * len(faces) >= 9  # the premise: face tripods, 3 grids each
    for hand, args in caught:
        assert_same_grid(hand, args)
    for hand, fargs in faces:
        want, rej_want = hand._faces(*fargs)
        with kernels.scope("numba"):
            got, rej_got = hand._faces(*fargs)
        assert_same_grasps(got, want)
        assert list(rej_got.items()) == list(rej_want.items())


def _random_rows(rng: np.random.Generator, P: int, cones: bool) -> TripodRows:
    """Random isosceles-ish face tripods: only the columns ``_face_grid`` reads are real."""
    c3 = rng.uniform(-100, 100, (P, 2))
    half = rng.uniform(20, 120, P)[:, None] * _units(rng, P)
    foot = c3 + rng.uniform(10, 200, P)[:, None] * _units(rng, P)
    contacts = np.stack([foot + half, foot - half, c3], axis=1)
    desired = _units(rng, 3 * P).reshape(P, 3, 2)
    desired[rng.random(P) < 0.1, 0] = 0.0  # a zero desired push
    z = np.zeros(P)
    return TripodRows(
        triplet=np.arange(P), thumb=np.full(P, 2), ia=np.zeros(P, dtype=np.intp),
        ib=np.ones(P, dtype=np.intp), c3=c3, ca=contacts[:, 0], cb=contacts[:, 1],
        contacts=contacts, desired=desired, normals=_units(rng, 3 * P).reshape(P, 3, 2),
        centroid=c3 + rng.normal(0, 40, (P, 2)), n_fl=rng.uniform(0.5, 3, P),
        n_cd=rng.uniform(20, 100, P), cone_cos=math.cos(math.radians(15.0)) if cones else None,
        rel=np.zeros((4, P)), g8=np.zeros((8, P)), nrm=np.zeros((6, P)), alpha=np.zeros((3, P)),
        delta=np.zeros((3, P)), delta_on=np.ones((3, P)), focus_rel=np.stack([z, z]))


def _units(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.uniform(0, 2 * math.pi, n)
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def test_random_face_grids_reach_every_reason_the_same() -> None:
    kernels.load()
    rng = np.random.default_rng(11)
    hand = BarrettHand(BarrettConfig(extension_min_mm=30.0, extension_max_mm=140.0,
                                     spread_min_deg=10.0, spread_max_deg=170.0))
    names = (Reason.SPREAD, Reason.EXTENSION_LOW, Reason.EXTENSION_HIGH)
    seen: Counter[str | None] = Counter()
    for trial in range(40):
        P = int(rng.integers(1, 9))
        rows = _random_rows(rng, P, trial % 4 != 0)
        mid = (rows.ca + rows.cb) / 2 - rows.c3
        theta = np.arctan2(mid[:, 1], mid[:, 0])
        if trial % 3 == 0:  # a random wrist orientation, not the symmetry axis
            theta = rng.uniform(-math.pi, math.pi, P)
        m = int(rng.choice([1, 9, 91]))
        lo, hi = (hand.phi_lo, hand.phi_hi) if trial % 2 else (0.0, math.pi)
        phi = np.sort(rng.uniform(lo, hi, (P, m)), axis=1)
        if trial % 5 == 0:
            phi[:, 0] = 0.0  # sin 0: infinite extensions
        _, best_q, lack, worst = assert_same_grid(hand, (rows, theta, phi))
        seen.update(None if np.isfinite(q) else names[k] if no else Reason.CONE
                    for q, no, k in zip(best_q.tolist(), lack.tolist(), worst.tolist(),
                                        strict=True))
    assert set(seen) == {None, Reason.SPREAD, Reason.EXTENSION_LOW, Reason.EXTENSION_HIGH,
                         Reason.CONE}  # the premise


def test_isosceles_rows_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    """The isosceles test of the wrist search (|c3 ca| = |c3 cb| to 1e-9 relative), by the
    kernel (only inside a kernels scope) and by numpy: on contacts rotated about the thumb
    contact (equal up to rounding), ones scaled 5e-10 (inside) and 2e-9 (outside) off that,
    random and nan rows."""
    calls: list[int] = []
    spy_on(monkeypatch, barrett_kernel, "isosceles", calls, lambda args: args[0].shape[1])
    rng = np.random.default_rng(5)
    P = 400
    c3 = rng.uniform(-100, 100, (P, 2))
    ra = rng.uniform(-150, 150, (P, 2))
    a = rng.uniform(0, 2 * math.pi, P)
    turned = np.stack([ra[:, 0] * np.cos(a) - ra[:, 1] * np.sin(a),
                       ra[:, 0] * np.sin(a) + ra[:, 1] * np.cos(a)], axis=1)
    kind = rng.integers(0, 4, P)
    scale = np.choose(kind, [1.0, 1 + 5e-10, 1 + 2e-9, 1.0])[:, None]
    rb = np.where(kind[:, None] == 3, rng.uniform(-150, 150, (P, 2)), turned * scale)
    rb[:3] = np.nan
    ca, cb = c3 + ra, c3 + rb
    rows = dataclasses.replace(_random_rows(rng, P, True), c3=c3, ca=ca, cb=cb,
                               rel=np.concatenate([ca - c3, cb - c3], axis=1).T.copy())
    want = barrett._isosceles(rows)
    assert calls == []
    with kernels.scope("numba"):
        got = barrett._isosceles(rows)
    assert calls == [P]
    assert (got.dtype, got.tolist()) == (want.dtype, want.tolist())
    inside = np.zeros(P, dtype=bool)
    inside[want] = True
    for k in range(4):  # the premise: both verdicts, where expected
        assert inside[3:][kind[3:] == k].all() if k < 2 else not inside[3:][kind[3:] == k].any()
    assert not inside[:3].any()


def test_face_bounds_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    """The face tripods' search boxes (_face_bounds) by the kernel (only inside a kernels
    scope) and by numpy, bit for bit: on random regions, axis-aligned ones among them (signed
    zeros in the dot products), thumb regions shorter than two margins, and faces too short
    or too far for an open box."""
    from graspd.planner.geometry import region_arrays

    calls: list[int] = []
    spy_on(monkeypatch, barrett_kernel, "face_bounds", calls, lambda args: args[0].size)
    rng = np.random.default_rng(9)
    hand = BarrettHand(BarrettConfig())
    regions = []
    for k in range(60):
        if k % 4 == 0:  # axis-aligned
            direction = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]][k % 16 // 4])
        else:
            direction = _units(rng, 1)[0]
        normal = np.array([-direction[1], direction[0]])
        length = float(rng.choice([rng.uniform(2, 12), rng.uniform(40, 200)]))
        regions.append(_region(k, rng.uniform(-150, 150, 2), direction, length, normal))
    g = region_arrays(regions)
    face = rng.integers(0, 60, 300).astype(np.intp)
    thumb = rng.integers(0, 60, 300).astype(np.intp)
    reach = math.tan(0.9 * math.radians(15.0))
    want = hand._face_bounds(g, face, thumb, 5.0, reach)
    assert calls == []
    with kernels.scope("numba"):
        got = hand._face_bounds(g, face, thumb, 5.0, reach)
    assert calls == [300]
    ok_w, place_w, *box_w = want
    ok_g, place_g, *box_g = got
    for x, y in [(ok_g, ok_w), *zip(box_g, box_w, strict=True),
                 *((getattr(place_g, f.name), getattr(place_w, f.name))
                   for f in dataclasses.fields(place_w))]:
        if isinstance(x, np.ndarray):
            assert (x.dtype, x.shape, x.tobytes()) == (y.dtype, y.shape, y.tobytes())
        else:
            assert x == y
    assert 50 < ok_w.size < 250  # the premise: open and empty boxes both
    assert (box_w[0][:, 0] < 5.0).any()  # a thumb region shorter than two margins


def test_face_grids_with_zero_desired_pushes_the_same() -> None:
    """A zero desired push has no FL term in numpy (einsum's dot from +0 gives angle 0); the
    kernel must not make it pi where both products are -0 (a push with both components
    negative): feasible grids (cones off, wide bounds), every desired push zero."""
    kernels.load()
    rng = np.random.default_rng(3)
    hand = BarrettHand(BarrettConfig(extension_min_mm=0.0, extension_max_mm=400.0,
                                     spread_min_deg=0.0, spread_max_deg=180.0))
    finite = 0
    for _ in range(10):
        rows = _random_rows(rng, 6, False)
        rows = dataclasses.replace(rows, desired=np.zeros_like(rows.desired))
        mid = (rows.ca + rows.cb) / 2 - rows.c3
        theta = np.arctan2(mid[:, 1], mid[:, 0])
        phi = np.tile(np.linspace(hand.phi_lo, hand.phi_hi, 37), (6, 1))
        finite += int(np.isfinite(assert_same_grid(hand, (rows, theta, phi))[1]).sum())
    assert finite > 10  # the premise: spreads that are scored
