"""Chessboard calibration through a known homography, and the careful config rewrite."""

from __future__ import annotations

import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers.vision_helpers import chessboard

from graspd.calibration import Calibration
from graspd.cli.commands.calibrate import set_section_values, write_values
from graspd.cli.main import main
from graspd.config import load_config
from graspd.errors import InputError
from graspd.vision.calibrate import calibrate_board, local_scale, parse_board
from graspd.vision.render import render_polygons

COLS, ROWS, SQUARE_MM = 7, 5, 20.0
# Table mm -> image px: tilted, rotated and in perspective.
M_TRUE = np.array([[2.6, 0.35, 150.0], [-0.25, 2.5, 90.0], [2e-4, -1.5e-4, 1.0]])


def _board_image(M: np.ndarray) -> np.ndarray:
    H = np.linalg.inv(M)
    return render_polygons(chessboard(COLS, ROWS, SQUARE_MM), Calibration(H / H[2, 2], 1.0),
                           640, 480,
                           object_grey=25, background_grey=225)


def _corners_mm() -> np.ndarray:
    r, c = np.mgrid[0:ROWS, 0:COLS]
    return np.stack([c.ravel(), r.ravel()], axis=1) * SQUARE_MM


@pytest.fixture(scope="module")
def board() -> np.ndarray:
    return _board_image(M_TRUE)


def test_recovered_homography_maps_true_corners_within_a_tenth_of_a_mm(board: np.ndarray) -> None:
    fit = calibrate_board(board, COLS, ROWS, SQUARE_MM)
    mm = _corners_mm()
    true_px = Calibration(M_TRUE, 1.0).px_to_mm(mm)  # M maps mm -> px
    err = np.hypot(*(fit.calibration.px_to_mm(true_px) - mm).T)
    print(f"board corners: max {err.max():.4f} mm, fit rms {fit.rms_mm:.4f} mm")
    assert err.max() < 0.1
    assert fit.rms_mm < 0.05
    assert np.hypot(*(fit.corners_px - true_px).T).max() < 0.25
    H_true = np.linalg.inv(M_TRUE)
    assert fit.mm_per_px == pytest.approx(local_scale(H_true / H_true[2, 2], (320, 240)),
                                          rel=2e-3)


def test_table_frame_does_not_depend_on_how_the_board_lies() -> None:
    # The same board turned half a turn: the origin is still the corner nearest the
    # image's top-left and the frame keeps the image's handedness.
    turn = np.array([[-1.0, 0.0, (COLS - 1) * SQUARE_MM], [0.0, -1.0, (ROWS - 1) * SQUARE_MM],
                     [0.0, 0.0, 1.0]])
    M = M_TRUE @ turn
    fit = calibrate_board(_board_image(M), COLS, ROWS, SQUARE_MM)
    true_px = Calibration(M, 1.0).px_to_mm(_corners_mm())
    nearest = true_px[np.argmin(np.hypot(*true_px.T))]
    assert np.hypot(*(fit.corners_px[0] - nearest)) < 0.25
    assert np.allclose(fit.calibration.px_to_mm(nearest.reshape(1, 2)), 0.0, atol=0.1)
    assert np.linalg.det(fit.H[:2, :2] - np.outer(fit.H[:2, 2], fit.H[2, :2])) > 0


def test_bad_board_specs_and_no_board() -> None:
    assert parse_board("8x6") == (8, 6) and parse_board(" 9X7 ") == (9, 7)
    for bad in ("8by6", "1x6", "8x", "0x0", "8x6x2"):
        with pytest.raises(InputError, match="--board"):
            parse_board(bad)
    with pytest.raises(InputError, match="no chessboard with 7x5 inner corners"):
        calibrate_board(np.full((480, 640), 200, np.uint8), COLS, ROWS, SQUARE_MM)
    with pytest.raises(InputError, match="square-mm"):
        calibrate_board(np.full((480, 640), 200, np.uint8), COLS, ROWS, 0.0)


CONFIG = """\
# site config
[vision]
blur_px = 1.5  # tuned on site

[calibration]
# measured 2024-05-01
mm_per_px = 0.4
homography = [
    [1.0, 0.0, 0.0],   # [not, a, header]
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
]
origin_px = [0.0, 0.0]

[planner]
beta_deg = 12.0
"""


def test_cli_writes_only_the_calibration_values(tmp_path: Path, board: np.ndarray,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    image = tmp_path / "board.png"
    cv2.imwrite(str(image), board)
    cfg_path = tmp_path / "graspd.toml"
    cfg_path.write_text(CONFIG)
    argv = ["calibrate", str(image), "--board", f"{COLS}x{ROWS}", "--square-mm", "20",
            "--config", str(cfg_path), "--write"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "mm_per_px = " in out and "wrote [calibration]" in out
    text = cfg_path.read_text()
    kept = [line for line in CONFIG.splitlines()
            if not line.startswith(("mm_per_px", "homography", "    [", "]"))]
    assert [line for line in text.splitlines()
            if not line.startswith(("mm_per_px", "homography", "    [", "]"))] == kept
    cfg = load_config(cfg_path)
    assert cfg.vision.blur_px == 1.5 and cfg.planner.beta_deg == 12.0
    cal = Calibration.from_config(cfg.calibration)
    mm = _corners_mm()
    true_px = Calibration(M_TRUE, 1.0).px_to_mm(mm)
    assert np.hypot(*(cal.px_to_mm(true_px) - mm).T).max() < 0.1
    assert 0.3 < cfg.calibration.mm_per_px < 0.5
    # Writing again replaces the same lines: the file comes out the same.
    assert main(argv) == 0
    assert cfg_path.read_text() == text


def test_cli_errors_are_one_line_and_change_nothing(tmp_path: Path, board: np.ndarray,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    image = tmp_path / "board.png"
    cv2.imwrite(str(image), board)
    base = ["calibrate", str(image), "--square-mm", "20"]
    assert main([*base, "--board", "7x5", "--write"]) == 1
    assert "--write needs --config" in capsys.readouterr().err
    cfg_path = tmp_path / "c.toml"
    cfg_path.write_text(CONFIG)
    assert main([*base, "--board", "6x6", "--config", str(cfg_path), "--write"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no chessboard" in err
    assert cfg_path.read_text() == CONFIG
    assert main(["calibrate", str(tmp_path / "none.png"), "--board", "7x5",
                 "--square-mm", "20"]) == 1
    assert "no such file" in capsys.readouterr().err


def test_section_rewrite_adds_what_is_missing(tmp_path: Path) -> None:
    identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    values = {"mm_per_px": 0.25, "homography": identity}
    added = set_section_values("[vision]\nblur_px = 2.0\n", "calibration", values)
    assert tomllib.loads(added) == {"vision": {"blur_px": 2.0}, "calibration": {
        "mm_per_px": 0.25, "homography": identity}}
    assert "\n    [1.0, 0.0, 0.0],\n" in added  # a matrix is written one row a line
    text = '[calibration]\norigin_px = [1.0, 2.0]\n\n[calibration_notes]\nmm_per_px = "x"\n'
    out = tomllib.loads(set_section_values(text, "calibration", {"mm_per_px": 0.25}))
    assert out == {"calibration": {"origin_px": [1.0, 2.0], "mm_per_px": 0.25},
                   "calibration_notes": {"mm_per_px": "x"}}
    tricky = 'note = """\n[calibration]\n"""\n[calibration]\nmm_per_px = 0.5\n'
    out = tomllib.loads(set_section_values(tricky, "calibration", {"mm_per_px": 0.125}))
    assert out == {"note": "[calibration]\n", "calibration": {"mm_per_px": 0.125}}
    # An inline table is a table too: the values go into it.
    inline = tomllib.loads(set_section_values("calibration = {origin_px = [1.0, 2.0]}\n",
                                              "calibration", {"mm_per_px": 0.25}))
    assert inline == {"calibration": {"origin_px": [1.0, 2.0], "mm_per_px": 0.25}}
    with pytest.raises(InputError, match="defines it otherwise"):
        set_section_values("calibration = 3\n", "calibration", values)
    with pytest.raises(InputError, match="not valid TOML"):
        set_section_values("[calibration\n", "calibration", values)


def test_rewrite_keeps_comments_order_and_untouched_lines_byte_for_byte() -> None:
    out = set_section_values(CONFIG, "calibration", {"mm_per_px": 0.3, "views": 4})
    expected = CONFIG.replace("mm_per_px = 0.4", "mm_per_px = 0.3").replace(
        "origin_px = [0.0, 0.0]\n", "origin_px = [0.0, 0.0]\nviews = 4\n")
    assert out == expected


def test_write_creates_a_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "new.toml"
    H = np.array([[0.5, 0.0, -10.0], [0.0, 0.5, -5.0], [0.0, 0.0, 1.0]])
    write_values(path, "calibration", {"homography": H.tolist(), "mm_per_px": 0.5})
    cfg = load_config(path)
    assert cfg.calibration.homography == H.tolist() and cfg.calibration.mm_per_px == 0.5


def test_cli_out_draws_the_corners_the_axes_and_a_legend(
        tmp_path: Path, board: np.ndarray, capsys: pytest.CaptureFixture[str]) -> None:
    from graspd.draw.calibration import CORNER, X_AXIS, Y_AXIS

    image, pic = tmp_path / "board.png", tmp_path / "found.png"
    cv2.imwrite(str(image), board)
    argv = ["calibrate", str(image), "--board", f"{COLS}x{ROWS}", "--square-mm", "20",
            "--out", str(pic)]
    assert main(argv) == 0
    assert f"wrote {pic}" in capsys.readouterr().out.splitlines()
    drawn = cv2.imread(str(pic), cv2.IMREAD_COLOR)
    assert drawn is not None and drawn.shape[0] == 480

    def near(px: np.ndarray, colour: tuple[int, int, int], r: int = 6) -> bool:
        x, y = (round(float(v)) for v in px)
        patch = drawn[y - r:y + r + 1, x - r:x + r + 1].reshape(-1, 3).astype(int)
        return bool(np.any(np.abs(patch - np.array(colour)).sum(axis=1) < 90))

    truth = Calibration(M_TRUE, 1.0)  # table mm -> image px, independent of the fit
    for p in truth.px_to_mm(_corners_mm()):
        assert near(p, CORNER)
    assert near(truth.px_to_mm(np.array([[40.0, 0.0]]))[0], X_AXIS, 3)
    assert near(truth.px_to_mm(np.array([[0.0, 40.0]]))[0], Y_AXIS, 3)
