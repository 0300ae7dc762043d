"""The desired pushes a hand model hands to the quality (GraspSet.desired) are exactly the
ones configure computes from the sources (toward the other contact of a pair, toward a
triplet's focus), bit for bit, on every bundled sample, with and without the kernels, the
infeasible grasps too. (A set without them, the parallel jaw's, gets them computed: its
test asserts Q = 0 on square pairs.)"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from helpers.kernels import sample_config, with_kernels

from graspd.config import Config
from graspd.planner import configure as configure_module
from graspd.planner.hands import GraspSet
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES


@pytest.mark.parametrize("choice", ["numpy", "auto"])
def test_hand_desired_pushes_are_the_sources(monkeypatch: pytest.MonkeyPatch, choice: str
                                             ) -> None:
    if choice == "auto":
        pytest.importorskip("numba")
    seen: list[tuple[GraspSet, Any, Any]] = []
    real = configure_module._configurations

    def spy(g: GraspSet, *args: Any) -> Any:
        seen.append((g, args[4], args[5]))
        return real(g, *args)

    monkeypatch.setattr(configure_module, "_configurations", spy)
    for name in SAMPLES:
        image, cfg = sample_config(name, Config())
        plan_image(image, with_kernels(cfg, choice), keep_all=True)
    grasps = pairs = 0
    for g, p, t in seen:
        if not len(g):
            continue
        assert g.desired is not None
        want = configure_module._desired_pushes(g, p, t)
        assert (g.desired.dtype, g.desired.shape) == (want.dtype, want.shape)
        assert g.desired.tobytes() == want.tobytes()
        grasps += len(g)
        pairs += int(np.sum(g.pair))
    assert grasps > 200 and 0 < pairs < grasps  # the premise: pairs and triplets both

