"""What the planner records in a Plan: its regions, pairs and triplets, made with
``plan.from_fields`` - the same objects as the dataclasses' own constructors make (every
field, nothing else), still frozen, on a bundled sample's plan - and its rejection counts
(``Plan.reject``, ``Plan.merge_rejections``)."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.plan import Pair, PairKind, Plan, Region, Triplet, from_fields
from graspd.planner.pipeline import plan_image
from graspd.samples import load_sample


def test_the_planners_regions_pairs_and_triplets_are_as_their_constructors_make_them() -> None:
    image, mm_per_px = load_sample("nut")
    cfg = Config()
    cfg = dataclasses.replace(cfg, calibration=dataclasses.replace(
        cfg.calibration, mm_per_px=mm_per_px, homography=[]))
    plan = plan_image(image, cfg)
    made = [*plan.regions, *plan.pairs, *plan.triplets]
    assert {type(x) for x in made} == {Region, Pair, Triplet}  # the premise: all three kinds
    for x in made:
        names = [f.name for f in dataclasses.fields(x)]
        assert list(vars(x)) == names
        again = type(x)(**vars(x))
        for name in names:
            a, b = getattr(x, name), getattr(again, name)
            assert a is b
        with pytest.raises(dataclasses.FrozenInstanceError):
            x.object = 99  # type: ignore[misc]


def test_from_fields_makes_what_the_constructor_makes() -> None:
    c = np.array([[0.0, 1.0], [2.0, 3.0]])
    p = from_fields(Pair, object=1, regions=(2, 3), contacts_mm=c, kind=PairKind.EXPAND,
                    epsilon=0.25)
    q = Pair(1, (2, 3), c, PairKind.EXPAND, 0.25)
    assert list(vars(p)) == list(vars(q)) and repr(p) == repr(q) and p.contacts_mm is c
    assert dataclasses.replace(p, epsilon=0.5).epsilon == 0.5


def test_rejections_add_up_and_a_stage_appears_with_its_first_count() -> None:
    plan = Plan(calibration=Calibration.from_scale(0.3), width=1, height=1)
    plan.merge_rejections("pairs", Counter({"not force closure": 0}))
    plan.reject("hand", "unreachable", 0)
    assert plan.rejections == {}
    plan.merge_rejections("pairs", Counter({"normals not opposed": 3, "not force closure": 0}))
    plan.reject("pairs", "normals not opposed")
    plan.merge_rejections("regions", {"shorter than min_region_mm": 2})
    plan.merge_rejections("pairs", Counter({"not force closure": 5, "normals not opposed": 1}))
    assert list(plan.rejections) == ["pairs", "regions"]
    assert plan.rejections["pairs"] == Counter({"normals not opposed": 5, "not force closure": 5})
    assert plan.rejections["regions"] == Counter({"shorter than min_region_mm": 2})
    assert all(isinstance(c, Counter) for c in plan.rejections.values())
