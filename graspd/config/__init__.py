"""Configuration: typed sections (:mod:`.sections`), the strict schema (:mod:`.schema`) and the
loader (:mod:`.loader`). Import what you need from here."""

from graspd.config.loader import config_from_mapping, load_config, render_toml
from graspd.config.sections import (
    MOVED_KEYS,
    ArmConfig,
    BarrettConfig,
    CalibrationConfig,
    CameraConfig,
    Config,
    DaemonConfig,
    ExecutorConfig,
    HandCanConfig,
    HandConfig,
    HandLinksConfig,
    HandModelConfig,
    HandSerialConfig,
    HandSimConfig,
    ParallelJawConfig,
    PlannerConfig,
    SceneConfig,
    VisionConfig,
)

__all__ = [
    "MOVED_KEYS",
    "ArmConfig",
    "BarrettConfig",
    "CalibrationConfig",
    "CameraConfig",
    "Config",
    "DaemonConfig",
    "ExecutorConfig",
    "HandCanConfig",
    "HandConfig",
    "HandLinksConfig",
    "HandModelConfig",
    "HandSerialConfig",
    "HandSimConfig",
    "ParallelJawConfig",
    "PlannerConfig",
    "SceneConfig",
    "VisionConfig",
    "config_from_mapping",
    "load_config",
    "render_toml",
]
