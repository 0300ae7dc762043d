"""Fake BH8-280 pucks 11..14 on any python-can bus, driving one ``HandSim``.

``FakePucks(bus, sim, faults).start()`` (or ``VirtualFake(sim, faults)``, the same on a private
virtual channel) answers host frames the way the Puck 2 firmware does as far as
reference/barrett-protocol.md says (checklist 4.2), in one background thread, so it works under
synchronous and asyncio code alike and on any bus (``virtual`` in-process, or behind the slcan
pty bridge of ``slcan_pty``):

* host frames are accepted from node 0 or node 6, addressed to a puck (11..14) or to group 0
  (0x400) or group 5 (0x405); frames from any other node (the pucks' own replies on a shared
  virtual bus, WAM pucks, the safety broadcast 0x540) are ignored, as are malformed payloads;
* each puck starts in STAT 0 with the Monitor table (id 8 = LOCK); ``SET STAT 2`` makes it
  silent for ``wake_time_s`` and then STAT 2 with the motor table (VERS 175);
* a GET is answered at once (the thread blocks in ``bus.recv`` and replies on receipt, well
  under 1 ms on a virtual bus) on group 6, length 4 or 6 as the property is 16 or 32 bits; P is
  answered packed on group 3 (3 bytes, no secondary encoder); a group GET gets one reply per
  puck, in puck order;
* a SET is never answered; the only frames ever sent are replies (TACT = 2 on a puck whose ROLE
  has the Tact bit sends its 5 tactile frames);
* CMD HI/C/O/M/IC/IO/T/TC/TO/HOME, SET M, MODE 0/2/3/4/5 with E/P/V/T and packed torques (slot
  = PIDX) go to the sim, which reports MODE non-zero while moving and 0, or 3 with HOLD = 1,
  when done (checklist 4.2 items 10-11). Motion is ignored while the sim is over temperature
  (ERROR then reads 1); CMD RESET returns a puck to STAT 0.

Faults (``faults.FaultPlan``; "exchange N" is the N-th host frame addressed to the hand):
``drop`` sends no reply; ``delay_ms`` sends it late (from the same thread, so later frames keep
their order); ``garbage`` replaces each reply by a frame of the wrong length (and sends one even
to a SET); ``errorframe`` sends a bus-error frame (SocketCAN class BUSERROR|PROT) first;
``busoff`` sends a BUSOFF error frame instead of the reply and ``unplug`` nothing, and from then
on the pucks are deaf and mute; ``nowake`` keeps a puck in STAT 0; ``overtemp`` calls
``sim.force_overtemp()``; ``stall`` is the sim's own. A puck that loses the bus (unplug,
bus-off) switches its motor off: the fake's choice (the firmware's is not documented), so a
test can check that the hand is left stopped.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import threading
import time
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, field

import can

from graspd.fake.faults import ExchangeFaults, FaultClock, FaultPlan
from graspd.fake.hand_sim import HandSim, SimFault
from graspd.fake.hand_spec import MOTORS
from graspd.protocol import bh280 as codec
from graspd.protocol.bh280 import ERR_BUSERROR, ERR_BUSOFF, ERR_PROT

VERS = 175
CMD_NAMES = {codec.Cmd.HI: "HI", codec.Cmd.C: "C", codec.Cmd.O: "O", codec.Cmd.M: "M",
             codec.Cmd.IC: "IC", codec.Cmd.IO: "IO", codec.Cmd.T: "T", codec.Cmd.TC: "TC",
             codec.Cmd.TO: "TO", codec.Cmd.HOME: "HOME"}
# Properties the puck owns rather than the sim (the sim keeps motion and stored values).
_PROTOCOL_DEFAULTS = {"BAUD": 10000, "LOCK": 0, "ADDR": 0, "VALUE": 0, "CMD": 0, "SAVE": 0,
                      "LOAD": 0, "DEF": 0, "FIND": 0, "VBUS": 42, "VLOGIC": 5, "ILOGIC": 100,
                      "IMOTOR": 2048}
_NEVER_STORED = frozenset({"M"})  # write-only: starts a move


@dataclass
class _Puck:
    puck: int
    stat: int = codec.Stat.RESET
    wake_at: float | None = None  # wall time at which a pending wake-up completes
    never_wakes: bool = False

    @property
    def motor(self) -> int:
        return self.puck - 10

    def table(self) -> codec.PropertyTable:
        return codec.MOTOR_TABLE if self.stat == codec.Stat.READY else codec.MONITOR_TABLE


@dataclass(order=True)
class _Pending:
    due: float
    seq: int
    frames: list[can.Message] = field(compare=False)


class FakePucks:
    """Pucks 11..14 of one hand on ``bus``; ``start()`` runs them in a daemon thread."""

    def __init__(self, bus: can.BusABC, sim: HandSim, faults: FaultPlan | None = None, *,
                 wake_time_s: float = 1.0, tactile: bool = False,
                 pucks: Iterable[int] = codec.HAND_PUCKS) -> None:
        self.bus = bus
        self.sim = sim
        self.faults = faults or FaultPlan()
        self.wake_time_s = wake_time_s
        self.pucks = {p: _Puck(p, never_wakes=p in self.faults.nowake) for p in pucks}
        self.exchanges = 0
        self._fault_clock = FaultClock(sim.clock_s())  # fault plans' @Ts count from here
        self.replies_sent = 0
        self.dead = False  # unplugged or bus-off: deaf and mute for good
        self._pending: list[_Pending] = []
        self._seq = itertools.count()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._tactile = tactile
        for name in codec.MOTOR_TABLE.ids:
            high_word = name.endswith("2") and name[:-1] in codec.WIDE_PROPERTIES
            if not high_word and name not in _NEVER_STORED and not sim.has(1, name):
                sim.define(name, _PROTOCOL_DEFAULTS.get(name, 0))
        if tactile:
            for m in MOTORS:
                sim.set(m, "ROLE", sim.get(m, "ROLE") | codec.RoleOption.TACT)

    # -- life cycle ----------------------------------------------------------------------------

    def start(self) -> FakePucks:
        """Start answering (idempotent); returns self."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="fake280", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (the bus is the caller's to shut down)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def __enter__(self) -> FakePucks:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stat(self, puck: int) -> int:
        """The STAT puck ``puck`` would report now (for tests)."""
        p = self.pucks[puck]
        self._finish_wake(p, time.monotonic())
        return p.stat

    # -- the loop ------------------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            for p in self.pucks.values():
                self._finish_wake(p, now)
            while self._pending and self._pending[0].due <= now:
                self._send(heapq.heappop(self._pending).frames)
            timeout = 0.05
            if self._pending:
                timeout = min(timeout, max(0.0, self._pending[0].due - now))
            try:
                msg = self.bus.recv(timeout=timeout)
            except can.CanError:
                return  # the bus was shut down
            if msg is not None and not msg.is_error_frame and not msg.is_extended_id \
                    and not msg.is_remote_frame:
                self.handle(msg.arbitration_id, bytes(msg.data))

    def _exchange_faults(self) -> ExchangeFaults:
        """This exchange's faults: by its number, and by simulated time since creation."""
        return self._fault_clock.at(self.faults, self.exchanges, self.sim.clock_s())

    def _finish_wake(self, p: _Puck, now: float) -> None:
        if p.wake_at is not None and now >= p.wake_at:
            p.wake_at = None
            p.stat = codec.Stat.RESET if p.never_wakes else codec.Stat.READY

    def _send(self, frames: Iterable[can.Message]) -> None:
        for msg in frames:
            try:
                self.bus.send(msg)
            except can.CanError:
                return
            self.replies_sent += 1

    # -- one host frame ------------------------------------------------------------------------

    def handle(self, can_id: int, data: bytes) -> None:
        """Act on one received frame (also callable directly, e.g. from a test)."""
        if self.dead:
            return
        try:
            frame = codec.decode_host_frame(can_id, data)
        except codec.ProtocolError:
            return  # a real puck ignores what it cannot parse
        if frame is None:
            return
        targets = [p for p in self.pucks.values() if frame.addresses(p.puck)]
        if not targets:
            return
        self.exchanges += 1
        fault = self._exchange_faults()
        now = time.monotonic()
        if fault.overtemp:
            self.sim.force_overtemp()
        if fault.unplug or fault.busoff:
            self.dead = True
            self._all_off()
            if fault.busoff:
                self._send([_error_frame(ERR_BUSOFF)])
            return
        replies: list[can.Message] = []
        for p in targets:
            self._finish_wake(p, now)
            if p.wake_at is not None:
                continue  # transceiver restarting: silent
            replies.extend(self._act(p, frame.payload, frame.is_group))
        if fault.garbage:
            replies = [_garbled(m) for m in replies] or [_garbled(_reply(
                targets[0].puck, codec.Group.PROPERTY, b"\x80\x00\x00\x00"))]
        if fault.errorframe:
            replies.insert(0, _error_frame(ERR_BUSERROR | ERR_PROT))
        if fault.drop or not replies:
            return
        if fault.delay_s > 0:
            heapq.heappush(self._pending, _Pending(now + fault.delay_s, next(self._seq), replies))
        else:
            self._send(replies)

    def _act(self, p: _Puck, payload: codec.HostPayload, group: bool) -> list[can.Message]:
        if isinstance(payload, codec.GetRequest):
            return self._get(p, payload.prop_id)
        if isinstance(payload, codec.PackedTorques):
            if p.stat == codec.Stat.READY and group:
                slot = self.sim.get(p.motor, "PIDX")
                if 1 <= slot <= 4:
                    self._sim_set(p, "T", payload.torques[slot - 1])
            return []
        table = p.table()
        name = table.names.get(payload.prop_id)
        if name is not None:
            return self._set(p, name, payload.value)
        return []

    def _get(self, p: _Puck, prop_id: int) -> list[can.Message]:
        table = p.table()
        name = table.names.get(prop_id)
        if name is None:
            return []  # unknown id: no answer
        if name == "P" and table is codec.MOTOR_TABLE:
            data = codec.encode_packed_position(_clip22(self.sim.get(p.motor, "P")))
            return [_reply(p.puck, codec.Group.POSITION, data)]
        if name.endswith("2") and name[:-1] in codec.WIDE_PROPERTIES:
            value, wide = (self._value(p, name[:-1]) >> 16) & 0xFFFF, False
        else:
            value, wide = self._value(p, name), table.is_wide(name)
        mask = 0xFFFFFFFF if wide else 0xFFFF
        return [_reply(p.puck, codec.Group.PROPERTY,
                       codec.encode_set(prop_id, value & mask, wide))]

    def _value(self, p: _Puck, name: str) -> int:
        if name == "STAT":
            return p.stat
        if name == "ERROR":
            return 1 if self.sim.overtemp else self.sim.get(p.motor, "ERROR")
        if name == "MODE":
            return self.sim.mode(p.motor)
        return self.sim.get(p.motor, name) if self.sim.has(p.motor, name) else 0

    def _set(self, p: _Puck, name: str, value: int) -> list[can.Message]:
        if name == "STAT":
            if value == codec.Stat.READY and p.stat != codec.Stat.READY:
                p.wake_at = time.monotonic() + self.wake_time_s
            return []
        if p.stat != codec.Stat.READY:
            return []  # the Monitor only understands STAT
        if name == "CMD":
            if value == codec.Cmd.RESET:
                self.sim.command([p.motor], "T")
                p.stat = codec.Stat.RESET
            elif value in CMD_NAMES:
                self._command(p, CMD_NAMES[codec.Cmd(value)])
            return []
        if name == "TACT" and value == codec.Tact.FULL:
            return self._tactile_frames(p)
        if name in ("M", "MODE") and self.sim.overtemp and value != 0:
            return []  # motion refused while over temperature
        self._sim_set(p, name, value)
        return []

    def _command(self, p: _Puck, cmd: str) -> None:
        with contextlib.suppress(SimFault):  # over temperature: refused (ERROR reads 1)
            self.sim.command([p.motor], cmd)

    def _sim_set(self, p: _Puck, name: str, value: int) -> None:
        # read-only, out of range or refused: the puck keeps its value
        with contextlib.suppress(KeyError, ValueError, SimFault):
            self.sim.set(p.motor, name, value)

    def _tactile_frames(self, p: _Puck) -> list[can.Message]:
        if not self.sim.get(p.motor, "ROLE") & codec.RoleOption.TACT:
            return []
        sg = self.sim.get(p.motor, "SG") if p.motor != 4 else 0
        cells = [min(codec.TACTILE_MAX, sg if 8 <= i < 16 else 0) for i in
                 range(codec.TACTILE_CELLS)]
        return [_reply(p.puck, codec.Group.TACT_FULL, f) for f in codec.encode_tactile(cells)]

    def _all_off(self) -> None:
        self.sim.command([p.motor for p in self.pucks.values()], "T")


def _reply(puck: int, group: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=codec.reply_id(puck, group), data=data,
                       is_extended_id=False)


def _garbled(msg: can.Message) -> can.Message:
    """The same id with a payload of a length no reader accepts (5 bytes)."""
    data = (bytes(msg.data) + b"\xff" * 5)[:5]
    return can.Message(arbitration_id=msg.arbitration_id, data=data, is_extended_id=False)


def _error_frame(err_class: int) -> can.Message:
    return can.Message(arbitration_id=err_class, is_error_frame=True, data=bytes(8),
                       is_extended_id=False)


def _clip22(value: int) -> int:
    return max(codec.POSITION_MIN, min(codec.POSITION_MAX, value))


class VirtualFake:
    """FakePucks on a private python-can ``virtual`` channel; ``open_bus()`` gives host buses.

    This is the in-process fake 280 (e.g. ``CanHand(fake.open_bus)``); ``close()`` stops the
    pucks and frees the channel.
    """

    def __init__(self, sim: HandSim, faults: FaultPlan | None = None, *,
                 wake_time_s: float = 1.0, tactile: bool = False) -> None:
        self.channel = f"graspd-fake280-{uuid.uuid4().hex}"
        self._bus = can.Bus(interface="virtual", channel=self.channel)
        self.pucks = FakePucks(self._bus, sim, faults, wake_time_s=wake_time_s,
                               tactile=tactile).start()

    def open_bus(self) -> can.BusABC:
        """A new host-side bus on the fake's channel."""
        return can.Bus(interface="virtual", channel=self.channel)

    def close(self) -> None:
        self.pucks.stop()
        self._bus.shutdown()
