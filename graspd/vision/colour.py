"""CIELAB for segmentation: lightness and chromaticity of grey or BGR frames, delta E.

Frames are uint8, grey (H, W) or BGR (H, W, 3) as OpenCV decodes them; a model of the table
is float32 in the same units. Colour goes through OpenCV's 8-bit Lab (L* scaled by 255/100,
a* and b* offset by 128), grey through the exact sRGB L* curve of its 256 levels, so both give
delta E 1976 in L* units. ``chroma`` is (a*, b*) / (L* + 16): in the cube-root range of CIELAB
a shadow that scales the light by k scales L* + 16, a* and b* alike by k^(1/3), so a shadow keeps
the chromaticity of the table it falls on while an object of another colour does not.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]


def _grey_lightness() -> F32:
    v = np.arange(256, dtype=np.float64) / 255.0
    lin = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    f = np.where(lin > (6 / 29) ** 3, np.cbrt(lin), lin / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.asarray(116.0 * f - 16.0, dtype=np.float32)


GREY_L = _grey_lightness()  # L* of each grey level (sRGB)
GREY_L8 = np.asarray(np.rint(GREY_L * 2.55), np.uint8)  # the same scaled like OpenCV's 8-bit L
L8_PER_L = 2.55


def as_uint8(image: NDArray[Any]) -> NDArray[np.uint8]:
    """A float frame or model rounded and saturated to uint8."""
    if image.dtype == np.uint8:
        return np.asarray(image)
    return np.asarray(cv2.convertScaleAbs(np.asarray(image, np.float32)), np.uint8)


def lab(image: NDArray[Any]) -> F32:
    """CIELAB of a grey or BGR frame (floats are rounded first): (H, W) L* for grey, since a*
    and b* are zero, (H, W, 3) float32 L*, a*, b* for colour."""
    u8 = as_uint8(image)
    if u8.ndim == 2:
        return np.asarray(cv2.LUT(u8, GREY_L).reshape(u8.shape), np.float32)
    lab8 = cv2.cvtColor(u8, cv2.COLOR_BGR2LAB).astype(np.float32)
    lab8[:, :, 0] *= np.float32(100.0 / 255.0)
    lab8[:, :, 1:] -= np.float32(128.0)
    return np.asarray(lab8)


def lightness(lab_image: F32) -> F32:
    """The L* plane of what :func:`lab` returned."""
    return lab_image if lab_image.ndim == 2 else np.asarray(lab_image[:, :, 0])


def delta_e(a: F32, b: F32) -> F32:
    """Per-pixel CIELAB distance (delta E 1976) of two images that :func:`lab` returned."""
    d = cv2.absdiff(a, b)
    if d.ndim == 2:
        return np.asarray(d)
    return np.asarray(cv2.sqrt(cv2.transform(d * d, np.ones((1, 3), np.float32))), np.float32)


def chroma(lab_image: F32) -> F32:
    """(H, W, 2) shadow-invariant chromaticity (a*, b*) / (L* + 16)."""
    return np.asarray(lab_image[:, :, 1:] / (lab_image[:, :, :1] + np.float32(16.0)), np.float32)


def is_grey(image: NDArray[Any]) -> bool:
    """Whether a frame carries no colour: one channel, or three equal ones."""
    if image.ndim == 2:
        return True
    sparse = image[::7, ::7]  # a colour frame usually shows it here already: no full pass
    if not (np.array_equal(sparse[:, :, 0], sparse[:, :, 1])
            and np.array_equal(sparse[:, :, 1], sparse[:, :, 2])):
        return False
    return bool(np.array_equal(image[:, :, 0], image[:, :, 1])
                and np.array_equal(image[:, :, 1], image[:, :, 2]))


def lab8(image: NDArray[Any]) -> NDArray[np.uint8]:
    """OpenCV's 8-bit CIELAB (L* x 2.55, a* + 128, b* + 128) of a BGR frame (floats rounded),
    or the 8-bit L* of a grey one: the cheap form segmentation compares."""
    u8 = as_uint8(image)
    if u8.ndim == 2:
        return np.asarray(cv2.LUT(u8, GREY_L8), np.uint8)
    return np.asarray(cv2.cvtColor(u8, cv2.COLOR_BGR2LAB), np.uint8)


_DE8_WEIGHTS = np.array([[1.0 / L8_PER_L**2, 1.0, 1.0]], np.float32)


def delta_e8(a: NDArray[np.uint8], b: NDArray[np.uint8]) -> NDArray[np.uint8] | F32:
    """Delta E 1976 (L* units, float32) of two :func:`lab8` images; for grey ones |dL*| x 2.55
    as uint8 (whole numbers: a float copy would only cost a pass over the frame)."""
    d = cv2.absdiff(a, b)
    if d.ndim == 2:
        return np.asarray(d, np.uint8)
    f = d.astype(np.float32)
    return np.asarray(cv2.sqrt(cv2.transform(f * f, _DE8_WEIGHTS)), np.float32)


def chroma8(lab8_image: NDArray[np.uint8]) -> F32:
    """:func:`chroma` of an 8-bit Lab image."""
    f = lab8_image.astype(np.float32)
    denom = f[:, :, :1] / np.float32(L8_PER_L) + np.float32(16.0)
    return np.asarray((f[:, :, 1:] - np.float32(128.0)) / denom, np.float32)
