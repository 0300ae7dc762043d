"""Drawing configurations: the best ones appear where their fingers are, the rest do not."""

from __future__ import annotations

import dataclasses

import numpy as np
from helpers.shapes import edge_regions, make_object, pair_on

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.draw.hand import draw_configurations
from graspd.plan import Plan
from graspd.planner.configure import configure


def _plan() -> Plan:
    box = make_object(np.array([[40, 30], [190, 30], [190, 170], [40, 170]], float))
    regions = edge_regions(box)
    confs, _ = configure([box], regions, [pair_on(box, regions[0], regions[2])], [], Config())
    return Plan(calibration=Calibration.from_scale(0.5), width=500, height=420, objects=[box],
                regions=regions, configurations=confs)


def test_draws_the_best_configurations_at_their_contacts() -> None:
    plan = _plan()
    blank = np.zeros((420, 500, 3), np.uint8)
    assert not draw_configurations(blank.copy(), plan, 0).any()
    one = draw_configurations(blank.copy(), plan, 1)
    best = plan.configurations[0]
    for p in plan.calibration.mm_to_px(best.contacts_mm):
        x, y = np.round(p).astype(int)
        assert one[y - 3:y + 4, x - 3:x + 4].any()  # the finger line ends at each contact
    both = draw_configurations(blank.copy(), plan, 5)
    assert (both != one).any()  # the second configuration adds its own drawing
    plan.configurations = [dataclasses.replace(c, rank=0) for c in plan.configurations]
    assert not draw_configurations(blank.copy(), plan, 5).any()
