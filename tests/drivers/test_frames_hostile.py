"""A bad frame in a replay is skipped and reported, never fatal; a stalled source's fault is
reported with one text per kind (not a new text every tick)."""

from __future__ import annotations

import struct
import time
import zlib
from pathlib import Path

import cv2
import numpy as np

from graspd.drivers.camera import FrameSource, Grey, ReplayGrabber


def bomb_png(w: int, h: int) -> bytes:
    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
            + chunk(b"IEND", b""))


def wait_until(predicate: object, timeout_s: float = 10.0) -> None:
    end = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < end:  # type: ignore[operator]
        time.sleep(0.01)


def test_a_bomb_in_a_replay_directory_is_skipped_and_frames_keep_coming(tmp_path: Path
                                                                         ) -> None:
    (tmp_path / "a_bomb.png").write_bytes(bomb_png(30000, 30000))
    cv2.imwrite(str(tmp_path / "b_good.png"), np.full((40, 60), 200, np.uint8))
    source = FrameSource(ReplayGrabber.from_spec(str(tmp_path)), rate_hz=200.0,
                         frame_timeout_s=5.0)
    source.start()
    try:
        wait_until(lambda: source.frames >= 3)
        assert source.frames >= 3  # the bomb came round at least twice and was skipped
        latest = source.latest
        assert latest is not None and latest.origin.endswith("b_good.png")
        assert source.fault is None
    finally:
        source.stop()


class OneFrame:
    """A grabber that delivers one frame and then nothing (a stalled camera)."""

    name = "stalled"
    paced = True

    def __init__(self) -> None:
        self.sent = False

    def open(self) -> None:
        pass

    def grab(self) -> tuple[Grey, str] | None:
        if self.sent:
            return None
        self.sent = True
        return np.zeros((4, 4), np.uint8), "stalled"

    def close(self) -> None:
        pass


def test_a_stalled_source_reports_one_fault_text_however_long_it_stalls() -> None:
    source = FrameSource(OneFrame(), rate_hz=100.0, frame_timeout_s=0.05, retry_s=0.01)
    source.start()
    try:
        wait_until(lambda: source.fault is not None)
        first = source.fault
        time.sleep(0.3)  # much longer than the timeout: an age in the text would have changed
        assert source.fault == first == "stalled: no new frame for more than 0.05 s"
    finally:
        source.stop()
