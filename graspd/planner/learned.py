"""Learned ranking: a logistic model of P(held) over a configuration's features, and the
ranking policies (``[ranking] policy``: q, epsilon, tolerance, learned).

The paper ranks by Q with "somewhat arbitrary" normalisation constants and asks for
experimental validation (section 5); ``graspd learn`` fits this model from the execution log
(``graspd.history.learn``) and the planner applies it here. Pure functions of their inputs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from graspd.config import RankingConfig
from graspd.errors import ConfigError
from graspd.plan import Configuration

Array = NDArray[np.float64]

Policy = Literal["q", "epsilon", "tolerance", "learned"]
POLICIES: Final[tuple[Policy, ...]] = ("q", "epsilon", "tolerance", "learned")

FEATURES: Final = ("triplet", "spread_deg", "ext_mean_mm", "ext_range_mm", "FL", "FE", "CD",
                   "Q", "epsilon", "tolerance_mm")
"""What the model sees of a configuration (all known before anything moves)."""


def features(c: Configuration, epsilon: float) -> dict[str, float]:
    """The feature values of ``c`` (``epsilon``: its source pair's or triplet's)."""
    ext = [float(d) for d in c.extensions_mm]
    return {"triplet": 1.0 if c.source == "triplet" else 0.0, "spread_deg": float(c.spread_deg),
            "ext_mean_mm": sum(ext) / len(ext), "ext_range_mm": max(ext) - min(ext),
            "FL": float(c.FL), "FE": float(c.FE), "CD": float(c.CD), "Q": float(c.Q),
            "epsilon": float(epsilon), "tolerance_mm": float(c.tolerance_mm)}


def matrix(rows: Sequence[Mapping[str, float]], names: Sequence[str] = FEATURES) -> Array:
    """Feature dicts as an (n, len(names)) array."""
    out: Array = np.array([[float(r[n]) for n in names] for r in rows], dtype=float).reshape(
        len(rows), len(names))
    return out


@dataclass(frozen=True)
class LearnedModel:
    """P(held) = sigmoid(bias + sum_i w_i (x_i - mean_i) / scale_i)."""

    names: tuple[str, ...]
    weights: tuple[float, ...]
    bias: float
    mean: tuple[float, ...]
    scale: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.names)
        if not (len(self.weights) == len(self.mean) == len(self.scale) == n) or n == 0:
            raise ConfigError("ranking: the model's names, weights, mean and scale must be "
                              "lists of one length")
        unknown = sorted(set(self.names) - set(FEATURES))
        if unknown:
            raise ConfigError(f"ranking: unknown model feature(s) {', '.join(unknown)} "
                              f"(known: {', '.join(FEATURES)})")
        if any(not math.isfinite(v) for v in (*self.weights, self.bias, *self.mean)) or any(
                not (math.isfinite(s) and s > 0) for s in self.scale):
            raise ConfigError("ranking: the model's numbers must be finite, its scales > 0")

    def predict(self, x: Array) -> Array:
        """P(held) for each row of ``x`` (columns in ``names`` order)."""
        z = self.bias + ((x - np.array(self.mean)) / np.array(self.scale)) @ np.array(
            self.weights)
        out: Array = 1.0 / (1.0 + np.exp(-np.clip(z, -50.0, 50.0)))
        return out

    def predict_one(self, feats: Mapping[str, float]) -> float:
        return float(self.predict(matrix([feats], self.names))[0])

    def to_json(self) -> dict[str, Any]:
        return {"features": list(self.names), "weights": list(self.weights), "bias": self.bias,
                "mean": list(self.mean), "scale": list(self.scale)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> LearnedModel:
        try:
            return cls(tuple(str(n) for n in d["features"]),
                       tuple(float(v) for v in d["weights"]), float(d["bias"]),
                       tuple(float(v) for v in d["mean"]), tuple(float(v) for v in d["scale"]))
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(f"ranking: the model needs features, weights, bias, mean and "
                              f"scale ({err})") from None


def model_of(cfg: RankingConfig) -> LearnedModel | None:
    """The model ``[ranking]`` holds, or None when it holds none."""
    if not cfg.features:
        return None
    return LearnedModel(tuple(cfg.features), tuple(cfg.weights), cfg.bias, tuple(cfg.mean),
                        tuple(cfg.scale))


def score_function(policy: Policy, model: LearnedModel | None
                   ) -> Callable[[Configuration, float], float]:
    """Lower is better: Q; minus epsilon; minus tolerance; minus the predicted success."""
    if policy == "q":
        return lambda c, eps: float(c.Q)
    if policy == "epsilon":
        return lambda c, eps: -float(eps)
    if policy == "tolerance":
        return lambda c, eps: -float(c.tolerance_mm)
    if model is None:
        raise ConfigError("ranking: policy 'learned' needs a model (graspd learn --write)")
    return lambda c, eps: -model.predict_one(features(c, eps))


def apply_policy(configurations: Sequence[Configuration], epsilon_of: Callable[
        [Configuration], float], policy: Policy = "q", model: LearnedModel | None = None
                 ) -> list[Configuration]:
    """Re-rank the usable configurations (rank >= 1) by ``policy``, ties by their Q order;
    with a model, every configuration gets its predicted success. Discarded ones (rank 0)
    keep their place after the usable ones."""
    predicted: dict[int, float] = {}  # id(configuration) -> P(held), each predicted once
    if model is not None:
        configurations = list(configurations)
        for i, c in enumerate(configurations):
            p = model.predict_one(features(c, epsilon_of(c)))
            configurations[i] = dataclasses.replace(c, predicted_success=round(p, 4))
            predicted[id(configurations[i])] = p
    if policy == "q":
        return list(configurations)
    score: Callable[[Configuration, float], float] = (
        (lambda c, eps: -predicted[id(c)]) if policy == "learned" and model is not None
        else score_function(policy, model))
    usable = [c for c in configurations if c.rank >= 1]
    rest = [c for c in configurations if c.rank < 1]
    usable.sort(key=lambda c: (score(c, epsilon_of(c)), c.rank))
    return [dataclasses.replace(c, rank=i + 1) for i, c in enumerate(usable)] + rest
