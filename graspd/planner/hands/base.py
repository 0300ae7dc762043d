"""The hand-model interface: what a gripper needs to turn grasps into configurations.

A hand model solves its own kinematics (pairs, triplets -> :class:`Grasp`), and reports the
shape of its fingertips and how far it opens them before closing, which is all that the
hand-independent stages (quality, reachability, positioning tolerance, ranking) need. So a new
gripper is one more module here; nothing else in the planner changes (the paper's closing
remark, section 7).

Every finger of a :class:`Grasp`, whatever the hand, has a closing line: it touches at
``contact = pivot + d * k`` and pushes along ``-k`` while closing, so it comes down at the
preshape extension ``d + clearance`` and moves toward its pivot.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.plan import Pair, Region, SceneObject, Source, Triplet
from graspd.planner.geometry import cross2
from graspd.planner.quality import Array, Norms, angles_between

IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

ROOM_TOL_MM = 1e-9  # round-off allowed when a fingertip exactly fills its region


class Reason:
    """The rejection reasons of the hand stage (keys of ``rejections["hand"]``)."""

    EXPANSION = "expansion grasp (the hand only squeezes)"
    SAME_SIDE = "contacts on the same side of the thumb axis"
    SPREAD = "spread out of range"
    EXTENSION_LOW = "extension below minimum (object too small for the hand)"
    EXTENSION_HIGH = "extension above maximum"
    NO_ROOM = "no room for the virtual finger"
    NO_PAD_ROOM = "no room for the jaw pad"
    OPENING = "opening out of range"
    TWO_FINGERS = "three-finger grasp on a two-finger hand"
    CONE = "finger force outside the friction cone"
    PRESHAPE = "unreachable: preshape on material"
    CLOSING = "unreachable: closing path crosses material"
    TIPS = "unreachable: fingertips collide"
    FACE = "two fingers on one face: no robust force closure a wrist width apart"


def columns(*cols: NDArray[Any]) -> NDArray[Any]:
    """``np.stack(cols, axis=1)`` in one allocation and a copy per column (for small batches
    np.stack's own Python costs more than the copies)."""
    first = cols[0]
    out = np.empty((first.shape[0], len(cols), *first.shape[1:]), dtype=np.result_type(*cols))
    for k, c in enumerate(cols):
        out[:, k] = c
    return out


def unique_inverse(a: IntArray) -> tuple[IntArray, IntArray]:
    """``np.unique(a, return_inverse=True)`` of a 1-D array; a single value (one object,
    the usual case) without numpy's sort."""
    if a.size and a.min() == a.max():
        return a[:1].copy(), np.zeros(a.size, dtype=np.intp)
    return np.unique(a, return_inverse=True)


def line_meets_region(points: Array, dirs: Array, starts: Array, ends: Array
                      ) -> tuple[Array, Array]:
    """Where lines ``points + mu * dirs`` meet the lines of region segments.

    All arrays (..., 2). Returns (lam, mu): lam the distance along the segment from its start
    (in [0, length] when the hit lies on the segment), mu the parameter along the line; both
    nan when the line is parallel to the segment.
    """
    seg = ends - starts
    length = np.linalg.norm(seg, axis=-1)
    t = seg / np.where(length > 0, length, 1.0)[..., None]
    den = cross2(t, dirs)
    ok = np.abs(den) > 1e-12
    den = np.where(ok, den, 1.0)
    rel = points - starts
    lam = np.where(ok, cross2(rel, dirs) / den, np.nan)
    mu = np.where(ok, cross2(rel, t) / den, np.nan)
    return np.asarray(lam), np.asarray(mu)


def fits_on_region(lam: Array, length_mm: Array | float, inset_mm: float = 0.0) -> BoolArray:
    """Whether every landing point ``lam`` (..., K) lies on its region (lengths (...,)) at
    least ``inset_mm`` from its ends (a fingertip that exactly fills its region is allowed
    its round-off), per row."""
    length = np.asarray(length_mm, dtype=float)[..., None]
    lo, hi = inset_mm - ROOM_TOL_MM, length - inset_mm + ROOM_TOL_MM
    return np.asarray(np.all((lam >= lo) & (lam <= hi), axis=-1))


@dataclass(frozen=True)
class TipShape:
    """A fingertip seen from above: a segment across the closing line, thickened by a radius.

    ``half_width_mm`` = 0 is a disc (a Barrett fingertip); > 0 a pad (a parallel jaw).
    """

    radius_mm: float
    half_width_mm: float = 0.0


@dataclass(frozen=True, eq=False)
class Grasp:
    """A kinematic solution for one pair or triplet and one finger assignment."""

    object: int
    source: Source
    index: int
    thumb: int  # which contact of the source the thumb (or first jaw) takes
    spread_deg: float
    extensions_mm: Array  # (F,)
    wrist_mm: Array  # (2,) palm centre C
    theta_deg: float
    contacts_mm: Array  # (F, 2)
    closing: Array  # (F, 2) unit k of each finger: contact = pivot + d k, pushes along -k
    focus_mm: Array  # (2,) configuration focus
    finger_regions: tuple[int, ...]  # region id each finger lands on
    finger_source: tuple[int, ...]  # which source contact each finger realises
    feasible: bool = True
    reason: str | None = None  # why it is infeasible, when it is

    @property
    def pivots_mm(self) -> Array:
        return np.asarray(self.contacts_mm - self.extensions_mm[:, None] * self.closing)


@dataclass(frozen=True, eq=False)
class GraspSet(Sequence[Grasp]):
    """Grasps with the same number of fingers F as arrays, row i being one :class:`Grasp`.

    The hand-independent stages work on these columns; indexing and iterating give Grasps.
    """

    object: IntArray  # (B,)
    pair: BoolArray  # (B,) the source is a pair (else a triplet)
    source_index: IntArray  # index into the pairs or the triplets (Sequence has an index())
    thumb: IntArray
    spread_deg: Array
    theta_deg: Array
    extensions_mm: Array  # (B, F)
    wrist_mm: Array  # (B, 2)
    contacts_mm: Array  # (B, F, 2)
    closing: Array  # (B, F, 2)
    focus_mm: Array  # (B, 2)
    finger_regions: IntArray  # (B, F)
    finger_source: IntArray  # (B, F)
    feasible: BoolArray
    reason: tuple[str | None, ...]
    # (B, F, 2) the desired push at each finger's source contact (quality.criteria's), when
    # the hand model has them at hand (else None: configure computes them from the sources).
    desired: Array | None = None

    @property
    def fingers(self) -> int:
        return int(self.contacts_mm.shape[1])

    def __len__(self) -> int:
        return int(self.object.size)

    @overload
    def __getitem__(self, i: int) -> Grasp: ...

    @overload
    def __getitem__(self, i: slice) -> GraspSet: ...

    def __getitem__(self, i: int | slice) -> Grasp | GraspSet:
        if isinstance(i, slice):
            return self.take(np.arange(len(self))[i])
        if not -len(self) <= i < len(self):
            raise IndexError(f"grasp {i} out of {len(self)}")
        return Grasp(
            object=int(self.object[i]), source=Source.PAIR if self.pair[i] else Source.TRIPLET,
            index=int(self.source_index[i]), thumb=int(self.thumb[i]),
            spread_deg=float(self.spread_deg[i]), extensions_mm=self.extensions_mm[i],
            wrist_mm=self.wrist_mm[i], theta_deg=float(self.theta_deg[i]),
            contacts_mm=self.contacts_mm[i], closing=self.closing[i], focus_mm=self.focus_mm[i],
            finger_regions=tuple(int(r) for r in self.finger_regions[i]),
            finger_source=tuple(int(r) for r in self.finger_source[i]),
            feasible=bool(self.feasible[i]), reason=self.reason[i])

    def __iter__(self) -> Iterator[Grasp]:
        return (self[i] for i in range(len(self)))

    def take(self, rows: IntArray) -> GraspSet:
        """The grasps of ``rows``, in that order."""
        r = np.asarray(rows, dtype=np.intp)
        n = len(self)
        if r.size == n and (n == 0 or (r[0] == 0 and r[-1] == n - 1
                                       and bool((r[1:] > r[:-1]).all()))):
            return self  # every row in order: the set itself (its columns are not written to)
        reasons = self.reason
        return GraspSet(
            object=self.object[r], pair=self.pair[r], source_index=self.source_index[r],
            thumb=self.thumb[r],
            spread_deg=self.spread_deg[r], theta_deg=self.theta_deg[r],
            extensions_mm=self.extensions_mm[r], wrist_mm=self.wrist_mm[r],
            contacts_mm=self.contacts_mm[r], closing=self.closing[r], focus_mm=self.focus_mm[r],
            finger_regions=self.finger_regions[r], finger_source=self.finger_source[r],
            feasible=self.feasible[r], reason=tuple(reasons[i] for i in r.tolist()),
            desired=None if self.desired is None else self.desired[r])

    @staticmethod
    def empty(fingers: int) -> GraspSet:
        z = np.zeros(0, dtype=np.intp)
        f = np.zeros(0)
        return GraspSet(object=z, pair=np.zeros(0, dtype=bool), source_index=z, thumb=z,
                        spread_deg=f, theta_deg=f, extensions_mm=np.zeros((0, fingers)),
                        wrist_mm=np.zeros((0, 2)), contacts_mm=np.zeros((0, fingers, 2)),
                        closing=np.zeros((0, fingers, 2)), focus_mm=np.zeros((0, 2)),
                        finger_regions=np.zeros((0, fingers), dtype=np.intp),
                        finger_source=np.zeros((0, fingers), dtype=np.intp),
                        feasible=np.zeros(0, dtype=bool), reason=())

    @staticmethod
    def of(grasps: Sequence[Grasp]) -> GraspSet:
        """Grasps (all with the same number of fingers) as one set."""
        if isinstance(grasps, GraspSet):
            return grasps
        if not grasps:
            return GraspSet.empty(0)
        F = len(grasps[0].contacts_mm)

        def col(name: str, shape: tuple[int, ...], dtype: type = float) -> NDArray[Any]:
            return np.array([getattr(g, name) for g in grasps], dtype=dtype).reshape(shape)

        B = len(grasps)
        return GraspSet(
            object=col("object", (B,), np.intp),
            pair=np.array([g.source == Source.PAIR for g in grasps], dtype=bool),
            source_index=col("index", (B,), np.intp), thumb=col("thumb", (B,), np.intp),
            spread_deg=col("spread_deg", (B,)), theta_deg=col("theta_deg", (B,)),
            extensions_mm=col("extensions_mm", (B, F)), wrist_mm=col("wrist_mm", (B, 2)),
            contacts_mm=col("contacts_mm", (B, F, 2)), closing=col("closing", (B, F, 2)),
            focus_mm=col("focus_mm", (B, 2)), finger_regions=col("finger_regions", (B, F), np.intp),
            finger_source=col("finger_source", (B, F), np.intp),
            feasible=col("feasible", (B,), bool), reason=tuple(g.reason for g in grasps))

    @staticmethod
    def join(parts: Sequence[GraspSet]) -> GraspSet:
        """The grasps of ``parts`` (all with the same number of fingers), in order."""
        parts = [p for p in parts if len(p)] or list(parts[:1])
        if len(parts) == 1:
            return parts[0]

        def cat(name: str) -> NDArray[Any]:
            return np.concatenate([getattr(p, name) for p in parts])

        known = all(p.desired is not None for p in parts)
        return GraspSet(
            object=cat("object"), pair=cat("pair"), source_index=cat("source_index"),
            thumb=cat("thumb"),
            spread_deg=cat("spread_deg"), theta_deg=cat("theta_deg"),
            extensions_mm=cat("extensions_mm"), wrist_mm=cat("wrist_mm"),
            contacts_mm=cat("contacts_mm"), closing=cat("closing"), focus_mm=cat("focus_mm"),
            finger_regions=cat("finger_regions"), finger_source=cat("finger_source"),
            feasible=cat("feasible"), reason=sum((p.reason for p in parts), ()),
            desired=cat("desired") if known else None)


def by_fingers(grasps: Sequence[Grasp]) -> list[tuple[IntArray, GraspSet]]:
    """``grasps`` split by finger count: the positions of each group and its set."""
    if isinstance(grasps, GraspSet):
        return [(np.arange(len(grasps)), grasps)] if len(grasps) else []
    groups: dict[int, list[int]] = {}
    for i, g in enumerate(grasps):
        groups.setdefault(len(g.contacts_mm), []).append(i)
    return [(np.array(idx, dtype=np.intp), GraspSet.of([grasps[i] for i in idx]))
            for idx in groups.values()]


@dataclass(frozen=True)
class RegionTable:
    """Regions as arrays, looked up by id (the hand-independent stages gather by id)."""

    ids: IntArray  # sorted
    start_mm: Array  # (R, 2), in the order of ids
    end_mm: Array
    normal: Array
    length_mm: Array  # (R,)

    @staticmethod
    def of(regions: Mapping[int, Region]) -> RegionTable:
        keys = sorted(regions)
        ids = np.array(keys, dtype=np.intp)
        rs = [regions[k] for k in keys]
        return RegionTable(
            ids=ids, start_mm=np.array([r.start_mm for r in rs], dtype=float).reshape(-1, 2),
            end_mm=np.array([r.end_mm for r in rs], dtype=float).reshape(-1, 2),
            normal=np.array([r.normal for r in rs], dtype=float).reshape(-1, 2),
            length_mm=np.array([r.length_mm for r in rs], dtype=float))

    def rows(self, region_ids: IntArray) -> IntArray:
        """Row of each region id (which must be in the table)."""
        return np.asarray(np.searchsorted(self.ids, region_ids), dtype=np.intp)


@dataclass(frozen=True)
class Scene:
    """What a hand model may look up while solving: regions and objects by id, friction."""

    regions: Mapping[int, Region]
    objects: Mapping[int, SceneObject]
    beta_deg: float
    forces_in_cones: bool = True  # feasibility includes each push inside its friction cone
    # With contacts = "refined": the planner settings a hand model searches its own contacts
    # with (two fingers on one face); None keeps the paper's contacts.
    refine: PlannerConfig | None = None

    def norms(self, object_id: int, eta_mm: float) -> Norms:
        return Norms.of(self.beta_deg, eta_mm, self.objects[object_id])

    @cached_property
    def table(self) -> RegionTable:
        return RegionTable.of(self.regions)

    def cone_cos(self) -> float | None:
        """cos of the friction-cone half-angle when pushes must stay inside their cones."""
        return math.cos(math.radians(self.beta_deg)) if self.forces_in_cones else None

    def pushes_outside_cones(self, closing: Array, normals: Array) -> BoolArray:
        """Per grasp (closing, normals (B, F, 2)): whether the check is on and some finger
        (pushing along -k) leaves its contact's friction cone."""
        if not self.forces_in_cones:
            return np.zeros(closing.shape[0], dtype=bool)
        return np.asarray(np.any(angles_between(-closing, normals)
                                 > math.radians(self.beta_deg), axis=-1))


class HandModel(ABC):
    """One gripper: kinematics for pairs and triplets, fingertip shape, preshape clearance."""

    name: str
    fingers: int

    @property
    @abstractmethod
    def tip(self) -> TipShape:
        """The fingertip footprint used by the reachability and room checks."""

    @property
    @abstractmethod
    def preshape_clearance_mm(self) -> float:
        """How far beyond its contact each finger is opened before closing."""

    @property
    @abstractmethod
    def eta_mm(self) -> float:
        """The optimal extension: N_FE = eta^2."""

    @abstractmethod
    def from_pairs(self, pairs: Sequence[tuple[int, Pair]], scene: Scene,
                   infeasible: bool = True) -> tuple[GraspSet, Counter[str]]:
        """Configurations for two-finger grasps ``(index, pair)``.

        Returns the kinematic solutions (with ``infeasible`` also the infeasible ones that
        have a geometry at all, flagged with their reason) and a count of every rejected
        candidate by reason.
        """

    @abstractmethod
    def from_triplets(self, triplets: Sequence[tuple[int, Triplet]], scene: Scene,
                      infeasible: bool = True) -> tuple[GraspSet, Counter[str]]:
        """Configurations for three-finger grasps; as :meth:`from_pairs`."""

    def from_grasps(self, pairs: Sequence[tuple[int, Pair]],
                    triplets: Sequence[tuple[int, Triplet]], scene: Scene,
                    infeasible: bool = True) -> tuple[GraspSet, Counter[str]]:
        """The configurations of pairs, then triplets (a model may share work between them)."""
        a, rejected = self.from_pairs(pairs, scene, infeasible)
        b, rej_t = self.from_triplets(triplets, scene, infeasible)
        rejected.update(rej_t)
        return GraspSet.join([a, b]), rejected

    @abstractmethod
    def params(self) -> dict[str, float | str]:
        """The hand's parameters, for the plan's ``params``."""
