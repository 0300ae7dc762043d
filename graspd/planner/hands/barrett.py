"""The planar Barrett Hand (DESIGN section 4, paper section 5).

Palm centre C, wrist orientation theta, u = (cos theta, sin theta), v = (-sin theta, cos theta)
(table frame, x right, y down, so v is u turned toward +y). Spread phi, wrist width w:

    F3 (thumb)  pivot C            k3 = -u                     contact C - d3 u, pushes +u
    F1          pivot C + (w/2) v  k1 = cos phi u + sin phi v  contact pivot + d1 k1, pushes -k1
    F2          pivot C - (w/2) v  k2 = cos phi u - sin phi v  contact pivot + d2 k2, pushes -k2

F1's and F2's lines cross the thumb axis at the configuration focus X = C - (w/2) cot phi u.

Triplets (paper eq. 2-4). With the thumb contact c3 and theta fixed, let a1, a2 > 0 be the
distances of the F1 and F2 contacts from the thumb axis (on its +v and -v sides) and p1, p2
their positions along it from c3, h = p1 - p2. Symmetric spread makes the triangles similar:
tan phi = a1/b1 = a2/b2 with b1 = b2 + h, so tan phi = (a1 - a2)/h, and then

    d1 = (a1 - w/2)/sin phi,  d2 = (a2 - w/2)/sin phi,  d3 = p1 - d1 cos phi,
    X  = c3 + (p1 - a1 cot phi) u.

a1 = a2 with h != 0 puts the palm at infinity (phi = 0 or 180): infeasible. a1 = a2 with
h = 0 (c3 equidistant from the other two: the isosceles case) leaves the palm free along the
symmetry axis, the only valid thumb axis there (paper); that family is searched over phi.
Everything else is a 1-D search over theta (``search.minimise_feasible``) of Q subject to
phi and every d within bounds and the contacts on opposite sides of the axis (the paper's
feasibility) and, unless ``hand_model.forces_in_cones`` is off, every finger's push inside its
contact's friction cone: a push outside it slips, and without that bound the Q-optimal
orientation for a smallish object is often a spread near 180 degrees with all three fingers
pushing the same way, feasible by the bounds but no grasp. The orientations where the thumb
axis passes through the midpoint of the finger contacts (a1 = a2: poles, phi -> 0 or 180) are
sampled densely on both sides, because feasible slivers hide next to them.

Pairs: the virtual finger. The thumb takes one contact; F1 and F2 close along the lines
C +- (w/2) v + t u and land where those lines meet the other contact's region, which must hold
both fingertips whole; phi = 0, C halfway between the two contacts, so d3 = |c1 - c2| / 2 and
d1 = d2 = d3 when the region is square to the grasp line (a tilted region changes d1, d2 by
+-(w/2) tan of the tilt: the fingers really stop where they meet it, and FE reports it). With
phi = 0 the finger lines never meet the thumb axis; the configuration focus is taken as C,
the centre of the grip.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from graspd.config import BarrettConfig
from graspd.plan import Pair, Triplet
from graspd.planner.hands.base import (
    Grasp,
    HandModel,
    Reason,
    Scene,
    TipShape,
    fits_on_region,
    line_meets_region,
)
from graspd.planner.hands.search import IntArray, minimise_feasible
from graspd.planner.quality import (
    Array,
    criteria,
    desired_directions,
    normalised_sum,
    unit,
)

_POLE_RATIO = 1.5  # geometric ratio of the extra samples crowding onto a pole
_POLE_MIN_RAD = 1e-8  # the closest of them
_DIAGNOSE_STEPS = 3  # rejection reasons are looked for on a grid this many steps coarser
_ISOSCELES_REL = 1e-9  # |c3c1| and |c3c2| equal to this relative precision: the isosceles case


def axes(theta_rad: Array) -> tuple[Array, Array]:
    """u and v, (..., 2), for wrist orientations in radians."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)


def finger_directions(theta_deg: float, spread_deg: float) -> Array:
    """Closing directions k (3, 2) of F1, F2, F3 for a wrist orientation and a spread."""
    u, v = axes(np.asarray(math.radians(theta_deg)))
    phi = math.radians(spread_deg)
    return np.stack([math.cos(phi) * u + math.sin(phi) * v,
                     math.cos(phi) * u - math.sin(phi) * v, -u])


def forward(wrist_mm: Array, theta_deg: float, spread_deg: float, extensions_mm: Array,
            wrist_width_mm: float) -> tuple[Array, Array]:
    """Forward model: contacts (3, 2) and closing directions k (3, 2), order F1, F2, F3."""
    _, v = axes(np.asarray(math.radians(theta_deg)))
    k = finger_directions(theta_deg, spread_deg)
    half = wrist_width_mm / 2
    c = np.asarray(wrist_mm, dtype=float)
    pivots = np.stack([c + half * v, c - half * v, c])
    return pivots + np.asarray(extensions_mm, dtype=float)[:, None] * k, k


def configuration_focus(wrist_mm: Array, theta_deg: float, spread_deg: float,
                        wrist_width_mm: float) -> Array:
    """X = C - (w/2) cot(phi) u; C itself for phi = 0 (parallel finger lines)."""
    u, _ = axes(np.asarray(math.radians(theta_deg)))
    phi = math.radians(spread_deg)
    c = np.asarray(wrist_mm, dtype=float)
    if abs(math.sin(phi)) < 1e-12:
        return c
    return np.asarray(c - wrist_width_mm / 2 * math.cos(phi) / math.sin(phi) * u)


@dataclass(frozen=True)
class Tripod:
    """Closed-form hand solutions for a batch of (thumb contact, finger contacts, theta)."""

    a_is_f1: Array  # bool: the first finger contact is on the +v side and takes F1
    side_mm: Array  # min(a1, a2): > 0 when the contacts are on opposite sides of the axis
    phi: Array  # spread, radians
    sin_phi: Array
    cos_phi: Array
    d: Array  # (M, 3) extensions F1, F2, F3
    wrist: Array  # (M, 2)
    focus: Array  # (M, 2)
    u: Array
    v: Array

    def closing(self) -> Array:
        """(M, 3, 2) closing directions k of F1, F2, F3."""
        cu, sv = self.cos_phi[:, None] * self.u, self.sin_phi[:, None] * self.v
        return np.stack([cu + sv, cu - sv, -self.u], axis=1)


def _complete(c3: Array, u: Array, v: Array, a_is_f1: Array, a1: Array, a2: Array, p1: Array,
              sin_phi: Array, cos_phi: Array, w: float) -> Tripod:
    with np.errstate(divide="ignore", invalid="ignore"):
        d1 = (a1 - w / 2) / sin_phi
        d2 = (a2 - w / 2) / sin_phi
        d3 = p1 - d1 * cos_phi
        x = p1 - a1 * cos_phi / sin_phi
    return Tripod(a_is_f1=a_is_f1, side_mm=np.minimum(a1, a2),
                  phi=np.arctan2(sin_phi, cos_phi), sin_phi=sin_phi, cos_phi=cos_phi,
                  d=np.stack([d1, d2, d3], axis=-1), wrist=c3 + d3[:, None] * u,
                  focus=c3 + x[:, None] * u, u=u, v=v)


def solve_tripod(c3: Array, ca: Array, cb: Array, theta_rad: Array, w: float) -> Tripod:
    """Paper eq. 2-4 for thumb contacts c3 and finger contacts ca, cb (M, 2) at theta (M,)."""
    u, v = axes(theta_rad)
    ra, rb = ca - c3, cb - c3
    aa, ab = np.einsum("mk,mk->m", ra, v), np.einsum("mk,mk->m", rb, v)
    pa, pb = np.einsum("mk,mk->m", ra, u), np.einsum("mk,mk->m", rb, u)
    a_is_f1 = aa >= ab
    a1 = np.where(a_is_f1, aa, ab)
    a2 = -np.where(a_is_f1, ab, aa)
    p1 = np.where(a_is_f1, pa, pb)
    h = p1 - np.where(a_is_f1, pb, pa)
    diff = a1 - a2
    r = np.hypot(diff, h)
    with np.errstate(divide="ignore", invalid="ignore"):
        sin_phi = np.abs(diff) / r
        cos_phi = np.where(diff >= 0, h, -h) / r
    return _complete(c3, u, v, a_is_f1, a1, a2, p1, sin_phi, cos_phi, w)


def solve_isosceles(c3: Array, ca: Array, cb: Array, theta_rad: Array, phi: Array, w: float
                    ) -> Tripod:
    """The equal-offset family: theta on the symmetry axis, the spread phi free."""
    u, v = axes(theta_rad)
    ra = ca - c3
    aa = np.einsum("mk,mk->m", ra, v)
    a_is_f1 = aa >= 0
    a = np.abs(aa)
    p = np.einsum("mk,mk->m", ra, u)
    return _complete(c3, u, v, a_is_f1, a, a, p, np.sin(phi), np.cos(phi), w)


@dataclass(frozen=True)
class _Problems:
    """One row per (triplet, thumb choice): thumb contact c3, finger contacts a and b."""

    triplet: IntArray  # index into the triplet list given to from_triplets
    thumb: IntArray
    ia: IntArray
    ib: IntArray
    c3: Array
    ca: Array
    cb: Array
    desired: Array  # (P, 3, 2) desired push direction at each source contact
    normals: Array  # (P, 3, 2) inward normal of each source contact's region
    centroid: Array  # (P, 2)
    n_fl: Array
    n_cd: Array
    cone_cos: float | None  # cos of the friction-cone half-angle, when pushes must stay inside


@dataclass(frozen=True)
class _Slacks:
    side: Array
    spread: Array
    low: Array
    high: Array
    cone: Array


def _pole_samples(pr: _Problems, step: float) -> Array:
    """(P, K) orientations crowding geometrically onto each problem's two poles.

    At the poles the thumb axis passes through the midpoint of the finger contacts (a1 = a2),
    phi goes to 0 or 180 and the extensions sweep through their whole range within a tiny
    fraction of a degree: the feasible orientations there are slivers no uniform grid sees.
    Offsets step * ratio**-k on both sides resolve them down to _POLE_MIN_RAD.
    """
    mid = (pr.ca + pr.cb) / 2 - pr.c3
    pole = np.arctan2(mid[:, 1], mid[:, 0])
    k = math.ceil(math.log(step / _POLE_MIN_RAD) / math.log(_POLE_RATIO))
    offsets = step * _POLE_RATIO ** -np.arange(1, k + 1)
    offsets = np.concatenate([offsets, -offsets, [0.0]])
    poles = np.stack([pole, pole + math.pi], axis=1)  # (P, 2)
    shifted = poles[:, :, None] + offsets[None, None, :]
    return np.asarray(shifted.reshape(len(pole), 2 * offsets.size))


def _sources(pr: _Problems, ids: IntArray, tp: Tripod) -> IntArray:
    """(M, 3): which source contact F1, F2 and F3 take in each solution."""
    return np.stack([np.where(tp.a_is_f1, pr.ia[ids], pr.ib[ids]),
                     np.where(tp.a_is_f1, pr.ib[ids], pr.ia[ids]), pr.thumb[ids]], axis=1)


class BarrettHand(HandModel):
    """The Barrett Hand BH8 seen from above."""

    name = "barrett"
    fingers = 3

    def __init__(self, cfg: BarrettConfig) -> None:
        self.cfg = cfg
        self.w = cfg.wrist_width_mm
        self.phi_lo = math.radians(cfg.spread_min_deg)
        self.phi_hi = math.radians(cfg.spread_max_deg)

    @property
    def tip(self) -> TipShape:
        return TipShape(radius_mm=self.cfg.fingertip_radius_mm)

    @property
    def preshape_clearance_mm(self) -> float:
        return self.cfg.preshape_clearance_mm

    @property
    def eta_mm(self) -> float:
        return self.cfg.eta_mm

    def params(self) -> dict[str, float | str]:
        c = self.cfg
        return {"hand": self.name, "wrist_width_mm": c.wrist_width_mm, "eta_mm": c.eta_mm,
                "extension_min_mm": c.extension_min_mm, "extension_max_mm": c.extension_max_mm,
                "spread_min_deg": c.spread_min_deg, "spread_max_deg": c.spread_max_deg,
                "fingertip_radius_mm": c.fingertip_radius_mm,
                "preshape_clearance_mm": c.preshape_clearance_mm}

    # -- feasibility --------------------------------------------------------------------

    def _slacks(self, tp: Tripod, pr: _Problems, ids: IntArray) -> _Slacks:
        """Normalised slack of every bound (> 0 inside) for solutions of problems ``ids``."""
        eta = self.cfg.eta_mm
        cone = np.ones(len(ids))  # off: always inside (a cos difference is at most 1)
        if pr.cone_cos is not None:  # cos(push, normal) - cos(beta): > 0 inside the cone
            normals = pr.normals[ids[:, None], _sources(pr, ids, tp)]
            cone = np.min(np.einsum("mfk,mfk->mf", -tp.closing(), normals), axis=-1) - pr.cone_cos
        return _Slacks(side=tp.side_mm / eta,
                       spread=np.minimum(tp.phi - self.phi_lo, self.phi_hi - tp.phi),
                       low=np.min(tp.d - self.cfg.extension_min_mm, axis=-1) / eta,
                       high=np.min(self.cfg.extension_max_mm - tp.d, axis=-1) / eta,
                       cone=cone)

    def _slack_matrix(self, tp: Tripod, pr: _Problems, ids: IntArray) -> Array:
        """(M, 5) slacks, the constraints of the wrist search."""
        s = self._slacks(tp, pr, ids)
        return np.stack([s.side, s.spread, s.low, s.high, s.cone], axis=-1)

    def _diagnose(self, tripod_at: Callable[[IntArray, Array], Tripod], pr: _Problems,
                  ids: IntArray, step: float) -> tuple[Array, list[str]]:
        """Why each of the problems ``ids`` has no feasible orientation, and where it came closest.

        The bounds are tried in order: the contacts on opposite sides of the thumb axis, then
        the spread and extension bounds (the hand's reach), then the friction cones. The first
        that no orientation meets together with the earlier ones is the reason; the
        orientation returned is the one that violates it least.
        """
        N = max(3, math.ceil(2 * math.pi / step))
        theta = -math.pi + 2 * math.pi * np.arange(N) / N
        pid = np.repeat(ids, N)
        with np.errstate(invalid="ignore"):
            s = self._slacks(tripod_at(pid, np.tile(theta, len(ids))), pr, pid)
        side, spread, low, high, cone = (np.nan_to_num(x, nan=-np.inf).reshape(len(ids), N)
                                         for x in (s.side, s.spread, s.low, s.high, s.cone))
        reach = np.stack([spread, low, high], axis=-1)
        reach_worst = np.where(side > 0, np.min(reach, axis=-1), -np.inf)
        cone_worst = np.where((side > 0) & (reach_worst >= 0), cone, -np.inf)
        names = (Reason.SPREAD, Reason.EXTENSION_LOW, Reason.EXTENSION_HIGH)
        out_theta = np.empty(len(ids))
        reasons = []
        for r in range(len(ids)):
            if not np.any(side[r] > 0):
                b, why = int(np.argmax(side[r])), Reason.SAME_SIDE
            elif not np.any(reach_worst[r] >= 0):
                b = int(np.argmax(reach_worst[r]))
                why = names[int(np.argmin(reach[r, b]))]
            else:
                b, why = int(np.argmax(cone_worst[r])), Reason.CONE
            out_theta[r] = theta[b]
            reasons.append(why)
        return out_theta, reasons

    def _check(self, d: Array, spread_rad: float) -> str | None:
        if not self.phi_lo <= spread_rad <= self.phi_hi:
            return Reason.SPREAD
        if np.any(d < self.cfg.extension_min_mm):
            return Reason.EXTENSION_LOW
        if np.any(d > self.cfg.extension_max_mm):
            return Reason.EXTENSION_HIGH
        return None

    # -- pairs: the virtual finger -------------------------------------------------------

    def from_pairs(self, pairs: Sequence[tuple[int, Pair]], scene: Scene
                   ) -> tuple[list[Grasp], Counter[str]]:
        grasps: list[Grasp] = []
        rejected: Counter[str] = Counter()
        r_tip = self.cfg.fingertip_radius_mm
        for index, pair in pairs:
            if pair.kind != "squeeze":
                rejected[Reason.EXPANSION] += 2
                continue
            c = np.asarray(pair.contacts_mm, dtype=float)
            for thumb in (0, 1):
                other = 1 - thumb
                ct, cv = c[thumb], c[other]
                region = scene.regions[pair.regions[other]]
                half = float(np.linalg.norm(cv - ct)) / 2
                u = unit(cv - ct)
                v = np.array([-u[1], u[0]])
                wrist = (ct + cv) / 2
                pivots = np.stack([wrist + self.w / 2 * v, wrist - self.w / 2 * v])
                lam, mu = line_meets_region(pivots, np.stack([u, u]),
                                            np.stack([region.start_mm] * 2),
                                            np.stack([region.end_mm] * 2))
                if not np.all(np.isfinite(lam)):
                    rejected[Reason.NO_ROOM] += 1
                    continue
                d = np.array([mu[0], mu[1], half])
                contacts = np.stack([pivots[0] + mu[0] * u, pivots[1] + mu[1] * u, ct])
                room = fits_on_region(lam, region.length_mm, r_tip)
                reason = None if room else Reason.NO_ROOM
                reason = reason or self._check(d, 0.0)
                regs = (region, region, scene.regions[pair.regions[thumb]])
                closing = np.stack([u, u, -u])
                if reason is None and scene.pushes_outside_cones(closing, regs):
                    reason = Reason.CONE
                if reason:
                    rejected[reason] += 1
                grasps.append(Grasp(
                    object=pair.object, source="pair", index=index, thumb=thumb, spread_deg=0.0,
                    extensions_mm=d, wrist_mm=wrist,
                    theta_deg=math.degrees(math.atan2(u[1], u[0])), contacts_mm=contacts,
                    closing=closing, focus_mm=wrist,
                    finger_regions=(pair.regions[other], pair.regions[other],
                                    pair.regions[thumb]),
                    finger_source=(other, other, thumb), feasible=reason is None,
                    reason=reason))
        return grasps, rejected

    # -- triplets: thumb choice and 1-D wrist search ---------------------------------------

    def _problems(self, triplets: Sequence[tuple[int, Triplet]], scene: Scene) -> _Problems:
        rows: list[tuple[int, int, int, int]] = []
        for k in range(len(triplets)):
            for j in range(3):
                ia, ib = (i for i in range(3) if i != j)
                rows.append((k, j, ia, ib))
        arr = np.array(rows, dtype=np.intp).reshape(-1, 4)
        contacts = np.array([t.contacts_mm for _, t in triplets], dtype=float).reshape(-1, 3, 2)
        desired = np.array([desired_directions(t) for _, t in triplets]).reshape(-1, 3, 2)
        normals = np.array([[scene.regions[r].normal for r in t.regions] for _, t in triplets],
                           dtype=float).reshape(-1, 3, 2)
        norms = [scene.norms(t.object, self.cfg.eta_mm) for _, t in triplets]
        cent = np.array([scene.objects[t.object].centroid_mm for _, t in triplets],
                        dtype=float).reshape(-1, 2)
        n = arr[:, 0]
        return _Problems(
            triplet=n, thumb=arr[:, 1], ia=arr[:, 2], ib=arr[:, 3],
            c3=contacts[n, arr[:, 1]], ca=contacts[n, arr[:, 2]], cb=contacts[n, arr[:, 3]],
            desired=desired[n], normals=normals[n], centroid=cent[n],
            cone_cos=math.cos(math.radians(scene.beta_deg)) if scene.forces_in_cones else None,
            n_fl=np.array([norms[i].fl_rad2 for i in n]),
            n_cd=np.array([norms[i].cd_mm for i in n]))

    def _score(self, pr: _Problems, ids: IntArray, tp: Tripod) -> Array:
        desired = pr.desired[ids[:, None], _sources(pr, ids, tp)]
        with np.errstate(invalid="ignore"):
            fl, fe, cd = criteria(-tp.closing(), desired, tp.d, tp.focus, pr.centroid[ids])
        return normalised_sum(fl, fe, cd, pr.n_fl[ids], self.cfg.eta_mm**2, pr.n_cd[ids])

    def from_triplets(self, triplets: Sequence[tuple[int, Triplet]], scene: Scene
                      ) -> tuple[list[Grasp], Counter[str]]:
        pr = self._problems(triplets, scene)
        P = len(pr.thumb)
        w = self.w
        step = math.radians(self.cfg.theta_step_deg)

        def tripod_at(ids: IntArray, theta: Array) -> Tripod:
            return solve_tripod(pr.c3[ids], pr.ca[ids], pr.cb[ids], theta, w)

        res = minimise_feasible(
            lambda ids, theta: self._slack_matrix(tripod_at(ids, theta), pr, ids),
            lambda ids, theta: self._score(pr, ids, tripod_at(ids, theta)),
            P, -math.pi, math.pi, step, periodic=True, extra=_pole_samples(pr, step))
        best_q = res.f.copy()
        best = [("theta", float(t), 0.0) for t in res.t]

        # The isosceles case: both directions of the symmetry axis, the spread free.
        ra, rb = pr.ca - pr.c3, pr.cb - pr.c3
        la, lb = np.linalg.norm(ra, axis=1), np.linalg.norm(rb, axis=1)
        iso = np.nonzero(np.abs(la - lb) <= _ISOSCELES_REL * np.maximum(la, lb))[0]
        if iso.size:
            mid = (ra + rb)[iso] / 2
            axis = np.arctan2(mid[:, 1], mid[:, 0])
            fam = np.concatenate([iso, iso])
            fam_theta = np.concatenate([axis, axis + math.pi])

            def tripod_family(ids: IntArray, phi: Array) -> Tripod:
                base = fam[ids]
                return solve_isosceles(pr.c3[base], pr.ca[base], pr.cb[base],
                                       fam_theta[ids], phi, w)

            fres = minimise_feasible(
                lambda ids, phi: self._slack_matrix(tripod_family(ids, phi), pr, fam[ids]),
                lambda ids, phi: self._score(pr, fam[ids], tripod_family(ids, phi)),
                fam.size, self.phi_lo, self.phi_hi, step, periodic=False)
            for k in np.nonzero(fres.found)[0]:
                p = int(fam[k])
                if fres.f[k] < best_q[p]:
                    best_q[p] = fres.f[k]
                    best[p] = ("iso", float(fam_theta[k]), float(fres.t[k]))

        failed = np.nonzero(~np.isfinite(best_q))[0]
        near, why = self._diagnose(tripod_at, pr, failed, _DIAGNOSE_STEPS * step)
        reasons: list[str | None] = [None] * P
        theta = np.array([t for _, t, _ in best])
        for q, t, r in zip(failed.tolist(), near, why, strict=True):
            theta[q], reasons[q] = t, r
        is_iso = np.array([k == "iso" for k, _, _ in best], dtype=bool)
        is_iso[failed] = False
        # The chosen solution of every problem, in two batch calls.
        ids = np.arange(P)
        tp_theta = tripod_at(ids, theta)
        iso_ids = np.nonzero(is_iso)[0]
        tp_iso = solve_isosceles(pr.c3[iso_ids], pr.ca[iso_ids], pr.cb[iso_ids], theta[iso_ids],
                                 np.array([best[p][2] for p in iso_ids]), w)
        row_of_iso = {int(p): k for k, p in enumerate(iso_ids)}
        k_theta, k_iso = tp_theta.closing(), tp_iso.closing()
        grasps: list[Grasp] = []
        rejected: Counter[str] = Counter(r for r in reasons if r is not None)
        for p in range(P):
            if p in row_of_iso:
                tp, row, dirs = tp_iso, row_of_iso[p], k_iso
            else:
                tp, row, dirs = tp_theta, p, k_theta
            grasp = self._triplet_grasp(triplets[int(pr.triplet[p])], pr, p, tp, row, dirs[row],
                                        reasons[p])
            if grasp is not None:
                grasps.append(grasp)
        return grasps, rejected

    def _triplet_grasp(self, item: tuple[int, Triplet], pr: _Problems, p: int, tp: Tripod,
                       row: int, closing: Array, reason: str | None) -> Grasp | None:
        """The Grasp of problem ``p`` from row ``row`` of a batch solution (None if degenerate)."""
        index, trip = item
        if not (np.all(np.isfinite(tp.d[row])) and np.all(np.isfinite(tp.focus[row]))):
            return None
        ia, ib = int(pr.ia[p]), int(pr.ib[p])
        j = int(pr.thumb[p])
        src = (ia, ib, j) if tp.a_is_f1[row] else (ib, ia, j)
        contacts = np.asarray(trip.contacts_mm, dtype=float)[list(src)]
        u = tp.u[row]
        return Grasp(
            object=trip.object, source="triplet", index=index, thumb=j,
            spread_deg=math.degrees(float(tp.phi[row])), extensions_mm=tp.d[row].copy(),
            wrist_mm=tp.wrist[row].copy(), theta_deg=math.degrees(math.atan2(u[1], u[0])),
            contacts_mm=contacts, closing=closing, focus_mm=tp.focus[row].copy(),
            finger_regions=tuple(trip.regions[i] for i in src), finger_source=src,
            feasible=reason is None, reason=reason)
