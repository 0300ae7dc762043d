"""Image files are checked before decoding: header sizes, bombs, FIFOs and devices refused."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from graspd.config.files import read_regular
from graspd.errors import InputError
from graspd.vision.header import image_size
from graspd.vision.io import read_image


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif"])
@pytest.mark.parametrize(("w", "h"), [(1, 1), (37, 5), (640, 480)])
def test_header_sizes_match_what_opencv_wrote(ext: str, w: int, h: int) -> None:
    ok, data = cv2.imencode(ext, np.zeros((h, w, 3), np.uint8))
    assert ok
    assert image_size(data.tobytes()) == (w, h)


def bomb_png(w: int, h: int) -> bytes:
    """A PNG whose header declares w x h grey pixels, with one tiny (truncated) IDAT."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress(b"\x00" * 4096)) + chunk(b"IEND", b""))


def test_a_decompression_bomb_is_refused_before_decoding(tmp_path: Path) -> None:
    path = tmp_path / "bomb.png"
    path.write_bytes(bomb_png(30000, 30000))
    with pytest.raises(InputError, match=r"30000x30000 pixels .* refused before decoding"):
        read_image(path)


def test_a_fifo_is_refused_not_waited_on(tmp_path: Path) -> None:
    fifo = tmp_path / "frame.png"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):
        read_image(fifo)


def test_a_device_is_refused() -> None:
    with pytest.raises(InputError, match="not a regular file"):
        read_regular("/dev/zero", "image", 1024)


def test_a_file_over_the_byte_limit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "big.png"
    path.write_bytes(b"\0" * 2048)
    with pytest.raises(InputError, match="over the 1024-byte limit"):
        read_regular(path, "image", 1024)


@pytest.mark.subprocess
def test_graspd_plan_refuses_a_bomb_under_a_memory_limit(tmp_path: Path) -> None:
    """Under a 1.5 GiB address-space limit: a one-line error, no traceback, no MemoryError."""
    path = tmp_path / "bomb.png"
    path.write_bytes(bomb_png(30000, 30000))
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (3 << 29, 3 << 29));"
            "from graspd.cli.main import main; sys.exit(main(['plan', sys.argv[1]]))")
    run = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode != 0
    assert "Traceback" not in run.stderr
    assert "30000x30000 pixels" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
