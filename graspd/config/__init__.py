"""Configuration: typed sections (:mod:`.sections`), the strict schema (:mod:`.schema`) and the
loader (:mod:`.loader`). Import what you need from here."""

from graspd.config.loader import config_from_mapping, load_config, render_toml
from graspd.config.sections import (
    ArmConfig,
    BarrettConfig,
    CalibrationConfig,
    CameraConfig,
    Config,
    DaemonConfig,
    ExecutorConfig,
    HandConfig,
    HandModelConfig,
    ParallelJawConfig,
    PlannerConfig,
    SceneConfig,
    VisionConfig,
)

__all__ = [
    "ArmConfig", "BarrettConfig", "CalibrationConfig", "CameraConfig", "Config", "DaemonConfig",
    "ExecutorConfig", "HandConfig", "HandModelConfig", "ParallelJawConfig", "PlannerConfig",
    "SceneConfig", "VisionConfig", "config_from_mapping", "load_config", "render_toml",
]
