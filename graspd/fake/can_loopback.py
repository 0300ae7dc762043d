"""The fake BH8-280 pucks answering on the caller's own thread: a loopback CAN bus.

:class:`LoopbackFake` is :class:`~graspd.fake.bh280.VirtualFake` without the threads: the
host's ``send`` hands the frame to :meth:`FakePucks.handle <graspd.fake.bh280.FakePucks.handle>`
at once and the replies wait in the host's receive queue, so a ``GET`` is answered before
``recv`` is called. Nothing ever blocks and nothing runs concurrently, which is what simulated
time needs (``graspd trials``: with the :class:`~graspd.fake.virtual_time.VirtualTimeLoop`
running executor work inline, the whole rig is one thread). Faults that need the pucks' own
clock (``delay_ms``) are not supported here; a dropped reply is an exchange timeout as on a
real bus, waited out in real time.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import can

from graspd.fake.bh280 import FakePucks
from graspd.fake.faults import FaultPlan
from graspd.fake.hand_sim import HandSim


class _PuckSide(can.BusABC):
    """What the pucks send on: straight into the host's receive queue."""

    def __init__(self, inbox: deque[can.Message]) -> None:
        super().__init__(channel="loopback-pucks")
        self._inbox = inbox

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._inbox.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


class _HostSide(can.BusABC):
    """The host's bus: sending runs the pucks; receiving never waits."""

    def __init__(self, fake: LoopbackFake) -> None:
        super().__init__(channel="loopback-host")
        self._fake = fake
        self._inbox: deque[can.Message] = fake.inbox

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not (msg.is_error_frame or msg.is_extended_id or msg.is_remote_frame):
            self._fake.pucks.handle(msg.arbitration_id, bytes(msg.data))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return (self._inbox.popleft() if self._inbox else None), False


class LoopbackFake:
    """FakePucks behind a loopback bus; ``open_bus()`` gives the host's end (one at a time)."""

    def __init__(self, sim: HandSim, faults: FaultPlan | None = None, **kw: Any) -> None:
        if faults is not None and faults.delay_s:
            raise ValueError("the loopback fake cannot delay replies (no thread to send them)")
        self.inbox: deque[can.Message] = deque()
        self._side = _PuckSide(self.inbox)
        self.pucks = FakePucks(self._side, sim, faults, wake_time_s=0.0, **kw)

    def open_bus(self) -> can.BusABC:
        self.inbox.clear()
        return _HostSide(self)

    def close(self) -> None:
        self.inbox.clear()
        self._side.shutdown()
