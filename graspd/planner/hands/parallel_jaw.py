"""A parallel-jaw gripper: the second hand model, to show only this stage changes per gripper.

Two flat pads close toward each other along one line. A squeeze pair becomes one
configuration (the jaws are symmetric, so swapping them gives the same grasp):

* wrist C halfway between the contacts, theta the direction from contact 0 to contact 1;
* jaw 1 at contact 0 closes along k = -u (pushes +u), jaw 2 at contact 1 along k = +u, both
  from the pivot C, so ``extensions_mm = (opening/2, opening/2)``, spread 0, thumb 0;
* the opening (contact distance) must lie in [opening_min_mm, opening_max_mm] with the
  preshape (opening + 2 clearance) no wider than opening_max_mm;
* each pad, finger_width_mm across the closing line, must land whole on its region;
* the configuration focus is C, the centre of the grip.

Triplets need three fingers: every one is rejected, with its reason.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

from graspd.config import ParallelJawConfig
from graspd.plan import Pair, PairKind, Triplet
from graspd.planner.hands.base import (
    GraspSet,
    HandModel,
    Reason,
    Scene,
    TipShape,
    fits_on_region,
    line_meets_region,
)
from graspd.planner.quality import Array


def jaw_directions(theta_deg: float | Array) -> Array:
    """Closing directions k (..., 2, 2) of jaw 1 and jaw 2 (jaw 1 pushes along +u)."""
    t = np.radians(theta_deg)
    u = np.stack([np.cos(t), np.sin(t)], axis=-1)
    return np.stack([-u, u], axis=-2)


class ParallelJaw(HandModel):
    """A two-finger parallel gripper with flat pads."""

    name = "parallel_jaw"
    fingers = 2

    def __init__(self, cfg: ParallelJawConfig) -> None:
        self.cfg = cfg

    @property
    def tip(self) -> TipShape:
        return TipShape(radius_mm=self.cfg.pad_thickness_mm / 2,
                        half_width_mm=self.cfg.finger_width_mm / 2)

    @property
    def preshape_clearance_mm(self) -> float:
        return self.cfg.preshape_clearance_mm

    @property
    def eta_mm(self) -> float:
        return self.cfg.opening_max_mm / 2

    def params(self) -> dict[str, float | str]:
        c = self.cfg
        return {"hand": self.name, "opening_min_mm": c.opening_min_mm,
                "opening_max_mm": c.opening_max_mm, "finger_width_mm": c.finger_width_mm,
                "pad_thickness_mm": c.pad_thickness_mm,
                "preshape_clearance_mm": c.preshape_clearance_mm}

    def from_pairs(self, pairs: Sequence[tuple[int, Pair]], scene: Scene,
                   infeasible: bool = True) -> tuple[GraspSet, Counter[str]]:
        rejected: Counter[str] = Counter()
        sq = [(i, p) for i, p in pairs if p.kind == PairKind.SQUEEZE]
        if len(sq) < len(pairs):
            rejected[Reason.EXPANSION] += len(pairs) - len(sq)
        if not sq:
            return GraspSet.empty(2), rejected
        B = len(sq)
        half_w = self.cfg.finger_width_mm / 2
        c = np.array([p.contacts_mm for _, p in sq], dtype=float).reshape(B, 2, 2)
        regs = np.array([p.regions for _, p in sq], dtype=np.intp).reshape(B, 2)
        tab = scene.table
        rr = tab.rows(regs)
        opening = np.linalg.norm(c[:, 1] - c[:, 0], axis=1)
        theta_deg = np.degrees(np.arctan2(c[:, 1, 1] - c[:, 0, 1], c[:, 1, 0] - c[:, 0, 0]))
        k = jaw_directions(theta_deg)
        u = k[:, 1]
        v = np.stack([-u[:, 1], u[:, 0]], axis=1)
        pads = np.ones(B, dtype=bool)
        for j in (0, 1):  # both pad edges of both jaws must meet their region
            edges = np.stack([c[:, j] + half_w * v, c[:, j] - half_w * v], axis=1)
            lam, _ = line_meets_region(edges, np.stack([u, u], axis=1),
                                       tab.start_mm[rr[:, j]][:, None],
                                       tab.end_mm[rr[:, j]][:, None])
            pads &= fits_on_region(lam, tab.length_mm[rr[:, j]])
        open_ok = ((self.cfg.opening_min_mm <= opening)
                   & (opening + 2 * self.cfg.preshape_clearance_mm <= self.cfg.opening_max_mm))
        cone = scene.pushes_outside_cones(k, tab.normal[rr])
        reasons = [Reason.NO_PAD_ROOM if not p else Reason.OPENING if not o else
                   Reason.CONE if co else None
                   for p, o, co in zip(pads.tolist(), open_ok.tolist(), cone.tolist(),
                                       strict=True)]
        rejected.update(r for r in reasons if r)
        feasible = np.array([r is None for r in reasons], dtype=bool)
        keep = np.arange(B) if infeasible else np.nonzero(feasible)[0]
        wrist = (c[:, 0] + c[:, 1]) / 2
        return GraspSet(
            object=np.array([p.object for _, p in sq], dtype=np.intp)[keep],
            pair=np.ones(keep.size, dtype=bool),
            source_index=np.array([i for i, _ in sq], dtype=np.intp)[keep],
            thumb=np.zeros(keep.size, dtype=np.intp), spread_deg=np.zeros(keep.size),
            theta_deg=theta_deg[keep],
            extensions_mm=np.stack([opening / 2, opening / 2], axis=1)[keep],
            wrist_mm=wrist[keep], contacts_mm=c[keep], closing=k[keep], focus_mm=wrist[keep],
            finger_regions=regs[keep], finger_source=np.tile(np.arange(2), (keep.size, 1)),
            feasible=feasible[keep], reason=tuple(reasons[i] for i in keep.tolist())), rejected

    def from_triplets(self, triplets: Sequence[tuple[int, Triplet]], scene: Scene,
                      infeasible: bool = True) -> tuple[GraspSet, Counter[str]]:
        rejected: Counter[str] = Counter()
        if triplets:
            rejected[Reason.TWO_FINGERS] += len(triplets)
        return GraspSet.empty(2), rejected
