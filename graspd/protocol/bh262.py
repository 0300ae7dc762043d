"""BH8-262 supervisory ASCII and RealTime (LOOP) codec, sans-IO (reference sections 1.2-1.8).

Encoding builds the exact command bytes (``1FGET P\\r``, ``SM 1570\\r``, ``123FSET MCV 75 MOV
80\\r``); :class:`ReplyParser` is fed whatever bytes arrive and returns complete replies. The
parser never touches a port and raises only :class:`graspd.errors.ProtocolError`.

One supervisory exchange on the wire::

    host -> hand :  1FGET P <CR>
    hand -> host :  1FGET P [<CR>] <LF><CR> <data> <LF><CR> =>_            (_ = space)
    errors       :  ...echo...    <LF><CR> ERR <n> <LF><CR> =>_

The parser checks the echo character by character (with or without the CR), then collects
text up to the ``=> `` prompt; lines end in LF CR (CR LF, lone LF or CR are tolerated), and
leading/trailing whitespace is ignored. RealTime: after ``<m>LOOP`` the hand answers ``*``;
each control block (header ``C``/``c``/``A``/``a`` plus per-motor data) is answered by ``*``
and, for ``C``/``A``, the feedback bytes; an error replaces ``*`` by ``LF CR ERR n LF CR =>``
and puts the hand back in supervisory mode. RealTime blocks are not echoed.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from graspd.errors import ProtocolError

CR = b"\r"
LF = b"\n"
EOL = b"\n\r"  # the hand's line ending: LF then CR
PROMPT = b"=> "
CTRL_C = b"\x03"
BANNER_MARK = b"BarrettHand Firmware"

ALL_MOTORS = (1, 2, 3, 4)
FINGERS = (1, 2, 3)
SPREAD = 4

COMMANDS = frozenset({"HI", "C", "O", "M", "HOME", "IC", "IO", "T", "TC", "TO", "FSET", "FGET",
                      "PSET", "PGET", "FDEF", "FLOAD", "FSAVE", "LOOP", "RESET"})
_NAME = re.compile(r"^[A-Z][A-Z0-9]{0,7}$")
ERR16 = 16  # "Couldn't reach position" (MAN 475711 p.39)


# ---- encoding ------------------------------------------------------------------------------

def motor_prefix(motors: Iterable[int] | None) -> str:
    """The selector for ``motors``: none/all four -> "", spread alone -> "S", else the digits.

    ``SM 1570``, ``123FSET ...`` and ``1FGET P`` are the forms Barrett code sends (reference
    section 1.4); ``G`` (= 123) is accepted by the fake but not produced.
    """
    if motors is None:
        return ""
    sel = sorted(set(motors))
    if not sel:
        raise ValueError("no motor selected")
    for m in sel:
        if m not in ALL_MOTORS:
            raise ValueError(f"motor must be 1..4, not {m!r}")
    if sel == list(ALL_MOTORS):
        return ""
    if sel == [SPREAD]:
        return "S"
    return "".join(str(m) for m in sel)


def parse_prefix(text: str) -> tuple[tuple[int, ...], str]:
    """Split a command line into (selected motors, rest); no prefix selects all four."""
    i = 0
    while i < len(text) and text[i] in "1234SG":
        i += 1
    sel: set[int] = set()
    for ch in text[:i]:
        if ch == "S":
            sel.add(SPREAD)
        elif ch == "G":
            sel.update(FINGERS)
        else:
            sel.add(int(ch))
    return (tuple(sorted(sel)) if sel else ALL_MOTORS), text[i:]


def _check_name(name: str) -> str:
    if not _NAME.match(name):
        raise ValueError(f"bad property name {name!r}")
    return name


def _check_int(value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"property values are integers, not {value!r}")
    return value


def encode_command(cmd: str, motors: Iterable[int] | None = None,
                   *args: int | str) -> bytes:
    """``<prefix><cmd>[ <args>]\\r``, e.g. ``encode_command("M", [4], 1570) == b"SM 1570\\r"``."""
    if cmd not in COMMANDS:
        raise ValueError(f"unknown BH8-262 command {cmd!r}")
    parts = [motor_prefix(motors) + cmd]
    for a in args:
        parts.append(_check_name(a) if isinstance(a, str) else str(_check_int(a)))
    return (" ".join(parts)).encode("ascii") + CR


STOP = encode_command("T")  # every motor off at once; also written outside an exchange


def _pairs(values: Mapping[str, int] | Sequence[tuple[str, int]]) -> list[tuple[str, int]]:
    items = list(values.items()) if isinstance(values, Mapping) else list(values)
    if not items:
        raise ValueError("FSET/PSET needs at least one property")
    return [(_check_name(n), _check_int(v)) for n, v in items]


def encode_fset(motors: Iterable[int] | None,
                values: Mapping[str, int] | Sequence[tuple[str, int]]) -> bytes:
    """``123FSET MCV 75 MOV 80\\r``: several pairs on one line."""
    flat: list[int | str] = []
    for n, v in _pairs(values):
        flat += [n, v]
    return encode_command("FSET", motors, *flat)


def encode_fget(motors: Iterable[int] | None, name: str) -> bytes:
    """``1FGET P\\r``."""
    return encode_command("FGET", motors, name)


def encode_pset(values: Mapping[str, int] | Sequence[tuple[str, int]]) -> bytes:
    """``PSET BAUD 384\\r``."""
    flat: list[int | str] = []
    for n, v in _pairs(values):
        flat += [n, v]
    return encode_command("PSET", None, *flat)


def encode_pget(name: str) -> bytes:
    """``PGET TEMP\\r``."""
    return encode_command("PGET", None, name)


# ---- replies -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Reply:
    """A complete supervisory reply: the data lines, or the hand's error number."""

    command: bytes  # the line it answers, without CR (b"" for a resync)
    lines: tuple[str, ...] = ()
    error: int | None = None

    @property
    def text(self) -> str:
        return " ".join(self.lines)

    def values(self) -> tuple[int, ...]:
        """The integers of the reply (FGET/PGET), in order."""
        try:
            return tuple(int(tok) for tok in self.text.split())
        except ValueError:
            raise ProtocolError(f"reply to {self.command!r} is not integers: "
                                f"{self.text[:40]!r}") from None


@dataclass(frozen=True)
class LoopEntered:
    """The ``*`` that answers ``<m>LOOP``: the hand is in RealTime now."""

    command: bytes


@dataclass(frozen=True)
class LoopReply:
    """The answer to one RealTime block: ``*`` plus ``data`` (empty for an acknowledgement)."""

    data: bytes


Event = Reply | LoopEntered | LoopReply


@dataclass
class _Pending:
    kind: str  # "line", "loop", "resync", "block"
    echo: bytes = b""  # expected echo (line without CR)
    feedback_len: int = 0


def _split_lines(text: bytes) -> tuple[str, ...]:
    try:
        s = text.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("non-ASCII bytes in a reply") from None
    return tuple(ln.strip() for ln in re.split(r"[\r\n]+", s) if ln.strip())


def _error_of(lines: tuple[str, ...], command: bytes) -> int | None:
    for ln in lines:
        if ln.startswith("ERR"):
            m = re.fullmatch(r"ERR\s*(-?\d+)", ln)
            if m is None:
                raise ProtocolError(f"malformed error {ln[:20]!r} in reply to {command!r}")
            return int(m.group(1))
    return None


@dataclass
class ReplyParser:
    """Incremental parser for what the hand sends back; one request outstanding at a time.

    Call ``expect_*`` right after writing a request, then :meth:`feed` the bytes that arrive;
    feed returns the completed events (at most one per request). Bytes arriving when nothing
    is expected, bytes that are not ASCII, a wrong echo, an over-long reply or a malformed
    error line raise :class:`ProtocolError`; the parser is then reset.
    """

    max_reply_bytes: int = 4096
    _pending: _Pending | None = None
    _buf: bytearray = field(default_factory=bytearray)
    _echo_pos: int = 0
    _cr_skipped: bool = False
    _star: bool = False
    leftover: bytes = b""

    @property
    def busy(self) -> bool:
        return self._pending is not None

    def reset(self) -> None:
        self._pending = None
        self._buf.clear()
        self._echo_pos = 0
        self._cr_skipped = False
        self._star = False

    def expect_reply(self, line: bytes) -> None:
        """A supervisory command ``line`` (ending in CR) was sent."""
        self._start(_Pending("line", echo=line.rstrip(b"\r")))

    def expect_loop(self, line: bytes) -> None:
        """``<m>LOOP\\r`` was sent: expect its echo and then ``*`` (or an error)."""
        self._start(_Pending("loop", echo=line.rstrip(b"\r")))

    def expect_resync(self) -> None:
        """A bare CR was sent after unknown traffic: accept anything up to a prompt."""
        self._start(_Pending("resync"))

    def expect_block(self, feedback_len: int) -> None:
        """A RealTime block was sent: expect ``*`` plus ``feedback_len`` bytes."""
        self._start(_Pending("block", feedback_len=feedback_len))

    def _start(self, pending: _Pending) -> None:
        if self._pending is not None:
            raise ProtocolError("a request is already outstanding")
        self.reset()
        self._pending = pending

    def feed(self, data: bytes) -> list[Event]:
        """Consume ``data`` up to the end of the outstanding request's answer.

        Returns that answer (a list of at most one event); bytes after it are kept in
        :attr:`leftover` for the caller to put back (the next request's, or stray ones).
        """
        view = memoryview(data)
        i = 0
        self.leftover = b""
        try:
            while i < len(view):
                p = self._pending
                if p is None:
                    raise ProtocolError(f"unexpected bytes from the hand: {bytes(view[i:i+16])!r}")
                i, event = self._consume(p, view, i)
                if event is not None:
                    self.reset()
                    self.leftover = bytes(view[i:])
                    return [event]
        except ProtocolError:
            self.reset()
            raise
        return []

    def _consume(self, p: _Pending, view: memoryview, i: int) -> tuple[int, Event | None]:
        # 1. the echo of the command, character by character
        if p.kind in ("line", "loop") and self._echo_pos < len(p.echo):
            b = view[i]
            want = p.echo[self._echo_pos]
            if b != want:
                raise ProtocolError(
                    f"echo mismatch after {bytes(p.echo[:self._echo_pos])!r}: got {bytes([b])!r}")
            self._echo_pos += 1
            return i + 1, None
        # 2. the optional echo of the CR
        if p.kind in ("line", "loop") and not self._cr_skipped:
            self._cr_skipped = True
            if view[i] == 0x0D:
                return i + 1, None
        if self._star:
            return self._block_bytes(p, view, i)
        if p.kind in ("block", "loop") and not self._buf.strip():
            b = view[i]
            if b == 0x2A:  # "*"
                if p.kind == "loop":
                    return i + 1, LoopEntered(p.echo)
                self._star = True
                return self._block_bytes(p, view, i + 1)
            if not self._buf and b not in (0x0A, 0x0D):
                raise ProtocolError(f"expected '*' from the hand, got {bytes([b])!r}")
        # 3. text up to the prompt
        b = view[i]
        if p.kind != "resync" and (b > 0x7E or (b < 0x20 and b not in (0x0A, 0x0D, 0x09))):
            raise ProtocolError(f"unexpected byte {bytes([b])!r} in a reply")
        self._buf.append(b)
        if len(self._buf) > self.max_reply_bytes:
            raise ProtocolError(f"reply longer than {self.max_reply_bytes} bytes without a prompt")
        if self._buf.endswith(PROMPT):
            body = bytes(self._buf[:-len(PROMPT)])
            if p.kind == "resync":
                return i + 1, Reply(b"", ())
            lines = _split_lines(body)
            err = _error_of(lines, p.echo)
            if p.kind in ("loop", "block") and err is None:
                raise ProtocolError("prompt instead of '*' in RealTime")
            return i + 1, Reply(p.echo, () if err is not None else lines, err)
        return i + 1, None

    def _block_bytes(self, p: _Pending, view: memoryview, i: int) -> tuple[int, Event | None]:
        need = p.feedback_len - len(self._buf)
        take = bytes(view[i:i + need])
        self._buf.extend(take)
        i += len(take)
        if len(self._buf) == p.feedback_len:
            return i, LoopReply(bytes(self._buf))
        return i, None


# ---- RealTime (LOOP) blocks ------------------------------------------------------------------

@dataclass(frozen=True)
class LoopConfig:
    """Which motors and items a RealTime session carries (set with FSET before LOOP).

    Control items per motor, in order: LCV (1 signed byte, 4.4 fixed point, times LCVC),
    LCPG (1 unsigned byte), LCT (2 bytes, high first). Feedback items per motor, in order:
    LFV (1 signed), LFS (1), LFAP (2, high first), LFDP (1 signed), LFBP (2), LFAIN (1);
    then the global LFT, 1 or 2 bytes (``lft_width``; the sources disagree, so it is off by
    default).
    """

    motors: tuple[int, ...] = FINGERS
    lcv: bool = True
    lcpg: bool = True
    lct: bool = False
    lfv: bool = True
    lfs: bool = True
    lfap: bool = True
    lfdp: bool = False
    lfbp: bool = False
    lfain: bool = False
    lft: bool = False
    lft_width: int = 1
    lcvc: int = 1
    lfvc: int = 1
    lfdpc: int = 1

    def __post_init__(self) -> None:
        if self.lft_width not in (1, 2):
            raise ValueError("lft_width must be 1 or 2")

    @classmethod
    def from_properties(cls, motors: Sequence[int], props: Mapping[str, int],
                        lft: bool = False, lft_width: int = 1) -> LoopConfig:
        """Build from the (first selected motor's) FSET flag values."""
        return cls(tuple(sorted(set(motors))), bool(props.get("LCV", 1)),
                   bool(props.get("LCPG", 1)), bool(props.get("LCT", 0)),
                   bool(props.get("LFV", 1)), bool(props.get("LFS", 1)),
                   bool(props.get("LFAP", 1)), bool(props.get("LFDP", 0)),
                   bool(props.get("LFBP", 0)), bool(props.get("LFAIN", 0)), lft, lft_width,
                   props.get("LCVC", 1), props.get("LFVC", 1), props.get("LFDPC", 1))

    def fset_values(self) -> dict[str, int]:
        """The FSET pairs that configure the hand for this session."""
        return {"LCV": int(self.lcv), "LCVC": self.lcvc, "LCPG": int(self.lcpg),
                "LCT": int(self.lct), "LFV": int(self.lfv), "LFVC": self.lfvc,
                "LFS": int(self.lfs), "LFAP": int(self.lfap), "LFDP": int(self.lfdp),
                "LFDPC": self.lfdpc, "LFBP": int(self.lfbp), "LFAIN": int(self.lfain)}

    @property
    def control_len(self) -> int:
        per = int(self.lcv) + int(self.lcpg) + 2 * int(self.lct)
        return per * len(self.motors)

    @property
    def feedback_len(self) -> int:
        per = (int(self.lfv) + int(self.lfs) + 2 * int(self.lfap) + int(self.lfdp)
               + 2 * int(self.lfbp) + int(self.lfain))
        return per * len(self.motors) + (self.lft_width if self.lft else 0)


@dataclass(frozen=True)
class MotorControl:
    """One motor's control data: velocity (signed byte), gain (byte), torque (16-bit)."""

    velocity: int = 0
    gain: int = 0
    torque: int = 0


@dataclass(frozen=True)
class MotorFeedback:
    velocity: int | None = None
    strain: int | None = None
    position: int | None = None
    delta_position: int | None = None
    breakaway_position: int | None = None
    analog: int | None = None


@dataclass(frozen=True)
class Feedback:
    motors: dict[int, MotorFeedback]
    temperature: int | None = None


def _s8(value: int) -> bytes:
    if not -128 <= value <= 127:
        raise ValueError(f"{value} does not fit a signed byte")
    return (value & 0xFF).to_bytes(1, "big")


def _u8(value: int) -> bytes:
    if not 0 <= value <= 255:
        raise ValueError(f"{value} does not fit an unsigned byte")
    return value.to_bytes(1, "big")


def _u16(value: int) -> bytes:
    return (value & 0xFFFF).to_bytes(2, "big")


def encode_control(cfg: LoopConfig, header: str,
                   controls: Mapping[int, MotorControl] | None = None) -> bytes:
    """A RealTime block: ``C``/``c`` with data for every LOOP motor, or ``A``/``a`` alone."""
    if header in ("A", "a"):
        return header.encode("ascii")
    if header not in ("C", "c"):
        raise ValueError(f"RealTime header must be C, c, A or a, not {header!r}")
    controls = controls or {}
    out = bytearray(header.encode("ascii"))
    for m in cfg.motors:
        ctl = controls.get(m, MotorControl())
        if cfg.lcv:
            out += _s8(ctl.velocity)
        if cfg.lcpg:
            out += _u8(ctl.gain)
        if cfg.lct:
            if not -32768 <= ctl.torque <= 32767:
                raise ValueError(f"torque {ctl.torque} does not fit 16 bits")
            out += _u16(ctl.torque)
    return bytes(out)


def decode_control(cfg: LoopConfig, data: bytes) -> dict[int, MotorControl]:
    """The per-motor control data of a ``C``/``c`` block (without its header byte)."""
    if len(data) != cfg.control_len:
        raise ProtocolError(f"control block of {len(data)} bytes, expected {cfg.control_len}")
    out: dict[int, MotorControl] = {}
    i = 0
    for m in cfg.motors:
        v = g = t = 0
        if cfg.lcv:
            v = int.from_bytes(data[i:i + 1], "big", signed=True)
            i += 1
        if cfg.lcpg:
            g = data[i]
            i += 1
        if cfg.lct:
            t = int.from_bytes(data[i:i + 2], "big", signed=True)
            i += 2
        out[m] = MotorControl(v, g, t)
    return out


def encode_feedback(cfg: LoopConfig, motors: Mapping[int, MotorFeedback],
                    temperature: int = 0) -> bytes:
    """The feedback bytes after ``*`` (what the fake sends)."""
    out = bytearray()
    for m in cfg.motors:
        fb = motors[m]
        if cfg.lfv:
            out += _s8(max(-128, min(127, fb.velocity or 0)))
        if cfg.lfs:
            out += _u8(max(0, min(255, fb.strain or 0)))
        if cfg.lfap:
            out += _u16(max(0, min(0xFFFF, fb.position or 0)))
        if cfg.lfdp:
            out += _s8(max(-128, min(127, fb.delta_position or 0)))
        if cfg.lfbp:
            out += _u16(max(0, min(0xFFFF, fb.breakaway_position or 0)))
        if cfg.lfain:
            out += _u8(max(0, min(255, fb.analog or 0)))
    if cfg.lft:
        lo, hi = (-128, 127) if cfg.lft_width == 1 else (-32768, 32767)
        t = max(lo, min(hi, temperature))
        out += t.to_bytes(cfg.lft_width, "big", signed=True)
    return bytes(out)


def decode_feedback(cfg: LoopConfig, data: bytes) -> Feedback:
    """Parse the feedback bytes after ``*``."""
    if len(data) != cfg.feedback_len:
        raise ProtocolError(f"feedback of {len(data)} bytes, expected {cfg.feedback_len}")
    motors: dict[int, MotorFeedback] = {}
    i = 0

    def take(n: int, signed: bool = False) -> int:
        nonlocal i
        value = int.from_bytes(data[i:i + n], "big", signed=signed)
        i += n
        return value

    for m in cfg.motors:
        motors[m] = MotorFeedback(
            velocity=take(1, True) if cfg.lfv else None,
            strain=take(1) if cfg.lfs else None,
            position=take(2) if cfg.lfap else None,
            delta_position=take(1, True) if cfg.lfdp else None,
            breakaway_position=take(2) if cfg.lfbp else None,
            analog=take(1) if cfg.lfain else None)
    temp = take(cfg.lft_width, True) if cfg.lft else None
    return Feedback(motors, temp)
