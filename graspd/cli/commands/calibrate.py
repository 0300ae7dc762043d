"""``graspd calibrate``: the camera-to-table homography, the lens, the workspace, the table.

* ``graspd calibrate IMAGE --board COLSxROWS --square-mm S``: the image-to-table homography from
  one top view of a chessboard (graspd.vision.calibrate), printed with mm_per_px and the fit
  residual.
* ``graspd calibrate IMAGE IMAGE... --board ... --square-mm ...``: several views; the lens
  (intrinsics and distortion) is fitted on all of them, the homography on the undistorted
  corners of the view lying on the table (``--table-view N``, the first by default).
  ``--json`` prints the fit; ``--out PIC.png`` draws corners, table axes and residuals.
* ``graspd calibrate --workspace IMAGE``: the workspace polygon detected in a view of the table
  (what segmentation would use), to record as ``vision.workspace_px``.
* ``graspd calibrate --background FRAME... --model F.npz``: an empty-table reference model
  (per-pixel mean and spread), segmentation's change detection.

``--write`` stores what was fitted in the config file (``--config F``): tomlkit keeps every
other line, comment and value, and the new text must load as a valid configuration before it
atomically replaces the old file, so a failed write changes nothing.
"""

from __future__ import annotations

import argparse
import json
import tomllib
from collections.abc import Mapping, MutableMapping
from pathlib import Path
from typing import Any

import numpy as np
import tomlkit
from tomlkit.exceptions import TOMLKitError

from graspd.calibration import Calibration
from graspd.config import Config, config_from_mapping, load_config
from graspd.config.files import write_atomic
from graspd.draw.calibration import draw_calibration
from graspd.draw.plan import write_image
from graspd.errors import ConfigError, InputError
from graspd.vision.background import build_reference, save_reference
from graspd.vision.calibrate import calibrate_board, calibrate_lens, parse_board
from graspd.vision.io import LoadedImage, read_image
from graspd.vision.segment import frame_of
from graspd.vision.workspace import find_workspace, small_copy

SECTION = "calibration"


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "calibrate", help="fit the camera-to-table homography (and lens) from chessboard views",
        description="Find a chessboard's inner corners in top views of the table, fit the "
                    "image-to-table homography (table origin at the inner corner nearest the "
                    "image's top-left, x along the board's rows) and, with several views, the "
                    "lens; print them. --write stores them in the config file's [calibration] "
                    "section, keeping the rest of the file. --workspace and --background "
                    "record the workspace polygon and an empty-table model instead.")
    p.add_argument("image", nargs="*", metavar="IMAGE",
                   help="views of the board (the first lying on the table, see --table-view)")
    p.add_argument("--board", metavar="COLSxROWS",
                   help="inner corners across and down, e.g. 8x6 for a board of 9x7 squares")
    p.add_argument("--square-mm", type=float, metavar="S",
                   help="side of one square in millimetres")
    p.add_argument("--table-view", type=int, default=1, metavar="N",
                   help="which IMAGE (1 = the first) shows the board lying on the table")
    p.add_argument("--json", action="store_true", help="print the fit as JSON")
    p.add_argument("--out", metavar="PIC.png",
                   help="draw the found corners, the table axes and the residuals")
    p.add_argument("--workspace", action="store_true",
                   help="detect the workspace polygon in IMAGE (an empty or laid table)")
    p.add_argument("--background", nargs="+", metavar="FRAME",
                   help="frames of the empty table: store a reference model (--model)")
    p.add_argument("--model", metavar="F.npz",
                   help="where --background writes the model (default: vision.background_model)")
    p.add_argument("--config", metavar="F", help="configuration file (TOML) to read and write")
    p.add_argument("--write", action="store_true",
                   help="store what was fitted in F (calibration, workspace_px or "
                        "background_model)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.write and not args.config:
        raise InputError("calibrate: --write needs --config F (the file to write)")
    config_path = Path(args.config) if args.config else None
    exists = config_path is not None and config_path.exists()
    cfg = load_config(config_path if exists or not args.write else None)  # --write may create
    if args.background:
        if args.image or args.board or args.workspace:
            raise InputError("calibrate: --background takes only frames of the empty table")
        return _background(args, cfg, config_path)
    if not args.image:
        raise InputError("calibrate: give IMAGE (a board view), --workspace IMAGE or "
                         "--background FRAME...")
    if args.workspace:
        return _workspace(args, cfg, config_path)
    if args.board is None or args.square_mm is None:
        raise InputError("calibrate: a board fit needs --board COLSxROWS and --square-mm S")
    cols, rows = parse_board(args.board)
    loaded = [read_image(path, cfg.vision.max_image_px, max_input_mpx=cfg.vision.max_input_mpx)
              for path in args.image]
    if not args.json:
        for im in loaded:
            for note in im.notes:
                print(note)
    fit = _fit(loaded, cols, rows, args.square_mm, args.table_view - 1)
    if args.json:
        print(json.dumps({k: v for k, v in fit.items() if not k.startswith("_")}))
    else:
        _print_fit(fit, cols, rows, args.square_mm, args.image)
    if args.out:
        write_image(Path(args.out), fit["_picture"], "calibrate")
        if not args.json:
            print(f"wrote {args.out}")
    if args.write:
        assert config_path is not None
        values: dict[str, Any] = {"homography": fit["homography"], "mm_per_px": fit["mm_per_px"]}
        if fit["camera_matrix"] is not None:
            values.update(camera_matrix=fit["camera_matrix"], dist_coeffs=fit["dist_coeffs"],
                          lens_size_px=fit["image_size_px"])
        elif cfg.calibration.camera_matrix:  # a homography of raw frames: no lens any more
            values.update(camera_matrix=[], dist_coeffs=[], lens_size_px=[])
        write_values(config_path, SECTION, values)
        if not args.json:
            print(f"wrote [calibration] {', '.join(values)} to {config_path}")
    return 0


def _fit(loaded: list[LoadedImage], cols: int, rows: int, square_mm: float,
         table_view: int) -> dict[str, Any]:
    """The fit as its JSON fields (in the original images' pixels), plus its picture."""
    sx, sy = loaded[0].scale
    back = np.diag([sx, sy, 1.0])  # downscaled pixels -> the original image's
    if not 0 <= table_view < len(loaded):
        raise InputError(f"calibrate: --table-view {table_view + 1} is not one of the "
                         f"{len(loaded)} images")
    table = loaded[table_view].grey
    if len(loaded) == 1:
        board = calibrate_board(table, cols, rows, square_mm)
        lens = None
        raw = board.corners_px
        fitted_mm = Calibration(board.H, 1.0).px_to_mm(raw)
        back_px = Calibration(board.H, 1.0).mm_to_px(board.corners_mm)
        rms_px = float(np.sqrt(np.mean(np.sum((back_px - raw) ** 2, axis=1))))
        views = 1
    else:
        if any(im.scale != loaded[0].scale for im in loaded):
            raise InputError("calibrate: all views must have the same size")
        lc = calibrate_lens([im.grey for im in loaded], cols, rows, square_mm, table_view)
        board, lens, raw = lc.board, lc.lens, lc.raw_corners_px
        fitted_mm = Calibration(board.H, 1.0).px_to_mm(lens.undistort_points(raw))
        rms_px, views = lc.rms_px, lc.views
    H = board.H @ back
    H = H / H[2, 2]

    picture = draw_calibration(table, board, lens, raw)
    residual = np.hypot(*(fitted_mm - board.corners_mm).T)
    K = None
    if lens is not None:
        Kb = np.diag([1.0 / sx, 1.0 / sy, 1.0])
        Kb[:2, 2] = [0.5 / sx - 0.5, 0.5 / sy - 0.5]
        K = (Kb @ lens.K).tolist()
    w0, h0 = loaded[0].original_size
    return {
        "rms_px": rms_px / float(np.sqrt(sx * sy)),
        "camera_matrix": K,
        "dist_coeffs": [] if lens is None else [float(v) for v in lens.dist],
        "homography": [[float(v) for v in row] for row in H],
        "views": views,
        "table_view": table_view + 1,
        "mm_per_px": board.mm_per_px * float(np.sqrt(sx * sy)),
        "rms_mm": float(np.sqrt(np.mean(residual**2))),
        "max_mm": float(residual.max()),
        "image_size_px": [w0, h0],
        "_picture": picture,
    }


def _print_fit(fit: dict[str, Any], cols: int, rows: int, square_mm: float,
               images: list[str]) -> None:
    print(f"chessboard: {cols}x{rows} inner corners, {square_mm:g} mm squares, "
          f"fit rms {fit['rms_mm']:.4f} mm, max {fit['max_mm']:.4f} mm")
    if fit["camera_matrix"] is not None:
        K = fit["camera_matrix"]
        print(f"lens: {fit['views']} views, reprojection rms {fit['rms_px']:.4f} px; "
              f"fx {K[0][0]:.2f} fy {K[1][1]:.2f} cx {K[0][2]:.2f} cy {K[1][2]:.2f}; "
              f"distortion {', '.join(f'{v:.5g}' for v in fit['dist_coeffs'])}")
        print(f"table view: image {fit['table_view']} ({images[fit['table_view'] - 1]}); "
              "the homography is for undistorted frames")
    print("table origin: the inner corner nearest the image's top-left; x along the board's rows")
    print(f"mm_per_px = {fit['mm_per_px']:.6g}  (at the image centre)")
    print("homography (image px -> table mm):")
    for row in fit["homography"]:
        print("  [" + ", ".join(f"{v: .9g}" for v in row) + "]")


def _workspace(args: argparse.Namespace, cfg: Config, config_path: Path | None) -> int:
    if len(args.image) != 1:
        raise InputError("calibrate: --workspace takes one IMAGE")
    loaded = read_image(args.image[0], cfg.vision.max_image_px, colour=True,
                        max_input_mpx=cfg.vision.max_input_mpx)
    small, factor = small_copy(frame_of(loaded.pixels))
    ws = find_workspace(small, factor)
    sx, sy = loaded.scale
    if ws.polygon_px is None:
        print("workspace: the table fills the view (no polygon needed)")
        polygon: list[list[float]] = []
    else:
        polygon = [[round(float(x) / sx, 2), round(float(y) / sy, 2)] for x, y in ws.polygon_px]
        print(f"workspace: {len(polygon)} corners (image px): {json.dumps(polygon)}")
    if args.write:
        assert config_path is not None
        write_values(config_path, "vision", {"workspace_px": polygon})
        print(f"wrote [vision] workspace_px to {config_path}")
    return 0


def _background(args: argparse.Namespace, cfg: Config, config_path: Path | None) -> int:
    model_path = args.model or cfg.vision.background_model
    if not model_path:
        raise InputError("calibrate: --background needs --model F.npz (or "
                         "vision.background_model in the config)")
    frames = [read_image(f, cfg.vision.max_image_px, colour=True,
                         max_input_mpx=cfg.vision.max_input_mpx) for f in args.background]
    model = build_reference([frame_of(im.pixels) for im in frames])
    save_reference(model_path, model, len(frames))
    assert model.spread_de is not None
    h, w = model.mean.shape[:2]
    print(f"background: {len(frames)} frame(s) {w}x{h}, spread median "
          f"{float(np.median(model.spread_de)):.2f} delta E, wrote {model_path}")
    if len(frames) < 3:
        print("note: with fewer than 3 frames the per-pixel spread is mostly the floor "
              "(take a few frames of the empty table)")
    if args.write:
        assert config_path is not None
        write_values(config_path, "vision", {"background_model": str(model_path)})
        print(f"wrote [vision] background_model to {config_path}")
    return 0


def write_values(path: Path, section: str, values: Mapping[str, Any],
                 who: str = "calibrate") -> None:
    """Set ``values`` in ``[section]`` of ``path`` (created if missing), keeping the rest;
    the result must load as a valid configuration and read the values back (``who`` names
    the command in errors)."""
    text = ""
    if path.exists():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise InputError(f"{who}: cannot read {path}: {err}") from None
    new = set_section_values(text, section, values)
    try:
        cfg = config_from_mapping(tomllib.loads(new))
    except (tomllib.TOMLDecodeError, ConfigError) as err:
        raise InputError(f"{who}: not writing {path}: the result would not load ({err})") \
            from None
    stored = getattr(cfg, section)
    for key, value in values.items():
        if getattr(stored, key) != value:
            raise InputError(f"{who}: not writing {path}: {section}.{key} did not read back")
    write_atomic(path, new, who)  # fsync'd temporary file, rename, fsync'd directory


def set_section_values(text: str, section: str, values: Mapping[str, Any]) -> str:
    """``text`` with ``key = value`` set in ``[section]`` for each of ``values``.

    tomlkit keeps every comment, blank line and the order of keys; an existing assignment is
    replaced where it stands, a missing one is added at the end of its table, and a missing
    table is appended. Lists of lists (matrices) are written one row a line.
    """
    try:
        doc = tomlkit.parse(text)
    except TOMLKitError as err:
        raise InputError(f"calibrate: the config file is not valid TOML: {err}") from None
    if section not in doc:
        if len(doc):
            doc.add(tomlkit.nl())
        doc[section] = tomlkit.table()
    table = doc[section]
    if not isinstance(table, MutableMapping):
        raise InputError(f"calibrate: cannot set [{section}]: the file defines it otherwise")
    for key, value in values.items():
        table[key] = _item(value)
    return tomlkit.dumps(doc)


def _item(value: Any) -> Any:
    """A TOML value; a list of lists becomes a multi-line array, one row a line."""
    if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
        arr = tomlkit.array()
        arr.extend(value)
        return arr.multiline(True)
    return value
