"""An slcan (Lawicel ASCII) CAN adapter on a pty, bridged to an in-process python-can bus.

``serve_slcan_pty(sim, faults)`` puts the fake BH8-280 pucks (``fake280.VirtualFake``) on a
private ``virtual`` channel and exposes that channel through the slave end of a pty, speaking
the serial-line protocol python-can's ``slcan`` interface expects, so any program can open it::

    can.Bus(interface="slcan", channel=path, bitrate=1000000)

Lawicel commands understood (each ends with CR; OK is CR, error is BEL 0x07):
``O`` open, ``L`` open listen-only, ``C`` close, ``S0``..``S8`` bit rate (S8 = 1 Mbit/s),
``sXXYY`` BTR registers, ``V`` / ``v`` versions, ``N`` serial number, ``F`` status flags, ``Z0`` /
``Z1`` timestamps, ``tIIIL<data>`` / ``TIIIIIIIIL<data>`` / ``rIIIL`` / ``RIIIIIIIIL`` transmit
(answered ``z`` / ``Z`` + CR when open, BEL when closed), a bare CR (python-can sends one when
no data bit rate is configured). Frames from the bus are written as ``tIIIL<data>`` CR while
the channel is open. Error frames cannot be expressed in slcan and are not forwarded, so a
bus-off behind the adapter looks like silence to the host.

The pure part (``SlcanState.handle``) turns one command line into the reply bytes and the
frame to transmit; ``SlcanBridge`` is the I/O around it (two threads: pty -> bus, bus -> pty).
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
from collections.abc import Callable
from dataclasses import dataclass

import can

from graspd.errors import ProtocolError
from graspd.fake.bh280 import VirtualFake
from graspd.fake.faults import FaultPlan
from graspd.fake.hand_sim import HandSim
from graspd.fake.pty import open_raw_pty

OK = b"\r"
ERROR = b"\a"
HW_VERSION = 10
SW_VERSION = 13
SERIAL_NUMBER = "GRSP"
BITRATES = {"S0": 10000, "S1": 20000, "S2": 50000, "S3": 100000, "S4": 125000, "S5": 250000,
            "S6": 500000, "S7": 750000, "S8": 1000000}
MAX_LINE = 64  # longer lines are not slcan commands; they are discarded with BEL


def format_frame(msg: can.Message) -> bytes:
    """A received frame in Lawicel form (no trailing CR)."""
    if msg.is_remote_frame:
        head = (f"R{msg.arbitration_id:08X}" if msg.is_extended_id
                else f"r{msg.arbitration_id:03X}")
        return f"{head}{msg.dlc:d}".encode()
    head = f"T{msg.arbitration_id:08X}" if msg.is_extended_id else f"t{msg.arbitration_id:03X}"
    return f"{head}{len(msg.data):d}{bytes(msg.data).hex().upper()}".encode()


def parse_frame(line: str) -> can.Message:
    """A ``t``/``T``/``r``/``R`` transmit command as a frame; ProtocolError if malformed."""
    kind = line[:1]
    id_len = 8 if kind in ("T", "R") else 3
    try:
        can_id = int(line[1:1 + id_len], 16)
        dlc = int(line[1 + id_len], 16)
    except (ValueError, IndexError):
        raise ProtocolError(f"slcan: bad frame command {line!r}") from None
    if dlc > 8 or len(line[1:1 + id_len]) != id_len or (id_len == 3 and can_id > 0x7FF):
        raise ProtocolError(f"slcan: bad frame command {line!r}")
    remote = kind in ("r", "R")
    hexdata = line[2 + id_len:]
    if remote:
        data = b""
        if hexdata:
            raise ProtocolError(f"slcan: remote frame with data {line!r}")
    else:
        try:
            data = bytes.fromhex(hexdata)
        except ValueError:
            raise ProtocolError(f"slcan: bad frame data {line!r}") from None
        if len(data) != dlc or len(hexdata) != 2 * dlc:
            raise ProtocolError(f"slcan: frame length {dlc} does not match {line!r}")
    return can.Message(arbitration_id=can_id, is_extended_id=id_len == 8,
                       is_remote_frame=remote, dlc=dlc, data=data)


@dataclass
class SlcanState:
    """The adapter's state: open or closed, listen-only, bit rate."""

    is_open: bool = False
    listen_only: bool = False
    bitrate: int = 1000000
    timestamps: bool = False

    def handle(self, line: str) -> tuple[bytes, can.Message | None]:
        """One command (without its CR) -> (reply bytes, frame to transmit or None)."""
        cmd = line[:1]
        if line == "":
            return OK, None
        if cmd in ("t", "T", "r", "R"):
            if not self.is_open or self.listen_only:
                return ERROR, None
            try:
                msg = parse_frame(line)
            except ProtocolError:
                return ERROR, None
            return (b"Z\r" if cmd in ("T", "R") else b"z\r"), msg
        if line in ("O", "L"):
            if self.is_open:
                return ERROR, None
            self.is_open, self.listen_only = True, line == "L"
            return OK, None
        if line == "C":
            self.is_open = False  # closing a closed channel is harmless for python-can
            return OK, None
        if line in BITRATES or (cmd == "s" and len(line) == 5):
            if self.is_open:
                return ERROR, None
            if line in BITRATES:
                self.bitrate = BITRATES[line]
            return OK, None
        if line == "V":
            return f"V{HW_VERSION:02d}{SW_VERSION:02d}\r".encode(), None
        if line == "v":
            return f"v{SW_VERSION:02d}{HW_VERSION:02d}\r".encode(), None
        if line == "N":
            return f"N{SERIAL_NUMBER}\r".encode(), None
        if line == "F":
            return b"F00\r", None
        if line in ("Z0", "Z1"):
            self.timestamps = line == "Z1"
            return OK, None
        return ERROR, None


class SlcanBridge:
    """Speaks slcan on ``fd`` (a pty master) and relays frames to and from ``bus``."""

    def __init__(self, fd: int, bus: can.BusABC) -> None:
        self.fd = fd
        self.bus = bus
        self.state = SlcanState()
        self._stop = threading.Event()
        self._write_lock = threading.Lock()
        self._threads = [threading.Thread(target=self._pty_loop, name="slcan-pty", daemon=True),
                         threading.Thread(target=self._bus_loop, name="slcan-bus", daemon=True)]
        os.set_blocking(fd, False)

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def _write(self, data: bytes) -> None:
        """Write to the pty; drop what does not fit (no host is reading) rather than block."""
        with self._write_lock, contextlib.suppress(BlockingIOError, OSError):
            os.write(self.fd, data)

    def _pty_loop(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.fd], [], [], 0.05)
                if not ready:
                    continue
                chunk = os.read(self.fd, 4096)
            except BlockingIOError:
                continue
            except OSError:
                return  # the pty is gone
            buf += chunk
            while b"\r" in buf:
                raw, buf = buf.split(b"\r", 1)
                line = raw.lstrip(b"\n").decode("ascii", "replace")
                reply, msg = self.state.handle(line) if len(raw) <= MAX_LINE else (ERROR, None)
                if msg is not None:
                    try:
                        self.bus.send(msg)
                    except can.CanError:
                        reply = ERROR
                self._write(reply)
            if len(buf) > MAX_LINE:
                buf = b""
                self._write(ERROR)

    def _bus_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=0.05)
            except can.CanError:
                return
            if msg is None or msg.is_error_frame or not self.state.is_open:
                continue
            self._write(format_frame(msg) + b"\r")

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            if t.is_alive() and t is not threading.current_thread():
                t.join(timeout=1.0)


def serve_slcan_pty(sim: HandSim, faults: FaultPlan | None = None, *,
                    wake_time_s: float = 1.0) -> tuple[str, Callable[[], None]]:
    """Fake BH8-280 pucks behind an slcan adapter on a new pty; returns (pty path, stop).

    ``sim`` is the ``HandSim`` the pucks drive, ``faults`` an optional ``FaultPlan``. The pty
    stays valid while hosts open and close it; ``stop()`` shuts everything down.
    """
    fake = VirtualFake(sim, faults, wake_time_s=wake_time_s)
    bridge_bus = fake.open_bus()
    master, slave, path = open_raw_pty()
    bridge = SlcanBridge(master, bridge_bus)
    bridge.start()
    stopped = threading.Event()

    def stop() -> None:
        if stopped.is_set():
            return
        stopped.set()
        bridge.stop()
        for fd in (master, slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        bridge_bus.shutdown()
        fake.close()

    return path, stop
