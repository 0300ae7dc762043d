"""The Barrett Hand's triplet wrist search, batched (the kinematics are in ``barrett``).

One row per (triplet, thumb choice). ``TripodEvaluator`` computes the closed-form hand
solution of paper eq. 2-4 at many (row, theta) at once, straight from components and angles,
with its slacks and Q. ``orientation_runs`` bounds where a row can be feasible at all, exactly:

* F1's and F2's extensions are >= extension_min_mm >= 0 only with both finger contacts more
  than w/2 from the thumb axis on opposite sides (d = (a - w/2) / sin phi): an arc each;
* with the friction-cone bound the thumb pushes along the axis, so the axis lies within beta
  of the thumb contact's normal; and F1, F2 push along theta + phi + pi and theta - phi + pi,
  so both inside their cones puts theta within beta of the bisector of their normals;
* next to a pole (a1 = a2) sin phi vanishes and some extension exceeds its maximum: a dead
  zone, where the pole's dense samples are dropped.

So the search only samples around the intersection of those arcs (most triplets have none
and are never searched), and ``TripodEvaluator.prune`` drops more cells by Lipschitz bounds
on the side and cone slacks. ``diagnose`` names why a row has no feasible orientation, on a
coarse grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from graspd.plan import Triplet
from graspd.planner import kernels
from graspd.planner.hands.base import Reason, Scene, unique_inverse
from graspd.planner.optimize import IntArray, Segments, full_segments, join_segments
from graspd.planner.quality import Array, unit

TWO_PI = 2.0 * math.pi
POLE_RATIO = 1.5  # geometric ratio of the extra samples crowding onto a pole
POLE_MIN_RAD = 1e-8  # the closest of them
WINDOW_MARGIN_RAD = 1e-7  # the exact windows are widened by this against round-off


@dataclass(frozen=True)
class HandBounds:
    """The Barrett Hand numbers the wrist search needs."""

    w: float  # wrist width, mm
    eta: float  # optimal extension, mm (slacks of lengths are divided by it)
    phi_lo: float  # spread bounds, rad
    phi_hi: float
    d_lo: float  # extension bounds, mm
    d_hi: float


@dataclass(frozen=True)
class TripodRows:
    """One row per (triplet, thumb choice): thumb contact c3, finger contacts a and b."""

    triplet: IntArray  # index into the triplet list given to from_triplets
    thumb: IntArray
    ia: IntArray
    ib: IntArray
    c3: Array  # (P, 2)
    ca: Array
    cb: Array
    contacts: Array  # (K, 3, 2) of each triplet
    desired: Array  # (P, 3, 2) desired push direction at each source contact
    normals: Array  # (P, 3, 2) inward normal of each source contact's region
    centroid: Array  # (P, 2)
    n_fl: Array
    n_cd: Array
    cone_cos: float | None  # cos of the friction-cone half-angle, when pushes must stay inside
    rel: Array  # (4, P): ca - c3 and cb - c3, components
    g8: Array  # (8, P): rel arranged so g8[:4] cos + g8[4:] sin = (c - c3) . v, . u
    nrm: Array  # (6, P): normals at contact a, contact b, the thumb contact, components
    alpha: Array  # (3, P): the directions (rad) of those normals
    delta: Array  # (3, P): the directions of the desired pushes, the same order
    delta_on: Array  # (3, P): 1, or 0 where a desired push is zero (its FL term is 0)
    focus_rel: Array  # (2, P): c3 - centroid

    @property
    def size(self) -> int:
        return int(self.thumb.size)


def tripod_rows(triplets: Sequence[tuple[int, Triplet]], scene: Scene, eta_mm: float,
                thumbs: IntArray | None = None, desired: Array | None = None) -> TripodRows:
    """The rows of ``triplets``: each with its three thumb choices, or with the one thumb
    contact ``thumbs`` (K,) gives where it is >= 0; ``desired`` (K, 3, 2) overrides the
    desired pushes where it is not nan (by default toward each triplet's focus)."""
    K = len(triplets)
    contacts = np.array([t.contacts_mm for _, t in triplets], dtype=float).reshape(K, 3, 2)
    focus = np.array([t.focus_mm for _, t in triplets], dtype=float).reshape(K, 2)
    tab = scene.table
    regions = np.array([t.regions for _, t in triplets], dtype=np.intp).reshape(K, 3)
    normals = tab.normal[tab.rows(regions)]
    objects, which = unique_inverse(np.array([t.object for _, t in triplets], dtype=np.intp))
    norms = [scene.norms(int(o), eta_mm) for o in objects]
    cent = np.array([scene.objects[int(o)].centroid_mm for o in objects],
                    dtype=float).reshape(-1, 2)[which]
    n_fl = np.array([m.fl_rad2 for m in norms], dtype=float)[which]
    n_cd = np.array([m.cd_mm for m in norms], dtype=float)[which]
    if kernels.on():
        return _tripod_rows_compiled(contacts, focus, desired, normals, cent, n_fl, n_cd,
                                     thumbs, scene.cone_cos())
    desired_focus = unit(focus[:, None, :] - contacts)  # a triplet's contacts push to its focus
    desired = desired_focus if desired is None else np.where(np.isnan(desired), desired_focus,
                                                             desired)
    if thumbs is None:
        n = np.repeat(np.arange(K), 3)
        j = np.tile(np.arange(3), K)
    else:  # three rows where thumbs < 0, else the one
        count = np.where(thumbs < 0, 3, 1)
        n = np.repeat(np.arange(K), count)
        j = np.where(thumbs[n] < 0, np.arange(n.size) - np.repeat(np.cumsum(count) - count,
                                                                  count), thumbs[n])
    ia, ib = np.array([1, 0, 0])[j], np.array([2, 2, 1])[j]
    c3, ca, cb = contacts[n, j], contacts[n, ia], contacts[n, ib]
    comps = np.concatenate([ca - c3, cb - c3], axis=1).T
    nrm = np.concatenate([normals[n, ia], normals[n, ib], normals[n, j]], axis=1).T
    des = np.concatenate([desired[n, ia], desired[n, ib], desired[n, j]], axis=1).T
    return TripodRows(
        triplet=n, thumb=j, ia=ia, ib=ib, c3=c3, ca=ca, cb=cb, contacts=contacts,
        desired=desired[n], normals=normals[n], centroid=cent[n], n_fl=n_fl[n], n_cd=n_cd[n],
        cone_cos=scene.cone_cos(), rel=np.ascontiguousarray(comps),
        g8=np.ascontiguousarray(np.stack([comps[1], comps[3], comps[0], comps[2], -comps[0],
                                          -comps[2], comps[1], comps[3]])),
        nrm=np.ascontiguousarray(nrm), alpha=np.arctan2(nrm[1::2], nrm[0::2]),
        delta=np.arctan2(des[1::2], des[0::2]),
        delta_on=((des[0::2] != 0) | (des[1::2] != 0)).astype(float),
        focus_rel=np.ascontiguousarray((c3 - cent[n]).T))


def _tripod_rows_compiled(contacts: Array, focus: Array, desired: Array | None,
                          normals: Array, cent: Array, n_fl: Array, n_cd: Array,
                          thumbs: IntArray | None, cone_cos: float | None) -> TripodRows:
    """``tripod_rows``'s tables by ``rows_kernel`` (the same bits); the angles stay numpy's
    np.arctan2, of arrays laid out as the numpy code's (transposes of (P, 6) arrays)."""
    from graspd.planner.hands.rows_kernel import tripod_rows as compiled

    c = np.ascontiguousarray
    K = contacts.shape[0]
    over = desired is not None
    thumb_k = np.full(K, -1, dtype=np.int64) if thumbs is None else c(thumbs, dtype=np.int64)
    (n, j, ia, ib, c3, ca, cb, des_p, nrm_p, cent_p, fl, cd, rel, g8, nrm, on, focus_rel,
     nrm_t, des_t) = compiled(contacts, focus, c(desired if over else contacts, dtype=float),
                              over, c(normals, dtype=float), c(cent), c(n_fl), c(n_cd),
                              thumb_k)
    nrm_f, des_f = nrm_t.T, des_t.T
    return TripodRows(
        triplet=n, thumb=j, ia=ia, ib=ib, c3=c3, ca=ca, cb=cb, contacts=contacts,
        desired=des_p, normals=nrm_p, centroid=cent_p, n_fl=fl, n_cd=cd, cone_cos=cone_cos,
        rel=rel, g8=g8, nrm=nrm, alpha=np.arctan2(nrm_f[1::2], nrm_f[0::2]),
        delta=np.arctan2(des_f[1::2], des_f[0::2]), delta_on=on, focus_rel=focus_rel)


class _Solution(NamedTuple):
    """The closed-form solution's parts at (row, theta), one value per point."""

    t: Array  # theta, its cos and sin
    c: Array
    s: Array
    f1: NDArray[np.bool_]  # contact a takes F1 (it lies on the +v side)
    a1: Array  # distances of the F1 and F2 contacts from the thumb axis
    a2: Array
    p1: Array  # the F1 contact's position along the axis, from the thumb contact
    sp: Array  # sin and cos of the spread, and the spread
    cp: Array
    phi: Array
    d: Array  # (3, M) extensions F1, F2, F3

    def take(self, k: IntArray) -> _Solution:
        return _Solution(self.t[k], self.c[k], self.s[k], self.f1[k], self.a1[k], self.a2[k],
                         self.p1[k], self.sp[k], self.cp[k], self.phi[k], self.d[:, k])


class TripodEvaluator:
    """(Call it, as ``search`` and ``diagnose`` do, with numpy's divide and invalid warnings
    off: degenerate solutions are computed as inf and nan and judged as such.)

    Slacks (C = 7: side, spread, low, high, and the friction cone of F1, F2 and the
    thumb) and Q of rows at orientations.

    Straight from components and angles, in few array operations (the search calls it
    dozens of times on small batches, where the calls cost more than the arithmetic). With
    k1 = (cos(theta + phi), sin(theta + phi)) and k2 = (cos(theta - phi), sin(theta - phi)),
    each cone slack is a cosine of an angle difference and each FL term the square of one.
    """

    def __init__(self, rows: TripodRows, bounds: HandBounds) -> None:
        self.rows, self.b = rows, bounds
        if kernels.on():  # the same tables compiled (rows_kernel)
            from graspd.planner.hands.rows_kernel import evaluator_rows

            c = np.ascontiguousarray
            self._slack_rows, self._q_rows, self._prune_rows = evaluator_rows(
                c(rows.g8), c(rows.alpha), c(rows.delta), c(rows.delta_on), c(rows.focus_rel),
                c(rows.n_fl), c(rows.n_cd), c(rows.rel), c(rows.nrm), float(bounds.eta))
            return
        # The per-row values of the slacks and of Q, each set gathered in one take.
        self._slack_rows = np.concatenate([rows.g8, rows.alpha])
        self._q_rows = np.concatenate([rows.delta, rows.delta_on, rows.focus_rel,
                                       rows.n_fl[None], rows.n_cd[None]])
        # prune's: the components, their Lipschitz bound L, their sums and differences, the
        # bounds of a1 - a2 and h, of r, and the largest normal.
        rax, ray, rbx, rby = rows.rel
        sums, diffs = (rax + rbx, ray + rby), (rax - rbx, ray - rby)
        Ld, Lh = np.hypot(*sums), np.hypot(*diffs)
        N = rows.nrm
        self._prune_rows = np.stack([
            rax, ray, rbx, rby, np.maximum(np.hypot(rax, ray), np.hypot(rbx, rby)) / bounds.eta,
            *sums, *diffs, Ld, Lh, np.hypot(Ld, Lh),
            np.sqrt(np.max(N[0::2] ** 2 + N[1::2] ** 2, axis=0))])

    def solution(self, ids: IntArray, theta: Array, G: Array | None = None) -> _Solution:
        """Paper eq. 2-4, as ``barrett.solve_tripod`` computes them (``G``: the rows' g8
        already gathered)."""
        c, s = np.cos(theta), np.sin(theta)
        G = self.rows.g8[:, ids] if G is None else G
        aa, ab, pa, pb = G[:4] * c + G[4:8] * s  # (c - c3) . v and (c - c3) . u
        return self.solved(theta, c, s, aa, ab, pa, pb)

    def solved(self, theta: Array, c: Array, s: Array, aa: Array, ab: Array, pa: Array,
               pb: Array) -> _Solution:
        """The solution from the contacts' offsets (c - c3) . v and positions (c - c3) . u."""
        f1 = aa >= ab
        a1, a2 = np.where(f1, aa, ab), -np.where(f1, ab, aa)
        p1 = np.where(f1, pa, pb)
        h = p1 - np.where(f1, pb, pa)
        diff = a1 - a2
        r = np.hypot(diff, h)
        d = np.empty((3, theta.size))
        sp = np.abs(diff) / r
        cp = np.where(diff >= 0, h, -h) / r
        np.divide(a1 - self.b.w / 2, sp, out=d[0])
        np.divide(a2 - self.b.w / 2, sp, out=d[1])
        np.subtract(p1, d[0] * cp, out=d[2])
        return _Solution(theta, c, s, f1, a1, a2, p1, sp, cp, np.arctan2(sp, cp), d)

    def reach_slacks(self, sol: _Solution, out: Array | None = None) -> Array:
        """(3, M) spread, low and high extension slacks, raw (rows 1-3 of ``slacks``)."""
        b = self.b
        S = np.empty((3, sol.t.size)) if out is None else out
        np.minimum(sol.phi - b.phi_lo, b.phi_hi - sol.phi, out=S[0])
        np.subtract(sol.d.min(axis=0), b.d_lo, out=S[1])
        np.subtract(b.d_hi, sol.d.max(axis=0), out=S[2])
        S[1:] /= b.eta
        return S

    def slacks(self, ids: IntArray, sol: _Solution, cone: bool = True,
               alpha: Array | None = None) -> Array:
        """(5, M) slacks, raw (nan and inf as computed); the cone row is 1 when unchecked
        (``alpha``: the rows' normal directions already gathered)."""
        b = self.b
        S = np.empty((5, ids.size))
        np.minimum(sol.a1, sol.a2, out=S[0])
        S[0] /= b.eta
        self.reach_slacks(sol, S[1:4])
        cone_cos = self.rows.cone_cos
        if cone_cos is None or not cone:
            S[4] = 1.0  # off: always inside (a cos difference is at most 1)
            return S
        # cos(push, normal) - cos(beta) of each finger, pushing along -k1, -k2 and u: each
        # cos(angle - A) as cos(angle) cos(A) + sin(angle) sin(A), from theta's and phi's
        # cos and sin (as ``tripod_kernel`` computes it, operation for operation).
        A = self.rows.alpha[:, ids] if alpha is None else alpha
        cA, sA = np.cos(A), np.sin(A)
        f1, c, s, cp, sp = sol.f1, sol.c, sol.s, sol.cp, sol.sp
        X = np.empty((3, ids.size))
        X[0] = -((c * cp - s * sp) * np.where(f1, cA[0], cA[1])
                 + (s * cp + c * sp) * np.where(f1, sA[0], sA[1]))  # theta + phi
        X[1] = -((c * cp + s * sp) * np.where(f1, cA[1], cA[0])
                 + (s * cp - c * sp) * np.where(f1, sA[1], sA[0]))  # theta - phi
        X[2] = c * cA[2] + s * sA[2]
        np.subtract(X.min(axis=0), cone_cos, out=S[4])
        return S

    def objective(self, ids: IntArray, sol: _Solution) -> Array:
        """Q = FL/N_FL + FE/N_FE + CD/N_CD of the solutions (as ``quality.criteria``)."""
        D = self._q_rows[:, ids]  # delta, delta_on, focus_rel, n_fl, n_cd
        f1, t, phi = sol.f1, sol.t, sol.phi
        X = np.empty((3, ids.size))  # push angle - desired angle of each finger
        np.subtract(t + phi + math.pi, np.where(f1, D[0], D[1]), out=X[0])
        np.subtract(t - phi + math.pi, np.where(f1, D[1], D[0]), out=X[1])
        np.subtract(t, D[2], out=X[2])
        X -= TWO_PI * np.round(X / TWO_PI)  # to [-pi, pi]
        # A zero desired push (delta_on 0, in contact order a, b, thumb) has no FL term: the
        # flags follow the fingers as the angles do (F1 on a where f1, else on b).
        X[0] *= np.where(f1, D[3], D[4])
        X[1] *= np.where(f1, D[4], D[3])
        X[2] *= D[5]
        d = sol.d
        fl = np.sum(X * X, axis=0)
        e = d[[0, 0, 1]] - d[[1, 2, 2]]
        fe = np.sum(e * e, axis=0)
        x = sol.p1 - sol.a1 * sol.cp / sol.sp  # focus = c3 + x u
        cd = np.hypot(D[6] + x * sol.c, D[7] + x * sol.s)  # D[6:8]: c3 - centroid
        q = fl / D[8] + fe / self.b.eta ** 2 + cd / D[9]
        return np.asarray(np.where(np.isfinite(q), q, np.inf))

    def prune(self, ids: IntArray, t0: Array, t1: Array, width: Array, S0: Array, S1: Array
              ) -> NDArray[np.bool_]:
        """Cells (t0, t1) where no orientation can be feasible, from Lipschitz bounds.

        A function that changes by at most M per radian is at most (f(t0) + f(t1) + M w) / 2
        on a cell of width w. The side slack min(a1, a2) / eta (a1, a2 change at most by
        L = max |c - c3|) must exceed (w/2) / eta. Every cone slack is the cos of an angle
        between a normal and a push along theta or theta +- phi (k1 = (cos(theta + phi),
        sin(theta + phi))), so it changes by at most |n| (1 + |phi'|); within a cell where
        neither the finger assignment nor the sign of a1 - a2 flips, phi =
        atan2(|a1 - a2|, +-h) is smooth with |phi'| <= (|ra + rb| + |ra - rb|) / r, and
        r = |(a1 - a2, h)| changes by at most |(|ra + rb|, |ra - rb|)|.
        """
        b = self.b
        K = self._prune_rows[:, ids]
        rax, ray, rbx, rby, L = K[:5]
        side = 0.5 * (S0[0] + S1[0] + L * width)
        dead = side < (b.w / 2) / b.eta - 1e-9
        if self.rows.cone_cos is None:
            return np.asarray(dead)
        sums, diffs = K[5:7], K[7:9]
        Ld, Lh, L_r, n_max = K[9:]
        parts = []
        for t in (t0, t1):
            c, s = np.cos(t), np.sin(t)
            f1 = (ray * c - rax * s) >= (rby * c - rbx * s)
            diff = sums[1] * c - sums[0] * s  # a1 - a2 = (ra + rb) . v
            h = diffs[0] * c + diffs[1] * s  # (ra - rb) . u, +-h
            parts.append((f1, diff >= 0, np.hypot(diff, h)))
        (f0, p0, r0), (f1_, p1, r1) = parts
        r_lo = 0.5 * (r0 + r1 - L_r * width)
        M = n_max * (1.0 + (Ld + Lh) / r_lo)
        cone = 0.5 * (S0[4] + S1[4] + M * width)
        smooth = (f0 == f1_) & (p0 == p1) & (r_lo > 0) & np.isfinite(cone)
        return np.asarray(dead | (smooth & (cone < -1e-9)))

    def __call__(self, ids: IntArray, theta: Array, want_f: bool) -> tuple[Array, Array]:
        """The search's ``Evaluate``: slacks with non-finite ones as -inf, and Q where every
        slack is > 0 (inf elsewhere) when ``want_f``."""
        G = self._slack_rows[:, ids]  # g8, alpha
        sol = self.solution(ids, theta, G)
        S = self.slacks(ids, sol, alpha=G[8:])
        np.copyto(S, -np.inf, where=~np.isfinite(S))
        if not want_f:
            return S, np.zeros(0)
        ok = S.min(axis=0) > 0
        n_ok = int(np.count_nonzero(ok))
        if 2 * n_ok > ids.size:  # mostly feasible: Q everywhere, kept where feasible
            return S, np.where(ok, self.objective(ids, sol), np.inf)
        f = np.full(ids.size, np.inf)
        if n_ok:
            k = np.nonzero(ok)[0]
            f[k] = self.objective(ids[k], sol.take(k))
        return S, f


def pole_samples(rows: TripodRows, step: float) -> Array:
    """(P, K) orientations crowding geometrically onto each row's two poles.

    At the poles the thumb axis passes through the midpoint of the finger contacts (a1 = a2),
    phi goes to 0 or 180 and the extensions sweep through their whole range within a tiny
    fraction of a degree: the feasible orientations there are slivers no uniform grid sees.
    Offsets step * ratio**-k on both sides resolve them down to POLE_MIN_RAD.
    """
    mid = (rows.ca + rows.cb) / 2 - rows.c3
    pole = np.arctan2(mid[:, 1], mid[:, 0])
    poles = np.stack([pole, pole + math.pi], axis=1)  # (P, 2)
    shifted = poles[:, :, None] + _pole_offsets(step)[None, None, :]
    return np.asarray(shifted.reshape(len(pole), -1))


@lru_cache(maxsize=8)
def _pole_offsets(step: float) -> Array:
    """The offsets of ``pole_samples`` (made once per step; not to be written to, left
    writeable for the kernels' one specialization)."""
    k = math.ceil(math.log(step / POLE_MIN_RAD) / math.log(POLE_RATIO))
    offsets = step * POLE_RATIO ** -np.arange(1, k + 1)
    return np.concatenate([offsets, -offsets, [0.0]])


def _arc_meet(lo1: Array, len1: Array, lo2: Array, len2: Array
              ) -> tuple[Array, Array, NDArray[np.bool_]]:
    """The smallest arc holding the intersection of arcs [lo, lo + len] (len <= 2 pi), as
    (lo, hi, nonempty) in the first arc's frame (lo1 <= lo <= hi <= lo1 + len1)."""
    s = lo1 + np.mod(lo2 - lo1, TWO_PI)
    e1 = lo1 + len1
    a_hi = np.minimum(e1, s + len2)
    a_ok = s < a_hi
    b_hi = np.minimum(e1, s + len2 - TWO_PI)  # the copy of arc 2 one turn back
    b_ok = lo1 < b_hi
    lo = np.where(b_ok, lo1, s)
    hi = np.where(a_ok, a_hi, b_hi)
    return lo, hi, a_ok | b_ok


def orientation_runs(rows: TripodRows, bounds: HandBounds, step: float
                     ) -> tuple[Segments, float]:
    """The search's sample runs: the grid and pole samples around each row's window.

    The grid is the periodic one of spacing ``step`` (-pi + 2 pi i / N) and the pole samples
    of ``pole_samples``, at exactly the orientations a search of the whole circle would use;
    a run holds every such sample within 2 h of its window (so every cell that meets the
    window has its two outer neighbours too). Rows whose window is most of the circle get
    the whole periodic grid. Returns the runs and the grid spacing h. (Compiled, the same
    bits, inside a kernels scope: ``tripods_kernel``.)
    """
    if kernels.on():
        from graspd.planner.hands.tripods_kernel import orientation_runs as compiled

        return compiled(rows, bounds, step)
    N = max(3, math.ceil(TWO_PI / step))
    h = TWO_PI / N
    m = WINDOW_MARGIN_RAD
    half = bounds.w / 2
    rax, ray, rbx, rby = rows.rel
    with np.errstate(divide="ignore", invalid="ignore"):
        ha = np.arccos(np.minimum(half / np.hypot(rax, ray), 1.0))
        hb = np.arccos(np.minimum(half / np.hypot(rbx, rby), 1.0))
    # Contact a at more than w/2 on the +v side (its push angle - 90 deg) and contact b on
    # the -v side: the arcs where each holds, and their meet X. X + pi swaps the two.
    xlo, xhi, x_ok = _arc_meet(np.arctan2(ray, rax) - math.pi / 2 - ha - m, 2 * ha + 2 * m,
                               np.arctan2(rby, rbx) + math.pi / 2 - hb - m, 2 * hb + 2 * m)
    x_ok &= (ha > 0) & (hb > 0)
    if rows.cone_cos is not None:  # one window within the thumb's cone: u . n3 > cos beta
        n3x, n3y = rows.nrm[4], rows.nrm[5]
        ct = rows.cone_cos / np.hypot(n3x, n3y)
        with np.errstate(invalid="ignore"):
            ht = np.arccos(np.clip(ct, -1.0, 1.0))
        tlo, tlen = np.arctan2(n3y, n3x) - ht - m, 2 * ht + 2 * m
        lo1, hi1, ok1 = _arc_meet(tlo, tlen, xlo, xhi - xlo)
        lo2, hi2, ok2 = _arc_meet(tlo, tlen, xlo + math.pi, xhi - xlo)
        ok = x_ok & (ct < 1) & (ok1 | ok2)
        lo = np.where(ok1, lo1, lo2)
        lo = np.where(ok1 & ok2, np.minimum(lo1, lo2), lo)
        hi = np.where(ok2, hi2, hi1)
        hi = np.where(ok1 & ok2, np.maximum(hi1, hi2), hi)
        # F1 pushes along theta + phi + pi, F2 along theta - phi + pi: both within beta of
        # their normals puts 2 theta within 2 beta of the sum of the normals' directions
        # (whichever contact F1 takes), so theta within beta of their bisector (mod pi). The
        # copy nearest the thumb's arc is the only one that can meet it (beta < pi/4).
        na, nb = np.hypot(rows.nrm[0], rows.nrm[1]), np.hypot(rows.nrm[2], rows.nrm[3])
        with np.errstate(invalid="ignore", divide="ignore"):
            hf = np.arccos(np.clip(rows.cone_cos / np.maximum(na, nb), -1.0, 1.0)) + m
        bis = 0.5 * (rows.alpha[0] + rows.alpha[1])
        bis += math.pi * np.round((tlo + 0.5 * tlen - bis) / math.pi)
        lo, hi = np.maximum(lo, bis - hf), np.minimum(hi, bis + hf)
        ok &= lo < hi
        keep = np.nonzero(ok)[0]
        return _runs(rows, keep, lo[keep], hi[keep], bounds, step, N, h), h
    # No cone bound: X and X + pi, or the whole circle when they (nearly) meet.
    wide = x_ok & (xhi - xlo + 6 * h >= math.pi)
    two = np.nonzero(x_ok & ~wide)[0]
    runs = _runs(rows, np.concatenate([two, two]), np.concatenate([xlo[two], xlo[two] + math.pi]),
                 np.concatenate([xhi[two], xhi[two] + math.pi]), bounds, step, N, h)
    full = np.nonzero(wide)[0]
    if full.size == 0:
        return runs, h
    fseg, _ = full_segments(full.size, -math.pi, math.pi, step, True,
                            pole_samples(rows, step)[full])
    fseg = Segments(problem=full[fseg.problem], start=fseg.start, stop=fseg.stop,
                    periodic=fseg.periodic, win_lo=fseg.win_lo, win_hi=fseg.win_hi,
                    clip_lo=fseg.clip_lo, clip_hi=fseg.clip_hi, t=fseg.t, t_eval=fseg.t_eval,
                    dead=fseg.dead)
    return join_segments([runs, fseg]), h


def _runs(rows: TripodRows, prob: IntArray, lo: Array, hi: Array, bounds: HandBounds,
          step: float, N: int, h: float) -> Segments:
    """Open runs over the windows [lo, hi] (unwrapped) of rows ``prob``."""
    G = prob.size
    tg = -math.pi + TWO_PI * np.arange(N) / N  # as the whole circle's grid, bit for bit
    i0 = np.floor((lo - 2 * h + math.pi) / h).astype(np.intp)
    i1 = np.ceil((hi + 2 * h + math.pi) / h).astype(np.intp)
    n_reg = i1 - i0 + 1
    width = int(n_reg.max(initial=0))
    cols = np.arange(width)
    inside = cols[None, :] < n_reg[:, None]
    gseg = np.nonzero(inside)[0]
    gi = (i0[:, None] + cols[None, :])[inside]
    g_eval = tg[np.mod(gi, N)]
    g_t = g_eval + TWO_PI * np.floor_divide(gi, N)
    r0 = tg[np.mod(i0, N)] + TWO_PI * np.floor_divide(i0, N)
    r1 = tg[np.mod(i1, N)] + TWO_PI * np.floor_divide(i1, N)
    # Pole samples within [r0, r1] (each pole's block spans less than a grid step), but for
    # those deep in the pole's dead zone.
    off = _pole_offsets(step)
    mid = (rows.ca[prob] + rows.cb[prob]) / 2 - rows.c3[prob]
    pole = np.arctan2(mid[:, 1], mid[:, 0])
    poles = np.stack([pole, pole + math.pi], axis=1)  # (G, 2)
    centre = 0.5 * (r0 + r1)
    near = poles + TWO_PI * np.round((centre[:, None] - poles) / TWO_PI)
    reach = np.max(np.abs(off))
    ps, pq = np.nonzero((near + reach >= r0[:, None]) & (near - reach <= r1[:, None]))
    ex = poles[ps, pq][:, None] + off[None, :]  # as pole_samples computes them
    p_t = ex + (near[ps, pq] - poles[ps, pq])[:, None]  # the run's turn
    take = (p_t >= r0[ps, None]) & (p_t <= r1[ps, None])
    dead = _pole_dead_zone(rows, prob[ps], pq, bounds)
    # A sample is only needed when a cell next to it, or next to its neighbour (the margin
    # peaks compare neighbours), leaves the dead zone: offsets sorted by size, keep all
    # but those whose two outer neighbours are still inside.
    mag = np.abs(off)
    inner = np.sort(np.unique(mag))
    rank = np.searchsorted(inner, mag)
    outer2 = inner[np.minimum(rank + 2, inner.size - 1)]  # two steps farther out
    take &= ~((outer2[None, :] <= dead[:, None]) & (rank[None, :] + 2 < inner.size))
    pseg = np.broadcast_to(ps[:, None], take.shape)[take]
    p_eval = -math.pi + np.mod(ex[take] + math.pi, TWO_PI)
    seg_of = np.concatenate([gseg, pseg])
    t = np.concatenate([g_t, p_t[take]])
    t_eval = np.concatenate([g_eval, p_eval])
    # Sorted by run, then t: a run's t spans less than 8 after its first grid sample.
    order = np.argsort(seg_of * 8.0 + (t - r0[seg_of]), kind="stable")
    t, t_eval, seg_of = t[order], t_eval[order], seg_of[order]
    counts = np.bincount(seg_of, minlength=G)
    stop = np.cumsum(counts)
    # A cell with both ends in a pole's dead zone is dead (each run meets at most one zone
    # per pole; the two lie half a turn apart).
    in_zone = np.zeros(t.size, dtype=bool)
    for q in (0, 1):
        zone = np.zeros(G)
        sel = pq == q
        zone[ps[sel]] = dead[sel]
        in_zone |= np.abs(t - near[seg_of, q]) <= zone[seg_of]
    last = np.zeros(t.size, dtype=bool)
    last[stop[counts > 0] - 1] = True
    nxt_in = np.append(in_zone[1:], False)
    inf = np.full(G, np.inf)
    return Segments(problem=prob, start=stop - counts, stop=stop,
                    periodic=np.zeros(G, dtype=bool), win_lo=lo, win_hi=hi, clip_lo=-inf,
                    clip_hi=inf, t=t, t_eval=t_eval, dead=in_zone & nxt_in & ~last)


def _pole_dead_zone(rows: TripodRows, ids: IntArray, which: IntArray, bounds: HandBounds
                    ) -> Array:
    """Half-width (rad) of an orientation interval around pole ``which`` of each row where
    no orientation is feasible (0 when none is shown).

    Near a pole the spread's sine |a1 - a2| / r vanishes, so F1's extension
    d1 = (a1 - w/2) / sin(phi) >= A r / |a1 - a2| with A = min(a1, a2) - w/2 exceeds the
    maximum. Within delta of the pole, |a1 - a2| = |(ra + rb) . v| <= |ra + rb| delta,
    A >= A_p - max(|ra|, |rb|) delta and r >= |h| >= |h_p| - |ra - rb| delta (values at the
    pole), so the zone is where (A_p - L delta)(|h_p| - L_h delta) > d_max |ra + rb| delta.
    """
    rax, ray, rbx, rby = rows.rel[:, ids]
    mx, my = 0.5 * (rax + rbx), 0.5 * (ray + rby)
    pole = np.arctan2(my, mx) + math.pi * which
    c, s = np.cos(pole), np.sin(pole)
    A = np.abs(ray * c - rax * s) - bounds.w / 2  # a1 = a2 = |(ca - c3) . v| at the pole
    hp = np.abs((rax - rbx) * c + (ray - rby) * s)
    L = np.maximum(np.hypot(rax, ray), np.hypot(rbx, rby))
    Lh = np.hypot(rax - rbx, ray - rby)
    Ld = 2.0 * np.hypot(mx, my)
    # The smallest root of L Lh x^2 - (A Lh + L hp + dmax Ld) x + A hp.
    B = A * Lh + L * hp + bounds.d_hi * Ld
    qa = L * Lh
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = np.sqrt(np.maximum(B * B - 4.0 * qa * A * hp, 0.0))
        root = 2.0 * A * hp / (B + disc)  # = (B - disc) / (2 qa), without cancellation
    ok = (A > 0) & (hp > 0) & np.isfinite(root)
    return np.where(ok, root * (1.0 - 1e-6), 0.0)


def diagnose(ev: TripodEvaluator, ids: IntArray, step: float, where: bool = True
             ) -> tuple[Array, list[str]]:
    """Why each of the rows ``ids`` has no feasible orientation, and where it came closest.

    The bounds are tried in order on a grid of spacing ``step``: the contacts on opposite
    sides of the thumb axis, then the spread and extension bounds (the hand's reach), then the
    friction cones. The first that no orientation meets together with the earlier ones is the
    reason; the orientation returned is the one that violates it least. Only the points where
    the earlier bounds hold are solved further. Without ``where`` only the reasons are
    computed (the cone slacks only place the closest orientation), the orientations are nan.
    (Compiled, the same results, inside a kernels scope: ``tripods_kernel``.)
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        if kernels.on():
            from graspd.planner.hands.tripods_kernel import diagnose as compiled

            return compiled(ev, ids, step, where)
        return _diagnose(ev, ids, step, where)


def _diagnose(ev: TripodEvaluator, ids: IntArray, step: float, where: bool
              ) -> tuple[Array, list[str]]:
    n = ids.size
    N = max(3, math.ceil(TWO_PI / step))
    theta = -math.pi + TWO_PI * np.arange(N) / N
    if n == 0:
        return np.zeros(0), []
    rax, ray, rbx, rby = ev.rows.rel[:, ids]
    c, s = np.cos(theta), np.sin(theta)
    # The finger contacts' offsets (c - c3) . v at every grid point, (n, N).
    aa = np.multiply.outer(ray, c)
    aa -= np.multiply.outer(rax, s)
    ab = np.multiply.outer(rby, c)
    ab -= np.multiply.outer(rbx, s)
    # The contacts on opposite sides: min(max(aa, ab), -min(aa, ab)) > 0 (finite: no nan).
    rr, jj = np.nonzero((np.maximum(aa, ab) > 0) & (np.minimum(aa, ab) < 0))
    cj, sj = c[jj], s[jj]
    sol = ev.solved(theta[jj], cj, sj, aa[rr, jj], ab[rr, jj], rax[rr] * cj + ray[rr] * sj,
                    rbx[rr] * cj + rby[rr] * sj)
    reach = _finite(ev.reach_slacks(sol)).min(axis=0)
    any_side = np.zeros(n, dtype=bool)
    any_side[rr] = True
    okr = np.nonzero(reach >= 0)[0]
    any_reach = np.zeros(n, dtype=bool)
    any_reach[rr[okr]] = True
    lack = np.nonzero(any_side & ~any_reach)[0]
    b_reach = np.zeros(n, dtype=np.intp)
    if where or lack.size:
        reach_worst = np.full((n, N), -np.inf)  # -inf where the contacts are on one side
        reach_worst[rr, jj] = reach
        b_reach = np.argmax(reach_worst, axis=1)
    # Which reach bound is worst where the reach came closest (solved afresh there: the
    # closest point may have had no solve when every reach slack was -inf).
    worst = np.zeros(n, dtype=np.intp)
    if lack.size:
        at = _finite(ev.reach_slacks(ev.solution(ids[lack], theta[b_reach[lack]])))
        worst[lack] = np.argmin(at, axis=0)
    names = (Reason.SPREAD, Reason.EXTENSION_LOW, Reason.EXTENSION_HIGH)
    reasons = [Reason.SAME_SIDE if not s_ok else names[w] if not r_ok else Reason.CONE
               for s_ok, r_ok, w in zip(any_side.tolist(), any_reach.tolist(), worst.tolist(),
                                        strict=True)]
    if not where:
        return np.full(n, np.nan), reasons
    side = np.minimum(np.maximum(aa, ab), -np.minimum(aa, ab)) / ev.b.eta
    cone_worst = np.full((n, N), -np.inf)
    if okr.size:
        cone_worst[rr[okr], jj[okr]] = _finite(ev.slacks(ids[rr[okr]], sol.take(okr))[4])
    b_side, b_cone = np.argmax(side, axis=1), np.argmax(cone_worst, axis=1)
    best = np.where(~any_side, b_side, np.where(~any_reach, b_reach, b_cone))
    return theta[best], reasons


def _finite(x: Array) -> Array:
    """nan as -inf and infinities as the largest finite numbers (``np.nan_to_num``)."""
    big = np.finfo(float).max
    out = np.clip(x, -big, big)
    np.copyto(out, -np.inf, where=np.isnan(x))
    return np.asarray(out)
