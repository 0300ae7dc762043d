"""Image files checked before decoding: a regular file, of bounded size, of bounded pixel count.

A few kilobytes of PNG can declare 30000 x 30000 pixels; decoding it (and converting it to
float) would allocate tens of GiB. So the file is read as a bounded regular file
(:func:`graspd.config.files.read_regular`: no FIFO, no device, at most ``MAX_FILE_BYTES``), and
its width and height are read from the header (PNG IHDR, JPEG SOFn, BMP info header, TIFF IFD0,
WebP, PNM/PAM/PFM, Sun raster, Radiance HDR)
and refused above the pixel limit, all before OpenCV sees a byte. A file whose header is none
of these is refused too (EXR, JPEG 2000, AVIF, GIF, ...): its size cannot be known before
decoding, and OpenCV's own cap (2**30 pixels) is far above what the planner can hold.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from graspd.config.files import read_regular
from graspd.errors import InputError

MAX_FILE_BYTES = 512 * 2**20  # no camera frame or sample comes near; /dev/zero would
MAX_INPUT_MPX = 25.0  # vision.max_input_mpx's default


def read_checked_image(path: Path, max_input_mpx: float = MAX_INPUT_MPX) -> NDArray[np.uint8]:
    """The bytes of an image file, refused unless regular, bounded and within the pixel limit."""
    data = read_regular(path, "image", MAX_FILE_BYTES)
    if not data:
        raise InputError(f"image: {path} is empty (0 bytes)")
    check_pixels(data, round(max_input_mpx * 1e6), f"image: {path}")
    return np.frombuffer(data, dtype=np.uint8)


def image_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG, JPEG, BMP, TIFF, WebP, PNM/PAM/PFM, Sun raster or
    Radiance header; None for other formats or cut headers."""
    try:
        if data.startswith(b"\x89PNG\r\n\x1a\n"):
            return _png(data)
        if data.startswith(b"\xff\xd8"):
            return _jpeg(data)
        if data.startswith(b"BM"):
            return _bmp(data)
        if data[:4] in (b"II*\x00", b"MM\x00*"):
            return _tiff(data)
        if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
            return _webp(data)
        if data[:4] == b"\x59\xa6\x6a\x95":  # Sun raster
            w, h = struct.unpack(">II", data[4:12])
            return int(w), int(h)
        if data[:1] == b"P" and data[1:2] in b"1234567Ff":
            return _pnm(data)
        if data.startswith((b"#?RADIANCE", b"#?RGBE")):
            return _hdr(data)
    except (struct.error, IndexError, ValueError):
        return None
    return None


def check_pixels(data: bytes, max_pixels: int, what: str) -> None:
    """Refuse an image whose header declares more than ``max_pixels`` (before decoding)."""
    size = image_size(data)
    if size is None:
        raise InputError(f"{what} is not a readable image: its header is not PNG, JPEG, BMP, "
                         "TIFF, WebP, PNM, Sun raster or Radiance; refused before decoding")
    w, h = size
    if w * h > max_pixels:
        raise InputError(f"{what}: {w}x{h} pixels ({w * h / 1e6:.2f} Mpx) is over the limit of "
                         f"{max_pixels / 1e6:g} Mpx (vision.max_input_mpx); refused before "
                         "decoding")


def _png(data: bytes) -> tuple[int, int] | None:
    if data[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", data[16:24])
    return int(w), int(h)


_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})


def _jpeg(data: bytes) -> tuple[int, int] | None:
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # no length
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2:i + 4])
        if marker in _SOF:
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return int(w), int(h)
        if marker == 0xDA or length < 2:  # scan data before any frame header
            return None
        i += 2 + length
    return None


def _bmp(data: bytes) -> tuple[int, int] | None:
    (header,) = struct.unpack("<I", data[14:18])
    if header == 12:  # OS/2 BITMAPCOREHEADER
        w, h = struct.unpack("<HH", data[18:22])
        return int(w), int(h)
    w, h = struct.unpack("<ii", data[18:26])
    return abs(int(w)), abs(int(h))


def _tiff(data: bytes) -> tuple[int, int] | None:
    e = "<" if data[:2] == b"II" else ">"
    (ifd,) = struct.unpack(e + "I", data[4:8])
    (count,) = struct.unpack(e + "H", data[ifd:ifd + 2])
    dims: dict[int, int] = {}
    for k in range(count):
        entry = data[ifd + 2 + 12 * k: ifd + 14 + 12 * k]
        tag, kind = struct.unpack(e + "HH", entry[:4])
        if tag in (256, 257):  # ImageWidth, ImageLength: SHORT (3) or LONG (4)
            fmt = e + ("H" if kind == 3 else "I")
            (dims[tag],) = struct.unpack(fmt, entry[8:8 + struct.calcsize(fmt)])
    if 256 in dims and 257 in dims:
        return dims[256], dims[257]
    return None


def _webp(data: bytes) -> tuple[int, int] | None:
    chunk = data[12:16]
    if chunk == b"VP8X":  # 24-bit canvas size minus one
        w = int.from_bytes(data[24:27], "little") + 1
        h = int.from_bytes(data[27:30], "little") + 1
        return w, h
    if chunk == b"VP8L":  # 14-bit sizes minus one, after the 0x2f signature
        bits = int.from_bytes(data[21:25], "little")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8 ":  # key frame: 14-bit sizes after the start code
        w, h = struct.unpack("<HH", data[26:30])
        return w & 0x3FFF, h & 0x3FFF
    return None


def _pnm(data: bytes) -> tuple[int, int] | None:
    """Netpbm: ``P1``..``P6`` and ``PF``/``Pf`` give width and height as the first two
    numbers after the magic (comments start with #); ``P7`` (PAM) names them."""
    head = data[:1024]
    if head[1:2] == b"7":
        fields = dict(ln.split(None, 1) for ln in head.split(b"\n")[1:]
                      if ln and not ln.startswith(b"#") and len(ln.split(None, 1)) == 2)
        return int(fields[b"WIDTH"]), int(fields[b"HEIGHT"])
    words = [w for ln in head[2:].split(b"\n") for w in ln.split(b"#", 1)[0].split()]
    return int(words[0]), int(words[1])


def _hdr(data: bytes) -> tuple[int, int] | None:
    """Radiance: after the header's blank line, a resolution line such as ``-Y 480 +X 640``."""
    head = data[:4096]
    end = head.find(b"\n\n")
    if end < 0:
        return None
    words = head[end + 2:].split(b"\n", 1)[0].split()
    size = {words[0][1:]: int(words[1]), words[2][1:]: int(words[3])}
    return size[b"X"], size[b"Y"]

