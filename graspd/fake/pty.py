"""The raw pty both wire front ends serve on (the fake BH8-262 line, the slcan adapter)."""

from __future__ import annotations

import os
import tty


def open_raw_pty() -> tuple[int, int, str]:
    """A new pty in raw mode: (master fd, slave fd, slave device path)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)
