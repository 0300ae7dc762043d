"""What the empty table looks like at every pixel: estimated from the frame, or a stored model.

* From the frame itself (no model stored): each channel of the table is a low-order polynomial
  surface in the image (``vision.background_degree``; the slow illumination gradient), fitted to
  the table pixels the workspace detection found on the small copy, then refitted three times
  to the samples within 3 robust sigmas of the fit, so objects and shadows that the detection
  took for table do not pull it.
* An empty-table reference (``graspd calibrate --background FRAME...``): the per-pixel mean of
  a few frames and the per-pixel spread of their CIELAB distance from it, which also covers a
  patterned table. It is read once per file (cached on path, size and modification time) and a
  frame is compared with it after a global exposure gain is divided out (auto exposure drifts).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.errors import InputError
from graspd.vision import polysurface
from graspd.vision.colour import delta_e, lab, lab8

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
MODEL_VERSION = 1
MIN_SPREAD_DE = 0.5  # per-pixel spread floor of a reference model, delta E
SPREAD_BLUR_PX = 2.0
MAX_SAMPLES = 800  # table samples the frame estimate is fitted to


@dataclass(frozen=True)
class Background:
    """The table's expected pixel values, their CIELAB, and (reference only) their spread."""

    mean: F32  # (H, W) grey or (H, W, 3) BGR, frame units
    spread_de: F32 | None  # (H, W) per-pixel delta E spread of a reference; None: estimated
    source: str  # "frame" or "reference"

    @cached_property
    def lab(self) -> F32:
        """colour.lab of the mean, computed once per model (and only when asked)."""
        return lab(self.mean)

    @cached_property
    def lab8(self) -> NDArray[np.uint8]:
        """colour.lab8 of the mean, computed once per model (and only when asked)."""
        return lab8(self.mean)

    def grey(self) -> Background:
        """The model of a colour table seen in grey (OpenCV's luma), made once."""
        if self.mean.ndim == 2:
            return self
        if "_grey" not in self.__dict__:
            mean = np.asarray(cv2.cvtColor(self.mean, cv2.COLOR_BGR2GRAY), np.float32)
            self.__dict__["_grey"] = Background(mean, self.spread_de, self.source)
        grey: Background = self.__dict__["_grey"]
        return grey

    def reduced(self, width: int, height: int) -> Background:
        """The model at a smaller size (detection runs at half size), made once per size."""
        if self.mean.shape[1::-1] == (width, height):
            return self
        cache = self.__dict__.setdefault("_reduced", {})
        if (width, height) not in cache:
            size = (width, height)
            mean = cv2.resize(self.mean, size, interpolation=cv2.INTER_AREA)
            spread = (None if self.spread_de is None else np.asarray(
                cv2.resize(self.spread_de, size, interpolation=cv2.INTER_AREA), np.float32))
            cache[(width, height)] = Background(np.asarray(mean, np.float32), spread,
                                                self.source)
        return cache[(width, height)]


def median(values: NDArray[Any]) -> float:
    """``float(np.median(values))`` of a 1-d array without NaNs, without np.median's checks
    and dispatch (a few of these run per frame on a few hundred values): the same partition,
    and the mean of the middle one or two as numpy's reduction adds them (from 0, in the
    values' float type, or float64 for integers), divided by their count."""
    n = values.size
    if n == 0:
        return float("nan")
    k = n // 2
    if values.dtype.kind == "f" and values.dtype.itemsize < 4:
        return float(np.median(values))  # float16: numpy accumulates in float32
    kind = values.dtype.type if values.dtype.kind == "f" else np.float64
    if n % 2:
        return float(kind(0.0) + kind(np.partition(values, k)[k]))
    part = np.partition(values, (k - 1, k))
    return float((kind(0.0) + kind(part[k - 1]) + kind(part[k])) / 2)


@lru_cache(maxsize=8)
def _bases(sh: int, sw: int, degree: int) -> tuple[int, F64, F64]:
    """For a small copy's size: the sample step, the design matrix of the thinned grid
    (samples, terms) and the full grid's (pixels, terms); made once per size."""
    step = max(1, int(np.ceil(np.sqrt(sh * sw / MAX_SAMPLES))))  # evenly thinned: it is smooth
    terms = polysurface.powers(degree)
    ys, xs = np.mgrid[0:sh:step, 0:sw:step]
    fy, fx = np.mgrid[0:sh, 0:sw]
    return (step, polysurface.design(xs, ys, sw, sh, terms),
            polysurface.design(fx, fy, sw, sh, terms))


def estimate(small: NDArray[Any], table_small: NDArray[np.uint8] | None, degree: int) -> F32:
    """The table surface on the small copy's grid from its table pixels (module docstring);
    :func:`surface` brings it to any size."""
    sh, sw = small.shape[:2]
    step, design, full = _bases(sh, sw, degree)
    values = small[::step, ::step].reshape(len(design), -1).astype(np.float64)
    if table_small is not None:
        keep = table_small[::step, ::step].ravel() > 0
        if keep.sum() >= 16:
            values, design = values[keep], design[keep]
    inliers = np.ones(len(values), bool)
    coef = np.zeros((design.shape[1], values.shape[1]))
    for _ in range(3):
        if inliers.sum() < 2 * design.shape[1]:
            break
        d_in = design[inliers]
        coef = polysurface.lstsq(d_in, values[inliers])
        res = np.sqrt(((values - design @ coef) ** 2).sum(axis=1))
        med = median(res[inliers])
        inliers = res < max(3.0 * 1.4826 * med, 1.5)
    grid = np.clip(full @ coef, 0.0, 255.0).reshape(sh, sw, -1)
    return np.asarray(grid[:, :, 0] if grid.shape[2] == 1 else grid, np.float32)


def surface(grid: F32, width: int, height: int) -> F32:
    """A surface on a coarser grid interpolated to ``width`` x ``height`` (a low-order surface
    is linear enough over one grid cell)."""
    if grid.shape[1::-1] == (width, height):
        return grid
    return np.asarray(cv2.resize(grid, (width, height), interpolation=cv2.INTER_LINEAR),
                      np.float32)


def from_frame(grid: F32, width: int, height: int) -> Background:
    """The frame estimate at ``width`` x ``height`` from its small grid; its 8-bit Lab is
    converted on the grid and interpolated (the surface is smooth), which is far cheaper."""
    model = Background(surface(grid, width, height), None, "frame")
    small = lab8(grid)
    model.__dict__["lab8"] = (small if small.shape[1::-1] == (width, height) else np.asarray(
        cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR), np.uint8))
    return model


def build_reference(frames: Sequence[NDArray[Any]]) -> Background:
    """An empty-table model from frames of the same size: per-pixel mean and delta E spread."""
    if not frames:
        raise InputError("background: no frames given")
    shape = frames[0].shape
    for f in frames:
        if f.shape != shape:
            raise InputError(f"background: frames differ in size ({f.shape[1]}x{f.shape[0]} "
                             f"vs {shape[1]}x{shape[0]})")
    stack = np.stack([np.asarray(f, np.float32) for f in frames])
    mean = np.asarray(stack.mean(axis=0), np.float32)
    mean_lab = lab(mean)
    if len(frames) > 1:
        de = np.stack([delta_e(lab(f), mean_lab) for f in frames])
        spread = np.sqrt((de**2).sum(axis=0) / (len(frames) - 1)).astype(np.float32)
        spread = cv2.GaussianBlur(spread, (0, 0), SPREAD_BLUR_PX)
    else:
        spread = np.zeros(shape[:2], np.float32)
    spread = np.maximum(spread, np.float32(MIN_SPREAD_DE))
    model = Background(mean, np.asarray(spread, np.float32), "reference")
    model.__dict__["lab"] = mean_lab  # already computed
    return model


def save_reference(path: str | Path, model: Background, frames: int) -> None:
    """Write a reference model as a compressed ``.npz``."""
    assert model.spread_de is not None
    try:
        with open(path, "wb") as f:
            np.savez_compressed(f, version=np.int64(MODEL_VERSION), frames=np.int64(frames),
                                mean=model.mean.astype(np.float32),
                                spread_de=model.spread_de.astype(np.float32))
    except OSError as err:
        raise InputError(f"background: cannot write {path}: {err.strerror or err}") from None


def load_reference(path: str | Path) -> Background:
    """The reference model in ``path``, read once per version of the file."""
    p = Path(path).expanduser()
    try:
        st = os.stat(p)
    except OSError as err:
        raise InputError(f"background: cannot read model {p}: {err.strerror or err}") from None
    return _load(str(p), st.st_size, st.st_mtime_ns)


@lru_cache(maxsize=4)
def _load(path: str, size: int, mtime_ns: int) -> Background:
    try:
        with np.load(path) as data:
            version = int(data["version"])
            mean = np.asarray(data["mean"], np.float32)
            spread = np.asarray(data["spread_de"], np.float32)
    except (OSError, KeyError, ValueError) as err:
        raise InputError(f"background: {path} is not a background model ({err})") from None
    if version != MODEL_VERSION or mean.shape[:2] != spread.shape or mean.ndim not in (2, 3):
        raise InputError(f"background: {path} is not a version {MODEL_VERSION} model")
    return Background(mean, spread, "reference")


def with_gain(model: Background, gain: float) -> Background:
    """The model under an exposure ``gain`` (all channels scaled alike)."""
    if abs(gain - 1.0) < 0.004:
        return model
    mean = np.asarray(np.clip(model.mean * np.float32(gain), 0.0, 255.0), np.float32)
    return Background(mean, model.spread_de, model.source)


def exposure_gain(frame: NDArray[Any], model: Background,
                  mask: NDArray[np.uint8] | None) -> float:
    """Robust global gain of ``frame`` over the model: the median ratio of table pixels
    (every fourth row and column; the objects, a minority, do not move a median)."""
    f = np.asarray(frame[::4, ::4], np.float32).reshape(-1)
    m = model.mean[::4, ::4].reshape(-1)
    ok = m > 8.0
    if mask is not None:
        ok &= np.repeat(mask[::4, ::4].reshape(-1) > 0, f.size // mask[::4, ::4].size)
    if ok.sum() < 16:
        return 1.0
    return median(f[ok] / m[ok])
