"""A BH8-262 client written from the reference alone (raw pyserial), against the fake.

It does what BHS and KH do (reference sections 1.2-1.8, 6.1): read the banner, resync with
a bare CR, send commands, strip the echo, find the reply after the first LF, read to "=> ",
and run KH's RealTime set-up and blocks.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

import pytest
import serial
from helpers.bh262_helpers import read_to_prompt, sync

from graspd.fake.bh262 import Fake262, Fake262Options
from graspd.fake.clock import ScaledClock
from graspd.fake.hand_sim import HandSim
from graspd.fake.world import World, sample_object

pytestmark = pytest.mark.pty

BAUD = 38400  # KH's hand runs at 38400


@contextlib.contextmanager
def hand_port(world: World | None = None, echo_cr: bool = True
              ) -> Iterator[tuple[serial.Serial, HandSim]]:
    sim = HandSim("bh8-262", clock=ScaledClock(20.0), world=world)
    fake = Fake262(sim, options=Fake262Options(baud=BAUD, echo_cr=echo_cr))
    port = serial.Serial(fake.open_pty(), BAUD, timeout=2.0)
    try:
        yield port, sim
    finally:
        port.close()
        fake.stop()


def command(port: serial.Serial, line: str) -> bytes:
    """Write a line, drop the echo (all but the CR, like BHS), return the rest up to => ."""
    port.write(line.encode() + b"\r")
    echo = port.read(len(line))
    assert echo == line.encode()
    return read_to_prompt(port)


def kh_values(reply: bytes) -> list[int]:
    """KH: the data starts after the first LF and one more character."""
    i = reply.index(b"\n")
    return [int(t) for t in reply[i + 2:].split(b"\n\r")[0].split()]


def test_banner_then_prompt() -> None:
    with hand_port() as (port, _):
        # the power-up banner may be gone by the time the port is opened (pyserial flushes on
        # open); RESET prints it again, and BHS checks its reply the same way
        sync(port)
        port.write(b"RESET\r")
        text = read_to_prompt(port)
        assert text.startswith(b"RESET")
        assert b"BarrettHand Firmware" in text
        assert text.index(b"\n", text.index(b"BarrettHand Firmware")) < len(text) - 3
        assert text.endswith(b"=> ") and not text.endswith(b"\n=> ")


@pytest.mark.parametrize("echo_cr", [True, False])
def test_supervisory_session_like_kh(echo_cr: bool) -> None:
    with hand_port(World([sample_object("box")]), echo_cr) as (port, sim):
        assert sync(port) == (b"\r" if echo_cr else b"") + b"\n\r=> "
        assert command(port, "HI") == (b"\r" if echo_cr else b"") + b"\n\r=> "
        reply = command(port, "FGET P")
        assert kh_values(reply) == [0, 0, 0, 0]  # no prefix: F1 F2 F3 S
        assert reply.endswith(b"\n\r0 0 0 0\n\r=> ")
        assert command(port, "SM 1570").endswith(b"\n\r=> ")
        assert kh_values(command(port, "SFGET P")) == [1570]
        assert command(port, "123FSET MCV 75 MOV 80 HSG 60").endswith(b"\n\r=> ")
        assert kh_values(command(port, "2FGET MOV")) == [80]
        # a close onto the box: blocking, and ERR 16 since the fingers stopped short of CT
        assert command(port, "GC").endswith(b"\n\rERR 16\n\r=> ")
        assert not any(sim.is_moving(m) for m in (1, 2, 3))
        sg = kh_values(command(port, "123FGET SG"))
        assert all(s > 60 for s in sg)
        assert kh_values(command(port, "123FGET BS")) == [0, 0, 0]
        assert command(port, "GO").endswith(b"=> ")
        assert kh_values(command(port, "123FGET P")) == [0, 0, 0]
        assert command(port, "PGET TEMP").split()[-2].isdigit()
        assert command(port, "FROB").endswith(b"\n\rERR 1\n\r=> ")
        assert command(port, "1FSET P 5").endswith(b"\n\rERR 4\n\r=> ")
        assert command(port, "1FSET MCV 5").endswith(b"\n\rERR 3\n\r=> ")
        assert command(port, "T") .endswith(b"\n\r=> ")


def test_kh_realtime_loop() -> None:
    with hand_port() as (port, sim):
        sync(port)
        command(port, "HI")
        command(port, "123FSET LCV 1 LCVC 1 LCPG 1 LFV 0 LFS 1 LFAP 1 LFDP 0 LFDPC 1")
        port.write(b"123LOOP\r")
        assert port.read(len("123LOOP")) == b"123LOOP"
        rest = port.read(2)
        assert rest == b"\r*"
        last = [0, 0, 0]
        for _ in range(5):
            # C v1 g1 v2 g2 v3 g3: close F1 and F3, leave F2
            port.write(b"C" + bytes([64, 1, 0, 1, 32, 1]))
            fb = port.read(10)
            assert fb[0:1] == b"*" and len(fb) == 10
            pos = [fb[2] << 8 | fb[3], fb[5] << 8 | fb[6], fb[8] << 8 | fb[9]]
            assert pos[0] >= last[0] and pos[1] == 0 and pos[2] >= last[2]
            last = pos
            time.sleep(0.02)
        assert last[0] > last[2] > 0  # F1 at twice F3's commanded velocity
        port.write(b"a")  # acknowledgement only
        assert port.read(1) == b"*"
        port.write(b"\x03")
        assert read_to_prompt(port) == b"\n\r=> "
        assert sim.all_stopped()
        assert kh_values(command(port, "1FGET P"))[0] >= last[0]


def test_baud_switch_like_bhs() -> None:
    with hand_port() as (port, _):
        sync(port)
        assert command(port, "PSET BAUD 96").endswith(b"\n\r=> ")
        port.baudrate = 9600
        # BHS: wait, flush, a bare CR. A CR that reaches the fake before it has switched is
        # noise at the wrong rate and gets no answer: poll with more CRs instead of one long
        # wait (bounded: 20 x 0.25 s).
        port.timeout = 0.25
        for _ in range(20):
            port.reset_input_buffer()
            port.write(b"\r")
            if port.read_until(b"=> ").endswith(b"\n\r=> "):
                break
        else:
            raise AssertionError("no prompt at 9600 baud after PSET BAUD 96")
        port.timeout = 2.0
        assert sync(port) == b"\r\n\r=> "  # drops a late answer to an earlier CR, if any
        assert kh_values(command(port, "PGET BAUD")) == [96]
        port.baudrate = BAUD  # the old rate: nothing intelligible comes back
        port.reset_input_buffer()
        port.timeout = 0.3
        port.write(b"FGET P\r")
        assert b"=> " not in port.read(64)
