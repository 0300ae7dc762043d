"""The slcan (Lawicel) adapter on a pty: the command set python-can's ``slcan`` interface uses,
and python-can itself talking to the fake pucks through it."""

from __future__ import annotations

import os
import select
import time
from collections.abc import Iterator

import can
import pytest
from can.interfaces.slcan import slcanBus

from graspd.errors import ProtocolError
from graspd.fake.clock import ScaledClock
from graspd.fake.hand_sim import HandSim
from graspd.fake.slcan_pty import SlcanState, format_frame, parse_frame, serve_slcan_pty


def test_python_can_open_sequence() -> None:
    state = SlcanState()
    # what slcanBus.__init__ writes for bitrate=1000000: C, S8, "" (no data rate), O
    assert [state.handle(c)[0] for c in ("C", "S8", "", "O")] == [b"\r"] * 4
    assert state.is_open and state.bitrate == 1000000
    assert state.handle("S6") == (b"\a", None)  # no bit-rate change while open
    assert state.handle("O") == (b"\a", None)
    assert state.handle("V") == (b"V1013\r", None)
    assert state.handle("N") == (b"NGRSP\r", None)
    assert state.handle("F") == (b"F00\r", None)
    assert state.handle("?") == (b"\a", None)
    assert state.handle("C") == (b"\r", None)
    assert state.handle("t00B108") == (b"\a", None)  # closed: no transmit


def test_transmit_commands() -> None:
    state = SlcanState(is_open=True)
    reply, msg = state.handle("t00B49D000D00")
    assert reply == b"z\r" and msg is not None
    assert (msg.arbitration_id, bytes(msg.data), msg.is_extended_id) == (
        0x00B, bytes.fromhex("9D000D00"), False)
    reply, msg = state.handle("T1234567821122")
    assert reply == b"Z\r" and msg is not None and msg.is_extended_id
    assert msg.arbitration_id == 0x12345678 and bytes(msg.data) == b"\x11\x22"
    reply, msg = state.handle("r0053")
    assert reply == b"z\r" and msg is not None and msg.is_remote_frame and msg.dlc == 3
    for bad in ("t00B2AA", "t00B9", "t8001AA", "tXYZ0", "t00B1AAB", "t00"):
        assert state.handle(bad) == (b"\a", None)
    listen = SlcanState()
    listen.handle("L")
    assert listen.handle("t00B108") == (b"\a", None)


def test_frame_formatting_roundtrip() -> None:
    msg = can.Message(arbitration_id=0x563, data=bytes.fromhex("80AFC8"), is_extended_id=False)
    assert format_frame(msg) == b"t563380AFC8"
    back = parse_frame(format_frame(msg).decode())
    assert (back.arbitration_id, bytes(back.data)) == (0x563, bytes.fromhex("80AFC8"))
    with pytest.raises(ProtocolError, match="frame length 3 does not match"):
        parse_frame("t5633")


@pytest.fixture
def pty_fake() -> Iterator[tuple[str, HandSim]]:
    sim = HandSim("bh8-280", clock=ScaledClock(10.0))
    path, stop = serve_slcan_pty(sim, None, wake_time_s=0.05)
    yield path, sim
    stop()


def open_slcan(path: str) -> slcanBus:
    bus = can.Bus(interface="slcan", channel=path, bitrate=1000000, sleep_after_open=0)
    assert isinstance(bus, slcanBus)
    return bus


def recv_n(bus: can.BusABC, n: int, timeout_s: float = 1.0) -> list[can.Message]:
    out: list[can.Message] = []
    end = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < end:
        msg = bus.recv(timeout=max(0.0, end - time.monotonic()))
        if msg is not None:
            out.append(msg)
    return out


@pytest.mark.pty
def test_python_can_slcan_talks_to_the_pucks(pty_fake: tuple[str, HandSim]) -> None:
    path, _ = pty_fake
    bus = open_slcan(path)
    try:
        assert bus.get_version(1.0) == (10, 13)
        bus.send(can.Message(arbitration_id=0x00B, data=[5], is_extended_id=False))
        (msg,) = recv_n(bus, 1)
        assert (msg.arbitration_id, bytes(msg.data)) == (0x566, bytes.fromhex("85000000"))
        bus.send(can.Message(arbitration_id=0x400, data=[0x85, 0, 2, 0], is_extended_id=False))
        # Silent while the transceivers restart (0.05 s); then ask the spread, the last puck
        # woken, until it answers STAT 2, rather than trusting one guessed sleep.
        time.sleep(0.05)
        end = time.monotonic() + 10.0
        while True:
            assert time.monotonic() < end, "the pucks did not wake"
            bus.send(can.Message(arbitration_id=0x00E, data=[5], is_extended_id=False))
            if (awake := recv_n(bus, 1, 0.5)):
                assert (awake[0].arbitration_id, bytes(awake[0].data)) == (
                    0x5C6, bytes.fromhex("85000200"))
                break
        bus.send(can.Message(arbitration_id=0x405, data=[48], is_extended_id=False))
        replies = recv_n(bus, 4)
        assert sorted(m.arbitration_id for m in replies) == [0x563, 0x583, 0x5A3, 0x5C3]
        assert all(bytes(m.data) == b"\x80\x00\x00" for m in replies)
    finally:
        bus.shutdown()
    # the adapter survives the host closing it; a second host finds the pucks awake
    bus = open_slcan(path)
    try:
        bus.send(can.Message(arbitration_id=0x00E, data=[5], is_extended_id=False))
        (msg,) = recv_n(bus, 1)
        assert (msg.arbitration_id, bytes(msg.data)) == (0x5C6, bytes.fromhex("85000200"))
    finally:
        bus.shutdown()


@pytest.mark.pty
def test_closed_channel_forwards_nothing(pty_fake: tuple[str, HandSim]) -> None:
    """A frame sent while the adapter is closed is refused (BEL) and never reaches a puck."""
    path, _ = pty_fake
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)

    def read_until(n_terminators: int) -> bytes:
        got, end = b"", time.monotonic() + 1.0
        while got.count(b"\r") + got.count(b"\a") < n_terminators and time.monotonic() < end:
            if select.select([fd], [], [], 0.05)[0]:
                got += os.read(fd, 64)
        return got

    try:
        os.write(fd, b"t00B105\r")
        assert read_until(1) == b"\a"
        os.write(fd, b"O\rt00B105\r")
        assert read_until(3) == b"\rz\rt566485000000\r"
    finally:
        os.close(fd)
