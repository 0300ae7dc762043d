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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from graspd.plan import Pair, Region, SceneObject, Triplet
from graspd.planner.quality import Array, Norms, angles_between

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


def cross2(a: Array, b: Array) -> Array:
    """z of the cross product of 2-vectors along the last axis."""
    return np.asarray(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])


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


def fits_on_region(lam: Array, length_mm: float, inset_mm: float = 0.0) -> bool:
    """Whether every landing point ``lam`` lies on a region at least ``inset_mm`` from its ends
    (a fingertip that exactly fills its region is allowed its round-off)."""
    lo, hi = inset_mm - ROOM_TOL_MM, length_mm - inset_mm + ROOM_TOL_MM
    return bool(np.all((lam >= lo) & (lam <= hi)))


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
    source: Literal["pair", "triplet"]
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


@dataclass(frozen=True)
class Scene:
    """What a hand model may look up while solving: regions and objects by id, friction."""

    regions: Mapping[int, Region]
    objects: Mapping[int, SceneObject]
    beta_deg: float
    forces_in_cones: bool = True  # feasibility includes each push inside its friction cone

    def norms(self, object_id: int, eta_mm: float) -> Norms:
        return Norms.of(self.beta_deg, eta_mm, self.objects[object_id])

    def pushes_outside_cones(self, closing: Array, regions: Sequence[Region]) -> bool:
        """Whether the check is on and some finger (pushing along -k) leaves its cone."""
        if not self.forces_in_cones:
            return False
        normals = np.array([r.normal for r in regions], dtype=float)
        return bool(np.any(angles_between(-closing, normals) > math.radians(self.beta_deg)))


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
    def from_pairs(self, pairs: Sequence[tuple[int, Pair]], scene: Scene
                   ) -> tuple[list[Grasp], Counter[str]]:
        """Configurations for two-finger grasps ``(index, pair)``.

        Returns the kinematic solutions (infeasible ones flagged with their reason, when they
        have a geometry at all) and a count of every rejected candidate by reason.
        """

    @abstractmethod
    def from_triplets(self, triplets: Sequence[tuple[int, Triplet]], scene: Scene
                      ) -> tuple[list[Grasp], Counter[str]]:
        """Configurations for three-finger grasps; as :meth:`from_pairs`."""

    @abstractmethod
    def params(self) -> dict[str, float | str]:
        """The hand's parameters, for the plan's ``params``."""
