"""Rendered table scenes with exact truth: light, dark and coloured objects on a textured grey
surface under an illumination gradient, cast shadows, a lightbox in its dark frame, objects
2 px apart, and change detection against an empty-table model.

Every scene is made here from exact polygons (graspd.vision.render.coverage gives each pixel's
exact covered fraction); the truth is the polygons' own shoelace area and centroid, computed in
this file. A found object must match a true one (centroid within 1 px, area within 5 %) and no
object may be left over (a phantom).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.config import VisionConfig
from graspd.samples.shapes import disk, ellipse, rectangle, regular_polygon
from graspd.vision.background import build_reference, load_reference, save_reference
from graspd.vision.contours import VisionResult, find_objects
from graspd.vision.render import coverage

MM_PER_PX = 0.5
CAL = Calibration.from_scale(MM_PER_PX)
W, H = 640, 480
Array = NDArray[np.float64]


def _truth(ring_mm: Array) -> tuple[float, Array]:
    """Shoelace area (mm²) and centroid (mm) of one simple polygon."""
    x, y = ring_mm[:, 0], ring_mm[:, 1]
    xj, yj = np.roll(x, -1), np.roll(y, -1)
    cr = x * yj - xj * y
    a = cr.sum() / 2.0
    return abs(a), np.array([((x + xj) * cr).sum(), ((y + yj) * cr).sum()]) / (6.0 * a)


def _cov(ring_mm: Array) -> Array:
    return coverage([[CAL.mm_to_px(ring_mm)]], W, H)


def _surface(grey: float, tint: Sequence[float] = (0.0, 0.0, 0.0), texture: float = 5.0,
             gradient: float = 0.4, seed: int = 1) -> tuple[Array, Array]:
    """A BGR table (float) with fine texture, and the illumination over the image."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.normal(0.0, 1.0, (H, W)), (0, 0), 1.5)
    tex *= texture / tex.std()
    base = np.dstack([grey + tint[c] + tex for c in range(3)])
    x = (np.arange(W) + 0.5) / W - 0.5
    y = (np.arange(H) + 0.5) / H - 0.5
    light = (1.0 + gradient * x)[None, :] * (1.0 + 0.25 * gradient * y)[:, None]
    return base, light


def _compose(base: Array, light: Array, objects: Sequence[tuple[Array, Sequence[float]]],
             shadows: Sequence[tuple[Array, float, float]] = (), noise: float = 2.0,
             seed: int = 2) -> NDArray[np.uint8]:
    """Objects (ring in mm, BGR colour) over the lit table; shadows (ring in mm, depth, soft
    sigma in px) darken only the table."""
    table = base.copy()
    for ring_mm, depth, sigma_px in shadows:
        soft = cv2.GaussianBlur(_cov(ring_mm), (0, 0), sigma_px)
        table *= (1.0 - depth * soft)[:, :, None]
    img = table
    for ring_mm, colour in objects:
        c = _cov(ring_mm)[:, :, None]
        img = img * (1.0 - c) + np.asarray(colour, float)[None, None, :] * c
    img = img * light[:, :, None]
    img = img + np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return np.asarray(np.clip(np.rint(img), 0, 255).astype(np.uint8))


def _score(res: VisionResult, rings: Sequence[Array]) -> dict[str, float]:
    """Match found objects to the true ones; fail on a miss, a phantom or a bad measure."""
    truth = [_truth(r) for r in rings]
    found = [o for o in res.objects if not o.touches_border]
    used: set[int] = set()
    worst_area, worst_px = 0.0, 0.0
    for area, centroid in truth:
        c_px = CAL.mm_to_px(centroid.reshape(1, 2))[0]
        d = [float(np.hypot(*(np.array(o.centroid_px) - c_px))) for o in found]
        k = int(np.argmin(d)) if d else -1
        assert k >= 0 and d[k] < 1.0, f"object at {c_px.round(1)} px not found ({d})"
        assert k not in used
        used.add(k)
        err = abs(found[k].area_mm2 - area) / area
        assert err < 0.05, f"object at {c_px.round(1)} px: area off by {100 * err:.1f} %"
        worst_area, worst_px = max(worst_area, err), max(worst_px, d[k])
    phantoms = [o for i, o in enumerate(found) if i not in used]
    assert not phantoms, f"phantoms at {[o.centroid_px for o in phantoms]}"
    stats = {"found": len(used), "present": len(truth), "phantoms": len(phantoms),
             "area_err_pct": 100 * worst_area, "centroid_px": worst_px}
    print(stats)
    return stats


def _at(ring: Array, x_mm: float, y_mm: float) -> Array:
    return np.asarray(ring, float) + np.array([x_mm, y_mm])


MIXED = [
    (_at(disk(22.0), 60.0, 60.0), (245.0, 245.0, 245.0)),  # white
    (_at(rectangle(50.0, 30.0), 170.0, 55.0), (25.0, 25.0, 25.0)),  # black
    (_at(regular_polygon(6, 24.0), 260.0, 70.0), (40.0, 40.0, 200.0)),  # red
    (_at(ellipse(30.0, 16.0, 30.0), 80.0, 170.0), (190.0, 120.0, 30.0)),  # blue
    (_at(regular_polygon(3, 26.0, 90.0), 190.0, 170.0), (60.0, 170.0, 60.0)),  # green
    (_at(rectangle(36.0, 36.0), 275.0, 180.0), (150.0, 150.0, 150.0)),  # lighter grey
]


def test_light_dark_and_coloured_objects_on_a_textured_lit_table() -> None:
    base, light = _surface(120.0, tint=(-6.0, 0.0, 8.0))  # warm mid-grey wood
    img = _compose(base, light, MIXED)
    res = find_objects(img, VisionConfig(), CAL)
    _score(res, [r for r, _ in MIXED])
    assert res.polarity == "mixed"
    # The grey method keeps one polarity and misses the other half.
    grey = find_objects(img, VisionConfig(segmentation="grey"), CAL)
    assert len([o for o in grey.objects if not o.touches_border]) < len(MIXED)


def test_cast_shadows_are_neither_objects_nor_parts_of_them() -> None:
    base, light = _surface(140.0, gradient=0.2)
    red = _at(rectangle(40.0, 28.0), 110.0, 110.0)
    white = _at(disk(18.0), 230.0, 150.0)
    shadows = [(_at(rectangle(40.0, 28.0), 122.0, 120.0), 0.45, 4.0),
               (_at(disk(18.0), 241.0, 160.0), 0.5, 5.0),
               (_at(ellipse(40.0, 20.0), 90.0, 200.0), 0.4, 4.0)]  # an object's off-view
    img = _compose(base, light, [(red, (40.0, 40.0, 170.0)), (white, (235.0, 235.0, 235.0))],
                   shadows)
    _score(find_objects(img, VisionConfig(), CAL), [red, white])
    # Grey frames too, by the soft edge alone. (The red box would be as grey as its shadow
    # here: in grey the two are one region, so the grey scene has a black box instead.)
    img = _compose(base, light, [(red, (25.0, 25.0, 25.0)), (white, (235.0, 235.0, 235.0))],
                   shadows)
    _score(find_objects(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), VisionConfig(), CAL),
           [red, white])


def test_a_mid_grey_object_with_sharp_edges_is_not_taken_for_a_shadow() -> None:
    base, light = _surface(160.0, texture=2.0, gradient=0.1)
    grey_box = _at(rectangle(50.0, 40.0), 160.0, 120.0)
    img = _compose(base, light, [(grey_box, (105.0, 105.0, 105.0))])  # 0.65 of the table
    _score(find_objects(img, VisionConfig(), CAL), [grey_box])


def test_lightbox_in_its_dark_frame_plans_only_on_the_panel() -> None:
    base, light = _surface(95.0, texture=6.0, gradient=0.1)  # the room
    panel = _at(rectangle(220.0, 160.0), 160.0, 120.0)
    frame = _at(rectangle(250.0, 190.0), 160.0, 120.0)
    parts = [_at(disk(15.0), 100.0, 90.0), _at(rectangle(40.0, 20.0), 200.0, 150.0),
             _at(regular_polygon(5, 18.0), 210.0, 80.0)]
    img = _compose(base, light, [(frame, (28.0, 28.0, 28.0)), (panel, (238.0, 238.0, 238.0)),
                                 *[(p, (50.0, 50.0, 50.0)) for p in parts]])
    _score(find_objects(img, VisionConfig(), CAL), parts)
    # Without the workspace the frame (cut by nothing) or the panel becomes an object.
    off = find_objects(img, VisionConfig(workspace="off"), CAL)
    assert len(off.objects) != len(parts) or any(o.area_mm2 > 20000 for o in off.objects)


def test_two_saturated_objects_two_pixels_apart_stay_two() -> None:
    base, light = _surface(235.0, texture=1.5, gradient=0.05)  # white
    gap_mm = 2 * MM_PER_PX
    a = _at(rectangle(60.0, 40.0), 130.0, 120.0)
    b = _at(rectangle(60.0, 40.0), 130.0 + 60.0 + gap_mm, 120.0)
    c = _at(disk(20.0), 150.0, 170.0 + gap_mm)  # below a, 2 px from its bottom edge
    img = _compose(base, light, [(a, (30.0, 30.0, 210.0)), (b, (30.0, 200.0, 230.0)),
                                 (c, (200.0, 60.0, 40.0))])
    stats = _score(find_objects(img, VisionConfig(), CAL), [a, b, c])
    assert stats["found"] == 3


def test_configured_workspace_polygon_overrides_the_detection() -> None:
    base, light = _surface(120.0, gradient=0.2)
    inside = _at(disk(15.0), 80.0, 80.0)
    outside = _at(disk(15.0), 250.0, 180.0)
    img = _compose(base, light, [(inside, (30.0, 30.0, 30.0)), (outside, (30.0, 30.0, 30.0))])
    poly_mm = [[20.0, 20.0], [160.0, 20.0], [160.0, 140.0], [20.0, 140.0]]
    for vcfg in (VisionConfig(workspace_mm=poly_mm),
                 VisionConfig(workspace_px=[[x / MM_PER_PX, y / MM_PER_PX] for x, y in poly_mm])):
        _score(find_objects(img, vcfg, CAL), [inside])


def test_change_detection_against_an_empty_table_model(tmp_path: Path) -> None:
    # A strongly patterned table (stripes and blotches): no smooth surface describes it.
    yy, xx = np.mgrid[0:H, 0:W]
    pattern = 40.0 * (((xx // 24) + (yy // 24)) % 2) + 15.0 * np.sin(xx / 7.0)
    base = np.dstack([110.0 + pattern, 120.0 + pattern, 125.0 + 0.5 * pattern])
    light = np.ones((H, W))
    empties = [_compose(base, light, [], noise=2.0, seed=10 + k) for k in range(4)]
    path = tmp_path / "table.npz"
    save_reference(path, build_reference(empties), len(empties))
    objs = [(_at(disk(20.0), 90.0, 90.0), (200.0, 200.0, 200.0)),
            (_at(rectangle(40.0, 30.0), 220.0, 150.0), (60.0, 50.0, 40.0))]
    # Exposure drifted by 4 % since the model was taken; fresh noise.
    img = _compose(base * 1.04, light, objs, noise=2.0, seed=99)
    vcfg = VisionConfig(background_model=str(path))
    res = find_objects(img, vcfg, CAL)
    _score(res, [r for r, _ in objs])
    assert load_reference(path) is load_reference(path)  # read once
    empty = find_objects(_compose(base * 0.97, light, [], seed=7), vcfg, CAL)
    assert empty.objects == []
    # Grey frames (a grey camera, or sources for the grey method): a colour model is compared
    # in its grey.
    _score(find_objects(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), vcfg, CAL),
           [r for r, _ in objs])
    # A model of another size is said, not used.
    small = find_objects(img[:240, :320], vcfg, CAL)
    assert any("background model" in n for n in small.notes)


def test_blank_textured_table_has_no_objects() -> None:
    base, light = _surface(128.0, texture=6.0, gradient=0.4)
    res = find_objects(_compose(base, light, []), VisionConfig(), CAL)
    assert res.objects == [] and any("blank frame" in n for n in res.notes)


@pytest.mark.parametrize("bad", [[[0.0, 0.0], [1.0, 1.0]], [[0.0, 0.0, 1.0]] * 3])
def test_bad_workspace_polygon_is_a_config_error(bad: list[list[float]]) -> None:
    from graspd.config import load_config
    from graspd.errors import ConfigError

    with pytest.raises(ConfigError, match="workspace_px"):
        load_config(None, {"vision.workspace_px": bad})


def test_plan_cli_says_once_what_scale_it_assumed_and_sees_colour(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from graspd.cli.main import main

    base, light = _surface(128.0, texture=2.0, gradient=0.0)
    # Red of the table's own luminance: invisible in grey, plain in colour.
    green = (128.0 - 0.299 * 230.0 - 0.114 * 40.0) / 0.587  # BGR (40, g, 230): luma 128
    box = _at(rectangle(50.0, 40.0), 160.0, 120.0)
    img = _compose(base, light, [(box, (40.0, green, 230.0))])
    grey = find_objects(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), VisionConfig(), CAL)
    assert grey.objects == []
    path = tmp_path / "red.png"
    cv2.imwrite(str(path), img)
    assert main(["plan", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.count("note: calibration: none configured; assumed the default 0.5 mm") == 1
    assert "object 0: area 1999 mm2" in out or "object 0: area 2000 mm2" in out
    assert "object 1:" not in out
    assert main(["plan", str(path), "--mm-per-px", "0.5"]) == 0
    assert "calibration: none" not in capsys.readouterr().out
    cfg = tmp_path / "c.toml"
    cfg.write_text("[calibration]\nmm_per_px = 0.5\norigin_px = [1.0, 0.0]\n")
    assert main(["plan", str(path), "--config", str(cfg)]) == 0
    assert "calibration: none" not in capsys.readouterr().out


def test_calibrate_records_the_background_model_and_the_workspace(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from graspd.cli.main import main
    from graspd.config import load_config

    base, light = _surface(95.0, texture=6.0, gradient=0.1)
    panel = _at(rectangle(220.0, 160.0), 160.0, 120.0)
    frame = _at(rectangle(250.0, 190.0), 160.0, 120.0)
    layers = [(frame, (28.0, 28.0, 28.0)), (panel, (238.0, 238.0, 238.0))]
    empties = []
    for k in range(3):
        empties.append(str(tmp_path / f"empty{k}.png"))
        cv2.imwrite(empties[-1], _compose(base, light, layers, seed=20 + k))
    cfg = tmp_path / "graspd.toml"
    cfg.write_text("[vision]\n# tuned\nblur_px = 1.0\n")
    model = tmp_path / "table.npz"
    assert main(["calibrate", "--background", *empties, "--model", str(model),
                 "--config", str(cfg), "--write"]) == 0
    assert "background: 3 frame(s) 640x480" in capsys.readouterr().out
    assert load_config(cfg).vision.background_model == str(model)
    assert main(["calibrate", "--workspace", empties[0], "--config", str(cfg), "--write"]) == 0
    assert "workspace: " in capsys.readouterr().out
    vcfg = load_config(cfg).vision
    poly = np.asarray(vcfg.workspace_px)
    panel_px = CAL.mm_to_px(panel)
    # The recorded polygon is the panel, to about one small-copy pixel (4 px).
    assert poly.min(axis=0) == pytest.approx(panel_px.min(axis=0), abs=5.0)
    assert poly.max(axis=0) == pytest.approx(panel_px.max(axis=0), abs=5.0)
    assert "# tuned" in cfg.read_text()
    # With both recorded, the objects on the panel are found by change detection.
    parts = [_at(disk(15.0), 100.0, 90.0), _at(rectangle(40.0, 20.0), 200.0, 150.0)]
    img = _compose(base, light, [*layers, *[(p, (50.0, 50.0, 50.0)) for p in parts]], seed=5)
    _score(find_objects(img, vcfg, CAL), parts)
    assert main(["calibrate", "--background", empties[0]]) == 1
    assert "--model" in capsys.readouterr().err


def test_touching_objects_are_cut_at_their_seam_and_a_waist_is_only_noted() -> None:
    base, light = _surface(225.0, texture=1.5, gradient=0.05)
    # Two discs of different colours touching at one point, and two same-colour boxes
    # touching corner to corner with a one-pixel overlap: joined in the mask by a neck.
    a, b = _at(disk(20.0), 90.0, 100.0), _at(disk(14.0), 90.0 + 34.0, 100.0)
    c = _at(rectangle(36.0, 30.0), 220.0, 90.0)
    d = _at(rectangle(36.0, 30.0), 220.0 + 36.0 - MM_PER_PX, 90.0 + 30.0 - MM_PER_PX)
    img = _compose(base, light, [(a, (40.0, 40.0, 200.0)), (b, (190.0, 90.0, 30.0)),
                                 (c, (60.0, 60.0, 60.0)), (d, (150.0, 40.0, 150.0))])
    res = find_objects(img, VisionConfig(), CAL)
    _score(res, [a, b, c, d])
    # Without neck splitting the pairs come out as one object each.
    assert len(find_objects(img, VisionConfig(neck_ratio=0.0), CAL).objects) == 2
    # One object of one colour with a thin waist (a dumbbell): not cut, but said.
    bar = _at(rectangle(40.0, 5.0), 125.0, 200.0)
    img = _compose(base, light, [(_at(disk(18.0), 100.0, 200.0), (50.0, 50.0, 50.0)),
                                 (_at(disk(18.0), 150.0, 200.0), (50.0, 50.0, 50.0)),
                                 (bar, (50.0, 50.0, 50.0))])
    res = find_objects(img, VisionConfig(), CAL)
    assert len(res.objects) == 1
    assert any("may be two touching objects" in n for n in res.notes)
    # A waist only a few pixels wide: every pixel of a cut there is on the object's own edge,
    # whose gradient is no seam.
    for width_mm in (1.5, 2.5):
        bar = _at(rectangle(40.0, width_mm), 125.0, 200.0)
        img = _compose(base, light, [(_at(disk(18.0), 100.0, 200.0), (50.0, 50.0, 50.0)),
                                     (_at(disk(18.0), 150.0, 200.0), (50.0, 50.0, 50.0)),
                                     (bar, (50.0, 50.0, 50.0))])
        assert len(find_objects(img, VisionConfig(), CAL).objects) == 1, width_mm


def test_the_table_estimate_is_kept_for_a_fixed_camera_and_refitted_when_the_scene_changes(
        ) -> None:
    from graspd.vision.segment import _TABLES

    base, light = _surface(95.0, texture=6.0, gradient=0.1)
    panel = _at(rectangle(220.0, 160.0), 160.0, 120.0)
    frame = _at(rectangle(250.0, 190.0), 160.0, 120.0)
    parts = [_at(disk(15.0), 100.0, 90.0), _at(rectangle(40.0, 20.0), 200.0, 150.0)]
    box = [(frame, (28.0, 28.0, 28.0)), (panel, (238.0, 238.0, 238.0))]
    lightbox = _compose(base, light, [*box, *[(p, (50.0, 50.0, 50.0)) for p in parts]])
    _score(find_objects(lightbox, VisionConfig(), CAL), parts)
    hits = _TABLES.hits
    moved = [_at(disk(15.0), 120.0, 100.0), parts[1]]  # an object moved on the panel
    again = _compose(base, light, [*box, *[(p, (50.0, 50.0, 50.0)) for p in moved]], seed=3)
    _score(find_objects(again, VisionConfig(), CAL), moved)
    assert _TABLES.hits == hits + 1  # same table and surroundings: the estimate was kept
    # The same camera now sees a table filling the view, with an object where the lightbox's
    # frame was: the estimate is refitted, not reused.
    table, tlight = _surface(238.0, texture=2.0, gradient=0.1)
    outside = [_at(disk(12.0), 25.0, 25.0), _at(disk(15.0), 100.0, 90.0)]
    plain = _compose(table, tlight, [(p, (50.0, 50.0, 50.0)) for p in outside])
    _score(find_objects(plain, VisionConfig(), CAL), outside)
    assert _TABLES.hits == hits + 1


@pytest.mark.parametrize("grey", [True, False])
def test_a_kept_table_estimate_segments_as_the_fresh_one_did(grey: bool) -> None:
    """A fixed camera's later frames read the kept estimate's surface interpolated over the
    whole frame once, the first frame its windows interpolated alone: the same values, so
    the same frame gives the same mask and the same contour points."""
    from graspd.vision.segment import _TABLES

    base, light = _surface(120.0, texture=4.0, gradient=0.3, seed=7)
    img = _compose(base, light, MIXED, seed=8)
    if grey:
        img = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), np.uint8)
    hits = _TABLES.hits
    first = find_objects(img, VisionConfig(), CAL)
    assert _TABLES.hits == hits  # a new scene: a fresh estimate
    second = find_objects(img, VisionConfig(), CAL)
    assert _TABLES.hits == hits + 1  # the same one: kept
    assert first.mask is not None and second.mask is not None
    assert np.array_equal(first.mask, second.mask)
    assert len(first.objects) == len(second.objects) >= 4  # grey: some colours are lost
    for a, b in zip(first.objects, second.objects, strict=True):
        for ca, cb in zip(a.contours, b.contours, strict=True):
            assert np.array_equal(ca.points_px, cb.points_px)
