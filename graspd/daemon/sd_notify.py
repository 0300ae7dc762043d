"""A few lines of systemd notify protocol (sd_notify(3)), with no library.

One datagram of ``KEY=value`` lines to ``$NOTIFY_SOCKET``. Outside systemd (no
``NOTIFY_SOCKET``) every call is a no-op that returns False, so the daemon runs the same way in a
terminal. Errors sending are returned to the caller's log, never raised into the control loop,
and a send never waits: a reader that has fallen behind (its queue full) loses the datagram
instead of stalling the event loop that also serves the E-stop.
"""

from __future__ import annotations

import os
import socket


def notify(*fields: str) -> bool:
    """Send ``fields`` (e.g. ``"READY=1"``, ``"STATUS=idle"``); True if a datagram was sent."""
    path = os.environ.get("NOTIFY_SOCKET")
    if not path:
        return False
    address = "\0" + path[1:] if path.startswith("@") else path
    payload = "\n".join(f.replace("\n", " ") for f in fields).encode()
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
            s.connect(address)
            s.send(payload, socket.MSG_DONTWAIT)
    except OSError:
        return False
    return True


def ready(status: str) -> bool:
    """READY=1 with a status line: config loaded, socket bound, hand initialised."""
    return notify("READY=1", f"STATUS={status}")


def status(text: str) -> bool:
    """One human-readable status line (``systemctl status`` shows it)."""
    return notify(f"STATUS={text}")


def stopping(text: str = "stopping") -> bool:
    """STOPPING=1: the service began its shutdown."""
    return notify("STOPPING=1", f"STATUS={text}")


def watchdog_ping() -> bool:
    """WATCHDOG=1: the main loop made progress within the watchdog period."""
    return notify("WATCHDOG=1")


def watchdog_period_s() -> float | None:
    """Half of ``WATCHDOG_USEC`` in seconds (sd_watchdog_enabled(3)), or None when not asked.

    A ``WATCHDOG_PID`` naming another process means the watchdog is not ours.
    """
    usec, pid = os.environ.get("WATCHDOG_USEC"), os.environ.get("WATCHDOG_PID")
    if not usec:
        return None
    try:
        if pid and int(pid) != os.getpid():
            return None
        value = int(usec)
    except ValueError:
        return None
    if value <= 0:
        return None
    return value / 2_000_000
