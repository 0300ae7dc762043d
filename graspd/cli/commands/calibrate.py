"""``graspd calibrate IMAGE --board COLSxROWS --square-mm S [--config F] [--write]``.

Fits the image-to-table homography from a chessboard (graspd.vision.calibrate), prints it with
mm_per_px and the fit residual, and with ``--write`` stores ``homography`` and ``mm_per_px`` in
the config file's ``[calibration]`` section. The rewrite touches only those two assignments
(or adds them, or the section): every other line, comment and value of the file stays as it
was, and the new text must load as a valid configuration before it atomically replaces the
old file, so a failed write changes nothing.
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
    p.add_argument("--out", metavar="PIC.png",
                   help="write a picture of the found corners, the table axes and the residuals")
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
    if args.out:
        from graspd.draw.calibration import draw_calibration
        from graspd.draw.plan import write_image

        write_image(Path(args.out), draw_calibration(loaded.grey, fit))
        print(f"wrote {args.out}")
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
    new = set_section_values(text, SECTION, {
        "homography": "[\n" + "".join(
            "    [" + ", ".join(repr(v) for v in row) + "],\n" for row in rows) + "]",
        "mm_per_px": repr(float(mm_per_px)),
    })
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


# -- a careful rewrite of one TOML table's plain assignments ----------------------------------

@dataclass(frozen=True)
class _Statement:
    kind: str  # "table", "array-table" or "key"
    name: str  # the table name, or the (first, undotted) key
    first: int  # line span, inclusive
    last: int


_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*(\]\]?)\s*(#.*)?$")
_PART = r"""(?:"(?:[^"\\]|\\.)*"|'[^']*'|[A-Za-z0-9_-]+)"""
_KEY = re.compile(rf"^\s*({_PART})((?:\s*\.\s*{_PART})*)\s*=")


def _statements(lines: list[str]) -> list[_Statement]:
    """Top-level statements of a TOML document with their line spans.

    Multi-line values (arrays, inline tables, triple-quoted strings) are followed by tracking
    strings, comments and bracket depth character by character, so a line inside a value is
    never taken for a table header.
    """
    out: list[_Statement] = []
    i = 0
    while i < len(lines):
        stripped = lines[i].strip()
        if not stripped or stripped.startswith("#"):
            i += 1
            continue
        if stripped.startswith("["):
            m = _HEADER.match(lines[i])
            if not m:
                raise InputError(f"calibrate: cannot parse line {i + 1}: {stripped}")
            name = re.sub(r"\s*\.\s*", ".", m.group(2)).replace('"', "").replace("'", "")
            out.append(_Statement("array-table" if m.group(1) == "[[" else "table", name, i, i))
            i += 1
            continue
        m = _KEY.match(lines[i])
        if not m:
            raise InputError(f"calibrate: cannot parse line {i + 1}: {stripped}")
        key = m.group(1).strip("\"'") + ("." if m.group(2) else "")  # "a." for a dotted a.b
        last = _value_end(lines, i, m.end())
        out.append(_Statement("key", key, i, last))
        i = last + 1
    return out


def _value_end(lines: list[str], line: int, col: int) -> int:
    """The last line of the value that starts at (line, col)."""
    depth = 0
    quote = ""  # the open string's delimiter: ", ', \"\"\" or '''
    while line < len(lines):
        s = lines[line]
        j = col
        while j < len(s):
            ch = s[j]
            if quote:
                if quote in ('"', '"""') and ch == "\\":
                    j += 2
                    continue
                if s.startswith(quote, j):
                    j += len(quote)
                    quote = ""
                    continue
                j += 1
                continue
            if ch == "#":
                break
            if s.startswith('"""', j) or s.startswith("'''", j):
                quote = s[j:j + 3]
                j += 3
                continue
            if ch in "\"'":
                quote = ch
            elif ch in "[{":
                depth += 1
            elif ch in "]}":
                depth -= 1
            j += 1
        if quote in ('"', "'"):
            raise InputError(f"calibrate: unterminated string on line {line + 1}")
        if depth <= 0 and not quote:
            return line
        line += 1
        col = 0
    raise InputError("calibrate: the config file ends inside a value")


def set_section_values(text: str, section: str, values: dict[str, str]) -> str:
    """``text`` with ``key = value`` set in ``[section]`` for each of ``values`` (TOML literals).

    Existing assignments are replaced in place (with all the lines a multi-line value spans);
    missing ones are added after the section's last statement; a missing section is appended.
    """
    lines = text.splitlines()
    statements = _statements(lines)
    start = next((k for k, s in enumerate(statements)
                  if s.kind == "table" and s.name == section), None)
    if start is None:
        try:
            defined = section in tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise InputError(f"calibrate: the config file is not valid TOML: {err}") from None
        if defined:
            raise InputError(f"calibrate: cannot add [{section}]: the file defines it otherwise")
        block = [f"[{section}]", *(f"{k} = {v}" for k, v in values.items())]
        joined = "\n".join(lines).rstrip("\n")
        return (joined + "\n\n" if joined else "") + "\n".join(block) + "\n"
    end = next((k for k in range(start + 1, len(statements))
                if statements[k].kind != "key"), len(statements))
    body = statements[start + 1:end]
    for s in body:
        if s.name.endswith(".") and s.name.rstrip(".") in values:
            raise InputError(f"calibrate: cannot rewrite {section}.{s.name.rstrip('.')}: "
                             "it is written as a dotted key")
    edits: list[tuple[int, int, list[str]]] = []
    missing = []
    for key, value in values.items():
        found = [s for s in body if s.name == key]
        if found:
            edits.append((found[0].first, found[0].last, f"{key} = {value}".split("\n")))
        else:
            missing.append(f"{key} = {value}")
    if missing:
        after = body[-1].last if body else statements[start].last
        edits.append((after + 1, after, "\n".join(missing).split("\n")))
    for first, last, new_lines in sorted(edits, key=lambda e: e[0], reverse=True):
        lines[first:last + 1] = new_lines
    return "\n".join(lines) + "\n"

