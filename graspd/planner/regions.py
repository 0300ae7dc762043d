"""Grasp regions (paper section 3.2): flat stretches of a contour, abstracted as segments.

For every contour (all contours of all objects go through as one batch of rings):

1. Resample at uniform arc length and compute the k-angular bending (``curvature``).
2. A *run* is a maximal cyclic stretch of samples with |bending| < ``alpha_deg``. Each ring is
   rotated to start at a non-flat sample first, so a run that wraps around the contour's start
   is one run; a contour flat everywhere (a large circle) is one cyclic run.
3. Runs are split by accumulated curvature: the local tangent direction (the chord from i-k to
   i+k, clipped to the run) may spread over at most ``max_turn_deg`` within one region. A run
   whose tangent spreads over S degrees is cut into ceil(S / max_turn_deg) pieces of equal
   tangent progress (recursively, should a piece still spread too far), so a circle gives
   equal short regions rather than one long one.
4. Each piece becomes a region: the least-squares line of its samples, bounded by the
   projections of its first and last samples, with the inward normal n = (-d_y, d_x) of its
   direction d of travel (material on the left). Pieces shorter than ``min_region_mm`` are
   dropped. ``normal_error_deg`` bounds how far the piece's local normals stray from n, bin
   by bin along the piece, for the robust force-closure test.

Everything is array arithmetic over all samples at once (prefix sums for the least-squares
fits); the only Python loops are over the rings (a few slice copies to rotate each) and over
the rare pieces an S-bend leaves still too spread.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.plan import Region, SceneObject, from_fields
from graspd.planner import kernels
from graspd.planner.curvature import curvature_rings
from graspd.planner.geometry import RegionArrays, dot2

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

ERROR_BINS = 16  # resolution of Region.normal_error_deg along the region
_BIG = np.iinfo(np.intp).max
_TO_NORMAL = np.array([-1.0, 1.0])  # d -> n = (-d_y, d_x)
_TO_DIRECTION = np.array([1.0, -1.0])  # n -> d = (n_y, -n_x), as region_arrays


@dataclass(frozen=True)
class Segments:
    """Grasp-region segments as arrays: R segments with their normals, in contour order."""

    start: Array  # (R, 2)
    end: Array  # (R, 2)
    normal: Array  # (R, 2) inward unit normals
    length: Array  # (R,)
    normal_error_deg: Array  # (R, ERROR_BINS): see Region.normal_error_deg
    offset_mm: Array  # (R, ERROR_BINS): see Region.offset_mm
    ring: IntArray  # (R,) index of the contour (in the list given) each segment is on

    def take(self, rows: IntArray) -> Segments:
        """The segments ``rows``, in that order."""
        return Segments(self.start.take(rows, axis=0), self.end.take(rows, axis=0),
                        self.normal.take(rows, axis=0), self.length.take(rows),
                        self.normal_error_deg.take(rows, axis=0),
                        self.offset_mm.take(rows, axis=0), self.ring.take(rows))

    @staticmethod
    def empty() -> Segments:
        z2, z1 = np.zeros((0, 2)), np.zeros(0)
        return Segments(z2, z2, z2, z1, np.zeros((0, ERROR_BINS)), np.zeros((0, ERROR_BINS)),
                        np.zeros(0, dtype=np.intp))


def contour_segments(contours: Sequence[Array], cfg: PlannerConfig,
                     rejections: Counter[str] | None = None) -> Segments:
    """The grasp-region segments of closed contours (each (N, 2), mm)."""
    rej = rejections if rejections is not None else Counter()
    if not contours:
        return Segments.empty()
    if kernels.on() and all(len(c) for c in contours):  # (a ring without points: numpy's error)
        from graspd.planner.regions_kernel import contour_segments as compiled

        return compiled(contours, cfg, rej)
    rings = curvature_rings(contours, cfg.k_mm, cfg.resample_mm)
    flat = np.abs(rings.bending_deg) < cfg.alpha_deg
    n_flat = np.add.reduceat(flat.astype(np.intp), rings.start)
    rej["contour has no flat stretch"] += int(np.count_nonzero(n_flat == 0))
    cyclic_ring = n_flat == rings.size
    # Rotate each ring to start at a non-flat sample, so no run crosses a ring's start.
    first_bent = np.minimum.reduceat(np.where(flat, _BIG, np.arange(len(flat))), rings.start)
    shift = np.where(cyclic_ring, 0, first_bent - rings.start).tolist()
    q, flat = rings.rolled(rings.points, shift), rings.rolled(flat, shift)
    # Runs of flat samples, not continued across a ring's start.
    before, after = np.empty_like(flat), np.empty_like(flat)
    before[1:], after[:-1] = flat[:-1], flat[1:]
    before[rings.start] = after[rings.start - 1] = False
    a = (flat > before).nonzero()[0]
    if len(a) == 0:
        return Segments.empty()
    b = (flat > after).nonzero()[0] + 1

    # Tangent directions of all run samples at once: chords clipped to their run, except on
    # a ring that is one cyclic run.
    idx, run = _ranges(a, b)
    count = b - a
    k = rings.k.take(rings.ring.take(a)).repeat(count)  # a run stays on its ring
    ahead, back = np.minimum(idx + k, (b - 1).repeat(count)), np.maximum(idx - k, a.repeat(count))
    if cyclic_ring.any():
        around = cyclic_ring.take(rings.ring.take(idx))
        ahead = np.where(around, rings.cyclic(idx, k), ahead)
        back = np.where(around, rings.cyclic(idx, -k), back)
    chord = q.take(ahead, axis=0) - q.take(back, axis=0)
    phi = np.degrees(_unwrap(np.arctan2(chord[:, 1], chord[:, 0])))
    run_first = count.cumsum() - count
    spread = np.maximum.reduceat(phi, run_first) - np.minimum.reduceat(phi, run_first)
    lo, hi = _split_runs(phi, run_first, count, run, spread, cfg.max_turn_deg)
    shift_to_samples = (a - run_first).take(run.take(lo))  # phi positions -> sample indices
    pa, pb = lo + shift_to_samples, hi + shift_to_samples

    start, end, direction = _fit_segments(q, pa, pb)
    length = dot2(end - start, direction)
    normal = direction[:, ::-1] * _TO_NORMAL  # (-d_y, d_x)
    error, offset = _normal_error(q, idx, pa, pb, start, direction, length,
                                  rings.k.take(rings.ring.take(pa)))
    keep = length >= cfg.min_region_mm
    rej["shorter than min_region_mm"] += len(keep) - int(np.count_nonzero(keep))
    return Segments(start.compress(keep, axis=0), end.compress(keep, axis=0),
                    normal.compress(keep, axis=0), length.compress(keep),
                    error.compress(keep, axis=0), offset.compress(keep, axis=0),
                    rings.ring.take(pa).compress(keep))


def find_regions(obj: SceneObject, cfg: PlannerConfig, first_id: int = 0,
                 rejections: Counter[str] | None = None) -> list[Region]:
    """All grasp regions of an object (every contour), with ids first_id, first_id + 1, ..."""
    return find_regions_all([obj], cfg, first_id, rejections)[obj.id]


def find_regions_all(objects: Sequence[SceneObject], cfg: PlannerConfig, first_id: int = 0,
                     rejections: Counter[str] | None = None) -> dict[int, list[Region]]:
    """The regions of several objects in one batch, ids consecutive from ``first_id``.

    Returns them per object id. At most ``max_regions`` per object are kept, the longest.
    """
    return {oid: found for oid, (found, _) in
            stacked_regions(objects, cfg, first_id, rejections).items()}


def stacked_regions(objects: Sequence[SceneObject], cfg: PlannerConfig, first_id: int = 0,
                    rejections: Counter[str] | None = None
                    ) -> dict[int, tuple[list[Region], RegionArrays]]:
    """``find_regions_all``, each object's regions with them stacked as ``region_arrays``
    gives them (for the pair and triplet stages)."""
    rej = rejections if rejections is not None else Counter()
    owners = [(obj, c) for obj in objects for c in obj.contours]
    seg = contour_segments([c.points_mm for _, c in owners], cfg, rej)
    ring_contour = [c.id for _, c in owners]
    every = np.arange(len(seg.length))
    seg_object = None if len(objects) == 1 else np.array(
        [obj.id for obj, _ in owners], dtype=np.intp).take(seg.ring)
    per_object: dict[int, tuple[list[Region], RegionArrays]] = {}
    next_id = first_id
    for obj in objects:
        mine = every if seg_object is None else (seg_object == obj.id).nonzero()[0]
        if len(mine) > cfg.max_regions:
            rej["over max_regions"] += len(mine) - cfg.max_regions
            longest = np.argsort(-seg.length.take(mine), kind="stable")[:cfg.max_regions]
            mine = np.sort(mine.take(longest))
        part = seg if len(mine) == len(every) else seg.take(mine)  # (all, in order: as is)
        oid = obj.id
        found = [from_fields(Region, id=rid, object=oid, contour=ring_contour[ring], start_mm=s,
                             end_mm=e, normal=n, length_mm=ln, normal_error_deg=tuple(err),
                             offset_mm=tuple(off))
                 for rid, ring, s, e, n, ln, err, off in zip(
                     range(next_id, next_id + len(mine)), part.ring.tolist(), part.start,
                     part.end, part.normal, part.length.tolist(), part.normal_error_deg.tolist(),
                     part.offset_mm.tolist(), strict=True)]
        per_object[obj.id] = found, RegionArrays(
            part.start, part.end, part.normal[:, ::-1] * _TO_DIRECTION, part.normal,
            part.length, part.normal_error_deg, part.offset_mm)
        next_id += len(mine)
    return per_object


def _ranges(a: IntArray, b: IntArray) -> tuple[IntArray, IntArray]:
    """The concatenated index ranges [a_i, b_i), and for each index the range it is in."""
    counts = b - a
    idx = np.arange(int(counts.sum()), dtype=np.intp) + (a - (counts.cumsum() - counts)).repeat(
        counts)
    return idx, np.arange(len(a), dtype=np.intp).repeat(counts)


def _unwrap(p: Array) -> Array:
    """``np.unwrap(p)`` (radians), with the same arithmetic, faster when jumps are few: only
    the steps of at least pi get a correction."""
    dd = p[1:] - p[:-1]
    jumps = (np.abs(dd) >= np.pi).nonzero()[0]
    out = p.copy()
    if len(jumps) == 0:
        out[1:] += 0.0  # as np.unwrap: p + 0 (a -0.0 becomes 0.0)
        return out
    d = dd.take(jumps)
    dmod = np.mod(d + np.pi, 2 * np.pi) - np.pi
    dmod[(dmod == -np.pi) & (d > 0)] = np.pi
    correct = np.zeros(len(dd))
    correct[jumps] = dmod - d
    out[1:] += correct.cumsum()
    return out


def _split_runs(phi: Array, first: IntArray, length: IntArray, run_of: IntArray,
                spread: Array, max_turn_deg: float) -> tuple[IntArray, IntArray]:
    """Cut every run (phi[first:first + length], runs contiguous; ``run_of`` the run of each
    position) into pieces whose tangent spread is at most max_turn_deg; returns the pieces'
    [lo, hi) positions in phi, in order.

    A run spreading over S degrees is cut where its tangent progress (how far the directions
    seen so far spread: a non-decreasing function from 0 to S) reaches S * i / n, with
    n = ceil(S / max_turn_deg). Running maxima and minima per run come from one accumulate
    over the whole array, each run lifted above (or pushed below) the previous ones; a piece
    still spreading too far (an S-bend) is cut again by ``_split``.
    """
    if not (spread > max_turn_deg).any():
        return first, first + length
    big = float(phi.max() - phi.min()) + 1.0
    lift = run_of * big
    progress = (np.maximum.accumulate(phi + lift) - np.minimum.accumulate(phi - lift)
                - 2.0 * lift)
    parts = np.maximum(1, np.ceil(spread / max_turn_deg - 1e-12)).astype(np.intp)
    # Targets spread * i / parts, i = 1 .. parts - 1, searched in a key rising run by run.
    extra_cuts = parts - 1
    owner = np.arange(len(first)).repeat(extra_cuts)
    step = np.arange(len(owner)) - (extra_cuts.cumsum() - extra_cuts).repeat(extra_cuts) + 1
    rise = float(spread.max()) + 1.0
    targets = spread.take(owner) * step / parts.take(owner) + owner * rise
    cuts = (progress + run_of * rise).searchsorted(targets, side="left")
    starts = np.concatenate([first, cuts])
    starts.sort()
    starts = starts.compress(np.concatenate([[True], starts[1:] > starts[:-1]]))
    ends = np.concatenate([starts[1:], [len(phi)]])
    piece_spread = np.maximum.reduceat(phi, starts) - np.minimum.reduceat(phi, starts)
    again = ((piece_spread > max_turn_deg) & (ends - starts >= 2)).nonzero()[0]
    if len(again) == 0:
        return starts, ends
    keep = np.ones(len(starts), dtype=bool)
    keep[again] = False
    extra: list[tuple[int, int]] = []
    for p in again.tolist():
        _split(phi, int(starts[p]), int(ends[p]), max_turn_deg, extra, offset=0)
    lo = np.concatenate([starts.compress(keep), np.array([e[0] for e in extra], dtype=np.intp)])
    hi = np.concatenate([ends.compress(keep), np.array([e[1] for e in extra], dtype=np.intp)])
    order = lo.argsort(kind="stable")
    return lo.take(order), hi.take(order)


def _split(phi: Array, lo: int, hi: int, max_turn_deg: float,
           out: list[tuple[int, int]], offset: int) -> None:
    """Cut phi[lo:hi] into pieces whose tangent spread is at most max_turn_deg.

    Appends (lo + offset, hi + offset) sample ranges to ``out``. A stretch spreading over S
    degrees is cut where its tangent progress (how far the directions seen so far spread, a
    non-decreasing function from 0 to S) reaches S * i / ceil(S / max_turn_deg); pieces still
    spreading too far (an S-bend) are cut again.
    """
    todo = [(lo, hi)]
    while todo:
        lo, hi = todo.pop()
        seg = phi[lo:hi]
        progress = np.maximum.accumulate(seg) - np.minimum.accumulate(seg)
        spread = float(progress[-1])
        if spread <= max_turn_deg or hi - lo < 2:
            out.append((lo + offset, hi + offset))
            continue
        n = math.ceil(spread / max_turn_deg)
        cuts = progress.searchsorted([spread * i / n for i in range(1, n)], side="left")
        bounds = [0]
        for cut in [*cuts.tolist(), hi - lo]:  # sorted; drop repeated cuts
            if cut > bounds[-1]:
                bounds.append(cut)
        if len(bounds) <= 2:  # no progress: cut where the spread first exceeds the limit
            bounds = [0, int((progress > max_turn_deg).argmax()), hi - lo]
        firsts = bounds[:-1]
        piece_spread = np.maximum.reduceat(seg, firsts) - np.minimum.reduceat(seg, firsts)
        for s, e, sp in zip(firsts, bounds[1:], piece_spread.tolist(), strict=True):
            if sp <= max_turn_deg or e - s < 2:
                out.append((lo + s + offset, lo + e + offset))
            else:
                todo.append((lo + s, lo + e))


def _fit_segments(q: Array, a: IntArray, b: IntArray) -> tuple[Array, Array, Array]:
    """Least-squares segments of the sample ranges [a, b): (start, end, unit direction)."""
    # The mean as q.mean(axis=0) sums it (in order), then every moment's prefix sums.
    c0 = np.array([q[:, 0].cumsum()[-1], q[:, 1].cumsum()[-1]]) / len(q)
    qc = q - c0
    x, y = qc[:, 0], qc[:, 1]
    terms = np.empty((5, len(q)))
    terms[0], terms[1] = x, y
    np.multiply(x, x, out=terms[2])
    np.multiply(y, y, out=terms[3])
    np.multiply(x, y, out=terms[4])
    sums = np.zeros((5, len(q) + 1))
    np.cumsum(terms, axis=1, out=sums[:, 1:])
    sx, sy, sxx, syy, sxy = sums.take(b, axis=1) - sums.take(a, axis=1)
    n = (b - a).astype(float)
    mx, my = sx / n, sy / n
    cxx, cyy, cxy = sxx / n - mx * mx, syy / n - my * my, sxy / n - mx * my
    theta = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
    d = np.empty((len(theta), 2))
    np.cos(theta, out=d[:, 0])
    np.sin(theta, out=d[:, 1])
    first, last = qc.take(a, axis=0), qc.take(b - 1, axis=0)
    d *= np.where(dot2(last - first, d) < 0, -1.0, 1.0)[:, None]
    centre = np.empty((len(mx), 2))
    centre[:, 0], centre[:, 1] = mx, my
    u0 = dot2(first - centre, d)
    u1 = dot2(last - centre, d)
    start = c0 + centre + u0[:, None] * d
    end = c0 + centre + u1[:, None] * d
    return start, end, d


def _normal_error(q: Array, idx: IntArray, a: IntArray, b: IntArray, start: Array, d: Array,
                  length: Array, k: IntArray) -> tuple[Array, Array]:
    """Per piece and bin of arc length, the largest angle (degrees) between the local contour
    direction and the segment's, and the largest distance (mm) of a sample from the segment's
    line, (R, ERROR_BINS) each; an empty bin takes the piece's maximum.

    ``idx``: the samples of the pieces [a, b), in order (the pieces are contiguous). The local
    directions at a sample are its two one-sided chords, to k samples ahead and from k back,
    clipped to the piece (so they never look across the corners that bound the region), and
    the larger deviation counts: at a corner inside the piece one of them is the true edge's
    direction, where a chord centred on the sample averages the two edges and understates
    the deviation near it (a 17 degree corner read 5 degrees where the edge is 9 off). On a
    smooth arc of radius R this reads about k_mm / 2R (radians) more than the tangent. The
    contour is resolved to k_mm: a facet shorter than that between two corners is averaged
    by both chords (0.8 mm at 14 degrees reads 7).
    """
    count = b - a
    piece = np.arange(len(a), dtype=np.intp).repeat(count)
    kp = k.repeat(count)
    dp = d.take(piece, axis=0)
    here = q.take(idx, axis=0)
    ahead = np.minimum(idx + kp, (b - 1).repeat(count))
    back = np.maximum(idx - kp, a.repeat(count))
    dev = np.zeros(len(idx))
    for chord, moved in ((q.take(ahead, axis=0) - here, ahead > idx),
                         (here - q.take(back, axis=0), back < idx)):
        angle = np.abs(np.degrees(np.arctan2(dp[:, 0] * chord[:, 1] - dp[:, 1] * chord[:, 0],
                                             dot2(dp, chord))))
        np.maximum(dev, np.where(moved, angle, 0.0), out=dev)
    rel = here - start.take(piece, axis=0)
    u = dot2(rel, dp)
    off = np.abs(dp[:, 0] * rel[:, 1] - dp[:, 1] * rel[:, 0])
    frac = u / np.maximum(length, 1e-12).take(piece)
    key = piece * ERROR_BINS + np.minimum(np.maximum((frac * ERROR_BINS).astype(np.intp), 0),
                                          ERROR_BINS - 1)
    # Samples of one bin are (nearly always) consecutive: reduce each run of equal keys,
    # then fold the few repeated keys.
    starts = np.concatenate([[True], key[1:] != key[:-1]]).nonzero()[0]
    out = []
    for value in (dev, off):
        flat = np.empty(len(a) * ERROR_BINS)
        flat.fill(-1.0)
        np.maximum.at(flat, key.take(starts), np.maximum.reduceat(value, starts))
        per_bin = flat.reshape(len(a), ERROR_BINS)
        whole = per_bin.max(axis=1, keepdims=True)
        out.append(np.where(per_bin < 0, np.maximum(whole, 0.0), per_bin))
    return out[0], out[1]
