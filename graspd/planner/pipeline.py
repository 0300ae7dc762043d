"""The planning pipeline: image -> objects -> regions -> pairs -> triplets (-> hand) -> Plan.

Each stage is a pure function of its inputs and the configuration, called here in pipeline
order and timed with ``time.perf_counter`` into ``Plan.timings_ms`` (milliseconds; keys
vision, regions, pairs, triplets, hand, total). Objects cut by the image border are reported
but not planned on. ``plan_image`` starts from a picture; ``plan_objects`` from objects a
caller already has (a scene model, a replayed contour, a test).
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.plan import Plan, Region, SceneObject
from graspd.planner import kernels
from graspd.planner.configure import configure
from graspd.planner.geometry import RegionArrays
from graspd.planner.hands import make_hand
from graspd.planner.learned import apply_policy, model_of
from graspd.planner.pairs import find_pairs
from graspd.planner.regions import stacked_regions
from graspd.planner.triplets import find_triplets
from graspd.vision.contours import find_objects

STAGES = ("vision", "regions", "pairs", "triplets", "hand")
_T = TypeVar("_T")


def plan_image(image: NDArray[np.generic], cfg: Config, *, path: str | None = None,
               calibration: Calibration | None = None, keep_all: bool = False) -> Plan:
    """Plan on one frame (any array ``graspd.vision`` accepts); calibration from ``cfg``.

    ``keep_all`` keeps the discarded hand configurations (rank 0, with their flags) too.
    """
    t0 = time.perf_counter()
    cal = calibration if calibration is not None else Calibration.from_config(cfg.calibration)
    vision = find_objects(image, cfg.vision, cal)
    vision_ms = (time.perf_counter() - t0) * 1e3
    height, width = np.asarray(image).shape[:2]
    plan = _new_plan(cfg, cal, int(width), int(height), path)
    plan.timings_ms["vision"] = vision_ms
    plan.notes.extend(vision.notes)
    plan.merge_rejections("vision", vision.rejections)
    if not vision.objects:
        plan.notes.append("no object found")
    _synthesise(plan, vision.objects, cfg, keep_all)
    plan.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
    return plan


def plan_objects(objects: Sequence[SceneObject], cfg: Config, *,
                 calibration: Calibration | None = None, width: int = 0, height: int = 0,
                 path: str | None = None, keep_all: bool = False) -> Plan:
    """Plan on objects that are already segmented (their contours in mm)."""
    t0 = time.perf_counter()
    cal = calibration if calibration is not None else Calibration.from_config(cfg.calibration)
    plan = _new_plan(cfg, cal, width, height, path)
    plan.timings_ms["vision"] = 0.0
    _synthesise(plan, objects, cfg, keep_all)
    plan.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
    return plan


def _new_plan(cfg: Config, cal: Calibration, width: int, height: int, path: str | None) -> Plan:
    return Plan(calibration=cal, width=width, height=height, path=path,
                params=dataclasses.asdict(cfg.planner),
                timings_ms={stage: 0.0 for stage in STAGES})


class _Timed:
    """Adds the block's wall time (ms) to ``plan.timings_ms[stage]`` (a class: half a
    generator context manager's cost, four times a plan)."""

    __slots__ = ("plan", "stage", "t0")

    def __init__(self, plan: Plan, stage: str) -> None:
        self.plan, self.stage = plan, stage

    def __enter__(self) -> None:
        self.t0 = time.perf_counter()

    def __exit__(self, *exc: object) -> None:
        timings = self.plan.timings_ms
        timings[self.stage] = timings.get(self.stage, 0.0) + (time.perf_counter() - self.t0) * 1e3


def _synthesise(plan: Plan, objects: Sequence[SceneObject], cfg: Config,
                keep_all: bool = False) -> None:
    """Regions, pairs, triplets and hand configurations of every object not cut by the
    border, into ``plan``."""
    plan.objects = list(objects)
    planned = [o for o in objects if not o.touches_border]
    plan.reject("regions", "object touches border", len(objects) - len(planned))
    with kernels.scope(cfg.planner.kernels):
        with _Timed(plan, "regions"):
            regions = regions_stage(plan, planned, cfg)
        with _Timed(plan, "pairs"):
            pairs_stage(plan, planned, regions, cfg)
        with _Timed(plan, "triplets"):
            triplets_stage(plan, planned, regions, cfg)
        with _Timed(plan, "hand"):
            hand_stage(plan, objects, cfg, keep_all)


Stacked = dict[int, tuple[list[Region], RegionArrays]]  # per object: regions, and as arrays


def regions_stage(plan: Plan, objects: Sequence[SceneObject], cfg: Config) -> Stacked:
    """Grasp regions of each object, ids unique within the plan; returns them per object,
    also stacked as arrays for the grasp finders."""
    rej: Counter[str] = Counter()
    per_object: Stacked = {}
    for obj in objects:
        per_object.update(stacked_regions([obj], cfg.planner, first_id=len(plan.regions),
                                          rejections=rej))
        plan.regions.extend(per_object[obj.id][0])
    plan.merge_rejections("regions", rej)
    return per_object


def pairs_stage(plan: Plan, objects: Sequence[SceneObject], regions: Stacked,
                cfg: Config) -> None:
    """Two-finger force-closure grasps of each object, appended to ``plan.pairs``."""
    plan.pairs.extend(_per_object(plan, "pairs", find_pairs, objects, regions, cfg))


def triplets_stage(plan: Plan, objects: Sequence[SceneObject], regions: Stacked,
                   cfg: Config) -> None:
    """Three-finger force-closure grasps of each object, appended to ``plan.triplets``."""
    plan.triplets.extend(_per_object(plan, "triplets", find_triplets, objects, regions, cfg))


def hand_stage(plan: Plan, objects: Sequence[SceneObject], cfg: Config,
               keep_all: bool = False) -> None:
    """The plan's pairs and triplets as ranked hand configurations (all objects are obstacles)."""
    configurations, rejections = configure(objects, plan.regions, plan.pairs, plan.triplets, cfg,
                                           keep_all=keep_all)
    plan.configurations = apply_policy(configurations, plan.source_epsilon,
                                       cfg.ranking.policy, model_of(cfg.ranking))
    plan.merge_rejections("hand", rejections)
    plan.params["hand"] = make_hand(cfg).params()


def _per_object(plan: Plan, stage: str, find: Callable[..., list[_T]],
                objects: Sequence[SceneObject], regions: Stacked, cfg: Config) -> list[_T]:
    """Run a grasp finder on each object's regions; count its rejections under ``stage``."""
    rej: Counter[str] = Counter()
    found: list[_T] = []
    for obj in objects:
        if obj.id in regions:
            mine, arrays = regions[obj.id]
            found.extend(find(mine, obj, cfg.planner, rej, arrays=arrays))
    plan.merge_rejections(stage, rej)
    return found
