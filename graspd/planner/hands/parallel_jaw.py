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

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np

from graspd.config import ParallelJawConfig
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
from graspd.planner.quality import Array


def jaw_directions(theta_deg: float) -> Array:
    """Closing directions k (2, 2) of jaw 1 and jaw 2 (jaw 1 pushes along +u)."""
    t = math.radians(theta_deg)
    u = np.array([math.cos(t), math.sin(t)])
    return np.stack([-u, u])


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

    def from_pairs(self, pairs: Sequence[tuple[int, Pair]], scene: Scene
                   ) -> tuple[list[Grasp], Counter[str]]:
        grasps: list[Grasp] = []
        rejected: Counter[str] = Counter()
        half_w = self.cfg.finger_width_mm / 2
        for index, pair in pairs:
            if pair.kind != "squeeze":
                rejected[Reason.EXPANSION] += 1
                continue
            c = np.asarray(pair.contacts_mm, dtype=float)
            opening = float(np.linalg.norm(c[1] - c[0]))
            theta_deg = math.degrees(math.atan2(c[1, 1] - c[0, 1], c[1, 0] - c[0, 0]))
            k = jaw_directions(theta_deg)
            u = k[1]
            v = np.array([-u[1], u[0]])
            reason = None
            for j in (0, 1):  # both pad edges of both jaws must meet their region
                region = scene.regions[pair.regions[j]]
                edges = np.stack([c[j] + half_w * v, c[j] - half_w * v])
                lam, _ = line_meets_region(edges, np.stack([u, u]),
                                           np.stack([region.start_mm] * 2),
                                           np.stack([region.end_mm] * 2))
                if not fits_on_region(lam, region.length_mm):
                    reason = Reason.NO_PAD_ROOM
            open_ok = (self.cfg.opening_min_mm <= opening
                       and opening + 2 * self.cfg.preshape_clearance_mm <= self.cfg.opening_max_mm)
            reason = reason or (None if open_ok else Reason.OPENING)
            regs = [scene.regions[r] for r in pair.regions]
            if reason is None and scene.pushes_outside_cones(k, regs):
                reason = Reason.CONE
            if reason:
                rejected[reason] += 1
            wrist = (c[0] + c[1]) / 2
            grasps.append(Grasp(
                object=pair.object, source="pair", index=index, thumb=0, spread_deg=0.0,
                extensions_mm=np.array([opening / 2, opening / 2]), wrist_mm=wrist,
                theta_deg=theta_deg, contacts_mm=c.copy(), closing=k, focus_mm=wrist,
                finger_regions=tuple(pair.regions),
                finger_source=(0, 1), feasible=reason is None, reason=reason))
        return grasps, rejected

    def from_triplets(self, triplets: Sequence[tuple[int, Triplet]], scene: Scene
                      ) -> tuple[list[Grasp], Counter[str]]:
        rejected: Counter[str] = Counter()
        if triplets:
            rejected[Reason.TWO_FINGERS] += len(triplets)
        return [], rejected
