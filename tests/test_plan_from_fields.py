"""``plan.from_fields``, with which the planner makes its regions, pairs and triplets: the
same objects as the dataclasses' own constructors make (every field, nothing else), still
frozen; on a bundled sample's plan."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graspd.config import Config
from graspd.plan import Pair, PairKind, Region, Triplet, from_fields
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
