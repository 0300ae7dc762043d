"""Measure BH8-262 command overhead beyond wire time: ``FGET P`` round trips on the fake.

Usage: python scripts/bh262_overhead.py [N]. For 9600 and 115200 baud it times N round trips
through SerialHand (asyncio transport + codec) and through a bare blocking pyserial loop, both
against the paced fake (every byte takes 10 bit times), and prints medians against the wire
time of the exchange's critical path: the command's bytes in, then the CR echo and the reply
out (the other echoes overlap the command in full duplex).
"""

from __future__ import annotations

import asyncio
import statistics
import sys
import time

import serial

from graspd.drivers.bh262 import SerialHand
from graspd.fake.bh262 import Fake262, Fake262Options
from graspd.fake.hand_sim import HandSim


def raw_round_trips(path: str, baud: int, n: int) -> list[float]:
    out = []
    with serial.Serial(path, baud, timeout=2.0) as port:
        time.sleep(0.2)
        port.reset_input_buffer()
        for _ in range(n):
            t0 = time.perf_counter()
            port.write(b"FGET P\r")
            buf = b""
            while not buf.endswith(b"=> "):
                buf += port.read(max(1, port.in_waiting))
            out.append(time.perf_counter() - t0)
    return out


async def driver_round_trips(path: str, baud: int, n: int) -> list[float]:
    hand = SerialHand(path, baud=baud, exchange_timeout_s=2.0)
    await hand.connect()
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        await hand.read_positions()
        out.append(time.perf_counter() - t0)
    await hand.disconnect()
    return out


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    for baud in (9600, 115200):
        fake = Fake262(HandSim("bh8-262"), options=Fake262Options(baud=baud))
        path = fake.open_pty()
        reply = b"\n\r0 0 0 0\n\r=> "
        wire_s = (len(b"FGET P\r") + 1 + len(reply)) * 10 / baud
        both_s = (2 * len(b"FGET P\r") + len(reply)) * 10 / baud
        raw = raw_round_trips(path, baud, n)
        drv = asyncio.run(driver_round_trips(path, baud, n))
        fake.stop()
        m_raw, m_drv = statistics.median(raw), statistics.median(drv)
        print(f"{baud:>6} baud: wire {wire_s*1e3:.2f} ms (all bytes both ways {both_s*1e3:.2f})"
              f" | raw pyserial median {m_raw*1e3:.2f} ms (+{(m_raw/wire_s-1)*100:.1f} %)"
              f" | SerialHand median {m_drv*1e3:.2f} ms (+{(m_drv/wire_s-1)*100:.1f} %),"
              f" p90 {statistics.quantiles(drv, n=10)[-1]*1e3:.2f} ms"
              f" | driver minus raw {(m_drv-m_raw)*1e3:.3f} ms")


if __name__ == "__main__":
    main()
