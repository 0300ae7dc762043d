"""Hand models behind one interface (``base.HandModel``), chosen by ``cfg.hand_model.kind``."""

from __future__ import annotations

from collections.abc import Callable

from graspd.config import Config
from graspd.errors import ConfigError
from graspd.planner.hands.barrett import BarrettHand
from graspd.planner.hands.base import Grasp, GraspSet, HandModel, Reason, Scene, TipShape
from graspd.planner.hands.parallel_jaw import ParallelJaw

HAND_MODELS: dict[str, Callable[[Config], HandModel]] = {
    "barrett": lambda cfg: BarrettHand(cfg.barrett),
    "parallel_jaw": lambda cfg: ParallelJaw(cfg.parallel_jaw),
}


def make_hand(cfg: Config) -> HandModel:
    """The hand model named by ``cfg.hand_model.kind``."""
    try:
        factory = HAND_MODELS[cfg.hand_model.kind]
    except KeyError:
        raise ConfigError(f"config: unknown hand_model.kind {cfg.hand_model.kind!r}") from None
    return factory(cfg)


__all__ = ["HAND_MODELS", "BarrettHand", "Grasp", "GraspSet", "HandModel", "ParallelJaw", "Reason",
           "Scene", "TipShape", "make_hand"]
