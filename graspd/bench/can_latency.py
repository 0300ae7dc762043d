"""Latency of the BH8-280 driver against the fake pucks on a python-can virtual bus.

``python -m graspd.bench.can_latency [N]`` prints, in microseconds (``time.perf_counter``
around each call, N samples, after the hand is woken and initialised):

* ``raw_get``: a bare python-can client, send a GET and block in ``recv`` for the reply (what
  the fake alone costs: the 1 ms / 2 ms client budgets of reference section 2.9 apply here);
* ``link_get`` / ``link_group_p``: ``PuckLink`` on the bus thread (GET TSTOP of F1; GET P to
  0x405 and its four packed replies);
* ``hand_get`` / ``hand_positions``: the same through ``CanHand``'s asyncio API (one
  executor hop each);
* ``positions_hz``: back-to-back ``read_positions`` for 2 s, against libbarrett's 500 Hz loop.

A virtual bus has no wire time; at 1 Mbit/s a GET and its 4-byte reply take ~0.14 ms on the
wire and a 4-puck position read ~0.33 ms (so ~3 kHz at most on a real bus).
"""

from __future__ import annotations

import asyncio
import sys
import time
from collections.abc import Callable

import can

from graspd.drivers.api import Motor
from graspd.drivers.bh280 import CanHand
from graspd.fake.bh280 import VirtualFake
from graspd.fake.hand_sim import HandSim
from graspd.kinematics import HandModel
from graspd.protocol import bh280 as codec


def percentiles_us(samples_s: list[float]) -> dict[str, float]:
    """p50, p99 and max of ``samples_s`` (seconds), in microseconds."""
    xs = sorted(samples_s)
    def at(q: float) -> float:
        return xs[min(len(xs) - 1, int(q * len(xs)))] * 1e6
    return {"p50_us": at(0.5), "p99_us": at(0.99), "max_us": xs[-1] * 1e6}


def _time(fn: Callable[[], object], n: int) -> list[float]:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


async def measure(n: int = 2000) -> dict[str, dict[str, float]]:
    """Run every measurement of the module doc; returns {name: {p50_us, p99_us, max_us}}."""
    fake = VirtualFake(HandSim(HandModel.BH8_280), wake_time_s=0.05)
    hand = CanHand(fake.open_bus, wake_time_s=0.05)
    try:
        await hand.connect()
        await hand.initialize(10.0)
        tstop, p = codec.MOTOR_TABLE.id_of("TSTOP"), codec.MOTOR_TABLE.id_of("P")
        res = {"raw_get": percentiles_us(_raw_get_times(fake, tstop, n))}
        link = hand.link
        loop = asyncio.get_running_loop()
        while link.drain() == link.max_drain:  # the raw client's traffic, seen by the hand
            pass
        res["link_get"] = percentiles_us(await loop.run_in_executor(
            None, _time, lambda: link.get(codec.PUCK_F1, tstop), n))
        res["link_group_p"] = percentiles_us(await loop.run_in_executor(
            None, _time, lambda: link.group_positions(p), n))
        for name, call in (("hand_get", lambda: hand.get_property(Motor.F1, "TSTOP")),
                           ("hand_positions", hand.read_positions)):
            xs = []
            for _ in range(n):
                t = time.perf_counter()
                await call()
                xs.append(time.perf_counter() - t)
            res[name] = percentiles_us(xs)
        count, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < 2.0:
            await hand.read_positions()
            count += 1
        res["positions_hz"] = {"rate_hz": count / (time.perf_counter() - t0)}
        return res
    finally:
        await hand.disconnect()
        fake.close()


def _raw_get_times(fake: VirtualFake, prop_id: int, n: int) -> list[float]:
    """A bare client on its own bus: send GET, block until F1's reply to it arrives."""
    raw = fake.open_bus()
    get = can.Message(arbitration_id=codec.node_id(codec.PUCK_F1), data=[prop_id],
                      is_extended_id=False)
    reply_id = codec.reply_id(codec.PUCK_F1, codec.Group.PROPERTY)

    def once() -> None:
        raw.send(get)
        while True:
            msg = raw.recv(1.0)
            if msg is None or (msg.arbitration_id == reply_id and msg.data[0] & 0x7F == prop_id):
                return

    try:
        return _time(once, n)
    finally:
        raw.shutdown()


def main(argv: list[str]) -> int:
    n = int(argv[0]) if argv else 2000
    for name, figures in asyncio.run(measure(n)).items():
        print(f"{name:16s} " + "  ".join(f"{k}={v:.1f}" for k, v in figures.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
