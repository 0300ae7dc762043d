"""Configurations and execution-log rows with known contents, for the learned-ranking tests."""

from __future__ import annotations

import dataclasses

import numpy as np

from graspd.plan import Configuration
from graspd.planner.learned import features


def config(q: float, tol: float, rank: int, source: str = "triplet") -> Configuration:
    return Configuration(object=0, source=source, index=rank, thumb=0, spread_deg=40.0,  # type: ignore[arg-type]
                         extensions_mm=(100.0, 100.0, 100.0), wrist_x_mm=0.0, wrist_y_mm=0.0,
                         theta_deg=0.0, contacts_mm=np.zeros((3, 2)), focus_mm=np.zeros(2),
                         FL=0.0, FE=0.0, CD=0.0, Q=q, tolerance_mm=tol, rank=rank)


def synthetic_log(n_objects: int = 4, per_config: int = 30) -> list[dict[str, object]]:
    """Objects with three configurations each; success depends only on tolerance_mm, and
    the configuration with the best Q is the least tolerant."""
    rng = np.random.default_rng(0)
    rows = []
    for o in range(n_objects):
        for k, (q, tol) in enumerate([(0.1, 1.0), (0.3, 4.0), (0.5, 8.0)]):
            c = dataclasses.replace(config(q, tol + 0.3 * o, k + 1), index=k)
            f = features(c, 0.1 + 0.05 * k)
            p = 1 / (1 + np.exp(-(f["tolerance_mm"] - 4.0)))
            for _ in range(per_config):
                rows.append({"object": f"o{o}", "kind": "triplet", "source_index": k,
                             "thumb": 0, "features": f, "noise": {"pose_mm": 3.0,
                                                                  "angle_deg": 3.0},
                             "verdict": "held" if rng.random() < p else "dropped"})
    return rows
