"""Raw pyserial helpers for talking to a BH8-262 (or its fake) the way BHS and KH do."""

from __future__ import annotations

import serial

PROBE = b"PGET BAUD"  # a harmless command whose echo cannot be part of the banner


def read_to_prompt(port: serial.Serial) -> bytes:
    """Read byte by byte until the text ends in the ``=> `` prompt."""
    out = b""
    while not out.endswith(b"=> "):
        b = port.read(1)
        assert b, f"timed out after {out!r}"
        out += b
    return out


def sync(port: serial.Serial) -> bytes:
    """Drop the power-up banner, then send a bare CR and return its reply up to the prompt.

    The banner may be gone (pyserial flushes on open), whole, or still arriving, and its last
    bytes can look exactly like a bare CR's reply; so no sleep is long enough and no reply can
    tell them apart. A probe command is answered only after the whole banner (the hand runs
    input in order), and its echo marks the end of the stale bytes; then the bare CR (BHS).
    """
    port.reset_input_buffer()
    port.write(PROBE + b"\r")
    for _ in range(4):  # at most the rest of the banner comes first
        if PROBE in read_to_prompt(port):
            break
    else:
        raise AssertionError("no reply to the sync probe")
    port.write(b"\r")
    return read_to_prompt(port)
