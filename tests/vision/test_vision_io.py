"""Reading every format, depth and alpha layout; clear errors; downscaling huge frames."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from graspd.calibration import Calibration
from graspd.config import VisionConfig
from graspd.errors import InputError
from graspd.samples.shapes import disk
from graspd.vision.contours import find_objects
from graspd.vision.io import read_image, to_grey
from graspd.vision.render import render_polygons

OBJ, BG = 40, 200


@pytest.fixture(scope="module")
def grey() -> np.ndarray:
    cal = Calibration.from_scale(0.5)
    return render_polygons([[disk(40.0) + np.array([80.0, 60.0])]], cal, 320, 240,
                           object_grey=OBJ, background_grey=BG)


def _variant(grey: np.ndarray, kind: str) -> np.ndarray:
    g8 = grey
    bgr = cv2.cvtColor(g8, cv2.COLOR_GRAY2BGR)
    opaque = np.full_like(g8, 255)
    return {
        "grey8": g8,
        "bgr8": bgr,
        "bgra8": np.dstack([bgr, opaque]),
        "grey16": g8.astype(np.uint16) * 257,
        "bgr16": bgr.astype(np.uint16) * 257,
        "bgra16": np.dstack([bgr, opaque]).astype(np.uint16) * 257,
    }[kind]


CASES = [(ext, kind) for ext in ("png", "tiff") for kind in
         ("grey8", "bgr8", "bgra8", "grey16", "bgr16", "bgra16")]
CASES += [("bmp", "grey8"), ("bmp", "bgr8"), ("bmp", "bgra8"), ("jpg", "grey8"), ("jpg", "bgr8")]


@pytest.mark.parametrize(("ext", "kind"), CASES)
def test_every_format_and_depth_reads_as_the_same_grey(tmp_path: Path, grey: np.ndarray,
                                                       ext: str, kind: str) -> None:
    path = tmp_path / f"img.{ext}"
    assert cv2.imwrite(str(path), _variant(grey, kind))
    img = read_image(path)
    assert img.grey.dtype == np.uint8 and img.grey.shape == grey.shape
    assert img.notes == () and img.scale == (1.0, 1.0) and img.path == str(path)
    tol = 8 if ext == "jpg" else 1
    assert np.abs(img.grey.astype(int) - grey.astype(int)).max() <= (40 if ext == "jpg" else tol)
    assert abs(int(img.grey[120, 160]) - OBJ) <= tol and abs(int(img.grey[3, 3]) - BG) <= tol


def test_transparent_background_becomes_background(tmp_path: Path, grey: np.ndarray) -> None:
    # A cut-out: the object opaque, the rest transparent with black colour underneath.
    alpha = np.where(grey < 120, 255, 0).astype(np.uint8)
    bgra = np.dstack([np.where(alpha > 0, grey, 0)] * 3 + [alpha])
    path = tmp_path / "cutout.png"
    cv2.imwrite(str(path), bgra)
    g = read_image(path).grey
    assert g[3, 3] == 255  # white: contrasts with the dark opaque object
    assert g[120, 160] == OBJ
    cal = Calibration.from_scale(0.5)
    assert len(find_objects(g, VisionConfig(), cal).objects) == 1


def test_transparent_hole_takes_the_scene_background(grey: np.ndarray) -> None:
    # Opaque scene whose object has a transparent patch: the patch shows the background grey.
    alpha = np.full(grey.shape, 255, np.uint8)
    alpha[110:130, 150:170] = 0
    g = to_grey(np.dstack([grey, alpha]))  # grey + alpha, two channels
    assert g[120, 160] == BG and g[3, 3] == BG and g[100, 160] == OBJ


def test_float_images_are_taken_as_unit_range(grey: np.ndarray) -> None:
    g = to_grey(grey.astype(np.float32) / 255.0)
    assert np.array_equal(g, grey)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_image(tmp_path / "nope.png")


def test_text_file_is_not_an_image(tmp_path: Path) -> None:
    path = tmp_path / "notes.png"
    path.write_text("this is not a picture\n")
    with pytest.raises(InputError, match="not a readable image"):
        read_image(path)


def test_zero_size(tmp_path: Path) -> None:
    path = tmp_path / "zero.png"  # "empty" must come from the message, not the name
    path.write_bytes(b"")
    with pytest.raises(InputError, match="empty"):
        read_image(path)
    with pytest.raises(InputError, match="empty"):
        to_grey(np.zeros((0, 640), np.uint8))
    with pytest.raises(InputError, match="is a directory"):
        read_image(tmp_path)


def test_error_messages_are_one_line(tmp_path: Path) -> None:
    path = tmp_path / "x.jpg"
    path.write_bytes(b"\xff\xd8garbage")
    with pytest.raises(InputError) as err:
        read_image(path)
    assert "\n" not in str(err.value)


def test_huge_image_is_downscaled_and_calibration_follows(tmp_path: Path) -> None:
    cal = Calibration.from_scale(0.25)
    big = render_polygons([[disk(40.0) + np.array([80.0, 60.0])]], cal, 640, 480)
    path = tmp_path / "big.png"
    cv2.imwrite(str(path), big)
    img = read_image(path, max_image_px=320)
    assert img.grey.shape == (240, 320) and img.original_size == (640, 480)
    assert img.scale == (0.5, 0.5)
    assert len(img.notes) == 1 and "downscaled 640x480 to 320x240" in img.notes[0]
    small_cal = img.calibration_for(cal)
    assert small_cal.mm_per_px == pytest.approx(0.5)
    # The same table point seen in both frames.
    p_big = np.array([[100.0, 60.0]])
    assert np.allclose(small_cal.px_to_mm(p_big * 0.5), cal.px_to_mm(p_big))
    found = find_objects(img.grey, VisionConfig(), small_cal).objects
    assert len(found) == 1
    assert found[0].area_mm2 == pytest.approx(np.pi * 40.0**2, rel=5e-3)
    assert found[0].centroid_mm == pytest.approx((80.0, 60.0), abs=0.1)
