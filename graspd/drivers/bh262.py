"""BH8-262 driver: the Hand API over RS-232 supervisory ASCII (reference section 1).

Exchanges are strictly one at a time (an asyncio lock): write one command line, read its echo
and reply up to the ``=> `` prompt, under a deadline (``exchange_timeout_s`` for property
traffic, the caller's deadline for blocking motion). On a timeout, garbage or a wrong echo
the driver sends ``T`` (stop all motors) if the link still works, marks the line for a resync
(a bare CR, read to the prompt) before the next exchange, and raises -- it never retries,
reconnects or resumes a motion by itself; :meth:`SerialHand.reconnect` is only called by its
user. ``ERR 16`` after a close or a move onto an object means "stopped outside MPE", which is
normal when grasping and is not raised from :meth:`close_until_contact`.

Close-until-contact classifies each finger after the blocking close returns (reference
section 1.6): **contact** if its SG is above the strain threshold (HSG stopped it), else
**limit** if it ended within MPE of its close target CT (nothing in the way), else **stall**
(stalled for TSTOP ms without enough strain: a low-friction or soft contact, an obstacle
below the gauge, a jammed finger).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Mapping

from graspd.drivers.api import (
    FINGERS,
    CloseParams,
    FingerResult,
    Hand,
    Motor,
    StopReason,
)
from graspd.drivers.serial_transport import SerialTransport
from graspd.errors import (
    CommunicationError,
    HandError,
    HandFaultError,
    HandTimeoutError,
    InputError,
    ProtocolError,
)
from graspd.kinematics import CountScale, HandModel, LinkModel
from graspd.protocol import bh262 as codec

VEL_COUNTS_S_PER_UNIT = 100.0  # MCV/MOV: counts per 10 ms (the fake's reading, see sim.py)
MCV_RANGE = (16, 4080)
HSG_RANGE = (0, 256)
ERR_MEANINGS = {16: "couldn't reach position", 7: "over temperature"}


def _describe(err: int) -> str:
    meaning = ERR_MEANINGS.get(err)
    return f"ERR {err}" + (f" ({meaning})" if meaning else "")


class SerialHand(Hand):
    """A BarrettHand BH8-262 on a serial port (any pyserial URL)."""

    model = HandModel.BH8_262

    def __init__(self, url: str, *, baud: int = 9600, exchange_timeout_s: float = 0.5,
                 resync_quiet_s: float = 0.05, baud_switch_wait_s: float = 1.0,
                 stop_timeout_s: float = 1.0, links: LinkModel | None = None) -> None:
        self.url = url
        self.baud = baud
        self.exchange_timeout_s = exchange_timeout_s
        self.resync_quiet_s = resync_quiet_s
        self.baud_switch_wait_s = baud_switch_wait_s
        self.stop_timeout_s = stop_timeout_s
        self.links = links or LinkModel()
        self.scale = CountScale.for_model(self.model)
        self._transport: SerialTransport | None = None
        self._parser = codec.ReplyParser()
        self._lock = asyncio.Lock()
        self._needs_resync = True
        self._ct: dict[Motor, int] = {}
        self._mpe: dict[Motor, int] = {}

    # ---- connection ------------------------------------------------------------------------

    async def connect(self) -> None:
        """Open the port and resynchronise (flush, bare CR, read to the prompt); no motion."""
        if self._transport is not None and self._transport.is_open:
            return
        transport = SerialTransport(self.url, self.baud)
        await transport.open()
        self._transport = transport
        self._needs_resync = True
        try:
            async with self._lock:
                await self._resync(self.exchange_timeout_s)
        except HandError:
            self._close_transport()
            raise

    async def reconnect(self) -> None:
        """Close and connect again (only ever called by the user of the driver)."""
        self._close_transport()
        await self.connect()

    async def disconnect(self) -> None:
        """Stop the motors if the hand still answers, then close the port."""
        try:
            if self._transport is not None:
                with contextlib.suppress(HandError):
                    await self.stop()
                self._close_transport()
        finally:
            self._run_exit_hooks()

    def _close_transport(self) -> None:
        if self._transport is not None:
            self._transport.close()
        self._transport = None
        self._parser.reset()
        self._needs_resync = True

    @property
    def connected(self) -> bool:
        return self._transport is not None and self._transport.is_open

    def _link(self) -> SerialTransport:
        if self._transport is None:
            raise CommunicationError(f"BH8-262 on {self.url} is not connected")
        return self._transport

    # ---- exchanges -------------------------------------------------------------------------

    async def _resync(self, timeout_s: float) -> None:
        """Discard input until the line is quiet, send a bare CR, read until a prompt followed
        by ``resync_quiet_s`` of quiet (so a banner or a late reply is never taken for it)."""
        link = self._link()
        self._parser.reset()
        try:
            async with asyncio.timeout(timeout_s):
                await self._drain_until_quiet(link)
                link.write(codec.CR)
                await self._read_to_prompt_and_quiet(link)
        except TimeoutError as err:
            raise HandTimeoutError(
                f"BH8-262 on {self.url}: no prompt within {timeout_s:.2f} s (wrong port, baud "
                f"{self.baud} or hand off?)") from err
        self._needs_resync = False

    async def _drain_until_quiet(self, link: SerialTransport) -> None:
        link.reset_input()
        while True:
            try:
                async with asyncio.timeout(self.resync_quiet_s):
                    await link.read_some()
            except TimeoutError:
                return

    async def _read_to_prompt_and_quiet(self, link: SerialTransport) -> None:
        tail = b""
        while True:
            data = await link.read_some()
            tail = (tail + data)[-len(codec.PROMPT):]
            if tail == codec.PROMPT:
                try:
                    async with asyncio.timeout(self.resync_quiet_s):
                        more = await link.read_some()
                except TimeoutError:
                    return
                tail = (tail + more)[-len(codec.PROMPT):]
                if tail == codec.PROMPT:
                    continue

    async def _exchange(self, line: bytes, timeout_s: float, *, what: str = "") -> codec.Reply:
        """Send one command line and return its reply (``reply.error`` set on ERR n)."""
        async with self._lock:
            link = self._link()
            if self._needs_resync:
                await self._resync(self.exchange_timeout_s)
            try:
                async with asyncio.timeout(timeout_s):
                    event = await self._send_and_read(link, line)
            except TimeoutError as err:
                await self._stop_after_failure(link)
                raise HandTimeoutError(
                    f"BH8-262: no reply to {what or line.decode().strip()!r} within "
                    f"{timeout_s:.2f} s") from err
            except ProtocolError as err:
                await self._stop_after_failure(link)
                raise ProtocolError(
                    f"BH8-262: bad reply to {what or line.decode().strip()!r}: {err}") from err
            except CommunicationError:
                self._needs_resync = True
                raise
            except asyncio.CancelledError:
                self._needs_resync = True
                self._parser.reset()
                raise
        if not isinstance(event, codec.Reply):
            raise ProtocolError(f"BH8-262: unexpected RealTime answer to {line!r}")
        return event

    async def _send_and_read(self, link: SerialTransport, line: bytes) -> codec.Event:
        self._parser.expect_reply(line)
        link.write(line)
        while True:
            data = await link.read_some()
            events = self._parser.feed(data)
            if events:
                link.unread(self._parser.leftover)
                return events[0]

    async def _stop_after_failure(self, link: SerialTransport) -> None:
        """Best effort after a failed exchange: stop every motor, leave the line to resync."""
        self._needs_resync = True
        self._parser.reset()
        if not link.is_open:
            return
        with contextlib.suppress(HandError, TimeoutError, OSError):
            link.reset_input()
            link.write(codec.STOP)
            async with asyncio.timeout(self.stop_timeout_s):
                await self._read_to_prompt_and_quiet(link)
            self._needs_resync = False

    async def _command(self, line: bytes, timeout_s: float, *, allow: tuple[int, ...] = (),
                       what: str = "") -> codec.Reply:
        reply = await self._exchange(line, timeout_s, what=what)
        if reply.error is not None and reply.error not in allow:
            raise HandFaultError(
                f"BH8-262 refused {what or line.decode().strip()!r}: {_describe(reply.error)}")
        return reply

    async def _values(self, motors: tuple[int, ...] | None, name: str) -> tuple[int, ...]:
        line = codec.encode_fget(motors, name)
        values = (await self._command(line, self.exchange_timeout_s)).values()
        want = 4 if motors is None else len(set(motors))
        if len(values) != want:
            raise ProtocolError(f"BH8-262: FGET {name} gave {len(values)} values, expected {want}")
        return values

    # ---- the Hand API ----------------------------------------------------------------------

    async def initialize(self, deadline_s: float) -> None:
        """HI (fingers, then spread; seconds), then cache CT and MPE of the fingers."""
        await self._command(codec.encode_command("HI"), deadline_s)
        await self._refresh_limits()

    async def _refresh_limits(self) -> None:
        ct = await self._values(FINGERS, "CT")
        mpe = await self._values(FINGERS, "MPE")
        self._ct = dict(zip(FINGERS, ct, strict=True))
        self._mpe = dict(zip(FINGERS, mpe, strict=True))

    async def preshape(self, spread_deg: float, finger_deg: Mapping[Motor, float],
                       deadline_s: float) -> None:
        """Set DP of each motor, then one blocking M for all of them (BHS
        GoToDifferentPositions); ERR 16 here means something blocked the preshape."""
        targets = {Motor.SPREAD: self.scale.to_counts(Motor.SPREAD, spread_deg)}
        for m, deg in finger_deg.items():
            if m not in FINGERS:
                raise InputError(f"preshape: {m!r} is not a finger")
            targets[m] = self.scale.to_counts(m, deg)
        for m, counts in targets.items():
            if not 0 <= counts <= 30000:
                raise InputError(f"preshape: {m.name} target {counts} counts is out of range")
        for m, counts in sorted(targets.items()):
            await self._command(codec.encode_fset([m], {"DP": counts}), self.exchange_timeout_s)
        reply = await self._command(codec.encode_command("M", list(targets)), deadline_s,
                                    allow=(codec.ERR16,))
        if reply.error == codec.ERR16:
            raise HandFaultError("BH8-262 preshape: a motor could not reach its position "
                                 "(ERR 16)")

    async def close_until_contact(self, params: CloseParams) -> dict[Motor, FingerResult]:
        """Close the fingers of ``params.velocity_deg_s`` at their velocities with HSG = the
        strain threshold and TSTOP; classify each (module docstring)."""
        fingers = tuple(sorted(params.velocity_deg_s))
        if not fingers or any(m not in FINGERS for m in fingers):
            raise InputError("close_until_contact: velocities must be given for fingers only")
        if not HSG_RANGE[0] <= params.strain_threshold <= HSG_RANGE[1]:
            raise InputError(f"close_until_contact: strain threshold {params.strain_threshold} "
                             f"outside {HSG_RANGE[0]}..{HSG_RANGE[1]}")
        if not 0 <= params.tstop_ms <= 65535:
            raise InputError(f"close_until_contact: TSTOP {params.tstop_ms} ms out of range")
        mcv = {m: self._velocity_units(params.velocity_deg_s[m]) for m in fingers}
        if not self._ct:
            await self._refresh_limits()
        common = {"HSG": params.strain_threshold, "TSTOP": params.tstop_ms}
        if len(set(mcv.values())) == 1:
            await self._command(codec.encode_fset(fingers, {"MCV": mcv[fingers[0]], **common}),
                                self.exchange_timeout_s)
        else:
            await self._command(codec.encode_fset(fingers, common), self.exchange_timeout_s)
            for m in fingers:
                await self._command(codec.encode_fset([m], {"MCV": mcv[m]}),
                                    self.exchange_timeout_s)
        await self._command(codec.encode_command("C", fingers), params.deadline_s,
                            allow=(codec.ERR16,), what="close")
        pos = await self._values(fingers, "P")
        sg = await self._values(fingers, "SG")
        out: dict[Motor, FingerResult] = {}
        for m, p, s in zip(fingers, pos, sg, strict=True):
            if s > params.strain_threshold:
                reason = StopReason.CONTACT
            elif p >= self._ct[m] - self._mpe[m]:
                reason = StopReason.LIMIT
            else:
                reason = StopReason.STALL
            out[m] = FingerResult(m, reason, self.scale.to_deg(m, p), s)
        return out

    def _velocity_units(self, deg_s: float) -> int:
        units = round(deg_s * self.scale.finger_counts_per_deg / VEL_COUNTS_S_PER_UNIT)
        if not MCV_RANGE[0] <= units <= MCV_RANGE[1]:
            lo = MCV_RANGE[0] * VEL_COUNTS_S_PER_UNIT / self.scale.finger_counts_per_deg
            hi = MCV_RANGE[1] * VEL_COUNTS_S_PER_UNIT / self.scale.finger_counts_per_deg
            raise InputError(f"finger velocity {deg_s:g} deg/s outside {lo:g}..{hi:g} deg/s")
        return units

    async def open(self, deadline_s: float) -> None:
        """Open the three fingers to OT (spread stays); blocks until done."""
        await self._command(codec.encode_command("O", FINGERS), deadline_s,
                            allow=(codec.ERR16,), what="open")

    async def stop(self) -> None:
        """``T``: every motor off at once. If another exchange is in flight (a blocking
        move), ``T`` is written straight away and the line is left to resync."""
        link = self._link()
        if self._lock.locked():
            link.write(codec.STOP)
            self._needs_resync = True
            return
        await self._command(codec.STOP, self.stop_timeout_s, what="stop")

    async def hold(self, enable: bool) -> None:
        """HOLD = 1 and a zero step (servo here), or HOLD = 0 and T (motors off)."""
        await self._command(codec.encode_fset(FINGERS, {"HOLD": int(enable)}),
                            self.exchange_timeout_s)
        if enable:
            await self._command(codec.encode_command("IC", FINGERS, 0), self.exchange_timeout_s,
                                allow=(codec.ERR16,))
        else:
            await self._command(codec.encode_command("T", FINGERS), self.exchange_timeout_s)

    async def read_positions(self) -> dict[Motor, float]:
        """``FGET P``: F1 F2 F3 S in degrees."""
        values = await self._values(None, "P")
        return {m: self.scale.to_deg(m, v) for m, v in zip(Motor, values, strict=True)}

    async def read_strain(self) -> dict[Motor, int]:
        values = await self._values(FINGERS, "SG")
        return dict(zip(FINGERS, values, strict=True))

    async def read_temperature(self) -> float:
        """``PGET TEMP`` / 10, degrees C."""
        reply = await self._command(codec.encode_pget("TEMP"), self.exchange_timeout_s)
        values = reply.values()
        if len(values) != 1:
            raise ProtocolError(f"BH8-262: PGET TEMP gave {reply.text!r}")
        return values[0] / 10.0

    async def get_property(self, motor: Motor | None, name: str) -> int:
        try:
            line = codec.encode_pget(name) if motor is None else codec.encode_fget([motor], name)
        except ValueError as err:
            raise InputError(f"get_property: {err}") from None
        values = (await self._command(line, self.exchange_timeout_s)).values()
        if len(values) != 1:
            raise ProtocolError(f"BH8-262: {name} gave {len(values)} values")
        return values[0]

    async def set_property(self, motor: Motor | None, name: str, value: int) -> None:
        try:
            line = (codec.encode_pset({name: value}) if motor is None
                    else codec.encode_fset([motor], {name: value}))
        except ValueError as err:
            raise InputError(f"set_property: {err}") from None
        if name == "BAUD" and motor is None:
            await self.change_baud(value * 100)
            return
        await self._command(line, self.exchange_timeout_s)
        if name in ("CT", "MPE"):
            self._ct.clear()

    async def change_baud(self, baud: int) -> None:
        """``PSET BAUD``, switch the host port, wait, flush, bare CR (BHS ``HandBaud``)."""
        if baud % 100:
            raise InputError(f"baud {baud} is not a multiple of 100")
        await self._command(codec.encode_pset({"BAUD": baud // 100}), self.exchange_timeout_s)
        link = self._link()
        await link.drain()
        link.set_baud(baud)
        self.baud = baud
        await asyncio.sleep(self.baud_switch_wait_s)
        async with self._lock:
            await self._resync(self.exchange_timeout_s)
