"""What the compiled-kernel tests share: configurations with a kernels choice, a bundled
sample with its calibration, and a spy on a kernel function."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from graspd.config import Config
from graspd.planner import kernels
from graspd.samples import load_sample


def with_kernels(cfg: Config, choice: str) -> Config:
    """``cfg`` with ``planner.kernels = choice``."""
    return dataclasses.replace(cfg, planner=dataclasses.replace(cfg.planner, kernels=choice))


def sample_config(name: str, cfg: Config) -> tuple[np.ndarray, Config]:
    """A bundled sample's image and ``cfg`` with the sample's calibration."""
    image, mm_per_px = load_sample(name)
    cal = dataclasses.replace(cfg.calibration, mm_per_px=mm_per_px, homography=[])
    return image, dataclasses.replace(cfg, calibration=cal)


def spy_on(monkeypatch: pytest.MonkeyPatch, module: ModuleType, name: str, calls: list[Any],
           note: Callable[[tuple[Any, ...]], Any] = lambda args: len(args[0])) -> None:
    """Wrap ``module.name`` so that each call appends ``note(args)`` to ``calls``. The
    kernels are loaded first: their warm-up calls each kernel, and is not a call to count."""
    kernels.load()
    real: Callable[..., Any] = getattr(module, name)

    def spy(*args: Any) -> Any:
        calls.append(note(args))
        return real(*args)

    monkeypatch.setattr(module, name, spy)
