"""The parallel-jaw model: pairs only, opening in range, pads on their regions."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.shapes import (
    centre_of,
    edge_regions,
    make_object,
    pair_on,
    regular_polygon,
    triplet_on,
)

from graspd.config import load_config
from graspd.planner.configure import configure
from graspd.planner.hands import Reason, make_hand

JAW = {"hand_model.kind": "parallel_jaw"}


def box(w: float, h: float, x0: float = 0.0) -> np.ndarray:
    return np.array([[x0, 0], [x0 + w, 0], [x0 + w, h], [x0, h]], float)


def test_registry_picks_the_configured_hand() -> None:
    assert make_hand(load_config()).name == "barrett"
    assert make_hand(load_config(overrides=JAW)).name == "parallel_jaw"


def test_parallel_jaw_configures_pairs_only_with_the_opening_in_range() -> None:
    cfg = load_config(overrides=JAW)
    hexagon = make_object(regular_polygon(6, 30.0, (100.0, 100.0)))
    regions = edge_regions(hexagon)
    pairs = [pair_on(hexagon, regions[i], regions[i + 3]) for i in range(3)]
    chosen = (regions[0], regions[2], regions[4])
    trip = triplet_on(hexagon, chosen, np.stack([centre_of(r) for r in chosen]),
                      np.array(hexagon.centroid_mm))
    confs, rejected = configure([hexagon], regions, pairs, [trip], cfg)
    assert rejected == {Reason.TWO_FINGERS: 1}
    assert len(confs) == 3 and all(c.source == "pair" and c.hand == "parallel_jaw"
                                   for c in confs)
    for c in confs:
        opening = sum(c.extensions_mm)
        assert opening == pytest.approx(60.0)  # across flats
        assert cfg.parallel_jaw.opening_min_mm <= opening <= cfg.parallel_jaw.opening_max_mm
        assert c.contacts_mm.shape == (2, 2) and c.spread_deg == 0.0 and c.thumb == 0
        np.testing.assert_allclose(c.contacts_mm, pairs[c.index].contacts_mm)
        assert abs(c.CD) < 1e-9 and abs(c.Q) < 1e-9


def test_too_wide_or_too_short_regions_are_rejected() -> None:
    cfg = load_config(overrides=JAW)
    wide = make_object(box(80, 200))  # 80 mm + 2 x 10 mm clearance > 85 mm
    regions = edge_regions(wide)
    confs, rejected = configure([wide], regions, [pair_on(wide, regions[1], regions[3])], [],
                                cfg, keep_all=True)
    assert rejected == {Reason.OPENING: 1} and confs[0].reason == Reason.OPENING
    short = make_object(box(40, 15))  # 15 mm faces for a 20 mm pad
    regions = edge_regions(short)
    confs, rejected = configure([short], regions, [pair_on(short, regions[1], regions[3])], [],
                                cfg)
    assert confs == [] and rejected == {Reason.NO_PAD_ROOM: 1}
