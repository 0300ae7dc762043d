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
Everything else is a 1-D search over theta (``search.search``, around the orientations
``tripods.orientation_runs`` shows can be feasible at all) of Q subject to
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
the centre of the grip. With refined contacts (``planner.contacts``) each squeeze pair also
gives face tripods: F1 and F2 on one region more than a wrist width apart, the thumb between
them on the other, all three placed for the largest robustly certain epsilon and solved as an
isosceles tripod (``_face_tripods``, ``_faces``; docs/contacts.md).
"""


from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from graspd.config import BarrettConfig, PlannerConfig
from graspd.plan import Pair, PairKind, Triplet
from graspd.planner import kernels
from graspd.planner.forceclosure import MIN_EPSILON
from graspd.planner.geometry import RegionArrays, region_arrays, verified_epsilon_at
from graspd.planner.hands.base import (
    ROOM_TOL_MM,
    GraspSet,
    HandModel,
    Reason,
    Scene,
    TipShape,
    columns,
    fits_on_region,
    line_meets_region,
)
from graspd.planner.hands.tripods import (
    TWO_PI,
    HandBounds,
    TripodEvaluator,
    TripodRows,
    diagnose,
    orientation_runs,
    tripod_rows,
)
from graspd.planner.optimize import (
    IntArray,
    minimise_feasible,
    search,
)
from graspd.planner.quality import Array, criteria, norm, normalised_sum, unit
from graspd.planner.refine import FacePlacement, search_contacts

_DIAGNOSE_STEPS = 3  # rejection reasons are looked for on a grid this many steps coarser
_ISOSCELES_REL = 1e-9  # |c3c1| and |c3c2| equal to this relative precision: the isosceles case
_FACE_MIN_SPREAD_MM = 1.0  # two fingers on one face: at least w + this apart (w: phi = 0)
_FACE_ZOOM = 9  # spreads per finer grid of the face tripods' spread search
# barrett_kernel's reason codes (NONE, NO_ROOM, SPREAD, EXTENSION_LOW, EXTENSION_HIGH, CONE).
_VF_REASONS: tuple[str | None, ...] = (None, Reason.NO_ROOM, Reason.SPREAD,
                                       Reason.EXTENSION_LOW, Reason.EXTENSION_HIGH, Reason.CONE)


@lru_cache(maxsize=16)
def _spaced(lo: float, hi: float, n: int) -> Array:
    """np.linspace(lo, hi, n), made once per hand (read-only)."""
    out = np.linspace(lo, hi, n)
    out.flags.writeable = False
    return out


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
class _Slacks:
    side: Array
    spread: Array
    low: Array
    high: Array
    cone: Array


def _triplet_columns(triplets: Sequence[tuple[int, Triplet]], tri: IntArray, src: IntArray
                     ) -> tuple[IntArray, IntArray, IntArray]:
    """The object, index and finger regions (the regions of the source contacts ``src``
    (K, 3)) of the triplets at positions ``tri`` (only those: most triplets build no
    solution), from one array (5, K)."""
    cols = np.array([(t.object, i, *t.regions) for i, t in (triplets[k] for k in tri.tolist())],
                    dtype=np.intp).reshape(-1, 5).T.copy()
    return cols[0], cols[1], cols[2 + src, np.arange(tri.size)[:, None]]


def _isosceles(rows: TripodRows) -> IntArray:
    """The rows whose finger contacts are equally far from the thumb contact (to
    _ISOSCELES_REL): the isosceles case."""
    if kernels.on():
        from graspd.planner.hands.barrett_kernel import isosceles

        return np.asarray(isosceles(np.ascontiguousarray(rows.rel), _ISOSCELES_REL))
    la, lb = norm(rows.ca - rows.c3), norm(rows.cb - rows.c3)
    return np.nonzero(np.abs(la - lb) <= _ISOSCELES_REL * np.maximum(la, lb))[0]


def _reasons(reasons: list[str | None] | None, kept: IntArray) -> tuple[str | None, ...]:
    """The reasons of the solutions ``kept`` (all feasible where ``reasons`` is None)."""
    if reasons is None:
        return (None,) * kept.size
    return tuple(reasons[p] for p in kept.tolist())


def _sources(rows: TripodRows, ids: IntArray, tp: Tripod) -> IntArray:
    """(M, 3): which source contact F1, F2 and F3 take in each solution."""
    return np.stack([np.where(tp.a_is_f1, rows.ia[ids], rows.ib[ids]),
                     np.where(tp.a_is_f1, rows.ib[ids], rows.ia[ids]), rows.thumb[ids]], axis=1)


class BarrettHand(HandModel):
    """The Barrett Hand BH8 seen from above."""

    name = "barrett"
    fingers = 3

    def __init__(self, cfg: BarrettConfig) -> None:
        self.cfg = cfg
        self.w = cfg.wrist_width_mm
        self.phi_lo = math.radians(cfg.spread_min_deg)
        self.phi_hi = math.radians(cfg.spread_max_deg)
        self.bounds = HandBounds(w=self.w, eta=cfg.eta_mm, phi_lo=self.phi_lo,
                                 phi_hi=self.phi_hi, d_lo=cfg.extension_min_mm,
                                 d_hi=cfg.extension_max_mm)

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

    def _slacks(self, tp: Tripod, rows: TripodRows, ids: IntArray) -> _Slacks:
        """Normalised slack of every bound (> 0 inside) for solutions of rows ``ids``."""
        eta = self.cfg.eta_mm
        cone = np.ones(len(ids))  # off: always inside (a cos difference is at most 1)
        if rows.cone_cos is not None:  # cos(push, normal) - cos(beta): > 0 inside the cone
            normals = rows.normals[ids[:, None], _sources(rows, ids, tp)]
            cone = (np.min(np.einsum("mfk,mfk->mf", -tp.closing(), normals), axis=-1)
                    - rows.cone_cos)
        return _Slacks(side=tp.side_mm / eta,
                       spread=np.minimum(tp.phi - self.phi_lo, self.phi_hi - tp.phi),
                       low=np.min(tp.d - self.cfg.extension_min_mm, axis=-1) / eta,
                       high=np.min(self.cfg.extension_max_mm - tp.d, axis=-1) / eta,
                       cone=cone)

    def _slack_matrix(self, tp: Tripod, rows: TripodRows, ids: IntArray) -> Array:
        """(M, 5) slacks, the constraints of the wrist search."""
        s = self._slacks(tp, rows, ids)
        return np.stack([s.side, s.spread, s.low, s.high, s.cone], axis=-1)

    def _check(self, d: Array, spread_rad: Array) -> list[str | None]:
        """The first bound each solution (extensions (M, 3), spreads (M,)) violates, if any."""
        spread = (spread_rad < self.phi_lo) | (spread_rad > self.phi_hi)
        low = np.any(d < self.cfg.extension_min_mm, axis=1)
        high = np.any(d > self.cfg.extension_max_mm, axis=1)
        return [Reason.SPREAD if s else Reason.EXTENSION_LOW if lo else
                Reason.EXTENSION_HIGH if hi else None
                for s, lo, hi in zip(spread.tolist(), low.tolist(), high.tolist(), strict=True)]

    # -- pairs: the virtual finger -------------------------------------------------------

    def from_pairs(self, pairs: Sequence[tuple[int, Pair]], scene: Scene,
                   infeasible: bool = True) -> tuple[GraspSet, Counter[str]]:
        return self.from_grasps(pairs, [], scene, infeasible)

    def from_grasps(self, pairs: Sequence[tuple[int, Pair]],
                    triplets: Sequence[tuple[int, Triplet]], scene: Scene,
                    infeasible: bool = True) -> tuple[GraspSet, Counter[str]]:
        """Pairs (the virtual finger, and with refined contacts two fingers on one face),
        then triplets."""
        sq = [(i, p) for i, p in pairs if p.kind == PairKind.SQUEEZE]
        virtual, rejected = self._virtual_finger(sq, len(pairs), scene, infeasible)
        faces: list[tuple[int, Triplet]] = []
        desired = np.zeros((0, 3, 2))
        source = np.zeros((0, 2), dtype=np.intp)
        if scene.refine is not None:
            faces, desired, source = self._face_tripods(sq, scene, scene.refine, rejected)
        parts = [virtual]
        if faces:
            rows = tripod_rows(faces, scene, self.cfg.eta_mm,
                               thumbs=np.full(len(faces), 2), desired=desired)
            face, rej_f = self._faces(faces, rows, infeasible)
            rejected.update(rej_f)
            k = face.source_index
            pair_index, thumb = source[k, 0], source[k, 1]
            # Finger sources: the face contacts (0, 1) realise the pair's other contact, 2 its
            # thumb.
            finger_source = np.where(face.finger_source == 2, thumb[:, None],
                                     1 - thumb[:, None])
            parts.append(dataclasses.replace(face, pair=np.ones(len(face), dtype=bool),
                                             source_index=pair_index, thumb=thumb,
                                             finger_source=finger_source))
        if triplets:
            trip, rej_t = self.from_triplets(triplets, scene, infeasible)
            rejected.update(rej_t)
            parts.append(trip)
        return GraspSet.join(parts), rejected

    def _virtual_finger(self, sq: Sequence[tuple[int, Pair]], n_pairs: int, scene: Scene,
                        infeasible: bool) -> tuple[GraspSet, Counter[str]]:
        """The squeeze pairs ``sq`` (of ``n_pairs``) through the virtual finger."""
        rejected: Counter[str] = Counter()
        if len(sq) < n_pairs:
            rejected[Reason.EXPANSION] += 2 * (n_pairs - len(sq))
        if not sq:
            return GraspSet.empty(3), rejected
        B = len(sq)
        c = np.array([p.contacts_mm for _, p in sq], dtype=float).reshape(B, 2, 2)
        # Per pair: its region ids, object and index.
        meta = np.array([(*p.regions, p.object, i) for i, p in sq], dtype=np.intp).reshape(B, 4)
        if kernels.on():
            return self._virtual_compiled(c, meta, scene, infeasible, rejected), rejected
        regs = meta[:, :2]
        k = np.arange(2 * B)  # grasp k: pair k // 2, its contact k % 2 the thumb's
        has, reasons, u, wrist, d, contacts = self._virtual_numpy(c, regs, k // 2, k % 2, scene)
        if not has.all():
            rejected[Reason.NO_ROOM] += int(np.sum(~has))
        rejected.update(r for r, h in zip(reasons, has.tolist(), strict=True) if h and r)
        feasible = has & np.array([r is None for r in reasons], dtype=bool)
        keep = np.nonzero(feasible if not infeasible else has)[0]
        n, thumb = keep // 2, keep % 2  # of the grasps kept
        other = 1 - thumb
        uk = u[keep]
        reg_o, reg_t = regs[n, other], regs[n, thumb]
        return GraspSet(
            object=meta[n, 2], pair=np.ones(keep.size, dtype=bool), source_index=meta[n, 3],
            thumb=thumb, spread_deg=np.zeros(keep.size),
            theta_deg=np.degrees(np.arctan2(u[keep, 1], u[keep, 0])), extensions_mm=d[keep],
            wrist_mm=wrist[keep], contacts_mm=contacts[keep], closing=columns(uk, uk, -uk),
            focus_mm=wrist[keep], finger_regions=columns(reg_o, reg_o, reg_t),
            finger_source=columns(other, other, thumb), feasible=feasible[keep],
            reason=tuple(reasons[k] for k in keep.tolist()), desired=columns(-uk, -uk, uk)
        ), rejected

    def _virtual_numpy(self, c: Array, regs: IntArray, n: IntArray, thumb: IntArray,
                       scene: Scene) -> tuple[NDArray[np.bool_], list[str | None], Array,
                                              Array, Array, Array]:
        """Per grasp (pair ``n``, its contact ``thumb`` the thumb's): whether the finger lines
        meet the other region, the reason (None where feasible or without that), u, the
        wrist, the extensions and the contacts."""
        other = 1 - thumb
        ct, cv = c[n, thumb], c[n, other]
        tab = scene.table
        ro, rt = tab.rows(regs[n, other]), tab.rows(regs[n, thumb])
        half = np.linalg.norm(cv - ct, axis=1) / 2
        u = unit(cv - ct)
        v = np.stack([-u[:, 1], u[:, 0]], axis=1)
        wrist = (ct + cv) / 2
        pivots = np.stack([wrist + self.w / 2 * v, wrist - self.w / 2 * v], axis=1)  # (R, 2, 2)
        uu = np.stack([u, u], axis=1)
        lam, mu = line_meets_region(pivots, uu, tab.start_mm[ro][:, None], tab.end_mm[ro][:, None])
        has = np.all(np.isfinite(lam), axis=1)
        d = np.stack([mu[:, 0], mu[:, 1], half], axis=1)
        room = fits_on_region(lam, tab.length_mm[ro], self.cfg.fingertip_radius_mm)
        check = self._check(d, np.zeros(d.shape[0]))
        normals = np.stack([tab.normal[ro], tab.normal[ro], tab.normal[rt]], axis=1)
        cone = scene.pushes_outside_cones(np.stack([u, u, -u], axis=1), normals)
        reasons = [None if not h else Reason.NO_ROOM if not ok else ch if ch else
                   Reason.CONE if co else None
                   for h, ok, ch, co in zip(has.tolist(), room.tolist(), check, cone.tolist(),
                                            strict=True)]
        contacts = np.stack([pivots[:, 0] + mu[:, :1] * u, pivots[:, 1] + mu[:, 1:] * u, ct],
                            axis=1)
        return has, reasons, u, wrist, d, contacts

    def _virtual_compiled(self, c: Array, meta: IntArray, scene: Scene, infeasible: bool,
                          rejected: Counter[str]) -> GraspSet:
        """``_virtual_finger``'s grasps by barrett_kernel (same results; its rejections into
        ``rejected``), the cone verdicts it leaves unsure (a push within 1e-9 rad of the
        cone's edge) by numpy's, the wrist orientations by numpy's arctan2."""
        from graspd.planner.hands import barrett_kernel as bk

        tab, cfg = scene.table, self.cfg
        has, code, u, wrist, d, contacts = bk.virtual_finger(
            np.ascontiguousarray(c), meta, np.ascontiguousarray(tab.ids),
            np.ascontiguousarray(tab.start_mm), np.ascontiguousarray(tab.end_mm),
            np.ascontiguousarray(tab.normal), np.ascontiguousarray(tab.length_mm, dtype=float),
            self.w, cfg.fingertip_radius_mm, ROOM_TOL_MM, self.phi_lo, self.phi_hi,
            cfg.extension_min_mm, cfg.extension_max_mm, scene.forces_in_cones,
            math.radians(scene.beta_deg))
        unsure = np.nonzero(code == bk.UNSURE)[0]
        if unsure.size:
            b, th = unsure // 2, unsure % 2
            ro, rt = tab.rows(meta[b, 1 - th]), tab.rows(meta[b, th])
            uq = u[unsure]
            normals = np.stack([tab.normal[ro], tab.normal[ro], tab.normal[rt]], axis=1)
            out = scene.pushes_outside_cones(np.stack([uq, uq, -uq], axis=1), normals)
            code[unsure] = np.where(out, bk.CONE, bk.NONE)
        (n_none, why, kept_code, obj, index, thumb, ux, uy, ext, wrist_k, focus, con, closing,
         desired, regions, source, feasible) = bk.virtual_grasps(has, code, u, wrist, d,
                                                                 contacts, meta, infeasible)
        names = _VF_REASONS
        if n_none:
            rejected[Reason.NO_ROOM] += n_none
        rejected.update([names[k] for k in why.tolist()])
        return GraspSet(
            object=obj, pair=np.ones(obj.size, dtype=bool), source_index=index, thumb=thumb,
            spread_deg=np.zeros(obj.size), theta_deg=np.degrees(np.arctan2(uy, ux)),
            extensions_mm=ext, wrist_mm=wrist_k, contacts_mm=con, closing=closing,
            focus_mm=focus, finger_regions=regions, finger_source=source, feasible=feasible,
            reason=tuple(names[k] for k in kept_code.tolist()), desired=desired)

    # -- pairs: two fingers on one face, a wrist width apart or more ------------------------

    def _face_tripods(self, pairs: Sequence[tuple[int, Pair]], scene: Scene,
                      cfg: PlannerConfig, rejected: Counter[str]
                      ) -> tuple[list[tuple[int, Triplet]], Array, IntArray]:
        """The face tripods of squeeze pairs: F1 and F2 on one face, more than a wrist width
        apart, and the thumb on the other region between them, placed for the largest epsilon
        that passes the robust test.

        The placement (``refine.search_contacts`` over the thumb's arc length u_t and the
        fingers' separation s): F1 and F2 symmetric about the thumb's foot on the face line,
        so the tripod is the isosceles one, its thumb axis square to the face and its spread
        free; w < s <= w + 2 p tan(0.9 beta) (p the thumb's distance from the face line: the
        spread that reaches s with the palm no farther than the thumb contact keeps F1's and
        F2's pushes inside their cones), and a fingertip radius inside the face's ends, as
        the virtual finger's room. Returns them as tripods (F1's and F2's contacts, then the
        thumb's; regions face, face, thumb; the focus unused), with the pair's desired pushes
        and (pair index, thumb) of each, for ``_faces``, which solves them with the thumb
        fixed, so the hand's contacts are exactly the searched ones. Faces too short for both
        fingertips are no candidates; a candidate without a robust force-closure placement
        counts in ``rejected`` as FACE.
        """
        r, w = self.cfg.fingertip_radius_mm, self.w
        cand = [(i, p, th) for i, p in pairs for th in (0, 1)
                if scene.regions[p.regions[1 - th]].length_mm >= w + 2 * r]
        if not cand:
            return [], np.zeros((0, 3, 2)), np.zeros((0, 2), dtype=np.intp)
        ids = sorted({rid for _, p, _ in cand for rid in p.regions})
        g = region_arrays([scene.regions[i] for i in ids])
        row_of = {rid: k for k, rid in enumerate(ids)}
        reach = math.tan(0.9 * math.radians(scene.beta_deg))
        tripods: list[tuple[int, Triplet]] = []
        desired: list[Array] = []
        source: list[tuple[int, int]] = []
        for obj_id in sorted({p.object for _, p, _ in cand}):
            mine = [(i, p, th) for i, p, th in cand if p.object == obj_id]
            face = np.array([row_of[p.regions[1 - th]] for _, p, th in mine], dtype=np.intp)
            thumb = np.array([row_of[p.regions[th]] for _, p, th in mine], dtype=np.intp)
            ok, to_u, lo, hi = self._face_bounds(g, face, thumb, cfg.refine_margin_mm, reach)
            rejected[Reason.FACE] += len(mine) - ok.size
            if not ok.size:
                continue
            idx = columns(face, face, thumb)
            obj = scene.objects[obj_id]
            x, e = search_contacts(idx[ok], lo, hi, g, obj, cfg, to_u=to_u)
            found = np.nonzero(e > 0)[0]
            u = to_u(found, x[found])
            contacts, eps = verified_epsilon_at(g, idx[ok[found]], u, obj, cfg)
            good = np.nonzero(eps > MIN_EPSILON)[0]
            rejected[Reason.FACE] += ok.size - good.size
            if not good.size:
                continue
            kept = [mine[k] for k in ok[found[good]].tolist()]
            toward = unit(np.array([p.contacts_mm[th] - p.contacts_mm[1 - th]
                                    for _, p, th in kept], dtype=float))
            desired.append(columns(toward, toward, -toward))  # the pair's pushes
            for (i, p, th), c, ep in zip(kept, contacts[good], eps[good].tolist(), strict=True):
                o, t = p.regions[1 - th], p.regions[th]
                tripods.append((len(tripods), Triplet(p.object, (o, o, t), c, c[2], ep)))
                source.append((i, th))
        return (tripods, np.concatenate(desired) if desired else np.zeros((0, 3, 2)),
                np.array(source, dtype=np.intp).reshape(-1, 2))

    def _face_bounds(self, g: RegionArrays, face: IntArray, thumb: IntArray, margin_mm: float,
                     reach: float) -> tuple[IntArray, FacePlacement, Array, Array]:
        """The face tripod candidates (rows ``face`` and ``thumb`` of ``g``) whose search box
        of (u_t, s) is not empty: their positions, placement, and the boxes' lower and upper
        corners (u_t a margin inside the thumb's region, w < s <= w + 2 p_max reach and a
        fingertip radius inside the face's ends)."""
        r, w = self.cfg.fingertip_radius_mm, self.w
        if kernels.on():
            from graspd.planner.hands.barrett_kernel import face_bounds

            c = np.ascontiguousarray
            ok, foot0, foot1, lf, p0, p1, lo, hi = face_bounds(
                c(face), c(thumb), c(g.start), c(g.direction), c(g.normal), c(g.length),
                float(margin_mm), w, w + _FACE_MIN_SPREAD_MM, reach, r)
            return ok, FacePlacement(foot0, foot1, lf, p0, p1, r, w, reach), lo, hi
        lf, lt = g.length[face], g.length[thumb]
        m = np.minimum(margin_mm, lt / 2)
        # The thumb's foot on the face line and its distance from it, linear in u_t.
        rel = g.start[thumb] - g.start[face]
        foot0, foot1 = np.einsum("bk,bk->b", rel, g.direction[face]), np.einsum(
            "bk,bk->b", g.direction[thumb], g.direction[face])
        p0, p1 = np.einsum("bk,bk->b", rel, g.normal[face]), np.einsum(
            "bk,bk->b", g.direction[thumb], g.normal[face])
        p_max = np.maximum(p0 + p1 * m, p0 + p1 * (lt - m))
        s_hi = np.minimum(w + 2 * p_max * reach, lf - 2 * r)
        lo = columns(m, np.full(face.size, w + _FACE_MIN_SPREAD_MM))
        hi = columns(lt - m, s_hi)
        ok = np.nonzero(hi[:, 1] > lo[:, 1])[0]
        return (ok, FacePlacement(foot0[ok], foot1[ok], lf[ok], p0[ok], p1[ok], r, w, reach),
                lo[ok], hi[ok])

    # -- triplets: thumb choice and 1-D wrist search ---------------------------------------

    def _score(self, rows: TripodRows, ids: IntArray, tp: Tripod) -> Array:
        desired = rows.desired[ids[:, None], _sources(rows, ids, tp)]
        with np.errstate(invalid="ignore"):
            fl, fe, cd = criteria(-tp.closing(), desired, tp.d, tp.focus, rows.centroid[ids])
        return normalised_sum(fl, fe, cd, rows.n_fl[ids], self.cfg.eta_mm**2, rows.n_cd[ids])

    def from_triplets(self, triplets: Sequence[tuple[int, Triplet]], scene: Scene,
                      infeasible: bool = True) -> tuple[GraspSet, Counter[str]]:
        return self._tripods(triplets, tripod_rows(triplets, scene, self.cfg.eta_mm),
                             infeasible)

    def _tripods(self, triplets: Sequence[tuple[int, Triplet]], rows: TripodRows,
                 infeasible: bool) -> tuple[GraspSet, Counter[str]]:
        """The wrist search and the solutions of ``rows`` (of ``triplets``)."""
        P = rows.size
        w = self.w
        step = math.radians(self.cfg.theta_step_deg)
        ev = TripodEvaluator(rows, self.bounds)
        runs, h = orientation_runs(rows, self.bounds, step)
        if kernels.on():
            from graspd.planner.hands.tripod_kernel import search_rows

            res = search_rows(ev, P, runs, h, TWO_PI)
        else:
            res = search(ev, P, runs, h, TWO_PI, ev.prune)
        best_q = res.f.copy()
        theta = res.t.copy()
        spread = np.full(P, np.nan)  # the isosceles family's spread, where it won

        # The isosceles case: both directions of the symmetry axis, the spread free.
        iso = _isosceles(rows)
        if iso.size:
            mid = ((rows.ca - rows.c3) + (rows.cb - rows.c3))[iso] / 2
            axis = np.arctan2(mid[:, 1], mid[:, 0])
            fam = np.concatenate([iso, iso])
            fam_theta = np.concatenate([axis, axis + math.pi])

            def tripod_family(ids: IntArray, phi: Array) -> Tripod:
                base = fam[ids]
                return solve_isosceles(rows.c3[base], rows.ca[base], rows.cb[base],
                                       fam_theta[ids], phi, w)

            fres = minimise_feasible(
                lambda ids, phi: self._slack_matrix(tripod_family(ids, phi), rows, fam[ids]),
                lambda ids, phi: self._score(rows, fam[ids], tripod_family(ids, phi)),
                fam.size, self.phi_lo, self.phi_hi, step, periodic=False)
            for k in np.nonzero(fres.found)[0]:
                p = int(fam[k])
                if fres.f[k] < best_q[p]:
                    best_q[p] = fres.f[k]
                    theta[p], spread[p] = fam_theta[k], fres.t[k]

        feasible = np.isfinite(best_q)
        failed = np.nonzero(~feasible)[0]
        near, why = diagnose(ev, failed, _DIAGNOSE_STEPS * step, where=infeasible)
        theta[failed], spread[failed] = near, np.nan
        reasons: list[str | None] | None = None  # of every row, when infeasible ones are built
        if infeasible:
            reasons = [None] * P
            for q, r in zip(failed.tolist(), why, strict=True):
                reasons[q] = r
        return (self._build(triplets, rows, theta, spread, feasible, reasons, infeasible),
                Counter(why))

    def _build(self, triplets: Sequence[tuple[int, Triplet]], rows: TripodRows, theta: Array,
               spread: Array, feasible: NDArray[np.bool_], reasons: list[str | None] | None,
               infeasible: bool) -> GraspSet:
        """The solutions of ``rows`` at ``theta`` (isosceles ones at their ``spread``, the
        others where it is nan): the ``feasible`` ones and, with ``infeasible``, the others
        too, with their ``reasons`` (of every row, None where feasible; needed only then)."""
        P, w = rows.size, self.w
        # The chosen solution of every problem built, in two batch calls.
        built = np.arange(P) if infeasible else np.nonzero(feasible)[0]
        if kernels.on():
            return self._build_compiled(triplets, rows, theta, spread, reasons, feasible, built)
        is_iso = np.isfinite(spread[built])
        by_theta, by_iso = built[~is_iso], built[is_iso]
        parts = [solve_tripod(rows.c3[by_theta], rows.ca[by_theta], rows.cb[by_theta],
                              theta[by_theta], w),
                 solve_isosceles(rows.c3[by_iso], rows.ca[by_iso], rows.cb[by_iso],
                                 theta[by_iso], spread[by_iso], w)]
        order = np.argsort(np.concatenate([by_theta, by_iso]), kind="stable")

        def col(name: str) -> Array:
            return np.concatenate([getattr(tp, name) for tp in parts])[order]

        d, focus, u = col("d"), col("focus"), col("u")
        a_is_f1 = col("a_is_f1").astype(bool)
        closing = np.concatenate([tp.closing() for tp in parts])[order]
        ok = np.all(np.isfinite(d), axis=1) & np.all(np.isfinite(focus), axis=1)  # degenerate
        kept = built[ok]
        src = np.where(a_is_f1[ok, None],
                       np.stack([rows.ia[kept], rows.ib[kept], rows.thumb[kept]], 1),
                       np.stack([rows.ib[kept], rows.ia[kept], rows.thumb[kept]], 1))
        tri = rows.triplet[kept]
        t_object, t_index, finger_regions = _triplet_columns(triplets, tri, src)
        return GraspSet(
            object=t_object, pair=np.zeros(kept.size, dtype=bool),
            source_index=t_index, thumb=rows.thumb[kept],
            spread_deg=np.degrees(col("phi")[ok]),
            theta_deg=np.degrees(np.arctan2(u[ok, 1], u[ok, 0])), extensions_mm=d[ok],
            wrist_mm=col("wrist")[ok], contacts_mm=rows.contacts[tri[:, None], src],
            closing=closing[ok], focus_mm=focus[ok],
            finger_regions=finger_regions, finger_source=src, feasible=feasible[kept],
            reason=_reasons(reasons, kept), desired=rows.desired[kept[:, None], src])

    def _build_compiled(self, triplets: Sequence[tuple[int, Triplet]], rows: TripodRows,
                        theta: Array, spread: Array, reasons: list[str | None] | None,
                        feasible: NDArray[np.bool_], built: IntArray) -> GraspSet:
        """``_build``'s solutions and columns by ``rows_kernel`` (the same bits): numpy's cos
        and sin of the orientations and spreads go in, numpy's arctan2 and degrees of the
        spreads and orientations are taken of what comes out."""
        from graspd.planner.hands.rows_kernel import built_tripods

        c = np.ascontiguousarray
        tb, pb = theta[built], spread[built]
        with np.errstate(invalid="ignore"):
            sin_p, cos_p = np.sin(pb), np.cos(pb)
        (kept, sin_phi, cos_phi, d, wrist, focus, ux, uy, closing, src, contacts, tri, thumb,
         desired) = built_tripods(c(rows.c3), c(rows.ca), c(rows.cb), c(rows.ia), c(rows.ib),
                                  c(rows.thumb), c(rows.triplet), c(rows.contacts),
                                  c(rows.desired), c(built), np.cos(tb), np.sin(tb), sin_p,
                                  cos_p, c(pb), float(self.w))
        t_object, t_index, finger_regions = _triplet_columns(triplets, tri, src)
        return GraspSet(
            object=t_object, pair=np.zeros(kept.size, dtype=bool),
            source_index=t_index, thumb=thumb,
            spread_deg=np.degrees(np.arctan2(sin_phi, cos_phi)),
            theta_deg=np.degrees(np.arctan2(uy, ux)), extensions_mm=d, wrist_mm=wrist,
            contacts_mm=contacts, closing=closing, focus_mm=focus,
            finger_regions=finger_regions, finger_source=src, feasible=feasible[kept],
            reason=_reasons(reasons, kept), desired=desired)

    def _faces(self, faces: Sequence[tuple[int, Triplet]], rows: TripodRows, infeasible: bool
               ) -> tuple[GraspSet, Counter[str]]:
        """The face tripods (isosceles by construction, thumb fixed: ``rows`` has one row
        each): the thumb axis through the fingers' midpoint, the spread the one free
        parameter, searched on the wrist search's grid and then on finer grids around the
        best feasible spread (a few batch calls; no wrist-orientation search needed). A face
        with no feasible spread is built at its least violating one, with the reason of the
        first bound no spread meets (the reach bounds, then the cones, as ``diagnose``)."""
        P = rows.size
        mid = (rows.ca + rows.cb) / 2 - rows.c3
        theta = np.arctan2(mid[:, 1], mid[:, 0])
        step = math.radians(self.cfg.theta_step_deg)
        n = max(2, math.ceil((self.phi_hi - self.phi_lo) / step) + 1)
        grid = np.empty((P, n))
        grid[:] = _spaced(self.phi_lo, self.phi_hi, n)
        best_phi, best_q, lack, worst = self._face_grid(rows, theta, grid)
        for h in (step, step / 4):  # finer grids around the best feasible spread
            # np.clip's bits (nan propagates, -0 stays) without its Python.
            fine = np.minimum(self.phi_hi, np.maximum(
                self.phi_lo, best_phi[:, None] + _spaced(-h, h, _FACE_ZOOM)[None, :]))
            fphi, fq, _, _ = self._face_grid(rows, theta, fine)
            better = fq < best_q
            best_phi, best_q = np.where(better, fphi, best_phi), np.where(better, fq, best_q)
        names = (Reason.SPREAD, Reason.EXTENSION_LOW, Reason.EXTENSION_HIGH)
        reasons: list[str | None] = [
            None if np.isfinite(q) else names[k] if no_reach else Reason.CONE
            for q, no_reach, k in zip(best_q.tolist(), lack.tolist(), worst.tolist(),
                                      strict=True)]
        return (self._build(faces, rows, theta, best_phi, np.isfinite(best_q), reasons,
                            infeasible),
                Counter(r for r in reasons if r))

    def _face_grid(self, rows: TripodRows, theta: Array, phi: Array
                   ) -> tuple[Array, Array, NDArray[np.bool_], IntArray]:
        """Per row, over its spreads ``phi`` (P, m) at ``theta``: the best feasible spread
        and its Q (inf when none; then the least violating spread), whether no spread meets
        the reach bounds (spread, extensions) and the worst of them where they came closest."""
        P, m = phi.shape
        ids = np.repeat(np.arange(P), m)
        if kernels.on():
            return self._face_grid_compiled(rows, theta[ids], phi)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            tp = solve_isosceles(rows.c3[ids], rows.ca[ids], rows.cb[ids], theta[ids],
                                 phi.ravel(), self.w)
            S = self._slack_matrix(tp, rows, ids)
            S = np.where(np.isfinite(S), S, -np.inf)
            q = np.where(np.all(S > 0, axis=1), self._score(rows, ids, tp), np.inf)
        q = np.where(np.isfinite(q), q, np.inf).reshape(P, m)
        every = np.arange(P)
        k = np.argmin(q, axis=1)
        reach = S[:, 1:4].reshape(P, m, 3)
        closest = reach.min(axis=2)
        j = np.argmax(closest, axis=1)
        lack = closest[every, j] < 0
        cone = np.where(closest >= 0, S[:, 4].reshape(P, m), -np.inf)
        fallback = np.where(lack, j, np.argmax(cone, axis=1))
        best_q = q[every, k]
        best_phi = phi[every, np.where(np.isfinite(best_q), k, fallback)]
        return best_phi, best_q, lack, np.argmin(reach[every, j], axis=1)

    def _face_grid_compiled(self, rows: TripodRows, theta: Array, phi: Array
                            ) -> tuple[Array, Array, NDArray[np.bool_], IntArray]:
        """``_face_grid`` by barrett_kernel (same results), the wrist orientations at each
        spread ``theta`` (P * m,): the trigonometry (arctan2 above all) stays numpy's, between
        the kernel's two halves."""
        from graspd.planner.hands import barrett_kernel as bk

        c = np.ascontiguousarray
        flat = phi.ravel()
        sin_p, cos_p = np.sin(flat), np.cos(flat)
        cone_cos = math.nan if rows.cone_cos is None else rows.cone_cos
        d, focus, side, cone, cross, dot = bk.face_geometry(
            c(rows.c3), c(rows.ca), c(rows.cb), c(rows.ia), c(rows.ib), c(rows.thumb),
            c(rows.normals), c(rows.desired), np.cos(theta), np.sin(theta), sin_p, cos_p,
            phi.shape[1], self.w, cone_cos)
        with np.errstate(invalid="ignore"):
            phi_a, ang = np.arctan2(sin_p, cos_p), np.arctan2(np.abs(cross), dot)
        cfg = self.cfg
        best_phi, best_q, lack, worst = bk.face_choose(
            d, focus, side, cone, phi_a, ang, c(phi), c(rows.centroid), c(rows.n_fl),
            c(rows.n_cd), cfg.eta_mm, cfg.eta_mm**2, self.phi_lo, self.phi_hi,
            cfg.extension_min_mm, cfg.extension_max_mm)
        return best_phi, best_q, lack, worst
