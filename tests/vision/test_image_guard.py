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


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif", ".webp", ".ppm", ".pgm",
                                 ".pbm", ".pfm", ".ras", ".hdr"])
@pytest.mark.parametrize(("w", "h"), [(1, 1), (37, 5), (640, 480)])
def test_header_sizes_match_what_opencv_wrote(ext: str, w: int, h: int) -> None:
    image = np.zeros((h, w) if ext in (".pgm", ".pbm") else (h, w, 3), np.uint8)
    ok, data = cv2.imencode(ext, image.astype(np.float32) if ext in (".pfm", ".hdr") else image)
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


def test_pam_and_lossy_webp_headers() -> None:
    pam = b"P7\nWIDTH 37\nHEIGHT 5\nDEPTH 1\nMAXVAL 255\nTUPLTYPE GRAYSCALE\nENDHDR\n"
    assert image_size(pam + b"\0" * 185) == (37, 5)
    ok, data = cv2.imencode(".webp", np.zeros((5, 37, 3), np.uint8), [cv2.IMWRITE_WEBP_QUALITY, 50])
    assert ok and data.tobytes()[12:16] == b"VP8 "
    assert image_size(data.tobytes()) == (37, 5)



@pytest.mark.parametrize("magic", [
    b"GIF89a\x30\x75\x30\x75",                      # GIF declaring 30000 x 30000
    b"\x76\x2f\x31\x01\x02\x00\x00\x00",            # OpenEXR
    b"\x00\x00\x00\x0cjP  \r\n\x87\n",              # JPEG 2000
    b"\x00\x00\x00\x1cftypavif",                    # AVIF
])
def test_a_format_whose_size_cannot_be_read_first_is_refused(tmp_path: Path,
                                                              magic: bytes) -> None:
    p = tmp_path / "frame.img"
    p.write_bytes(magic + bytes(64))
    with pytest.raises(InputError, match=r"not a readable image: its header is not PNG") as err:
        read_image(p)
    assert "\n" not in str(err.value)
