"""``graspd calibrate IMAGE --board COLSxROWS --square-mm S [--config F] [--write]``.

Fits the image-to-table homography from a chessboard (graspd.vision.calibrate), prints it with
mm_per_px and the fit residual, and with ``--write`` stores ``homography`` and ``mm_per_px`` in
the config file's ``[calibration]`` section. The rewrite (tomlkit, style-preserving) touches
only those assignments (or adds them, or the section): every other line, comment and value of
the file stays as it was, and the new text must load as a valid configuration before it
atomically replaces the old file, so a failed write changes nothing.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import tomllib
from collections.abc import Mapping, MutableMapping
from pathlib import Path
from typing import Any

import numpy as np
import tomlkit
from tomlkit.exceptions import TOMLKitError

from graspd.config import config_from_mapping, load_config
from graspd.errors import ConfigError, InputError
from graspd.vision.calibrate import calibrate_board, parse_board
from graspd.vision.io import read_image

SECTION = "calibration"


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "calibrate", help="fit the camera-to-table homography from a chessboard image",
        description="Find a chessboard's inner corners in a top view of the table, fit the "
                    "image-to-table homography (table origin at the inner corner nearest the "
                    "image's top-left, x along the board's rows) and print it; --write stores "
                    "it in the config file's [calibration] section, keeping the rest of the file.")
    p.add_argument("image", metavar="IMAGE", help="top view of the board lying on the table")
    p.add_argument("--board", required=True, metavar="COLSxROWS",
                   help="inner corners across and down, e.g. 8x6 for a board of 9x7 squares")
    p.add_argument("--square-mm", required=True, type=float, metavar="S",
                   help="side of one square in millimetres")
    p.add_argument("--config", metavar="F", help="configuration file (TOML) to read and write")
    p.add_argument("--write", action="store_true",
                   help="store homography and mm_per_px in F's [calibration] section")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    cols, rows = parse_board(args.board)
    if args.write and not args.config:
        raise InputError("calibrate: --write needs --config F (the file to write)")
    config_path = Path(args.config) if args.config else None
    exists = config_path is not None and config_path.exists()
    cfg = load_config(config_path if exists or not args.write else None)  # --write may create
    loaded = read_image(args.image, cfg.vision.max_image_px)
    for note in loaded.notes:
        print(note)
    fit = calibrate_board(loaded.grey, cols, rows, args.square_mm)
    sx, sy = loaded.scale
    H = fit.H @ np.diag([sx, sy, 1.0])  # back to the original image's pixels
    H = H / H[2, 2]
    mm_per_px = fit.mm_per_px * float(np.sqrt(sx * sy))
    print(f"chessboard: {cols}x{rows} inner corners, {args.square_mm:g} mm squares, "
          f"fit rms {fit.rms_mm:.4f} mm, max {fit.max_mm:.4f} mm")
    print("table origin: the inner corner nearest the image's top-left; x along the board's rows")
    print(f"mm_per_px = {mm_per_px:.6g}  (at the image centre)")
    print("homography (image px -> table mm):")
    for row in H:
        print("  [" + ", ".join(f"{v: .9g}" for v in row) + "]")
    if args.write:
        assert config_path is not None
        write_calibration(config_path, H, mm_per_px)
        print(f"wrote [calibration] homography and mm_per_px to {config_path}")
    return 0


def write_calibration(path: Path, H: np.ndarray, mm_per_px: float) -> None:
    """Store the homography and scale in ``path`` (created if missing), keeping the rest."""
    text = ""
    if path.exists():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise InputError(f"calibrate: cannot read {path}: {err}") from None
    rows = [[float(v) for v in row] for row in H]
    new = set_section_values(text, SECTION, {"homography": rows, "mm_per_px": float(mm_per_px)})
    try:
        cfg = config_from_mapping(tomllib.loads(new))
    except (tomllib.TOMLDecodeError, ConfigError) as err:
        raise InputError(f"calibrate: not writing {path}: the result would not load ({err})") \
            from None
    if cfg.calibration.homography != rows:
        raise InputError(f"calibrate: not writing {path}: the homography did not read back")
    _replace_file(path, new)


def _replace_file(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path`` and rename it over ``path``."""
    try:
        mode = path.stat().st_mode & 0o777 if path.exists() else 0o644
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or Path("."))
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.chmod(tmp, mode)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError as err:
        raise InputError(f"calibrate: cannot write {path}: {err.strerror or err}") from None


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
