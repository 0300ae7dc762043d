"""Raw pyserial helpers for talking to a BH8-262 (or its fake) the way BHS and KH do."""

from __future__ import annotations

import time

import serial


def read_to_prompt(port: serial.Serial) -> bytes:
    """Read byte by byte until the text ends in the ``=> `` prompt."""
    out = b""
    while not out.endswith(b"=> "):
        b = port.read(1)
        assert b, f"timed out after {out!r}"
        out += b
    return out


def sync(port: serial.Serial) -> bytes:
    """Let the power-up banner finish, drop it, then a bare CR up to the prompt (BHS)."""
    time.sleep(0.05)
    port.reset_input_buffer()
    port.write(b"\r")
    return read_to_prompt(port)
