"""The fake BH8-262: supervisory ASCII and RealTime byte for byte, on a pty, over a HandSim.

A thread owns the pty master and behaves as reference section 4.1 says:

* 8N1 at ``options.baud`` (9600 unless a saved BAUD is emulated); with ``pace`` every byte
  takes its wire time (10 bits) in both directions, so timing matches a real line; with
  ``check_line_rate`` input is ignored while the client's termios rate differs from the
  hand's, and what it sends then arrives as 0xFF bytes (what a mismatched rate looks like:
  nothing intelligible in either direction).
* Power-up and ``RESET`` print the banner (containing ``BarrettHand Firmware`` then LF), then
  the prompt ``=> ``.
* Every received character is echoed at once; LF is ignored (not echoed, not part of a
  command, so no LF ever appears in an echo); CR is echoed when ``echo_cr`` (the reference
  leaves it open; the default echoes it).
* On CR the line runs: replies are ``LF CR <data> LF CR =>_``, no data gives ``LF CR =>_``,
  errors ``LF CR ERR n LF CR =>_``. Motion commands block: the prompt comes only when every
  selected motor has stopped; a position move that ends outside MPE answers ERR 16. With
  ``abort_on_input`` a byte arriving during a blocking move terminates that move at once (as
  T would; the byte is then read as the start of the next command) -- the real firmware's
  behaviour here is not documented.
* Prefixes 1-4, S, G, combinations, none = all; FSET/PSET with several pairs; FGET with one
  value per selected motor in motor order (no prefix: F1 F2 F3 S).
* ``PSET BAUD n`` answers at the old rate, then switches to n*100 baud.
* ``<m>LOOP`` answers ``*``; then blocks ``C``/``c``/``A``/``a`` (not echoed) carry the
  items of reference section 1.8; Ctrl-C leaves RealTime, stops the LOOP motors and (with
  ``prompt_after_loop_exit``) prints ``LF CR =>_``. LCV commands the velocity in 4.4 fixed
  point 262 velocity units (counts per 10 ms) times LCVC; LFV reports it the same way divided
  by LFVC; LFT is the temperature in degrees C (1 byte) or tenths of a degree (2 bytes).

Error numbers other than 16 are not documented; the fake uses 1 unknown command, 2 bad
argument or property, 3 value out of range, 4 read-only property, 7 over temperature.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import termios
import threading
import time
from collections import deque
from dataclasses import dataclass, field

from graspd.fake.faults import ExchangeFaults, FaultClock, FaultPlan
from graspd.fake.hand_sim import HandSim, SimFault
from graspd.fake.pty import open_raw_pty
from graspd.kinematics import HandModel
from graspd.protocol import bh262 as codec

ERR_UNKNOWN = 1
ERR_ARGUMENT = 2
ERR_RANGE = 3
ERR_READ_ONLY = 4
BAUD_VALUES = (6, 12, 24, 48, 96, 192, 384, 576, 1152)  # PSET BAUD accepts these (x100)
MOTION = frozenset({"HI", "C", "O", "M", "HOME", "IC", "IO", "TC", "TO"})
GARBAGE = b"\xff\xfe\x00\x9c#!\xff\n\r\xfe=> "

_BAUD_CONST = {b: getattr(termios, f"B{b}") for b in (
    600, 1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400)}


@dataclass(frozen=True)
class Fake262Options:
    """How the fake behaves where the reference is uncertain or tests need speed."""

    baud: int = 9600
    echo_cr: bool = True
    pace: bool = True
    check_line_rate: bool = True
    abort_on_input: bool = True
    prompt_after_loop_exit: bool = True
    lft_width: int = 1
    banner: bytes = b"\n\rBarrettHand Firmware Version 4.4 (graspd fake BH8-262)\n\r"


class _Unplugged(Exception):
    """Raised inside the fake thread when the fault plan pulls the cable."""


@dataclass
class _Line:
    """The wire: paces bytes at the line rate in both directions."""

    fd: int
    baud: int
    pace: bool
    rx_free: float = 0.0
    tx_free: float = 0.0
    written: int = field(default=0)

    @property
    def char_s(self) -> float:
        return 10.0 / self.baud

    def arrival(self, read_at: float) -> float:
        """When a byte the host wrote (seen at ``read_at``) has fully arrived."""
        if not self.pace:
            return read_at
        self.rx_free = max(read_at, self.rx_free) + self.char_s
        return self.rx_free

    def send(self, data: bytes, not_before: float = 0.0) -> None:
        """Write ``data``, each byte when its frame would have finished."""
        if not data:
            return
        if not self.pace:
            self._write(data)
            return
        start = max(time.monotonic(), self.tx_free, not_before)
        due = [start + (i + 1) * self.char_s for i in range(len(data))]
        self.tx_free = due[-1]
        i = 0
        while i < len(data):
            now = time.monotonic()
            j = i
            while j < len(data) and due[j] <= now:
                j += 1
            if j > i:
                self._write(data[i:j])
                i = j
            else:
                time.sleep(max(0.0, due[i] - now))

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.fd, view)
            except BlockingIOError:
                select.select([], [self.fd], [], 0.05)
                continue
            except OSError as err:
                raise _Unplugged from err
            view = view[n:]
            self.written += n


class Fake262:
    """The BH8-262 front end on a pty; ``open_pty()`` starts it and returns the slave path."""

    def __init__(self, sim: HandSim, faults: FaultPlan | None = None,
                 options: Fake262Options | None = None) -> None:
        if sim.model is not HandModel.BH8_262:
            raise ValueError("Fake262 needs a bh8-262 HandSim")
        self.sim = sim
        self.faults = faults or FaultPlan()
        self.options = options or Fake262Options()
        self.exchanges = 0
        self._fault_clock = FaultClock(sim.clock_s())  # fault plans' @Ts count from here
        self.path = ""
        self.unplugged = False
        self._master = -1
        self._slave = -1
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._line: _Line | None = None
        self._inbox: deque[tuple[int, float]] = deque()
        self._saved: dict[int, dict[str, int]] = {}
        self._loop_cfg: codec.LoopConfig | None = None
        self._last_p: dict[int, int] = {}
        self._loop_buf = bytearray()
        self._new_baud: int | None = None
        self.error: BaseException | None = None

    # ---- life ------------------------------------------------------------------------------

    def open_pty(self) -> str:
        """Create the pty, print the banner, start serving; returns the slave device path."""
        if self._thread is not None:
            return self.path
        master, slave, self.path = open_raw_pty()
        attrs = termios.tcgetattr(slave)
        speed = _BAUD_CONST.get(self.options.baud, termios.B9600)
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._line = _Line(master, self.options.baud, self.options.pace)
        self._thread = threading.Thread(target=self._run, name="fake262", daemon=True)
        self._thread.start()
        return self.path

    def stop(self) -> None:
        """Stop serving and close the pty (the client then sees the line vanish)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._close_fds()

    @property
    def baud(self) -> int:
        return self._line.baud if self._line else self.options.baud

    def _close_fds(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1

    # ---- the thread ----------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._send(self.options.banner + codec.PROMPT)
            buf = bytearray()
            while not self._stop.is_set():
                data = self._next_bytes()
                if data is None:
                    continue
                for b in data:
                    self._on_byte(b, buf)
        except _Unplugged:
            self.unplugged = True
            self._close_fds()
        except BaseException as err:  # keep the cause for tests; the line just goes dead
            self.error = err
            self._close_fds()

    def _next_bytes(self, wait_s: float = 0.05) -> bytes | None:
        """The next received bytes, paced to the line rate (None if nothing came)."""
        if not self._inbox:
            self._read_input(wait_s)
        if not self._inbox:
            return None
        out = bytearray()
        while self._inbox:
            b, due = self._inbox[0]
            now = time.monotonic()
            if due > now:
                if out:
                    break
                time.sleep(due - now)
            self._inbox.popleft()
            out.append(b)
        return bytes(out)

    def _read_input(self, wait_s: float) -> None:
        try:
            ready, _, _ = select.select([self._master], [], [], wait_s)
        except (OSError, ValueError) as err:
            raise _Unplugged from err
        if not ready:
            return
        try:
            data = os.read(self._master, 4096)
        except BlockingIOError:
            return
        except OSError as err:
            if err.errno == errno.EIO:  # no client has the slave open: nothing to read
                time.sleep(wait_s)
                return
            raise _Unplugged from err
        if self.options.check_line_rate and not self._rate_matches():
            return  # noise at the wrong rate
        assert self._line is not None
        now = time.monotonic()
        for b in data:
            self._inbox.append((b, self._line.arrival(now)))

    def _rate_matches(self) -> bool:
        try:
            attrs = termios.tcgetattr(self._slave)
        except termios.error:
            return True
        want = _BAUD_CONST.get(self.baud)
        return want is None or attrs[4] == want

    def _send(self, data: bytes) -> None:
        assert self._line is not None
        if self.options.check_line_rate and not self._rate_matches():
            data = b"\xff" * len(data)  # framing errors: what a mismatched rate receives
        self._line.send(data)

    # ---- supervisory -------------------------------------------------------------------------

    def _on_byte(self, b: int, buf: bytearray) -> None:
        if self._loop_cfg is not None:
            self._on_loop_byte(b)
            return
        if b == 0x0A or b == 0x03:
            return  # LF never echoed; Ctrl-C outside RealTime is ignored
        if b != 0x0D:
            self._send(bytes([b]))
            buf.append(b)
            return
        if self.options.echo_cr:
            self._send(b"\r")
        line = bytes(buf)
        buf.clear()
        self.exchanges += 1
        faults = self._exchange_faults()
        if faults.overtemp:
            self.sim.force_overtemp()
        reply = self._execute(line, faults)
        self._deliver(reply, faults)
        if self._new_baud is not None and self._line is not None:
            self._line.baud, self._new_baud = self._new_baud, None

    def _exchange_faults(self) -> ExchangeFaults:
        """This exchange's faults: by its number, and by simulated time since creation."""
        return self._fault_clock.at(self.faults, self.exchanges, self.sim.clock_s())

    def _deliver(self, reply: bytes, faults: ExchangeFaults) -> None:
        if faults.unplug:
            self._send(reply[: max(1, len(reply) // 2)])
            raise _Unplugged
        if faults.drop:
            return
        if faults.delay_s > 0:
            self._stop.wait(faults.delay_s)
        self._send(GARBAGE if faults.garbage else reply)

    @staticmethod
    def _ok(data: str = "") -> bytes:
        if data:
            return codec.EOL + data.encode("ascii") + codec.EOL + codec.PROMPT
        return codec.EOL + codec.PROMPT

    @staticmethod
    def _err(n: int) -> bytes:
        return codec.EOL + f"ERR {n}".encode("ascii") + codec.EOL + codec.PROMPT

    def _execute(self, raw: bytes, faults: ExchangeFaults) -> bytes:
        try:
            text = raw.decode("ascii").strip().upper()
        except UnicodeDecodeError:
            return self._err(ERR_UNKNOWN)
        if not text:
            return self._ok()
        motors, rest = codec.parse_prefix(text)
        words = rest.split()
        if not words:
            return self._err(ERR_UNKNOWN)
        cmd, args = words[0], words[1:]
        # "M1570" style: a number glued to the command word
        for name in ("M", "IC", "IO"):
            if cmd.startswith(name) and cmd[len(name):].isdigit() and len(cmd) > len(name):
                cmd, args = name, [cmd[len(name):], *args]
        try:
            if cmd in MOTION:
                return self._motion(motors, cmd, args, faults)
            if cmd == "T":
                self.sim.command(motors, "T")
                return self._ok()
            if cmd == "FSET":
                return self._fset(motors, args)
            if cmd == "FGET":
                return self._fget(motors, args)
            if cmd == "PSET":
                return self._pset(args)
            if cmd == "PGET":
                if len(args) != 1:
                    return self._err(ERR_ARGUMENT)
                return self._ok(str(self.sim.get_global(args[0])))
            if cmd in ("FDEF", "FLOAD", "FSAVE"):
                return self._persist(motors, cmd)
            if cmd == "LOOP":
                return self._enter_loop(motors)
            if cmd == "RESET":
                self.sim.command(codec.ALL_MOTORS, "T")
                return codec.EOL + self.options.banner + codec.PROMPT
            if cmd == "VERS":
                return self._ok("BarrettHand Firmware Version 4.4 (graspd fake)")
        except KeyError:
            return self._err(ERR_ARGUMENT)
        except ValueError:
            return self._err(ERR_RANGE)
        except SimFault as err:
            return self._err(err.code)
        return self._err(ERR_UNKNOWN)

    def _motion(self, motors: tuple[int, ...], cmd: str, args: list[str],
                faults: ExchangeFaults) -> bytes:
        arg: int | None = None
        if args:
            if len(args) != 1 or not args[0].lstrip("-").isdigit():
                return self._err(ERR_ARGUMENT)
            arg = int(args[0])
            if not 0 <= arg <= 30000:  # the BHand API's range for positions and steps
                return self._err(ERR_RANGE)
        self.sim.command(motors, cmd, arg)
        if faults.unplug or faults.drop:
            return self._ok()  # the reply will not be delivered anyway
        self._wait_motion(motors)
        if self.sim.overtemp:
            return self._err(7)
        if cmd in self.sim.params.err16_commands and any(
                self.sim.ended_outside_mpe(m) for m in motors):
            return self._err(codec.ERR16)
        return self._ok()

    def _wait_motion(self, motors: tuple[int, ...]) -> None:
        """Block like the firmware: until every selected motor has stopped."""
        while not self._stop.is_set():
            if self.sim.wait_until_stopped(motors, timeout_s=0.005, cancel=self._stop):
                return
            if self.options.abort_on_input:
                if not self._inbox:
                    self._read_input(0.0)
                if self._inbox:
                    self.sim.command(motors, "T")

    def _fset(self, motors: tuple[int, ...], args: list[str]) -> bytes:
        pairs = self._pairs(args)
        if pairs is None:
            return self._err(ERR_ARGUMENT)
        for name, _ in pairs:
            if self.sim.read_only(name) or not all(self.sim.has(m, name) for m in motors):
                return self._err(ERR_READ_ONLY if self.sim.read_only(name) else ERR_ARGUMENT)
        for name, value in pairs:  # validate everything before changing anything
            rng = self.sim.spec.ranges.get(name)
            if rng is not None and not rng[0] <= value <= rng[1]:
                return self._err(ERR_RANGE)
        for name, value in pairs:
            for m in motors:
                self.sim.set(m, name, value)
        return self._ok()

    def _fget(self, motors: tuple[int, ...], args: list[str]) -> bytes:
        if len(args) != 1:
            return self._err(ERR_ARGUMENT)
        values = [self.sim.get(m, args[0]) for m in motors]
        if args[0] == "P":
            self._last_p.update(dict(zip(motors, values, strict=True)))
        return self._ok(" ".join(str(v) for v in values))

    def _pset(self, args: list[str]) -> bytes:
        pairs = self._pairs(args)
        if pairs is None:
            return self._err(ERR_ARGUMENT)
        baud: int | None = None
        for name, value in pairs:
            if name == "BAUD":
                if value not in BAUD_VALUES:
                    return self._err(ERR_RANGE)
                baud = value
            elif name in ("TEMP", "PTEMP", "UPSECS"):
                return self._err(ERR_READ_ONLY)
        for name, value in pairs:
            if name != "BAUD":
                self.sim.set_global(name, value)
        if baud is not None:
            self.sim.set_global("BAUD", baud)
            self._new_baud = baud * 100
        return self._ok()

    @staticmethod
    def _pairs(args: list[str]) -> list[tuple[str, int]] | None:
        if not args or len(args) % 2:
            return None
        out = []
        for name, value in zip(args[::2], args[1::2], strict=True):
            try:
                out.append((name, int(value)))
            except ValueError:
                return None
        return out

    def _persist(self, motors: tuple[int, ...], cmd: str) -> bytes:
        spec = self.sim.spec
        for m in motors:
            if cmd == "FSAVE":
                self._saved[m] = {n: self.sim.get(m, n) for n in
                                  (spec.spread_defaults if m == 4 else spec.finger_defaults)}
                continue
            source = self._saved.get(m) if cmd == "FLOAD" else None
            if source is None:
                source = dict(spec.spread_defaults if m == 4 else spec.finger_defaults)
            for n, v in source.items():
                if not self.sim.read_only(n):
                    self.sim.set(m, n, v)
        return self._ok()

    # ---- RealTime ----------------------------------------------------------------------------

    def _enter_loop(self, motors: tuple[int, ...]) -> bytes:
        props = {n: self.sim.get(motors[0], n) for n in codec.LoopConfig().fset_values()}
        self._loop_cfg = codec.LoopConfig.from_properties(
            motors, props, lft=bool(self.sim.get_global("LFT")), lft_width=self.options.lft_width)
        self._loop_buf = bytearray()
        self._last_p.update({m: self.sim.get(m, "P") for m in motors})
        return b"*"

    def _on_loop_byte(self, b: int) -> None:
        cfg = self._loop_cfg
        assert cfg is not None
        buf = self._loop_buf
        if not buf:
            if b == 0x03:
                self._leave_loop()
                return
            if b not in b"CcAa":
                return  # not a block header: ignored
        buf.append(b)
        header = chr(buf[0])
        need = 1 + (cfg.control_len if header in "Cc" else 0)
        if len(buf) < need:
            return
        self._loop_buf = bytearray()
        self.exchanges += 1
        faults = self._exchange_faults()
        if faults.overtemp:
            self.sim.force_overtemp()
        reply = self._loop_block(cfg, header, bytes(buf[1:]))
        self._deliver(reply, faults)

    def _loop_block(self, cfg: codec.LoopConfig, header: str, data: bytes) -> bytes:
        sim = self.sim
        vel_unit = sim.spec.vel_counts_s_per_unit
        try:
            if header in "Cc" and cfg.lcv:
                controls = codec.decode_control(cfg, data)
                for m in cfg.motors:
                    props_lcvc = sim.get(m, "LCVC")
                    v_units = controls[m].velocity * props_lcvc / 16.0
                    sim.velocity(m, v_units * vel_unit)
        except SimFault as err:
            self._loop_cfg = None
            return self._err(err.code)
        if sim.overtemp:
            self._loop_cfg = None
            return self._err(7)
        if header in "ca":
            return b"*"
        fb: dict[int, codec.MotorFeedback] = {}
        lfdpd = sim.get_global("LFDPD")
        snap = sim.snapshot()
        for m in cfg.motors:
            ms = snap.motor(m)
            v_units = ms.v_counts_s / vel_unit
            lfvc = max(1, sim.get(m, "LFVC"))
            lfdpc = max(1, sim.get(m, "LFDPC"))
            delta = ms.p - self._last_p.get(m, ms.p)
            dp = max(-128, min(127, int(delta / lfdpc)))
            self._last_p[m] = ms.p if lfdpd else self._last_p.get(m, ms.p) + dp * lfdpc
            fb[m] = codec.MotorFeedback(
                velocity=round(v_units * 16 / lfvc), strain=min(255, ms.sg), position=ms.p,
                delta_position=dp, breakaway_position=sim.get(m, "BP"), analog=0)
        temp = snap.temperature_c * (1 if cfg.lft_width == 1 else 10)
        return b"*" + codec.encode_feedback(cfg, fb, round(temp))

    def _leave_loop(self) -> None:
        cfg = self._loop_cfg
        self._loop_cfg = None
        if cfg is not None:
            self.sim.command(cfg.motors, "T")
        if self.options.prompt_after_loop_exit:
            self._send(codec.EOL + codec.PROMPT)
