"""Asyncio byte transport over pyserial (no pyserial-asyncio dependency).

The port is opened with ``serial_for_url(url, timeout=0, write_timeout=0)`` -- non-blocking
reads and writes -- and driven by ``loop.add_reader`` / ``loop.add_writer`` on its file
descriptor, the way pymodbus' serial transport does (daemon conventions section 2.3). It owns
the port's life: open, read, write, change rate, flush, close; it knows nothing about the
Barrett protocol. A vanished device (unplugged adapter, closed pty master) surfaces as
:class:`graspd.errors.CommunicationError` on the next read or write; the transport never
reopens by itself.
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any

import serial

from graspd.errors import CommunicationError, ProtocolError

MAX_BUFFERED_BYTES = 65536  # input nobody reads beyond this is a runaway device


class SerialTransport:
    """One open serial port: ``write`` bytes, ``await read_some()`` what arrived."""

    def __init__(self, url: str, baud: int, *, exclusive: bool = True) -> None:
        self.url = url
        self.baud = baud
        self._exclusive = exclusive
        self._serial: Any = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._rx = bytearray()
        self._rx_event = asyncio.Event()
        self._tx = bytearray()
        self._tx_done: asyncio.Event = asyncio.Event()
        self._tx_done.set()
        self._error: CommunicationError | None = None
        self._fd = -1

    # ---- life ------------------------------------------------------------------------------

    async def open(self) -> None:
        """Open the port (CommunicationError if it cannot be opened)."""
        if self._serial is not None:
            return
        try:
            port = serial.serial_for_url(self.url, baudrate=self.baud, bytesize=8, parity="N",
                                         stopbits=1, timeout=0, write_timeout=0,
                                         exclusive=self._exclusive)
        except (serial.SerialException, OSError, ValueError) as err:
            raise CommunicationError(f"cannot open {self.url}: {err}") from err
        self._serial = port
        self._loop = asyncio.get_running_loop()
        self._fd = port.fileno()
        self._error = None
        self._rx.clear()
        self._tx.clear()
        self._tx_done.set()
        self._loop.add_reader(self._fd, self._on_readable)

    @property
    def is_open(self) -> bool:
        """Open and not known to be broken."""
        return self._serial is not None and self._error is None

    def close(self) -> None:
        """Close the port; idempotent."""
        port, self._serial = self._serial, None
        if port is None:
            return
        if self._loop is not None:
            self._loop.remove_reader(self._fd)
            self._loop.remove_writer(self._fd)
        with contextlib.suppress(serial.SerialException, OSError):
            port.close()
        if self._error is None:
            self._error = CommunicationError(f"{self.url} is closed")
        self._rx_event.set()
        self._tx_done.set()

    # ---- data --------------------------------------------------------------------------------

    def write(self, data: bytes) -> None:
        """Queue ``data`` for sending; it goes out as fast as the port takes it."""
        self._check()
        if self._tx:
            self._tx += data
            return
        try:
            n = self._serial.write(data)
        except (serial.SerialException, OSError) as err:
            self._fail(err)
            self._check()
            return
        n = len(data) if n is None else n
        if n < len(data):
            self._tx += data[n:]
            self._tx_done.clear()
            assert self._loop is not None
            self._loop.add_writer(self._fd, self._on_writable)

    async def drain(self) -> None:
        """Wait until everything written has been handed to the port."""
        await self._tx_done.wait()
        self._check()

    async def read_some(self) -> bytes:
        """Whatever has arrived (waits for at least one byte); CommunicationError if broken."""
        while not self._rx:
            self._check()
            self._rx_event.clear()
            await self._rx_event.wait()
        data = bytes(self._rx)
        self._rx.clear()
        return data

    def unread(self, data: bytes) -> None:
        """Put bytes back in front of the input (what a parser did not consume)."""
        if data:
            self._rx[:0] = data
            self._rx_event.set()

    def reset_input(self) -> None:
        """Discard everything received so far, here and in the OS buffer."""
        self._rx.clear()
        if self._serial is not None and self._error is None:
            try:
                self._serial.reset_input_buffer()
            except (serial.SerialException, OSError) as err:
                self._fail(err)

    def set_baud(self, baud: int) -> None:
        """Switch the host side of the line to ``baud``."""
        self._check()
        try:
            self._serial.baudrate = baud
        except (serial.SerialException, OSError, ValueError) as err:
            raise CommunicationError(f"{self.url}: cannot set {baud} baud: {err}") from err
        self.baud = baud

    # ---- internals ---------------------------------------------------------------------------

    def _check(self) -> None:
        if self._error is not None:
            raise self._error
        if self._serial is None:
            raise CommunicationError(f"{self.url} is not open")

    def _fail(self, err: BaseException) -> None:
        if self._error is None:
            self._error = CommunicationError(f"{self.url}: link lost: {err}")
            self._error.__cause__ = err
        if self._loop is not None and self._fd >= 0:
            self._loop.remove_reader(self._fd)
            self._loop.remove_writer(self._fd)
        self._rx_event.set()
        self._tx_done.set()

    def _on_readable(self) -> None:
        try:
            data = self._serial.read(4096)
        except (serial.SerialException, OSError) as err:
            self._fail(err)
            return
        if data:
            self._rx += data
            if len(self._rx) > MAX_BUFFERED_BYTES:
                self._rx.clear()
                self._fail(ProtocolError("input overflow: the device talks without pause"))
            self._rx_event.set()

    def _on_writable(self) -> None:
        try:
            n = self._serial.write(bytes(self._tx))
        except (serial.SerialException, OSError) as err:
            self._fail(err)
            return
        del self._tx[:n or 0]
        if not self._tx:
            assert self._loop is not None
            self._loop.remove_writer(self._fd)
            self._tx_done.set()
