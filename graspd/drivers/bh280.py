"""BH8-280 driver: the Hand API over Puck CAN frames (any python-can interface).

Transport and threading: all bus I/O runs in ``bh280_link.PuckLink`` on one dedicated worker
thread (a single-worker executor), so the python-can bus is touched by one thread only and the
asyncio loop never blocks. There is no receive queue of our own: frames wait in the
interface's own buffer and are read with ``bus.recv`` under a deadline, the buffer is drained
(bounded) before every request, and python-can's unbounded ``AsyncBufferedReader`` is not used.
Motion waits poll MODE from the event loop (``asyncio.sleep`` between polls), so a ``stop()``
from another task gets onto the bus within one exchange.

What it does, following libbarrett and the BHand API (reference sections 2.7, 2.8, 4.4):

* ``initialize``: GET STAT of each puck; SET STAT 2 to sleeping ones, ``wake_spacing_s``
  apart; wait ``wake_time_s``; require STAT 2 within ``wake_window_s``. Then GET ROLE
  (must be BHAND), VERS (>= 132 picks the id table), CTS, IPNM; check that HOLD, CMD, MODE, P,
  T and SG have the same ids on all pucks; read HOLD, TSTOP (0 is replaced by pyHand's 50/150,
  since a move never ends with TSTOP 0), MV, MCV, OT and CT; then CMD=HI to F1, F2, F3 and wait,
  then HI to the spread and wait.
* A move is done when MODE is 0, or 3 on a puck whose HOLD is not 0.
* Temperature (TEMP, deg C) is checked before and after every motion and every 0.25 s during
  one: a puck at or above min(``can_max_temp_c``, its OTEMP) is a HandFaultError.
* ``preshape``: SET M per motor (BHand's GoToPosition; the puck runs its trapezoid), wait, and
  require every motor within ``can_position_tolerance_deg`` of its target.
* ``close_until_contact``: per finger SET HSG = threshold, TSTOP, MV = MCV = velocity, CMD=C;
  each finger is classified when it is first seen done: *contact* if its SG is above the
  threshold (the puck's HSG stop), else *limit* if it is within tolerance of its close target
  CT, else *stall* (stopped by TSTOP on something that did not load the gauge). HSG goes back
  to 0 (off, pyHand's default) and TSTOP/MV/MCV to their initial values afterwards.
* ``stop``: CMD=T then MODE=0 to the hand group 0x405.
* Any HandError (or cancellation) during a motion tries ``stop`` and re-raises; nothing is
  retried or resumed.

Positions are converted with ``kinematics.CountScale.bh280(CTS)`` (CTS read from each puck).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import math
from collections.abc import AsyncIterator, Awaitable, Callable, Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

import can

from graspd.drivers.api import (
    ALL_MOTORS,
    FINGERS,
    CloseParams,
    FingerResult,
    Hand,
    Motor,
    StopReason,
)
from graspd.drivers.bh280_link import PuckLink, check_ids
from graspd.errors import (
    CommunicationError,
    HandError,
    HandFaultError,
    HandTimeoutError,
    InputError,
)
from graspd.kinematics import CountScale, HandModel, LinkModel
from graspd.protocol import bh280 as codec

R = TypeVar("R")

TSTOP_DEFAULT_MS = {Motor.F1: 50, Motor.F2: 50, Motor.F3: 50, Motor.SPREAD: 150}  # pyHand
TEMP_CHECK_EVERY_S = 0.25  # how often a motion wait also reads TEMP


def puck_of(motor: Motor) -> int:
    """Puck id of a motor: F1..F3 -> 11..13, spread -> 14."""
    return int(motor) + 10


def motor_of(puck: int) -> Motor:
    return Motor(puck - 10)


class CanHand(Hand):
    """A BH8-280 on a python-can bus opened by ``open_bus`` (called in ``connect``)."""

    model = HandModel.BH8_280

    def __init__(self, open_bus: Callable[[], can.BusABC], *, host_id: int = 0,
                 exchange_timeout_s: float = 0.5, wake_time_s: float = 1.0,
                 wake_window_s: float = 1.0, wake_spacing_s: float = 0.01,
                 poll_interval_s: float = 0.025, max_temp_c: float = 65.0,
                 position_tolerance_deg: float = 3.0, links: LinkModel | None = None) -> None:
        self._open_bus = open_bus
        self.host_id = host_id
        self.exchange_timeout_s = exchange_timeout_s
        self.wake_time_s = wake_time_s
        self.wake_window_s = wake_window_s
        self.wake_spacing_s = wake_spacing_s
        self.poll_interval_s = poll_interval_s
        self.max_temp_c = max_temp_c
        self.position_tolerance_deg = position_tolerance_deg
        self.links = links or LinkModel()
        self._link: PuckLink | None = None
        self._executor: ThreadPoolExecutor | None = None
        self._tables: dict[int, codec.PropertyTable] = {}
        self._scales: dict[int, CountScale] = {}  # per puck, from its CTS at initialisation
        self._hold: dict[int, int] = {}
        self._saved: dict[str, dict[int, int]] = {}  # TSTOP, MV, MCV as found after init
        self._limits: dict[int, tuple[int, int]] = {}  # OT, CT per puck
        self._temp_limit: dict[int, float] = {}  # deg C, per puck
        self.ipnm: dict[int, int] = {}
        self.role: dict[int, int] = {}
        self.vers: dict[int, int] = {}
        self.initialized = False

    # -- plumbing ------------------------------------------------------------------------------

    @property
    def link(self) -> PuckLink:
        if self._link is None or self._link.closed:
            raise CommunicationError("BH8-280 is not connected")
        return self._link

    async def _run(self, fn: Callable[..., R], *args: Any) -> R:
        """Run one blocking link call on the bus thread."""
        if self._executor is None or self._link is None or self._link.closed:
            raise CommunicationError("BH8-280 is not connected")
        loop = asyncio.get_running_loop()
        try:
            return await loop.run_in_executor(self._executor, functools.partial(fn, *args))
        except HandError as err:  # the link says which puck; the fault must say which hand
            if str(err).startswith("BH8-280"):
                raise
            raise type(err)(f"BH8-280: {err}") from err

    def _table(self) -> codec.PropertyTable:
        if not self._tables:
            raise HandFaultError("BH8-280 is not initialized (property ids unknown)")
        return self._tables[codec.PUCK_F1]

    def _pid(self, name: str) -> int:
        return self._table().id_of(name)

    def _scale(self, puck: int) -> CountScale:
        scale = self._scales.get(puck)
        return scale if scale is not None else CountScale.for_model(self.model)

    def _to_deg(self, puck: int, counts: int) -> float:
        return self._scale(puck).to_deg(puck - 10, counts)

    def _to_counts(self, puck: int, deg: float) -> int:
        return self._scale(puck).to_counts(puck - 10, deg)

    def _require_initialized(self) -> None:
        self.link  # noqa: B018 - raises CommunicationError when not connected
        if not self.initialized:
            raise HandFaultError("BH8-280 is not initialized: run initialize (HI) first")

    async def _set(self, pucks: Iterable[int] | None, name: str, value: int,
                   table: codec.PropertyTable | None = None) -> None:
        """SET a property on each puck in ``pucks`` (None: one frame to the hand group), in
        one bus-thread job: the frames leave back to back, so fingers sent CMD start together
        (no thread round trip between them)."""
        table = table or self._table()
        pid, wide = table.id_of(name), table.is_wide(name)
        link = self.link
        pucks = None if pucks is None else list(pucks)
        targets = [link.to_hand()] if pucks is None else [link.to_puck(p) for p in pucks]

        def send_all() -> None:
            for target in targets:
                link.set(target, pid, value, wide)

        await self._run(send_all)
        if table.canonical(name) == "HOLD":
            for p in codec.HAND_PUCKS if pucks is None else pucks:
                self._hold[p] = value

    async def _group_get(self, name: str, pucks: Iterable[int] = codec.HAND_PUCKS
                         ) -> dict[int, int]:
        return await self._run(self.link.group_get, self._pid(name), tuple(pucks))

    @contextlib.asynccontextmanager
    async def _motion(self) -> AsyncIterator[None]:
        """Stop the motors if the block fails or is cancelled; never retry."""
        try:
            yield
        except (HandError, asyncio.CancelledError):
            await self._try_stop()
            raise

    async def _try_stop(self) -> None:
        with contextlib.suppress(HandError):
            await self.stop()

    # -- connection ----------------------------------------------------------------------------

    async def connect(self) -> None:
        if self._link is not None and not self._link.closed:
            return
        if self.host_id in codec.HAND_PUCKS:
            raise CommunicationError(
                f"host_id {self.host_id} is a hand puck's node id (use 0 or 6)")
        executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bh280-can")
        loop = asyncio.get_running_loop()
        try:
            bus = await loop.run_in_executor(executor, self._open_bus)
        except (can.CanError, OSError, ValueError, ImportError) as err:
            executor.shutdown(wait=False)
            raise CommunicationError(f"cannot open the CAN bus: {err}") from err
        self._executor = executor
        self._link = PuckLink(bus, self.host_id, self.exchange_timeout_s)
        self.initialized = False

    async def disconnect(self) -> None:
        try:
            await self._close_link()
        finally:
            self._run_exit_hooks()

    async def reconnect(self) -> None:
        """Close and connect again (only ever called by the user of the driver)."""
        with contextlib.suppress(HandError):
            await self._close_link()
        await self.connect()

    async def _close_link(self) -> None:
        if self._link is None:
            return
        try:
            if not self._link.closed:
                await self._try_stop()
                with contextlib.suppress(HandError):
                    await self._run(self._link.close)
        finally:
            self._link.closed = True
            if self._executor is not None:
                self._executor.shutdown(wait=False)
            self._link = None
            self._executor = None
            self.initialized = False

    # -- initialisation ------------------------------------------------------------------------

    async def _wake(self) -> None:
        """STAT 0 -> SET STAT 2 (spaced), wait, require STAT 2 (libbarrett ``Puck::wake``)."""
        link = self.link
        stat_id = codec.MONITOR_TABLE.id_of("STAT")  # same id in every table
        stats: dict[int, int] = {}
        for puck in codec.HAND_PUCKS:
            stats[puck] = await self._run(link.get, puck, stat_id)
        asleep = [p for p, s in stats.items() if s != codec.Stat.READY]
        for puck in asleep:
            await self._run(link.set, link.to_puck(puck), stat_id, codec.Stat.READY, False)
            await asyncio.sleep(self.wake_spacing_s)
        if not asleep:
            return
        await asyncio.sleep(self.wake_time_s)
        loop = asyncio.get_running_loop()
        window_end = loop.time() + self.wake_window_s
        for puck in asleep:
            while True:
                left = window_end - loop.time()
                probe = min(self.exchange_timeout_s, max(left, 0.001))
                stat = await self._run(link.try_get, puck, stat_id, probe)
                if stat == codec.Stat.READY:
                    break
                if loop.time() >= window_end:
                    said = "no answer" if stat is None else f"STAT {stat}"
                    raise HandFaultError(f"puck {puck} did not wake after SET STAT 2 ({said})")
                await asyncio.sleep(min(0.05, max(window_end - loop.time(), 0)))

    async def _identify(self) -> None:
        """ROLE, VERS, CTS, IPNM of each puck, and libbarrett's property-id check."""
        link = self.link
        tables: dict[int, codec.PropertyTable] = {}
        for puck in codec.HAND_PUCKS:
            role = await self._run(link.get, puck, codec.MONITOR_TABLE.id_of("ROLE"))
            vers = await self._run(link.get, puck, codec.MONITOR_TABLE.id_of("VERS"))
            if codec.role_kind(role) != codec.Role.BHAND:
                raise HandFaultError(
                    f"puck {puck} has ROLE {role} (role {codec.role_kind(role)}), not BHAND (5)")
            table = codec.motor_table(vers)
            if table is None:
                raise HandFaultError(
                    f"puck {puck} runs firmware VERS {vers}; VERS >= "
                    f"{codec.MIN_SUPPORTED_VERS} is required")
            tables[puck], self.role[puck], self.vers[puck] = table, role, vers
        check_ids(tables)
        self._tables = tables
        for puck in codec.HAND_PUCKS:
            cts = await self._run(link.get, puck, self._pid("CTS"))
            if cts <= 0:
                raise HandFaultError(f"puck {puck} reports CTS {cts} counts per revolution")
            self._scales[puck] = CountScale.for_model(self.model, cts)
            self.ipnm[puck] = await self._run(link.get, puck, self._pid("IPNM"))
        self._hold = await self._group_get("HOLD")
        tstop = await self._group_get("TSTOP")
        for puck, value in tstop.items():
            if value == 0:  # a move would never end (reference 4.4 item 6)
                value = TSTOP_DEFAULT_MS[motor_of(puck)]
                await self._set((puck,), "TSTOP", value)
                tstop[puck] = value
        self._saved = {"TSTOP": tstop, "MV": await self._group_get("MV"),
                       "MCV": await self._group_get("MCV")}
        ot, ct = await self._group_get("OT"), await self._group_get("CT")
        self._limits = {p: (ot[p], ct[p]) for p in codec.HAND_PUCKS}
        otemp = await self._group_get("OTEMP")
        self._temp_limit = {p: min(self.max_temp_c, t if t > 0 else math.inf)
                            for p, t in otemp.items()}

    async def initialize(self, deadline_s: float) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + deadline_s
        self.initialized = False
        async with self._motion():
            await self._wake()
            await self._identify()
            await self._check_temperature()
            for motor in FINGERS:
                await self._set((puck_of(motor),), "CMD", codec.Cmd.HI)
            await self._wait_done([puck_of(m) for m in FINGERS], deadline, "HI (fingers)")
            await self._set((codec.PUCK_SPREAD,), "CMD", codec.Cmd.HI)
            await self._wait_done([codec.PUCK_SPREAD], deadline, "HI (spread)")
        self.initialized = True

    # -- waiting -------------------------------------------------------------------------------

    def _done(self, puck: int, mode: int) -> bool:
        return mode == codec.Mode.IDLE or (mode == codec.Mode.PID and self._hold.get(puck, 0) != 0)

    async def _wait_done(self, pucks: Iterable[int], deadline: float, what: str,
                         on_done: Callable[[int], Awaitable[None]] | None = None) -> None:
        """Poll the group MODE until every puck in ``pucks`` is done, or the deadline passes."""
        loop = asyncio.get_running_loop()
        pending = set(pucks)
        next_temp = loop.time() + TEMP_CHECK_EVERY_S
        while pending:
            modes = await self._group_get("MODE")
            for puck in sorted(pending):
                if self._done(puck, modes[puck]):
                    pending.discard(puck)
                    if on_done is not None:
                        await on_done(puck)
            if not pending:
                break
            now = loop.time()
            if now >= deadline:
                busy = ", ".join(f"{motor_of(p).name} MODE {modes[p]}" for p in sorted(pending))
                raise HandTimeoutError(f"{what}: still moving at the deadline ({busy})")
            if now >= next_temp:
                await self._check_temperature()
                next_temp = now + TEMP_CHECK_EVERY_S
            await asyncio.sleep(min(self.poll_interval_s, max(deadline - now, 0.0)))
        await self._check_temperature()

    async def _check_temperature(self) -> None:
        """Any puck at or above its limit: min(can_max_temp_c, the puck's own OTEMP)."""
        temps = await self._group_get("TEMP")
        limit = {p: self._temp_limit.get(p, self.max_temp_c) for p in temps}
        hot = {p: t for p, t in temps.items() if t >= limit[p]}
        if hot:
            text = ", ".join(f"puck {p} at {t} °C (limit {limit[p]:g})"
                             for p, t in sorted(hot.items()))
            raise HandFaultError(f"over temperature: {text}")

    # -- motion --------------------------------------------------------------------------------

    def _check_target(self, motor: Motor, deg: float) -> int:
        puck = puck_of(motor)
        ot, ct = self._limits[puck]
        counts = self._to_counts(puck, deg)
        lo, hi = min(ot, ct), max(ot, ct)
        if not math.isfinite(deg) or not lo <= counts <= hi:
            raise InputError(
                f"{motor.name} target {deg:.1f} deg is outside its range "
                f"{self._to_deg(puck, lo):.1f}..{self._to_deg(puck, hi):.1f} deg; nothing moved")
        return counts

    async def _check_arrival(self, targets: Mapping[int, int], what: str) -> None:
        positions = await self._run(self.link.group_positions, self._pid("P"), tuple(targets))
        tol = self.position_tolerance_deg
        for puck, target in targets.items():
            err = self._to_deg(puck, positions[puck].position - target)
            if abs(err) > tol:
                raise HandFaultError(
                    f"{what}: {motor_of(puck).name} stopped at "
                    f"{self._to_deg(puck, positions[puck].position):.1f} deg, "
                    f"{abs(err):.1f} deg from its target {self._to_deg(puck, target):.1f} deg")

    async def preshape(self, spread_deg: float, finger_deg: Mapping[Motor, float],
                       deadline_s: float) -> None:
        self._require_initialized()
        wanted = {Motor.SPREAD: spread_deg, **{m: d for m, d in finger_deg.items()}}
        if any(m not in ALL_MOTORS for m in wanted):
            raise HandFaultError(f"preshape: unknown motors in {sorted(wanted)}")
        targets = {puck_of(m): self._check_target(m, d) for m, d in wanted.items()}
        deadline = asyncio.get_running_loop().time() + deadline_s
        async with self._motion():
            await self._check_temperature()
            await self._set(targets, "HSG", 0)
            for puck, counts in targets.items():
                await self._set((puck,), "M", counts)
            await self._wait_done(targets, deadline, "preshape")
            await self._check_arrival(targets, "preshape")

    async def close_until_contact(self, params: CloseParams) -> dict[Motor, FingerResult]:
        self._require_initialized()
        fingers = [m for m in FINGERS if m in params.velocity_deg_s]
        if set(params.velocity_deg_s) - set(FINGERS) or not fingers:
            raise InputError("close: velocities must be given for fingers F1..F3 only")
        if params.tstop_ms <= 0 or params.tstop_ms > 32767:
            raise InputError("close: tstop_ms must be 1..32767 (0 disables the stall stop)")
        full = self.model.facts.strain_full_scale
        if not 0 <= params.strain_threshold <= full:
            raise InputError(f"close: strain_threshold must be 0..{full}")
        mv: dict[int, int] = {}
        for m in fingers:
            v = params.velocity_deg_s[m]
            if not math.isfinite(v) or v <= 0:
                raise HandFaultError(f"close: {m.name} velocity {v} deg/s must be positive")
            mv[puck_of(m)] = max(1, min(32767, round(v * self._scale(puck_of(m)).per_deg(m)
                                                     / 1000.0)))
        pucks = list(mv)
        loop = asyncio.get_running_loop()
        deadline = loop.time() + params.deadline_s
        results: dict[Motor, FingerResult] = {}

        async def classify(puck: int) -> None:
            motor = motor_of(puck)
            pos = (await self._run(self.link.get_position, puck, self._pid("P"))).position
            sg = await self._run(self.link.get, puck, self._pid("SG"))
            ct = self._limits[puck][1]
            if params.strain_threshold > 0 and sg > params.strain_threshold:
                reason = StopReason.CONTACT
            elif abs(self._to_deg(puck, ct - pos)) <= self.position_tolerance_deg:
                reason = StopReason.LIMIT
            else:
                reason = StopReason.STALL
            results[motor] = FingerResult(motor, reason, self._to_deg(puck, pos), sg)

        try:
            async with self._motion():
                await self._check_temperature()
                for puck, velocity in mv.items():
                    await self._set((puck,), "HSG", params.strain_threshold)
                    await self._set((puck,), "TSTOP", params.tstop_ms)
                    await self._set((puck,), "MV", velocity)
                    await self._set((puck,), "MCV", velocity)
                await self._set(pucks, "CMD", codec.Cmd.C)
                await self._wait_done(pucks, deadline, "close until contact", classify)
        finally:
            with contextlib.suppress(HandError):
                await self._restore(pucks)
        return {m: results[m] for m in fingers}

    async def _restore(self, pucks: Iterable[int]) -> None:
        """HSG back to 0 (off) and TSTOP/MV/MCV to what initialize found."""
        for puck in pucks:
            await self._set((puck,), "HSG", 0)
            for name, values in self._saved.items():
                await self._set((puck,), name, values[puck])

    async def open(self, deadline_s: float) -> None:
        self._require_initialized()
        pucks = [puck_of(m) for m in FINGERS]
        deadline = asyncio.get_running_loop().time() + deadline_s
        async with self._motion():
            await self._check_temperature()
            await self._set(pucks, "HSG", 0)
            for puck in pucks:
                await self._set((puck,), "CMD", codec.Cmd.O)
            await self._wait_done(pucks, deadline, "open")
            await self._check_arrival({p: self._limits[p][0] for p in pucks}, "open")

    async def stop(self) -> None:
        """CMD=T and MODE=0 to the hand group, then a group GET of MODE to confirm."""
        table = self._tables.get(codec.PUCK_F1, codec.MOTOR_TABLE)
        link = self.link
        await self._run(link.set, link.to_hand(), table.id_of("CMD"), codec.Cmd.T, False)
        await self._run(link.set, link.to_hand(), table.id_of("MODE"), codec.Mode.IDLE, False)
        await self._expect_modes(codec.HAND_PUCKS, codec.Mode.IDLE, "stop", table)

    async def _expect_modes(self, pucks: Iterable[int], mode: int, what: str,
                            table: codec.PropertyTable | None = None) -> None:
        """A group GET of MODE (which also shows the SETs before it were received)."""
        pucks = tuple(pucks)
        modes = await self._run(self.link.group_get, (table or self._table()).id_of("MODE"),
                                pucks)
        wrong = {motor_of(p).name: modes[p] for p in pucks if modes[p] != mode}
        if wrong:
            raise HandFaultError(f"{what}: MODE {wrong} after the command (expected {mode})")

    async def hold(self, enable: bool) -> None:
        self._require_initialized()
        pucks = [puck_of(m) for m in FINGERS]
        async with self._motion():
            if enable:
                positions = await self._run(self.link.group_positions, self._pid("P"), pucks)
                for puck in pucks:
                    await self._set((puck,), "HOLD", 1)
                    await self._set((puck,), "P", positions[puck].position)
                    await self._set((puck,), "MODE", codec.Mode.PID)
            else:
                await self._set(pucks, "HOLD", 0)
                await self._set(pucks, "MODE", codec.Mode.IDLE)
            await self._expect_modes(pucks, codec.Mode.PID if enable else codec.Mode.IDLE,
                                     "hold")

    # -- reading -------------------------------------------------------------------------------

    async def read_positions(self) -> dict[Motor, float]:
        self._require_initialized()
        replies = await self._run(self.link.group_positions, self._pid("P"), codec.HAND_PUCKS)
        return {motor_of(p): self._to_deg(p, r.position) for p, r in sorted(replies.items())}

    async def read_strain(self) -> dict[Motor, int]:
        self._require_initialized()
        values = await self._group_get("SG")
        return {motor_of(p): values[p] for p in sorted(values) if motor_of(p) in FINGERS}

    async def read_temperature(self) -> float:
        self._require_initialized()
        return float(max((await self._group_get("TEMP")).values()))

    async def get_property(self, motor: Motor | None, name: str) -> int:
        if motor is None:
            raise HandFaultError("BH8-280 properties belong to a puck: name a motor")
        table = await self._puck_table(puck_of(motor))
        pid = table.id_of(name)
        puck = puck_of(motor)
        if table is not codec.MONITOR_TABLE and table.canonical(name) == "P":
            return (await self._run(self.link.get_position, puck, pid)).position
        return await self._run(self.link.get, puck, pid)

    async def set_property(self, motor: Motor | None, name: str, value: int) -> None:
        stat_id = codec.MONITOR_TABLE.id_of("STAT")
        if motor is None:  # one frame to the hand group, with the (common) motor table
            await self._set(None, name, value)
            await self._run(self.link.group_get, stat_id)
        else:  # like libbarrett's blocking SET: a GET STAT shows the puck has taken it
            puck = puck_of(motor)
            await self._set((puck,), name, value, await self._puck_table(puck))
            await self._run(self.link.get, puck, stat_id)

    async def _puck_table(self, puck: int) -> codec.PropertyTable:
        """The id table of one puck: the motor table once initialized, else Monitor if asleep."""
        if puck in self._tables:
            return self._tables[puck]
        stat = await self._run(self.link.get, puck, codec.MONITOR_TABLE.id_of("STAT"))
        if stat != codec.Stat.READY:
            return codec.MONITOR_TABLE
        vers = await self._run(self.link.get, puck, codec.MONITOR_TABLE.id_of("VERS"))
        table = codec.motor_table(vers)
        if table is None:
            raise HandFaultError(f"puck {puck} runs unsupported firmware VERS {vers}")
        return table
