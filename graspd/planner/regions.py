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
fits); the only Python loop is over the rare pieces an S-bend leaves still too spread.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.plan import Region, SceneObject
from graspd.planner.curvature import curvature_rings
from graspd.planner.geometry import dot2

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

ERROR_BINS = 16  # resolution of Region.normal_error_deg along the region


@dataclass(frozen=True)
class Segments:
    """Grasp-region segments as arrays: R segments with their normals, in contour order."""

    start: Array  # (R, 2)
    end: Array  # (R, 2)
    normal: Array  # (R, 2) inward unit normals
    length: Array  # (R,)
    normal_error_deg: Array  # (R, ERROR_BINS): see Region.normal_error_deg
    ring: IntArray  # (R,) index of the contour (in the list given) each segment is on


def contour_segments(contours: Sequence[Array], cfg: PlannerConfig,
                     rejections: Counter[str] | None = None) -> Segments:
    """The grasp-region segments of closed contours (each (N, 2), mm)."""
    rej = rejections if rejections is not None else Counter()
    if not contours:
        return _empty()
    rings = curvature_rings(contours, cfg.k_mm, cfg.resample_mm)
    flat = np.abs(rings.bending_deg) < cfg.alpha_deg
    n_flat = np.add.reduceat(flat.astype(np.intp), rings.start)
    rej["contour has no flat stretch"] += int(np.count_nonzero(n_flat == 0))
    cyclic_ring = n_flat == rings.size
    # Rotate each ring to start at a non-flat sample, so no run crosses a ring's start.
    local = np.arange(len(flat)) - rings.start[rings.ring]
    big = np.iinfo(np.intp).max
    shift = np.minimum.reduceat(np.where(flat, big, local), rings.start)
    shift = np.where(cyclic_ring, 0, shift)
    order = rings.cyclic(np.arange(len(flat)), shift[rings.ring])
    q, flat = rings.points[order], flat[order]
    first = np.zeros(len(flat), dtype=bool)
    first[rings.start] = True
    last = np.roll(first, -1)
    run_lo = np.flatnonzero(flat & (first | ~np.roll(flat, 1)))
    run_hi = np.flatnonzero(flat & (last | ~np.roll(flat, -1))) + 1
    if len(run_lo) == 0:
        return _empty()

    # Tangent directions of all run samples at once: chords clipped to their run, except on
    # a ring that is one cyclic run.
    a, b = run_lo.astype(np.intp), run_hi.astype(np.intp)
    idx, run = _ranges(a, b)
    k = rings.k[rings.ring[idx]]
    ahead, back = np.minimum(idx + k, b[run] - 1), np.maximum(idx - k, a[run])
    around = cyclic_ring[rings.ring[idx]]
    ahead = np.where(around, rings.cyclic(idx, k), ahead)
    back = np.where(around, rings.cyclic(idx, -k), back)
    chord = q[ahead] - q[back]
    phi = np.degrees(np.unwrap(np.arctan2(chord[:, 1], chord[:, 0])))
    run_first = np.cumsum(b - a) - (b - a)
    spread = np.maximum.reduceat(phi, run_first) - np.minimum.reduceat(phi, run_first)
    lo, hi = _split_runs(phi, run_first, b - a, spread, cfg.max_turn_deg)
    shift_to_samples = (a - run_first)[run[lo]]  # phi positions -> sample indices
    pa, pb = lo + shift_to_samples, hi + shift_to_samples

    start, end, direction = _fit_segments(q, pa, pb)
    length = dot2(end - start, direction)
    normal = direction[:, ::-1] * np.array([-1.0, 1.0])  # (-d_y, d_x)
    error = _normal_error(q, pa, pb, start, direction, length, rings.k[rings.ring[pa]])
    keep = length >= cfg.min_region_mm
    rej["shorter than min_region_mm"] += int(np.count_nonzero(~keep))
    return Segments(start[keep], end[keep], normal[keep], length[keep], error[keep],
                    rings.ring[pa][keep])


def find_regions(obj: SceneObject, cfg: PlannerConfig, first_id: int = 0,
                 rejections: Counter[str] | None = None) -> list[Region]:
    """All grasp regions of an object (every contour), with ids first_id, first_id + 1, ..."""
    return find_regions_all([obj], cfg, first_id, rejections)[obj.id]


def find_regions_all(objects: Sequence[SceneObject], cfg: PlannerConfig, first_id: int = 0,
                     rejections: Counter[str] | None = None) -> dict[int, list[Region]]:
    """The regions of several objects in one batch, ids consecutive from ``first_id``.

    Returns them per object id. At most ``max_regions`` per object are kept, the longest.
    """
    rej = rejections if rejections is not None else Counter()
    owners = [(obj, c) for obj in objects for c in obj.contours]
    seg = contour_segments([c.points_mm for _, c in owners], cfg, rej)
    per_object: dict[int, list[Region]] = {obj.id: [] for obj in objects}
    ring_object = np.array([obj.id for obj, _ in owners], dtype=np.intp)
    next_id = first_id
    for obj in objects:
        mine = np.flatnonzero(ring_object[seg.ring] == obj.id)
        if len(mine) > cfg.max_regions:
            rej["over max_regions"] += len(mine) - cfg.max_regions
            longest = np.argsort(-seg.length[mine], kind="stable")[:cfg.max_regions]
            mine = np.sort(mine[longest])
        for i in mine.tolist():
            contour = owners[int(seg.ring[i])][1]
            per_object[obj.id].append(Region(
                id=next_id, object=obj.id, contour=contour.id,
                start_mm=seg.start[i], end_mm=seg.end[i], normal=seg.normal[i],
                length_mm=float(seg.length[i]),
                normal_error_deg=tuple(seg.normal_error_deg[i].tolist())))
            next_id += 1
    return per_object


def _empty() -> Segments:
    z2, z1 = np.zeros((0, 2)), np.zeros(0)
    return Segments(z2, z2, z2, z1, np.zeros((0, ERROR_BINS)), np.zeros(0, dtype=np.intp))


def _ranges(a: IntArray, b: IntArray) -> tuple[IntArray, IntArray]:
    """The concatenated index ranges [a_i, b_i), and for each index the range it is in."""
    counts = b - a
    which = np.repeat(np.arange(len(a)), counts)
    idx = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts) + a[which]
    return idx.astype(np.intp), which.astype(np.intp)


def _split_runs(phi: Array, first: IntArray, length: IntArray, spread: Array,
                max_turn_deg: float) -> tuple[IntArray, IntArray]:
    """Cut every run (phi[first:first + length], runs contiguous) into pieces whose tangent
    spread is at most max_turn_deg; returns the pieces' [lo, hi) positions in phi, in order.

    A run spreading over S degrees is cut where its tangent progress (how far the directions
    seen so far spread: a non-decreasing function from 0 to S) reaches S * i / n, with
    n = ceil(S / max_turn_deg). Running maxima and minima per run come from one accumulate
    over the whole array, each run lifted above (or pushed below) the previous ones; a piece
    still spreading too far (an S-bend) is cut again by ``_split``.
    """
    if not np.any(spread > max_turn_deg):
        return first, first + length
    run_of = np.repeat(np.arange(len(first)), length)
    big = float(phi.max() - phi.min()) + 1.0
    lift = run_of * big
    progress = (np.maximum.accumulate(phi + lift) - np.minimum.accumulate(phi - lift)
                - 2.0 * lift)
    parts = np.maximum(1, np.ceil(spread / max_turn_deg - 1e-12)).astype(np.intp)
    # Targets spread * i / parts, i = 1 .. parts - 1, searched in a key rising run by run.
    owner = np.repeat(np.arange(len(first)), parts - 1)
    step = np.arange(int((parts - 1).sum())) - np.repeat(np.cumsum(parts - 1) - (parts - 1),
                                                          parts - 1) + 1
    rise = float(spread.max()) + 1.0
    targets = spread[owner] * step / parts[owner] + owner * rise
    cuts = np.searchsorted(progress + run_of * rise, targets, side="left")
    starts = np.sort(np.concatenate([first, cuts]))
    starts = starts[np.concatenate([[True], np.diff(starts) > 0])]
    ends = np.append(starts[1:], len(phi))
    piece_spread = np.maximum.reduceat(phi, starts) - np.minimum.reduceat(phi, starts)
    again = np.flatnonzero((piece_spread > max_turn_deg) & (ends - starts >= 2))
    if len(again) == 0:
        return starts, ends
    keep = np.ones(len(starts), dtype=bool)
    keep[again] = False
    extra: list[tuple[int, int]] = []
    for p in again.tolist():
        _split(phi, int(starts[p]), int(ends[p]), max_turn_deg, extra, offset=0)
    lo = np.concatenate([starts[keep], np.array([e[0] for e in extra], dtype=np.intp)])
    hi = np.concatenate([ends[keep], np.array([e[1] for e in extra], dtype=np.intp)])
    order = np.argsort(lo, kind="stable")
    return lo[order], hi[order]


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
        cuts = np.searchsorted(progress, spread * np.arange(1, n) / n, side="left")
        bounds = np.concatenate([[0], cuts, [hi - lo]])  # sorted; drop repeated cuts
        bounds = bounds[np.concatenate([[True], np.diff(bounds) > 0])]
        if len(bounds) <= 2:  # no progress: cut where the spread first exceeds the limit
            bounds = np.array([0, int(np.argmax(progress > max_turn_deg)), hi - lo])
        firsts = bounds[:-1]
        piece_spread = np.maximum.reduceat(seg, firsts) - np.minimum.reduceat(seg, firsts)
        for s, e, sp in zip(firsts.tolist(), bounds[1:].tolist(), piece_spread.tolist(),
                            strict=True):
            if sp <= max_turn_deg or e - s < 2:
                out.append((lo + s + offset, lo + e + offset))
            else:
                todo.append((lo + s, lo + e))


def _fit_segments(q: Array, a: IntArray, b: IntArray) -> tuple[Array, Array, Array]:
    """Least-squares segments of the sample ranges [a, b): (start, end, unit direction)."""
    c0 = q.mean(axis=0)
    x, y = (q - c0).T
    sums = np.zeros((len(q) + 1, 5))
    np.cumsum(np.stack([x, y, x * x, y * y, x * y], axis=1), axis=0, out=sums[1:])
    sx, sy, sxx, syy, sxy = (sums[b] - sums[a]).T
    n = (b - a).astype(float)
    mx, my = sx / n, sy / n
    cxx, cyy, cxy = sxx / n - mx * mx, syy / n - my * my, sxy / n - mx * my
    theta = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
    d = np.column_stack([np.cos(theta), np.sin(theta)])
    first, last = q[a] - c0, q[b - 1] - c0
    d *= np.where(dot2(last - first, d) < 0, -1.0, 1.0)[:, None]
    centre = np.column_stack([mx, my])
    u0 = dot2(first - centre, d)
    u1 = dot2(last - centre, d)
    start = c0 + centre + u0[:, None] * d
    end = c0 + centre + u1[:, None] * d
    return start, end, d


def _normal_error(q: Array, a: IntArray, b: IntArray, start: Array, d: Array,
                  length: Array, k: IntArray) -> Array:
    """Per piece and bin of arc length, the largest angle (degrees) between the local contour
    direction and the segment's, (R, ERROR_BINS); an empty bin takes the piece's maximum.

    The local direction at a sample is the chord from k samples back to k ahead, clipped to
    the piece, so it never looks across the corners that bound the region.
    """
    idx, piece = _ranges(a, b)
    kp = k[piece]
    chord = q[np.minimum(idx + kp, b[piece] - 1)] - q[np.maximum(idx - kp, a[piece])]
    dp = d[piece]
    dev = np.abs(np.degrees(np.arctan2(dp[:, 0] * chord[:, 1] - dp[:, 1] * chord[:, 0],
                                       dot2(dp, chord))))
    u = dot2(q[idx] - start[piece], dp)
    frac = u / np.maximum(length[piece], 1e-12)
    key = piece * ERROR_BINS + np.minimum(np.maximum((frac * ERROR_BINS).astype(np.intp), 0),
                                          ERROR_BINS - 1)
    # Samples of one bin are (nearly always) consecutive: reduce each run of equal keys,
    # then fold the few repeated keys.
    starts = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
    flat_error = np.full(len(a) * ERROR_BINS, -1.0)
    np.maximum.at(flat_error, key[starts], np.maximum.reduceat(dev, starts))
    error = flat_error.reshape(len(a), ERROR_BINS)
    whole = error.max(axis=1, keepdims=True)
    return np.where(error < 0, np.maximum(whole, 0.0), error)
