"""Lens calibration: a chessboard seen through a known camera with visible barrel distortion.

The views are made here: each board is rendered exactly (anti-aliased coverage) in the ideal
pinhole image of a known pose, then warped through the known distortion (every raw pixel takes
the ideal image at its undistorted position, cv2.undistortPoints of the known camera). The
truth is the known camera and, for the view on the table, the board corners' raw positions by
cv2.projectPoints. The fit must recover fx within 1 % and put those corners within 0.5 mm of
their board positions; the homography alone cannot (about 2.5 mm here).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers.vision_helpers import chessboard
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.cli.main import main
from graspd.config import load_config
from graspd.vision.calibrate import calibrate_board, calibrate_lens
from graspd.vision.lens import Lens, Undistorter
from graspd.vision.render import render_polygons

COLS, ROWS, SQUARE_MM = 9, 6, 25.0
W, H = 640, 480
K_TRUE = np.array([[620.0, 0.0, 322.0], [0.0, 618.0, 236.0], [0.0, 0.0, 1.0]])
D_TRUE = np.array([-0.30, 0.11, 0.0006, -0.0004, 0.0])
CENTRE_MM = np.array([175.0, 110.0])  # where the plate of the plan test lies on the table
PAD = 200  # the ideal image reaches this far beyond the raw frame (barrel: it reaches out)
CENTRE = np.array([COLS - 1, ROWS - 1]) * SQUARE_MM / 2
POSES = [  # (rotation vector, board-centre distance mm, centre offset mm); first: on the table
    ((0.0, 0.0, 0.03), 345.0, (0.0, 0.0)),
    ((0.45, 0.0, 0.0), 480.0, (10.0, -5.0)),
    ((-0.4, 0.15, 0.1), 470.0, (-15.0, 10.0)),
    ((0.1, 0.5, -0.05), 500.0, (5.0, 0.0)),
    ((0.0, -0.45, 0.2), 460.0, (0.0, 12.0)),
    ((0.3, 0.3, 0.0), 520.0, (-10.0, -10.0)),
]
Array = NDArray[np.float64]


def _pose(rvec: tuple[float, float, float], dist_mm: float, off: tuple[float, float]
          ) -> tuple[Array, Array]:
    """Rotation about the board's centre, the centre ``dist_mm`` in front of the camera."""
    R, _ = cv2.Rodrigues(np.array(rvec))
    t = np.array([off[0], off[1], dist_mm]) - R @ np.array([*CENTRE, 0.0])
    return np.array(rvec, float), t


def _corners_mm() -> Array:
    r, c = np.mgrid[0:ROWS, 0:COLS]
    return np.stack([c.ravel(), r.ravel()], axis=1).astype(float) * SQUARE_MM


@pytest.fixture(scope="module")
def distort_map() -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """For every raw pixel (OpenCV centres), its position in the padded ideal image."""
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 60, 1e-9)
    und = cv2.undistortPoints(pts, K_TRUE, D_TRUE, None, None, K_TRUE, crit).reshape(H, W, 2)
    return (und[:, :, 0] + PAD).astype(np.float32), (und[:, :, 1] + PAD).astype(np.float32)


def _view(pose: tuple[Array, Array], maps: tuple[NDArray[np.float32], NDArray[np.float32]],
          polygons: list[list[Array]] | None = None) -> NDArray[np.uint8]:
    """The raw frame of ``polygons`` (board mm; default: the board) seen in ``pose``."""
    rvec, t = pose
    R, _ = cv2.Rodrigues(rvec)
    M = K_TRUE @ np.column_stack([R[:, 0], R[:, 1], t])  # board mm -> ideal px (centres)
    M = np.array([[1.0, 0.0, PAD + 0.5], [0.0, 1.0, PAD + 0.5], [0.0, 0.0, 1.0]]) @ M
    Hm = np.linalg.inv(M)
    shapes = chessboard(COLS, ROWS, SQUARE_MM) if polygons is None else polygons
    ideal = render_polygons(shapes, Calibration(Hm / Hm[2, 2], 1.0),
                            W + 2 * PAD, H + 2 * PAD, object_grey=25, background_grey=225)
    raw = cv2.remap(ideal, maps[0], maps[1], cv2.INTER_LINEAR, borderValue=225)
    noise = np.random.default_rng(int(1000 * abs(rvec).sum())).normal(0, 1.0, raw.shape)
    return np.asarray(np.clip(np.rint(raw + noise), 0, 255), np.uint8)


@pytest.fixture(scope="module")
def views(distort_map: tuple[NDArray[np.float32], NDArray[np.float32]]
          ) -> list[NDArray[np.uint8]]:
    return [_view(_pose(*p), distort_map) for p in POSES]


def _true_table_px() -> Array:
    """Raw positions (graspd pixels) of the table view's corners, by cv2.projectPoints."""
    rvec, t = _pose(*POSES[0])
    obj = np.c_[_corners_mm(), np.zeros(COLS * ROWS)]
    px, _ = cv2.projectPoints(obj, rvec, t, K_TRUE, D_TRUE)
    return np.asarray(px.reshape(-1, 2) + 0.5)


def _error_mm(H: Array, lens: Lens | None, table_mm_of_first_corner: Array) -> Array:
    px = _true_table_px()
    if lens is not None:
        px = lens.undistort_points(px)
    mm = Calibration(H, 1.0).px_to_mm(px)
    # The fit's table frame has its origin at the corner nearest the image's top-left, x along
    # the board rows: for the table view (barely turned) that is board corner (0, 0).
    return np.asarray(np.hypot(*(mm - table_mm_of_first_corner - _corners_mm()).T))


def test_lens_fit_recovers_the_camera_and_puts_corners_within_half_a_mm(
        views: list[NDArray[np.uint8]]) -> None:
    fit = calibrate_lens(views, COLS, ROWS, SQUARE_MM, table_view=0)
    K = fit.lens.K
    print(f"lens: rms {fit.rms_px:.4f} px, per view {np.round(fit.view_rms_px, 4)}; "
          f"fx {K[0, 0]:.2f} fy {K[1, 1]:.2f} cx {K[0, 2]:.2f} cy {K[1, 2]:.2f}; "
          f"dist {np.round(fit.lens.dist, 4)}")
    assert K[0, 0] == pytest.approx(K_TRUE[0, 0], rel=0.01)
    assert K[1, 1] == pytest.approx(K_TRUE[1, 1], rel=0.01)
    assert fit.rms_px < 0.3
    err = _error_mm(fit.board.H, fit.lens, np.zeros(2))
    only = calibrate_board(views[0], COLS, ROWS, SQUARE_MM)
    err_h = _error_mm(only.H, None, np.zeros(2))
    print(f"table corners: lens + homography max {err.max():.3f} mm rms "
          f"{np.sqrt(np.mean(err**2)):.3f}; homography alone max {err_h.max():.3f} mm")
    assert err.max() < 0.5
    assert err_h.max() > 1.0  # the distortion is visible: a homography alone is not enough
    # The fit's own residual on the table view agrees.
    assert fit.board.max_mm < 0.5


def test_undistorted_frames_take_the_homography_and_the_table_is_built_once(
        views: list[NDArray[np.uint8]]) -> None:
    fit = calibrate_lens(views, COLS, ROWS, SQUARE_MM)
    und = Undistorter(fit.lens)
    frames = [und(views[0]) for _ in range(3)]
    assert und.tables_built == 1
    # On the undistorted frame a homography alone is now right to half a millimetre.
    again = calibrate_board(frames[-1], COLS, ROWS, SQUARE_MM)
    px = fit.lens.undistort_points(_true_table_px())
    mm = Calibration(again.H, 1.0).px_to_mm(px)
    assert np.hypot(*(mm - _corners_mm()).T).max() < 0.5
    # Points: distorting undoes undistorting.
    p = _true_table_px()
    assert np.abs(fit.lens.distort_points(fit.lens.undistort_points(p)) - p).max() < 1e-3


def test_calibrate_cli_json_out_and_write(tmp_path: Path, views: list[NDArray[np.uint8]],
                                          capsys: pytest.CaptureFixture[str]) -> None:
    files = []
    for i, v in enumerate(views):
        files.append(str(tmp_path / f"view{i}.png"))
        cv2.imwrite(files[-1], v)
    cfg = tmp_path / "graspd.toml"
    cfg.write_text("# site\n[calibration]\nmm_per_px = 0.4  # old\n")
    pic = tmp_path / "fit.png"
    argv = ["calibrate", *files, "--board", f"{COLS}x{ROWS}", "--square-mm", "25", "--json",
            "--out", str(pic), "--config", str(cfg), "--write"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"rms_px", "camera_matrix", "dist_coeffs", "homography", "views"}
    assert out["views"] == len(views) and out["table_view"] == 1
    assert np.asarray(out["camera_matrix"]).shape == (3, 3)
    assert out["camera_matrix"][2] == [0.0, 0.0, 1.0] and out["camera_matrix"][0][1] == 0.0
    assert np.asarray(out["homography"]).shape == (3, 3) and len(out["dist_coeffs"]) == 5
    drawn = cv2.imread(str(pic))
    assert drawn is not None and drawn.shape[0] == H and drawn.shape[1] >= W  # + legend
    assert not np.array_equal(drawn[:, :, 0], drawn[:, :, 2])  # coloured marks drawn
    text = cfg.read_text()
    assert text.startswith("# site\n[calibration]\n") and "camera_matrix" in text
    loaded = load_config(cfg).calibration
    lens = Lens.from_config(loaded)
    assert lens is not None and lens.size == (W, H)
    assert lens.K[0, 0] == pytest.approx(K_TRUE[0, 0], rel=0.01)
    err = _error_mm(np.asarray(loaded.homography), lens, np.zeros(2))
    assert err.max() < 0.5
    # One view: the homography-only fit of before, and the lens is cleared from the config.
    assert main(["calibrate", files[0], "--board", f"{COLS}x{ROWS}", "--square-mm", "25",
                 "--json", "--config", str(cfg), "--write"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert one["views"] == 1 and one["camera_matrix"] is None and one["dist_coeffs"] == []
    assert load_config(cfg).calibration.camera_matrix == []


def test_lens_errors_are_one_line(tmp_path: Path, views: list[NDArray[np.uint8]],
                                  capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "a.png"
    cv2.imwrite(str(f), views[0])
    assert main(["calibrate", str(f), str(f), "--board", "9x6", "--square-mm", "25",
                 "--table-view", "3"]) == 1
    assert "--table-view 3" in capsys.readouterr().err
    assert main(["calibrate", str(f)]) == 1
    assert "--board" in capsys.readouterr().err
    assert main(["calibrate"]) == 1
    assert capsys.readouterr().err.count("\n") == 1


async def test_daemon_frame_sources_undistort_with_one_table(
        tmp_path: Path, views: list[NDArray[np.uint8]]) -> None:
    from graspd.config import config_from_mapping
    from graspd.drivers.factory import make_frames

    fit = calibrate_lens(views, COLS, ROWS, SQUARE_MM)
    cv2.imwrite(str(tmp_path / "a.png"), views[0])
    cv2.imwrite(str(tmp_path / "b.png"), views[1])
    cfg = config_from_mapping({
        "camera": {"source": "replay", "replay": str(tmp_path), "rate_hz": 200.0},
        "calibration": {"homography": fit.board.H.tolist(), "camera_matrix": fit.lens.K.tolist(),
                        "dist_coeffs": fit.lens.dist.tolist(), "lens_size_px": [W, H]}})
    source = make_frames(cfg, Calibration.from_config(cfg.calibration), None, None)
    source.start()
    try:
        seen = []
        while len(seen) < 4:
            frame = await source.wait_frame(seen[-1].id if seen else 0, timeout_s=10.0)
            seen.append(frame)
    finally:
        source.stop()
    assert source.undistort is not None and source.undistort.tables_built == 1
    expected = Undistorter(fit.lens)(views[0])
    first = next(f for f in seen if f.origin.endswith("a.png"))
    assert np.array_equal(first.image, expected)
    assert not np.array_equal(first.image, views[0])
    # Without a lens in the config the factory's source passes frames through.
    plain = make_frames(config_from_mapping({"camera": {"source": "replay",
                                                        "replay": str(tmp_path)}}),
                        Calibration.from_config(cfg.calibration), None, None)
    assert plain.undistort is None


def test_plan_undistorts_with_the_lens_and_measures_true_millimetres(
        tmp_path: Path, views: list[NDArray[np.uint8]],
        distort_map: tuple[NDArray[np.float32], NDArray[np.float32]],
        capsys: pytest.CaptureFixture[str]) -> None:
    from graspd.samples.shapes import rectangle

    fit = calibrate_lens(views, COLS, ROWS, SQUARE_MM)
    # A 60 x 40 mm plate near a corner of the view on the table (where distortion is largest).
    plate = rectangle(60.0, 40.0) + CENTRE_MM
    img = _view(_pose(*POSES[0]), distort_map, [[plate]])
    path = tmp_path / "plate.png"
    cv2.imwrite(str(path), img)
    cfg = tmp_path / "lens.toml"
    K = fit.lens.K.tolist()
    H_ = fit.board.H.tolist()
    cfg.write_text(f"[calibration]\nhomography = {H_}\ncamera_matrix = {K}\n"
                   f"dist_coeffs = {fit.lens.dist.tolist()}\nlens_size_px = [{W}, {H}]\n")
    assert main(["plan", str(path), "--config", str(cfg), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert any(n.startswith("lens: undistorted") for n in out["notes"])
    (obj,) = out["objects"]
    assert obj["area_mm2"] == pytest.approx(2400.0, rel=0.01)
    centre = Calibration(fit.board.H, 1.0).px_to_mm(np.array([obj["centroid_px"]]))[0]
    assert np.hypot(*(centre - CENTRE_MM)) < 0.3
    # The homography alone, on the raw frame, is off by more.
    H_raw = calibrate_board(views[0], COLS, ROWS, 25.0).H
    raw = tmp_path / "raw.toml"
    raw.write_text(f"[calibration]\nhomography = {H_raw.tolist()}\n")
    assert main(["plan", str(path), "--config", str(raw), "--json"]) == 0
    (bad,) = json.loads(capsys.readouterr().out)["objects"]
    off = Calibration(H_raw, 1.0).px_to_mm(np.array([bad["centroid_px"]]))[0]
    print(f"plate centre: lens {np.hypot(*(centre - CENTRE_MM)):.3f} mm, homography "
          f"alone {np.hypot(*(off - CENTRE_MM)):.3f} mm; area {obj['area_mm2']:.1f} vs "
          f"{bad['area_mm2']:.1f} mm2 (true 2400)")
    assert abs(bad["area_mm2"] - 2400.0) > 2 * abs(obj["area_mm2"] - 2400.0) + 10.0
