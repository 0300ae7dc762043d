"""``graspd fake-hand``: the protocol-faithful fake hand as its own process, on a pty.

``--model bh8-262`` serves the supervisory/RealTime ASCII protocol on a pty (open it with
pyserial at ``--baud``); ``--model bh8-280`` serves the four pucks behind an slcan adapter on a
pty (``can.Bus(interface="slcan", channel=PATH, bitrate=1000000)``). The pty path is the only
line printed on stdout; the process runs until SIGTERM or SIGINT and then exits 0.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType

from graspd.errors import InputError
from graspd.fake.clock import ScaledClock
from graspd.fake.faults import FaultPlan
from graspd.fake.hand_sim import HandSim
from graspd.fake.world import SAMPLES, World, sample_object
from graspd.kinematics import HandModel

_BAUDS = (600, 1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "fake-hand", help="run a protocol-faithful fake Barrett Hand on a pty",
        description="Run the fake hand in this process and print the pty path it serves. "
                    "bh8-262: RS-232 supervisory ASCII (pyserial); bh8-280: CAN pucks behind "
                    "an slcan adapter (python-can interface 'slcan', 1 Mbit/s). Runs until "
                    "SIGTERM or SIGINT.")
    p.add_argument("--model", required=True, choices=[m.value for m in HandModel])
    p.add_argument("--object", metavar="SAMPLE", choices=SAMPLES,
                   help=f"object under the palm ({', '.join(SAMPLES)})")
    p.add_argument("--fault", metavar="SPEC", action="append", default=[],
                   help="fault plan items, e.g. 'drop@3,delay_ms=300@4' (repeatable)")
    p.add_argument("--baud", type=int, default=9600, metavar="N",
                   help="bh8-262: the rate the hand starts at (its saved BAUD), default 9600")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="simulated time runs X times faster than real time (default 1)")
    p.add_argument("--no-echo-cr", action="store_true",
                   help="bh8-262: do not echo the CR that ends a command")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.baud not in _BAUDS:
        raise InputError(f"fake-hand: --baud must be one of {', '.join(map(str, _BAUDS))}")
    if not 0.01 <= args.speed <= 1000:
        raise InputError("fake-hand: --speed must be in 0.01..1000")
    faults = FaultPlan.parse(",".join(args.fault))
    world = World()
    if args.object:
        world.add_object(sample_object(args.object))
    model = HandModel(args.model)
    sim = HandSim(model, clock=ScaledClock(args.speed), world=world, faults=faults)
    stop: Callable[[], None]
    if model is HandModel.BH8_262:
        from graspd.fake.bh262 import Fake262, Fake262Options

        fake = Fake262(sim, faults, Fake262Options(baud=args.baud, echo_cr=not args.no_echo_cr))
        path = fake.open_pty()
        stop = fake.stop
    else:
        from graspd.fake.slcan_pty import serve_slcan_pty

        path, stop = serve_slcan_pty(sim, faults)
    done = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        done.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        sys.stdout.write(path + "\n")
        sys.stdout.flush()
        while not done.wait(0.5):
            pass
    finally:
        stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 0
