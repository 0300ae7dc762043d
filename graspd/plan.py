"""The plan's data types and their JSON form (DESIGN section 5).

Everything geometric is kept in table millimetres (the planner's frame); pixels appear only
in the JSON, converted with the plan's calibration. Conventions used by every stage:

* A contour's points are ordered so the material lies on the left: the unit tangent t gives
  the inward normal n = (-t_y, t_x). Outer contours therefore have a positive shoelace area
  (sum of x_i*y_{i+1} - x_{i+1}*y_i) and holes a negative one.
* Region ids are unique within a plan; ``Region.contour`` is a contour id of its object.
* Finger order in configurations is F1, F2, F3.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration

Array = NDArray[np.float64]
Rejections = dict[str, Counter[str]]

PLAN_VERSION = 1
_D = TypeVar("_D")


def from_fields(cls: type[_D], **fields: Any) -> _D:
    """An instance of the frozen dataclass ``cls`` with these fields (all of them, by name),
    as ``cls(**fields)`` makes it but without the generated ``__init__``'s ``object.__setattr__``
    per field (half its cost: the planner makes hundreds of regions, pairs and triplets per
    frame)."""
    made = object.__new__(cls)
    made.__dict__.update(fields)
    return made


def from_rows(cls: type[_D], names: tuple[str, ...], rows: Iterable[Iterable[Any]]) -> list[_D]:
    """``from_fields`` for many instances: one per row of values, in ``names``' order (every
    field of ``cls``)."""
    new = object.__new__
    out = []
    for row in rows:
        made = new(cls)
        made.__dict__.update(zip(names, row, strict=False))  # rows of names' length
        out.append(made)
    return out


class PairKind(StrEnum):
    """How a pair holds its object: pushing into it, or outward against a gap's walls."""

    SQUEEZE = "squeeze"
    EXPAND = "expand"


class Source(StrEnum):
    """What a configuration realises: a pair or a triplet (``Configuration.index`` into it)."""

    PAIR = "pair"
    TRIPLET = "triplet"


@dataclass(frozen=True, eq=False)
class Contour:
    """One closed boundary: an object's outside or one of its holes."""

    id: int
    hole: bool
    points_px: Array  # (N, 2), not repeating the first point at the end
    points_mm: Array  # the same points in the table frame


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One segmented object: outer contour first, then its holes."""

    id: int
    contours: tuple[Contour, ...]
    centroid_px: tuple[float, float]
    centroid_mm: tuple[float, float]
    area_mm2: float
    semi_axes_mm: tuple[float, float]  # major, minor of the equivalent ellipse
    axis_deg: float  # major axis direction, from +x toward +y
    touches_border: bool = False  # cut by the image border: reported, not planned on


@dataclass(frozen=True, eq=False)
class Region:
    """A grasp region abstracted as its least-squares segment and one inward normal."""

    id: int
    object: int
    contour: int
    start_mm: Array  # (2,)
    end_mm: Array  # (2,)
    normal: Array  # (2,) inward unit normal, table frame
    length_mm: float
    # How far the contour's own normal strays from ``normal`` along the region: the largest
    # deviation (degrees) in each of equal bins of arc length from start to end (empty: 0).
    normal_error_deg: tuple[float, ...] = ()
    # How far the contour strays from the segment's line (mm), bin by bin as above (empty: 0).
    offset_mm: tuple[float, ...] = ()


@dataclass(frozen=True, eq=False)
class Pair:
    """A two-finger force-closure grasp on two regions."""

    object: int
    regions: tuple[int, int]
    contacts_mm: Array  # (2, 2)
    kind: PairKind
    epsilon: float


@dataclass(frozen=True, eq=False)
class Triplet:
    """A three-finger force-closure grasp on three regions."""

    object: int
    regions: tuple[int, int, int]
    contacts_mm: Array  # (3, 2)
    focus_mm: Array  # (2,)
    epsilon: float


@dataclass(frozen=True, eq=False)
class Configuration:
    """A hand configuration that realises a pair or a triplet (planar hand model)."""

    object: int
    source: Source
    index: int  # index into Plan.pairs or Plan.triplets
    thumb: int  # which contact of the source the thumb (F3) takes
    spread_deg: float
    extensions_mm: tuple[float, ...]  # F1, F2, F3
    wrist_x_mm: float
    wrist_y_mm: float
    theta_deg: float
    contacts_mm: Array  # (fingers, 2), F1, F2, F3
    focus_mm: Array  # configuration focus X
    FL: float
    FE: float
    CD: float
    Q: float
    feasible: bool = True
    reachable: bool = True
    tolerance_mm: float = 0.0
    rank: int = 0
    hand: str = "barrett"
    reason: str | None = None  # why it was discarded, when it was
    predicted_success: float | None = None  # P(held) from the learned model, when configured


@dataclass
class Plan:
    """The result of planning on one frame."""

    calibration: Calibration
    width: int
    height: int
    path: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    timings_ms: dict[str, float] = field(default_factory=dict)
    objects: list[SceneObject] = field(default_factory=list)
    regions: list[Region] = field(default_factory=list)
    pairs: list[Pair] = field(default_factory=list)
    triplets: list[Triplet] = field(default_factory=list)
    configurations: list[Configuration] = field(default_factory=list)
    rejections: Rejections = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def reject(self, stage: str, reason: str, n: int = 1) -> None:
        """Count ``n`` candidates dropped by ``stage`` for ``reason``."""
        if n:
            self._stage(stage)[reason] += n

    def merge_rejections(self, stage: str, counts: Counter[str] | dict[str, int]) -> None:
        mine = None  # the stage's counter, made at its first nonzero count (as ``reject``)
        for reason, n in counts.items():
            if n:
                if mine is None:
                    mine = self._stage(stage)
                mine[reason] = mine.get(reason, 0) + n

    def _stage(self, stage: str) -> Counter[str]:
        got = self.rejections.get(stage)
        if got is None:
            got = self.rejections[stage] = Counter()
        return got

    def source_epsilon(self, c: Configuration) -> float:
        """The Ferrari-Canny epsilon of the pair or triplet ``c`` was made from (0 when the
        plan does not hold it, as in a hand-made plan of configurations only)."""
        sources: list[Pair] | list[Triplet] = self.pairs if c.source == "pair" else self.triplets
        return sources[c.index].epsilon if 0 <= c.index < len(sources) else 0.0

    def to_json(self) -> dict[str, Any]:
        """The plan JSON of DESIGN section 5."""
        cal = self.calibration

        def px(p: Array) -> list[list[float]]:
            return [[round(float(x), 3), round(float(y), 3)] for x, y in cal.mm_to_px(p)]

        def pt(p: Array) -> list[float]:
            return px(np.asarray(p).reshape(1, 2))[0]

        regions_by_object: dict[int, list[Region]] = {}
        for r in self.regions:
            regions_by_object.setdefault(r.object, []).append(r)
        objects = []
        for o in self.objects:
            objects.append({
                "id": o.id,
                "centroid_px": [round(o.centroid_px[0], 3), round(o.centroid_px[1], 3)],
                "area_mm2": round(o.area_mm2, 3),
                "semi_axes_mm": [round(o.semi_axes_mm[0], 3), round(o.semi_axes_mm[1], 3)],
                "touches_border": o.touches_border,
                "contours": [{"id": c.id, "hole": c.hole,
                              "points_px": [[round(float(x), 2), round(float(y), 2)]
                                            for x, y in c.points_px]}
                             for c in o.contours],
                "regions": [{
                    "id": r.id, "contour": r.contour,
                    "start_px": pt(r.start_mm), "end_px": pt(r.end_mm),
                    "normal": [round(float(v), 6) for v in cal.vec_mm_to_px(
                        ((r.start_mm + r.end_mm) / 2).reshape(1, 2), r.normal.reshape(1, 2))[0]],
                    "length_mm": round(r.length_mm, 3),
                } for r in regions_by_object.get(o.id, [])],
            })
        return {
            "version": PLAN_VERSION,
            "image": {"path": self.path, "width": self.width, "height": self.height,
                      "mm_per_px": cal.mm_per_px},
            "params": self.params,
            "timings_ms": {k: round(v, 4) for k, v in self.timings_ms.items()},
            "objects": objects,
            "pairs": [{"object": p.object, "regions": list(p.regions),
                       "contacts_px": px(p.contacts_mm), "kind": p.kind,
                       "epsilon": round(p.epsilon, 6)} for p in self.pairs],
            "triplets": [{"object": t.object, "regions": list(t.regions),
                          "contacts_px": px(t.contacts_mm), "focus_px": pt(t.focus_mm),
                          "epsilon": round(t.epsilon, 6)} for t in self.triplets],
            "configurations": [{
                "rank": c.rank, "object": c.object, "source": c.source, "index": c.index,
                "hand": c.hand, "thumb": c.thumb, "spread_deg": round(c.spread_deg, 4),
                "extensions_mm": [round(d, 4) for d in c.extensions_mm],
                "wrist": {"x_mm": round(c.wrist_x_mm, 4), "y_mm": round(c.wrist_y_mm, 4),
                          "theta_deg": round(c.theta_deg, 4)},
                "contacts_px": px(c.contacts_mm),
                "focus_px": pt(c.focus_mm),
                "quality": {"FL": round(c.FL, 6), "FE": round(c.FE, 6), "CD": round(c.CD, 6),
                            "Q": round(c.Q, 6)},
                "feasible": c.feasible, "reachable": c.reachable,
                "tolerance_mm": round(c.tolerance_mm, 3),
                **({"reason": c.reason} if c.reason else {}),
                **({"predicted_success": c.predicted_success}
                   if c.predicted_success is not None else {}),
            } for c in self.configurations],
            "rejections": {stage: dict(sorted(c.items())) for stage, c in self.rejections.items()},
            "notes": list(self.notes),
        }
