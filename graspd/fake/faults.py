"""Fault plans for the fake hand: what to break, and when.

A plan is parsed from a spec string (``graspd fake-hand --fault SPEC``): items separated by
commas or whitespace, each ``KIND[=VALUE][@WHEN]``. "Exchange N" counts, from 1, the requests
a front end receives: on the BH8-262 every CR-terminated line (a bare CR too) and every
RealTime block; on the BH8-280 every host frame addressed to the hand. For the exchange-only
kinds, ``KIND=N`` is accepted as a synonym of ``KIND@N``.

=====================  ============================================================
item                   effect
=====================  ============================================================
``drop@N``             exchange N is carried out but its reply is never sent
                       (262: the echo is sent, the reply and prompt are not)
``delay_ms=MS@N``      the reply to exchange N is sent MS milliseconds late
``garbage@N``          the reply to exchange N is replaced by bytes/a frame that do
                       not parse
``unplug@N``           the line dies during exchange N (262: after the echo and part of
                       the reply the pty is closed; CAN: the fake stops answering for good)
``busoff@N``           CAN: a bus-off error frame instead of the reply to exchange N,
                       and no answers afterwards
``errorframe@N``       CAN: one error frame before the reply to exchange N
``nowake=PUCK``        CAN: puck PUCK (11..14) never leaves STAT 0
``stall=M@DEGdeg``     motor M (1..4) stalls, without strain, when it closes past DEG
                       degrees (``deg`` suffix optional)
``overtemp@N``         from exchange N the hand is over temperature: motors stop, motion
                       is refused (262: ERR 7 / 280: puck ERROR set), until it cools
=====================  ============================================================

``WHEN`` is an exchange number ``N`` or a time ``Ts`` (``drop@2.5s``): simulated seconds
after the front end was created; a timed item applies to the first exchange at or after that
time (the front end passes each exchange's time and the previous one's to :meth:`FaultPlan.at`),
so a test can aim a fault at a phase of a grasp without counting exchanges.

Parse errors are one-line :class:`graspd.errors.InputError` messages. The plan is immutable;
front ends keep their own exchange counter and ask :meth:`FaultPlan.at` what to do.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from graspd.errors import InputError

_EXCHANGE_KINDS = ("drop", "garbage", "unplug", "busoff", "errorframe", "overtemp")
_KINDS = (*_EXCHANGE_KINDS, "delay_ms", "nowake", "stall")
_TIMED_KINDS = (*_EXCHANGE_KINDS, "delay_ms")
_ITEM = re.compile(r"^(?P<kind>[a-z_]+)(?:=(?P<value>[^@]+))?(?:@(?P<when>.+))?$")


@dataclass(frozen=True)
class ExchangeFaults:
    """What a front end must do to one exchange."""

    drop: bool = False
    delay_s: float = 0.0
    garbage: bool = False
    unplug: bool = False
    busoff: bool = False
    errorframe: bool = False
    overtemp: bool = False

    @property
    def any(self) -> bool:
        return self != _NO_FAULTS


_NO_FAULTS = ExchangeFaults()


@dataclass(frozen=True)
class TimedFault:
    """An exchange fault aimed at a time: the first exchange at or after ``t_s``."""

    kind: str
    t_s: float
    delay_s: float = 0.0


@dataclass(frozen=True)
class FaultPlan:
    """A parsed fault spec (see the module doc); the empty plan injects nothing."""

    drop: frozenset[int] = frozenset()
    delay_s: dict[int, float] = field(default_factory=dict)
    garbage: frozenset[int] = frozenset()
    unplug: int | None = None
    busoff: int | None = None
    errorframe: frozenset[int] = frozenset()
    overtemp: int | None = None
    nowake: frozenset[int] = frozenset()
    stall_deg: dict[int, float] = field(default_factory=dict)
    timed: tuple[TimedFault, ...] = ()
    spec: str = ""

    def at(self, exchange: int, t_s: float | None = None,
           previous_t_s: float = float("-inf")) -> ExchangeFaults:
        """The faults for exchange number ``exchange`` (1-based), made at simulated ``t_s``.

        A timed item applies when ``previous_t_s < its time <= t_s`` (``previous_t_s``: the
        time of the exchange before), i.e. to the first exchange at or after its time.
        """
        if not self.spec:
            return _NO_FAULTS
        due = {f.kind: f for f in self.timed
               if t_s is not None and previous_t_s < f.t_s <= t_s}
        return ExchangeFaults(
            drop=exchange in self.drop or "drop" in due,
            delay_s=self.delay_s.get(exchange, due["delay_ms"].delay_s if "delay_ms" in due
                                     else 0.0),
            garbage=exchange in self.garbage or "garbage" in due,
            unplug=self.unplug == exchange or "unplug" in due,
            busoff=self.busoff == exchange or "busoff" in due,
            errorframe=exchange in self.errorframe or "errorframe" in due,
            overtemp=self.overtemp == exchange or "overtemp" in due,
        )

    def __bool__(self) -> bool:
        return bool(self.spec)

    @classmethod
    def parse(cls, spec: str | None) -> FaultPlan:
        """Parse a spec string; ``None`` or blank gives the empty plan."""
        if spec is None or not spec.strip():
            return cls()
        drop: set[int] = set()
        garbage: set[int] = set()
        errorframe: set[int] = set()
        delay: dict[int, float] = {}
        nowake: set[int] = set()
        stall: dict[int, float] = {}
        single: dict[str, int] = {}
        timed: list[TimedFault] = []
        for item in re.split(r"[,\s]+", spec.strip()):
            m = _ITEM.match(item)
            if m is None or m["kind"] not in _KINDS:
                raise InputError(f"fault spec: cannot parse {item!r} (kinds: {', '.join(_KINDS)})")
            kind, value, when = m["kind"], m["value"], m["when"]
            if when is not None and kind in _TIMED_KINDS and re.fullmatch(r"[0-9.]+s", when):
                timed.append(_timed(item, kind, value, when))
            elif kind in _EXCHANGE_KINDS:
                if (value is None) == (when is None):
                    raise InputError(f"fault spec: {item!r} needs exactly one exchange, as "
                                     f"{kind}@N")
                n = _positive_int(item, value if when is None else when)
                if kind == "drop":
                    drop.add(n)
                elif kind == "garbage":
                    garbage.add(n)
                elif kind == "errorframe":
                    errorframe.add(n)
                else:
                    if kind in single:
                        raise InputError(f"fault spec: {kind} given twice")
                    single[kind] = n
            elif kind == "delay_ms":
                if value is None or when is None:
                    raise InputError(f"fault spec: {item!r} must be delay_ms=MS@N")
                ms = _number(item, value)
                if not 0 <= ms <= 600_000:
                    raise InputError(f"fault spec: {item!r}: delay must be 0..600000 ms")
                delay[_positive_int(item, when)] = ms / 1000.0
            elif kind == "nowake":
                if value is None or when is not None:
                    raise InputError(f"fault spec: {item!r} must be nowake=PUCK")
                puck = _positive_int(item, value)
                if not 11 <= puck <= 14:
                    raise InputError(f"fault spec: {item!r}: puck must be 11..14")
                nowake.add(puck)
            else:  # stall
                if value is None or when is None:
                    raise InputError(f"fault spec: {item!r} must be stall=MOTOR@DEGdeg")
                motor = _positive_int(item, value)
                if not 1 <= motor <= 4:
                    raise InputError(f"fault spec: {item!r}: motor must be 1..4")
                deg = _number(item, when.removesuffix("deg"))
                if not 0 <= deg <= 180:
                    raise InputError(f"fault spec: {item!r}: angle must be 0..180 deg")
                stall[motor] = deg
        return cls(drop=frozenset(drop), delay_s=delay, garbage=frozenset(garbage),
                   unplug=single.get("unplug"), busoff=single.get("busoff"),
                   errorframe=frozenset(errorframe), overtemp=single.get("overtemp"),
                   nowake=frozenset(nowake), stall_deg=stall, timed=tuple(timed),
                   spec=spec.strip())


def _timed(item: str, kind: str, value: str | None, when: str) -> TimedFault:
    t_s = _number(item, when.removesuffix("s"))
    if t_s < 0:
        raise InputError(f"fault spec: {item!r}: the time must be 0 s or more")
    if kind != "delay_ms":
        if value is not None:
            raise InputError(f"fault spec: {item!r} must be {kind}@Ts")
        return TimedFault(kind, t_s)
    if value is None:
        raise InputError(f"fault spec: {item!r} must be delay_ms=MS@Ts")
    ms = _number(item, value)
    if not 0 <= ms <= 600_000:
        raise InputError(f"fault spec: {item!r}: delay must be 0..600000 ms")
    return TimedFault(kind, t_s, ms / 1000.0)


def _positive_int(item: str, text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise InputError(f"fault spec: {item!r}: {text!r} is not a whole number") from None
    if n < 1:
        raise InputError(f"fault spec: {item!r}: {n} must be 1 or more")
    return n


def _number(item: str, text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise InputError(f"fault spec: {item!r}: {text!r} is not a number") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise InputError(f"fault spec: {item!r}: {text!r} is not finite")
    return x


@dataclass
class FaultClock:
    """Where a front end is in simulated time for its plan's ``@Ts`` items.

    ``now_s`` must be read off the clock without advancing the hand (``HandSim.clock_s``):
    asking the time must not move the simulation.
    """

    t0_s: float  # @Ts counts from here (the front end's creation)
    last_t_s: float = float("-inf")

    def at(self, plan: FaultPlan, exchange: int, now_s: float) -> ExchangeFaults:
        """The faults of exchange number ``exchange``, made at simulated ``now_s``."""
        t_s = now_s - self.t0_s
        faults = plan.at(exchange, t_s, self.last_t_s)
        self.last_t_s = t_s
        return faults
