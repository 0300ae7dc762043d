"""The simulated Barrett Hand behind both fake front ends (BH8-262 serial, BH8-280 CAN).

One :class:`HandSim` models four motors (F1, F2, F3 = 1..3, spread = 4) in encoder counts of
the hand model's scale (:class:`graspd.kinematics.CountScale`), with a per-motor and a global
property store holding raw firmware values. It knows nothing about bytes or frames; the front
ends translate their protocol into the calls below.

Public API (stable; front ends and tests use only this)::

    sim = HandSim("bh8-262" | "bh8-280", clock=..., world=..., faults=..., params=...)
    sim.get(motor, name) -> int          # property of motor 1..4 (live or stored)
    sim.set(motor, name, value)          # may start motion: M, E/MODE, V, P, T (see below)
    sim.get_global(name) / sim.set_global(name, value)     # hand-wide (262 PGET/PSET)
    sim.has(motor, name) / sim.names(motor) / sim.define(name, default, motors=...)
    sim.read_only(name) -> bool          # properties a 262 FSET may not write
    sim.command(motors, cmd, arg=None)   # HI C O M IC IO T TC TO HOME; SimFault if refused
    sim.velocity(motor, counts_per_s)    # velocity mode (262 RealTime LCV, 280 MODE 4 + V)
    sim.set_mode(motor, mode)            # 280 MODE: 0 idle, 2 torque, 3 PID, 4 velocity, 5 trap
    sim.mode(motor) -> int               # 280 MODE semantics (0 / 3 when done, see below)
    sim.is_moving(motor) / sim.all_stopped()
    sim.wait_until_stopped(motors, timeout_s, cancel=None) -> bool   # wall-clock timeout
    sim.ended_outside_mpe(motor) -> bool # the last position move ended outside MPE (ERR16)
    sim.stop_reason(motor) -> str | None # goal | stall | strain | terminated | overtemp | idle
    sim.force_overtemp() / sim.overtemp  # over-temperature fault (FaultPlan overtemp@N)
    sim.snapshot() -> SimSnapshot        # everything at one instant, for tests and the daemon

Time. The model is advanced lazily to ``clock()`` on every call, in fixed ``params.step_s``
steps of simulated time (idle stretches are skipped in one go), so reading state costs a
lock and a few float operations. ``clock`` is any monotonic seconds function: ``time.monotonic``
(real time), :class:`ScaledClock` (sim time runs ``speed`` times faster; tests use it) or
:class:`ManualClock` (advanced by hand).

Motion. A commanded move is a trapezoid (acceleration ACCEL, top speed MCV closing / MOV
opening on the 262, MV on the 280) to its target within the joint stops and OT..CT: ``C``/``O``
to CT/OT, ``M`` to the argument or DP, ``IC``/``IO`` by the argument or DS, ``HOME`` to 0 (fingers
first, then the spread), ``TC``/``TO`` like C/O (torque control at stall is not modelled beyond
ending the move, and no ERR16). ``HI`` drives the motor open onto its stop, waits
``params.hi_settle_s`` and zeroes the encoder there (fingers first, then spread). ``T`` switches
the motors off at once. Termination follows reference section 1.6, checked every step:

1. stall: the motor is driven but blocked (joint stop, object squeezed to the torque limit,
   the outer link at its stop after breakaway, an injected stall); after TSTOP ms of stall it
   stops (TSTOP = 0: at once on the 262, never on the 280);
2. strain (fingers, commanded moves only): SG > HSG while closing or SG < LSG while opening
   stops at once (the direction condition is the fake's reading of the manual: a finger
   squeezed above HSG can still open); HSG >= 255 on the 262 and HSG = 0 or >= 4095 on the
   280 disable the high check;
3. goal: the trapezoid reaches its target (within MPE).

Then HOLD = 1 servoes at the stop position (MODE 3), HOLD = 0 switches off (MODE 0); with the
worm drives the finger stays where it is either way. A position move (C, O, M, IC, IO, HOME)
that stops more than MPE from its goal sets :meth:`ended_outside_mpe` (the 262's ERR16).

Contact and strain. With a :class:`~graspd.fake.world.World`, a closing finger asks the
world where its fingertip first meets material (:meth:`World.first_contact`, extension mm,
converted with the :class:`~graspd.kinematics.LinkModel`); past that inner angle it squeezes:
the strain rises linearly from rest to full scale over ``params.squeeze_full_deg`` and the
motor is blocked at ``params.squeeze_stall_deg``. SG is ``rest + frac*(full-rest)`` on a 0..255
(262) or 0..4095 (280) scale; the spread has no gauge (it reads 255 on the 262, 0 on the 280).
Breakaway: while a finger closes and its strain reaches ``params.breakaway_frac`` (only
possible when HSG does not stop it first), the clutch slips: BD = 1, BP = P, the inner joint
stays where it is and only the outer link moves on (motor/93.75 per degree) up to its stop
``params.distal_max_deg``; O, TO and HI clear BD/BP. Temperature rises with effort (moving,
pushing, servoing against strain) and relaxes to ambient; reaching the limit (262:
``params.overtemp_c``, 280: the puck's OTEMP) stops every motor and refuses motion until it
has cooled by ``params.overtemp_hysteresis_c``.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace

from graspd.fake.faults import FaultPlan
from graspd.fake.physical_world import PhysicalWorld
from graspd.fake.world import FingerPress, GripState, World
from graspd.kinematics import CountScale, LinkModel

MOTORS = (1, 2, 3, 4)
FINGER_MOTORS = (1, 2, 3)
SPREAD = 4

# 280 MODE values (reference section 2.6).
MODE_IDLE = 0
MODE_TORQUE = 2
MODE_PID = 3
MODE_VELOCITY = 4
MODE_TRAPEZOID = 5

COMMANDS = ("HI", "C", "O", "M", "IC", "IO", "T", "TC", "TO", "HOME")

# 262 status bit the fake sets in S while over temperature (the real bit meanings are not
# documented, reference section 5 item 1).
STATUS_OVERTEMP = 0x0100


class SimFault(Exception):
    """The simulated hand refuses a command (over temperature); ``code`` is the 262 ERR n."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


ERR_OVERTEMP = 7  # the ERR n the fake 262 answers while over temperature (fake's choice)


class ManualClock:
    """A clock that only moves when told to (deterministic unit tests)."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._now = start_s
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            return self._now

    def advance(self, dt_s: float) -> None:
        with self._lock:
            self._now += dt_s


class ScaledClock:
    """Simulated time running ``speed`` times faster than ``time.monotonic``."""

    def __init__(self, speed: float = 1.0) -> None:
        if speed <= 0:
            raise ValueError("clock speed must be positive")
        self.speed = speed
        self._t0 = time.monotonic()

    def __call__(self) -> float:
        return (time.monotonic() - self._t0) * self.speed


@dataclass(frozen=True)
class ModelSpec:
    """What differs between the BH8-262 and the BH8-280 as far as the model is concerned."""

    model: str
    scale: CountScale
    vel_counts_s_per_unit: float  # MCV/MOV/MV/V unit in counts/s
    accel_counts_s2_per_unit: float  # ACCEL unit in counts/s^2
    sg_full_scale: int
    spread_sg: int  # what the spread (no gauge) reads as SG
    finger_max_deg: float  # hard stop of the inner joint
    spread_max_deg: float
    tstop_zero_never: bool  # TSTOP = 0 means "never stop on stall"
    temp_units_per_c: float  # TEMP/PTEMP raw units per degree C
    finger_defaults: Mapping[str, int]
    spread_defaults: Mapping[str, int]
    global_defaults: Mapping[str, int]
    read_only: frozenset[str]
    ranges: Mapping[str, tuple[int, int]]

    def hsg_enabled(self, hsg: int) -> bool:
        if self.model == "bh8-262":
            return hsg < 255
        return 0 < hsg < self.sg_full_scale


_LOOP_PROPS = {"LCV": 1, "LCVC": 1, "LCPG": 1, "LCT": 0, "LFV": 1, "LFVC": 1, "LFS": 1,
               "LFAP": 1, "LFDP": 0, "LFDPC": 1, "LFBP": 0, "LFAIN": 0}

# BH8-262: velocities in counts per 10 ms, ACCEL in counts per 10 ms per ms (fake's choice;
# the reference gives only the ranges), SG 0..255, TEMP in tenths of a degree C.
BH262 = ModelSpec(
    model="bh8-262",
    scale=CountScale.bh262(),
    vel_counts_s_per_unit=100.0,
    accel_counts_s2_per_unit=100_000.0,
    sg_full_scale=255,
    spread_sg=255,
    finger_max_deg=142.4,
    spread_max_deg=180.0,
    tstop_zero_never=False,
    temp_units_per_c=10.0,
    finger_defaults={"MCV": 100, "MOV": 100, "ACCEL": 4, "HSG": 256, "LSG": 0, "TSTOP": 50,
                     "HOLD": 0, "MPE": 20, "DP": 0, "DS": 2500, "OT": 0, "CT": 17800,
                     "SN": 0, **_LOOP_PROPS},
    spread_defaults={"MCV": 60, "MOV": 60, "ACCEL": 4, "HSG": 256, "LSG": 0, "TSTOP": 50,
                     "HOLD": 1, "MPE": 5, "DP": 0, "DS": 350, "OT": 0, "CT": 3150,
                     "SN": 0, **_LOOP_PROPS},
    global_defaults={"BAUD": 96, "LFT": 0, "LFDPD": 0, "SN": 26201},
    read_only=frozenset({"P", "S", "SG", "BD", "BP", "BS", "TEMP", "PTEMP", "UPSECS", "OD",
                         "SN"}),
    ranges={"MCV": (16, 4080), "MOV": (16, 4080), "HSG": (0, 256), "LSG": (0, 256),
            "HOLD": (0, 1), "TSTOP": (0, 65535), "MPE": (0, 30000), "DP": (0, 30000),
            "DS": (0, 30000), "OT": (0, 30000), "CT": (0, 30000), "ACCEL": (1, 255),
            "BAUD": (6, 1152), "LCV": (0, 1), "LCPG": (0, 1), "LCT": (0, 1), "LFV": (0, 1),
            "LFS": (0, 1), "LFAP": (0, 1), "LFDP": (0, 1), "LFBP": (0, 1), "LFAIN": (0, 1),
            "LFT": (0, 1), "LFDPD": (0, 1), "LCVC": (1, 255), "LFVC": (1, 255),
            "LFDPC": (1, 255)},
)

_280_COMMON = {"VERS": 175, "ERROR": 0, "STAT": 0, "OTEMP": 60, "T": 0, "MT": 2200,
               "MCV": 200, "MOV": 200, "E": 0, "OT": 0, "DS": 25600, "CTS": 4096, "IVEL": -75,
               "IOFF": 0, "MPE": 250, "KI": 0, "ACCEL": 200, "IPNM": 20000, "HALLH": 7,
               "POLES": 6, "IKP": 500, "IKI": 204, "IKCOR": 102, "TIE": 0, "GRPA": 0, "GRPB": 7,
               "GRPC": 5, "HSG": 0, "LSG": 0, "TACT": 0, "TACTID": 0, "LCVC": 1, "LCTC": 0,
               "LFLAGS": 0, "MDS": 0, "MOFST": 0, "IOFST": 0, "THERM": 0}

# BH8-280: velocities in counts/ms, ACCEL Q8.8 counts/ms^2, SG 0..4095, TEMP in degrees C,
# pyHand's set_puck_like values as power-up defaults (reference section 2.8).
BH280 = ModelSpec(
    model="bh8-280",
    scale=CountScale.bh280(),
    vel_counts_s_per_unit=1000.0,
    accel_counts_s2_per_unit=1_000_000.0 / 256.0,
    sg_full_scale=4095,
    spread_sg=0,
    finger_max_deg=140.0,
    spread_max_deg=180.6,
    tstop_zero_never=True,
    temp_units_per_c=1.0,
    finger_defaults={**_280_COMMON, "ROLE": 5 | 0x0800, "CT": 195000, "DP": 45000, "MV": 200,
                     "HOLD": 0, "TSTOP": 50, "KP": 500, "KD": 2500},
    spread_defaults={**_280_COMMON, "ROLE": 5, "CT": 35950, "DP": 17975, "MV": 50, "HOLD": 1,
                     "TSTOP": 150, "KP": 1000, "KD": 10000},
    global_defaults={},
    read_only=frozenset({"SG", "TEMP", "PTEMP", "UPSECS", "OD", "JP", "THERM"}),
    ranges={"HOLD": (0, 1), "TSTOP": (0, 65535), "MODE": (0, 5)},
)

SPECS = {"bh8-262": BH262, "bh8-280": BH280}

# Properties computed from the motion state (get); some of them start motion when set.
_LIVE = frozenset({"P", "V", "SG", "BD", "BP", "BS", "S", "TEMP", "PTEMP", "MODE", "JP", "OD",
                   "UPSECS"})


@dataclass(frozen=True)
class SimParams:
    """Tunables of the physical model (not properties of the hand)."""

    step_s: float = 0.001  # integration step around events, simulated seconds
    max_step_s: float = 0.5  # longest step across an uneventful stretch
    squeeze_full_deg: float = 2.0  # inner-joint squeeze past contact for full-scale strain
    squeeze_stall_deg: float = 2.0  # squeeze at which the motor can push no further
    sg_rest_frac: float = 0.0  # SG at rest, fraction of full scale
    breakaway_frac: float = 0.8  # strain fraction at which a closing finger breaks away
    distal_max_deg: float = 48.0  # outer-link stop, relative (coupled) angle
    hi_settle_s: float = 0.05  # HI keeps pushing onto the open stop this long, then zeroes
    start_deg: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # power-up joints
    ambient_c: float = 25.0
    heat_c_per_s: float = 0.05  # temperature rise per second at full effort of one motor
    cool_tau_s: float = 600.0  # relaxation time constant toward ambient
    overtemp_c: float = 65.0  # 262 over-temperature limit (280: the puck's OTEMP)
    overtemp_hysteresis_c: float = 5.0
    err16_commands: frozenset[str] = frozenset({"C", "O", "M", "IC", "IO", "HOME"})


@dataclass
class _Drive:
    """What a motor is being made to do."""

    cmd: str  # command or mode that started it
    kind: str  # "pos" (trapezoid), "vel" (velocity), "torque", "follow" (PID servo), "hi"
    target: float = 0.0  # q counts, for pos / follow
    vel: float = 0.0  # counts/s: top speed (pos, follow) or commanded velocity (vel, hi)
    accel: float = 1.0  # counts/s^2
    err16: bool = False  # eligible for "ended outside MPE"
    strain_stop: bool = False  # HSG/LSG apply
    after: tuple[int, ...] = ()  # wait until these motors have stopped before starting
    ends: bool = True  # False for the servo / streamed modes
    mode: int = MODE_TRAPEZOID  # 280 MODE reported while it runs
    settle_s: float = 0.0  # HI: time pushed onto the stop so far


@dataclass
class _ContactCache:
    key: tuple[int, float]
    from_q: float  # inner-joint q the sweep started at
    q_contact: float | None  # inner-joint q of the first contact
    obj: int


@dataclass
class _MotorState:
    q: float  # joint (motor) position in counts from the open stop
    zero: float = 0.0  # encoder offset: P = q - zero
    v: float = 0.0  # counts/s
    drive: _Drive | None = None
    mode_after: int = MODE_IDLE  # 0 or 3 once stopped
    stall_t: float = 0.0
    bd: bool = False  # reported breakaway flag
    bp: float = 0.0  # reported breakaway P
    bp_mech: float | None = None  # q where the clutch slipped (mechanical state)
    strain_frac: float = 0.0
    contact: _ContactCache | None = None
    contact_obj: int = -1
    err16: bool = False
    reason: str | None = None
    odometer: float = 0.0
    effort: float = 0.0
    props: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class MotorSnapshot:
    motor: int
    p: int  # encoder counts (P)
    deg: float  # joint angle from P (inner joint for fingers)
    inner_deg: float  # true inner-joint angle (differs from deg after breakaway)
    v_counts_s: float
    mode: int
    moving: bool
    sg: int
    strain_frac: float
    contact_object: int  # -1 when not touching
    bd: bool
    reason: str | None
    ended_outside_mpe: bool


@dataclass(frozen=True)
class SimSnapshot:
    time_s: float
    temperature_c: float
    overtemp: bool
    motors: tuple[MotorSnapshot, ...]

    def motor(self, m: int) -> MotorSnapshot:
        return self.motors[m - 1]


class HandSim:
    """The simulated hand (see the module docstring for the API and the rules)."""

    def __init__(self, model: str = "bh8-262", *, clock: Callable[[], float] = time.monotonic,
                 world: World | None = None, faults: FaultPlan | None = None,
                 params: SimParams | None = None, links: LinkModel | None = None,
                 spec: ModelSpec | None = None) -> None:
        if spec is None:
            if model not in SPECS:
                raise ValueError(f"unknown hand model {model!r}")
            spec = SPECS[model]
        self.spec = spec
        self.model = spec.model
        self.scale = spec.scale
        self.params = params or SimParams()
        self.links = links or LinkModel()
        self.world = world
        # A physical world is driven every step; its fingertips give strain and blocking.
        self._table = world if isinstance(world, PhysicalWorld) else None
        self._clock = clock
        self._lock = threading.RLock()
        self._t = clock()
        self._t0 = self._t
        self._temp_c = self.params.ambient_c
        self._peak_c = self._temp_c
        self._overtemp = False
        self._globals: dict[str, int] = dict(spec.global_defaults)
        self._stall_q: dict[int, float] = {}
        self._live_names = _LIVE - ({"JP"} if self.model == "bh8-262" else {"BS", "S"})
        self._m: dict[int, _MotorState] = {}
        for m in MOTORS:
            defaults = spec.spread_defaults if m == SPREAD else spec.finger_defaults
            props = dict(defaults)
            if self.model == "bh8-280":
                props.update({"SN": 1000 + m, "ID": 10 + m, "PIDX": m, "JIDX": 7 + m})
            q = self.scale.to_counts(m, self.params.start_deg[m - 1])
            self._m[m] = _MotorState(q=float(q), zero=float(q), props=props)
        for m, deg in (faults.stall_deg if faults else {}).items():
            self._stall_q[m] = deg * self.scale.per_deg(m)
        if world is not None:
            world.bind_grip(self.grip_state)

    # ---- properties ----------------------------------------------------------------------

    def has(self, motor: int, name: str) -> bool:
        """Does ``motor`` have property ``name``?"""
        self._check_motor(motor)
        return name in self._live_names or name in self._m[motor].props

    def names(self, motor: int) -> tuple[str, ...]:
        """All property names of ``motor``, sorted."""
        self._check_motor(motor)
        return tuple(sorted(set(self._m[motor].props) | self._live_names))

    def read_only(self, name: str) -> bool:
        return name in self.spec.read_only

    def define(self, name: str, default: int, motors: Iterable[int] = MOTORS) -> None:
        """Add a stored property (front ends add protocol-only ones, e.g. the 280's LOCK)."""
        with self._lock:
            for m in motors:
                self._m[m].props.setdefault(name, int(default))

    def get(self, motor: int, name: str) -> int:
        """A property of ``motor`` (1..4); KeyError if it has no such property."""
        self._check_motor(motor)
        with self._lock:
            self._advance()
            st = self._m[motor]
            if name in self._live_names:
                return self._live(motor, st, name)
            return st.props[name]

    def set(self, motor: int, name: str, value: int) -> None:
        """Write a property. KeyError: unknown name; ValueError: out of its range.

        Writes that act (mostly 280 semantics): ``M`` starts a move to the value; ``MODE``
        calls :meth:`set_mode`; ``E`` is the MODE 5 endpoint; ``V`` the velocity command (takes
        effect at once in MODE 4); ``P`` the PID target (MODE 3); ``T`` the torque command
        (MODE 2); ``BD`` = 0 clears the breakaway flag. Other live properties are ignored.
        """
        self._check_motor(motor)
        value = int(value)
        with self._lock:
            self._advance()
            st = self._m[motor]
            if name not in self._live_names and name not in st.props and name != "M":
                raise KeyError(name)
            self._check_range(name, value)
            if name == "M":
                self._start_move(motor, "M", value + st.zero)
            elif name == "MODE":
                self.set_mode(motor, value)
            elif name == "V":
                st.props["V"] = value
                if st.drive is not None and st.drive.kind == "vel" and st.drive.cmd == "MODE":
                    cps = value * self.spec.vel_counts_s_per_unit
                    st.drive.vel = self._clamp_velocity(motor, cps)
            elif name == "P":
                st.props["P"] = value
                if st.drive is not None and st.drive.kind == "follow":
                    st.drive.target = self._clamp_q(motor, value + st.zero)
            elif name == "BD":
                if value == 0:
                    st.bd = False
                    st.bp = 0.0
            elif name in _LIVE:
                return
            else:
                st.props[name] = value

    def get_global(self, name: str) -> int:
        """A hand-wide property (262 PGET): TEMP, PTEMP, UPSECS are live, others stored."""
        with self._lock:
            self._advance()
            if name == "TEMP":
                return round(self._temp_c * self.spec.temp_units_per_c)
            if name == "PTEMP":
                return round(self._peak_c * self.spec.temp_units_per_c)
            if name == "UPSECS":
                return int(self._t - self._t0)
            return self._globals[name]

    def set_global(self, name: str, value: int) -> None:
        with self._lock:
            if name not in self._globals:
                raise KeyError(name)
            self._check_range(name, int(value))
            self._globals[name] = int(value)

    def global_names(self) -> tuple[str, ...]:
        return tuple(sorted({*self._globals, "TEMP", "PTEMP", "UPSECS"}))

    # ---- commands ------------------------------------------------------------------------

    def command(self, motors: Iterable[int], cmd: str, arg: int | None = None) -> None:
        """Start ``cmd`` on ``motors`` (and return at once; see :meth:`wait_until_stopped`).

        ``arg``: the target P for ``M`` (else each motor's DP), the step for ``IC``/``IO``
        (else DS). Raises ValueError for an unknown command, SimFault while over temperature
        (``T`` is always accepted).
        """
        if cmd not in COMMANDS:
            raise ValueError(f"unknown command {cmd!r}")
        sel = self._motor_list(motors)
        with self._lock:
            self._advance()
            if cmd == "T":
                for m in sel:
                    self._finish(m, "terminated", off=True)
                return
            if self._overtemp:
                raise SimFault("over temperature", ERR_OVERTEMP)
            fingers = tuple(m for m in sel if m != SPREAD)
            for m in sel:
                st = self._m[m]
                props = st.props
                after = fingers if (m == SPREAD and cmd in ("HI", "HOME")) else ()
                if cmd == "HI":
                    st.bd, st.bp = False, 0.0
                    self._begin(m, _Drive("HI", "hi", vel=-self._speed(m, "MOV"),
                                          accel=self._accel(m), after=after))
                elif cmd in ("C", "TC"):
                    self._start_move(m, cmd, props["CT"] + st.zero, after=after)
                elif cmd in ("O", "TO"):
                    st.bd, st.bp = False, 0.0
                    self._start_move(m, cmd, props["OT"] + st.zero, after=after)
                elif cmd == "M":
                    target = props["DP"] if arg is None else arg
                    self._start_move(m, cmd, target + st.zero)
                elif cmd in ("IC", "IO"):
                    step = props["DS"] if arg is None else arg
                    p_now = round(st.q - st.zero)
                    target = p_now + (step if cmd == "IC" else -step)
                    self._start_move(m, cmd, target + st.zero)
                else:  # HOME
                    self._start_move(m, cmd, st.zero, after=after)

    def velocity(self, motor: int, counts_per_s: float) -> None:
        """Velocity mode at ``counts_per_s`` (clamped to the top speed), stall rules apply."""
        self._check_motor(motor)
        with self._lock:
            self._advance()
            if self._overtemp:
                raise SimFault("over temperature", ERR_OVERTEMP)
            d = _Drive("VEL", "vel", vel=self._clamp_velocity(motor, counts_per_s),
                       accel=self._accel(motor), mode=MODE_VELOCITY)
            self._begin(motor, d)

    def set_mode(self, motor: int, mode: int) -> None:
        """280 MODE write: 0 idle (off), 2 torque (T), 3 PID hold/follow P, 4 velocity (V),
        5 trapezoid to E."""
        self._check_motor(motor)
        with self._lock:
            self._advance()
            st = self._m[motor]
            if mode == MODE_IDLE:
                self._finish(motor, "idle", off=True)
                return
            if self._overtemp:
                raise SimFault("over temperature", ERR_OVERTEMP)
            acc = self._accel(motor)
            if mode == MODE_TORQUE:
                self._begin(motor, _Drive("MODE", "torque", accel=acc, ends=False,
                                          mode=MODE_TORQUE))
            elif mode == MODE_PID:
                self._begin(motor, _Drive("MODE", "follow", target=st.q, vel=self._speed(
                    motor, "MV"), accel=acc, ends=False, mode=MODE_PID))
                st.props["P"] = round(st.q - st.zero)
            elif mode == MODE_VELOCITY:
                v = st.props.get("V", 0) * self.spec.vel_counts_s_per_unit
                self._begin(motor, _Drive("MODE", "vel", vel=self._clamp_velocity(motor, v),
                                          accel=acc, mode=MODE_VELOCITY))
            elif mode == MODE_TRAPEZOID:
                self._start_move(motor, "E", st.props.get("E", 0) + st.zero)
            else:
                raise ValueError(f"unsupported MODE {mode}")

    def force_overtemp(self) -> None:
        """Heat the hand past its limit now (the ``overtemp`` fault)."""
        with self._lock:
            self._advance()
            self._temp_c = max(self._temp_c, self._overtemp_limit() + 5.0)
            self._check_overtemp()

    # ---- state ---------------------------------------------------------------------------

    @property
    def overtemp(self) -> bool:
        with self._lock:
            self._advance()
            return self._overtemp

    def now(self) -> float:
        """Simulated time of the last advance, seconds."""
        with self._lock:
            self._advance()
            return self._t

    def mode(self, motor: int) -> int:
        """280 MODE: the running drive's mode, else 3 (stopped with HOLD = 1) or 0."""
        self._check_motor(motor)
        with self._lock:
            self._advance()
            return self._mode(self._m[motor])

    def is_moving(self, motor: int) -> bool:
        """True while a command or velocity/torque mode drives the motor (not PID hold)."""
        self._check_motor(motor)
        with self._lock:
            self._advance()
            return self._moving(self._m[motor])

    def all_stopped(self) -> bool:
        with self._lock:
            self._advance()
            return not any(self._moving(st) for st in self._m.values())

    def wait_until_stopped(self, motors: Iterable[int], timeout_s: float | None = None,
                           cancel: threading.Event | None = None,
                           poll_s: float = 0.001) -> bool:
        """Block until every motor in ``motors`` has stopped; False on timeout or cancel.

        ``timeout_s`` is wall-clock seconds (None: no limit); ``cancel`` ends the wait early.
        """
        sel = self._motor_list(motors)
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        waiter = cancel or threading.Event()
        while True:
            with self._lock:
                self._advance()
                if not any(self._moving(self._m[m]) for m in sel):
                    return True
            if waiter.is_set() or (deadline is not None and time.monotonic() >= deadline):
                return False
            waiter.wait(poll_s)

    def ended_outside_mpe(self, motor: int) -> bool:
        """Did the last position move of ``motor`` stop more than MPE from its goal?"""
        self._check_motor(motor)
        with self._lock:
            self._advance()
            return self._m[motor].err16

    def stop_reason(self, motor: int) -> str | None:
        """Why the last drive of ``motor`` ended (None while running or never driven)."""
        self._check_motor(motor)
        with self._lock:
            self._advance()
            return self._m[motor].reason

    def position_deg(self, motor: int) -> float:
        """P of ``motor`` in joint degrees."""
        return self.scale.to_deg(motor, self.get(motor, "P"))

    def grip_state(self) -> GripState:
        """The spread angle and the fingers pressing on world objects (for World.lift)."""
        with self._lock:
            self._advance()
            presses = tuple(FingerPress(m, st.contact_obj, st.strain_frac)
                            for m, st in self._m.items()
                            if m != SPREAD and st.contact_obj >= 0 and st.strain_frac > 0)
            return GripState(self._spread_deg(), presses)

    def snapshot(self) -> SimSnapshot:
        with self._lock:
            self._advance()
            motors = []
            for m, st in self._m.items():
                motors.append(MotorSnapshot(
                    motor=m, p=round(st.q - st.zero),
                    deg=self.scale.to_deg(m, st.q - st.zero),
                    inner_deg=self.scale.to_deg(m, self._inner_q(st)),
                    v_counts_s=st.v, mode=self._mode(st), moving=self._moving(st),
                    sg=self._sg(m, st), strain_frac=st.strain_frac,
                    contact_object=st.contact_obj if st.strain_frac > 0 else -1, bd=st.bd,
                    reason=st.reason, ended_outside_mpe=st.err16))
            return SimSnapshot(self._t, self._temp_c, self._overtemp, tuple(motors))

    # ---- internals: starting and ending drives -------------------------------------------

    def _check_motor(self, motor: int) -> None:
        if motor not in self._m:
            raise ValueError(f"motor must be 1..4, not {motor!r}")

    def _motor_list(self, motors: Iterable[int]) -> tuple[int, ...]:
        sel = tuple(sorted(set(motors)))
        for m in sel:
            self._check_motor(m)
        return sel

    def _check_range(self, name: str, value: int) -> None:
        rng = self.spec.ranges.get(name)
        if rng is not None and not rng[0] <= value <= rng[1]:
            raise ValueError(f"{name} = {value} outside {rng[0]}..{rng[1]}")

    def _speed(self, m: int, name: str) -> float:
        props = self._m[m].props
        raw = props.get("MV", props.get(name, 100)) if self.model == "bh8-280" else props[name]
        return max(1.0, abs(raw) * self.spec.vel_counts_s_per_unit)

    def _accel(self, m: int) -> float:
        return max(1.0, self._m[m].props.get("ACCEL", 1) * self.spec.accel_counts_s2_per_unit)

    def _clamp_velocity(self, m: int, v: float) -> float:
        top = self._speed(m, "MCV" if v >= 0 else "MOV")
        return max(-top, min(top, v))

    def _q_max(self, m: int) -> float:
        deg = self.spec.spread_max_deg if m == SPREAD else self.spec.finger_max_deg
        return deg * self.scale.per_deg(m)

    def _clamp_q(self, m: int, q: float) -> float:
        return max(0.0, min(self._q_max(m), q))

    def _start_move(self, m: int, cmd: str, target_q: float, after: tuple[int, ...] = ()) -> None:
        st = self._m[m]
        lo, hi = st.props.get("OT", 0) + st.zero, st.props.get("CT", 0) + st.zero
        if hi > lo:
            target_q = max(lo, min(hi, target_q))
        closing = target_q >= st.q
        speed = self._speed(m, "MCV" if closing else "MOV")
        self._begin(m, _Drive(cmd, "pos", target=target_q, vel=speed, accel=self._accel(m),
                              err16=cmd in self.params.err16_commands,
                              strain_stop=True, after=after))

    def _begin(self, m: int, drive: _Drive) -> None:
        st = self._m[m]
        st.drive = drive
        st.stall_t = 0.0
        st.err16 = False
        st.reason = None

    def _finish(self, m: int, reason: str, off: bool = False) -> None:
        st = self._m[m]
        d = st.drive
        if d is not None and d.err16 and reason != "goal":
            mpe = st.props.get("MPE", 0)
            st.err16 = abs(d.target - st.q) > mpe
        st.drive = None
        st.v = 0.0
        st.stall_t = 0.0
        st.reason = reason
        hold = st.props.get("HOLD", 0) != 0 and not off
        st.mode_after = MODE_PID if hold else MODE_IDLE

    def _mode(self, st: _MotorState) -> int:
        if st.drive is not None:
            return st.drive.mode
        return st.mode_after

    @staticmethod
    def _moving(st: _MotorState) -> bool:
        return st.drive is not None and st.drive.ends

    def _overtemp_limit(self) -> float:
        if self.model == "bh8-280":
            return float(min(st.props.get("OTEMP", 60) for st in self._m.values()))
        return self.params.overtemp_c

    def _check_overtemp(self) -> None:
        limit = self._overtemp_limit()
        if not self._overtemp and self._temp_c >= limit:
            self._overtemp = True
            for m, st in self._m.items():
                if st.drive is not None:
                    self._finish(m, "overtemp", off=True)
                st.mode_after = MODE_IDLE
        elif self._overtemp and self._temp_c < limit - self.params.overtemp_hysteresis_c:
            self._overtemp = False

    # ---- internals: live values -----------------------------------------------------------

    def _live(self, m: int, st: _MotorState, name: str) -> int:
        if name == "P":
            return round(st.q - st.zero)
        if name == "V":
            return round(st.v / self.spec.vel_counts_s_per_unit)
        if name == "SG":
            return self._sg(m, st)
        if name in ("BD", "BS"):
            return int(st.bd)
        if name == "BP":
            return round(st.bp)
        if name == "S":
            return STATUS_OVERTEMP if self._overtemp else 0
        if name == "TEMP":
            return round(self._temp_c * self.spec.temp_units_per_c)
        if name == "PTEMP":
            return round(self._peak_c * self.spec.temp_units_per_c)
        if name == "MODE":
            return self._mode(st)
        if name == "JP":
            # Secondary encoder: the inner joint at 50:1 with CTS counts per revolution.
            inner_deg = self.scale.to_deg(m, self._inner_q(st))
            return round(inner_deg * 50.0 * st.props.get("CTS", 4096) / 360.0)
        if name == "OD":
            return int(st.odometer / 1000.0)
        return int(self._t - self._t0)  # UPSECS

    def _sg(self, m: int, st: _MotorState) -> int:
        if m == SPREAD:
            return self.spec.spread_sg
        full = self.spec.sg_full_scale
        rest = self.params.sg_rest_frac * full
        return min(full, round(rest + st.strain_frac * (full - rest)))

    def _inner_q(self, st: _MotorState) -> float:
        if st.bp_mech is not None and st.q > st.bp_mech:
            return st.bp_mech
        return st.q

    def _spread_deg(self) -> float:
        return self._m[SPREAD].q / self.scale.spread_counts_per_deg

    # ---- internals: time -----------------------------------------------------------------

    def _advance(self) -> None:
        """Integrate up to the clock: ``step_s`` steps around events, one long step across
        stretches where nothing can happen (cruising, waiting out a stall, idle)."""
        now = self._clock()
        if now <= self._t:
            return
        fine = self.params.step_s
        while True:
            if all(self._quiescent(st) for st in self._m.values()):
                self._idle_to(now)
                return
            remaining = now - self._t
            if remaining < fine:
                return
            dt = fine
            horizon = min(self._time_to_event(m, st) for m, st in self._m.items())
            if self._table is not None and any(self._m[m].drive is not None
                                               for m in FINGER_MOTORS):
                # Objects move: a touch can come sooner than the sweep predicts.
                horizon = min(horizon, self._table.params.step_s)
            if horizon > fine:
                dt = min(remaining, horizon, self.params.max_step_s)
                dt = max(fine, fine * math.floor(dt / fine))
            self._step(dt)
            self._t += dt

    def _time_to_event(self, m: int, st: _MotorState) -> float:
        """How long motor ``m`` can be integrated in one step without missing anything."""
        fine = self.params.step_s
        d = st.drive
        if d is None:
            return math.inf
        if d.after:
            return math.inf if any(self._moving(self._m[a]) for a in d.after) else fine
        if st.stall_t > 0.0 and d.kind in ("pos", "vel"):
            tstop = st.props.get("TSTOP", 0)
            if tstop == 0 and self.spec.tstop_zero_never:
                return math.inf  # pushing on, forever: nothing but heat changes
            return max(fine, tstop / 1000.0 - st.stall_t)
        if d.kind not in ("pos", "vel") or st.strain_frac > 0.0:
            return fine
        v = st.v
        t = math.inf
        if d.kind == "pos":
            dist = d.target - st.q
            if dist == 0.0 or v * dist < 0.0:
                return fine  # arriving, or still reversing
            v_des = math.copysign(d.vel, dist)
            if v * v >= 2.0 * d.accel * abs(dist) - 1e-6:
                t = 2.0 * abs(dist) / abs(v)  # braking: lands on the target after this long
            else:  # until braking could begin, at the top speed (a safe bound)
                t = (abs(dist) - d.vel * d.vel / (2.0 * d.accel)) / d.vel - fine
        else:
            v_des = d.vel
        speed = max(abs(v), abs(v_des))
        if speed == 0.0:
            return math.inf if v_des == 0.0 else fine
        if v > 0.0 or v_des > 0.0:
            hi = self._q_max(m)
            if m != SPREAD:
                hi = min(hi, self._closing_block(m, st), self._stall_q.get(m, math.inf))
                qc = self._contact_q(m, st)
                if qc is not None and st.q < qc:
                    hi = min(hi, qc)  # the touch itself is an event: strain starts there
            t = min(t, (hi - st.q) / speed - fine)
        if v < 0.0 or v_des < 0.0:
            t = min(t, st.q / speed - fine)
        return t

    def _quiescent(self, st: _MotorState) -> bool:
        """Nothing can change for this motor until someone writes to it."""
        d = st.drive
        if d is None:
            return True
        if d.ends or st.v != 0.0 or d.after:
            return False
        if d.kind == "follow":
            return st.q == d.target
        return d.kind == "torque" and st.props.get("T", 0) == 0

    def _idle_to(self, now: float) -> None:
        """Skip an idle stretch: only the temperature changes (effort of HOLD servos)."""
        span = now - self._t
        effort = sum(self._hold_effort(st) for st in self._m.values())
        target = self.params.ambient_c + effort * self.params.heat_c_per_s * self.params.cool_tau_s
        self._temp_c = target + (self._temp_c - target) * math.exp(-span / self.params.cool_tau_s)
        self._peak_c = max(self._peak_c, self._temp_c)
        self._t = now
        self._check_overtemp()
        self._advance_table(span)
        self._update_strain_all()

    @staticmethod
    def _hold_effort(st: _MotorState) -> float:
        return st.strain_frac if st.mode_after == MODE_PID else 0.0

    def _update_strain_all(self) -> None:
        """Re-evaluate contact with the world for resting fingers (the palm may have moved)."""
        if self.world is None:
            return
        for m in FINGER_MOTORS:
            st = self._m[m]
            if st.drive is None and (st.strain_frac > 0.0 or st.contact_obj >= 0):
                self._strain(m, st)

    def _step(self, dt: float) -> None:
        effort = 0.0
        for m in MOTORS:
            st = self._m[m]
            d = st.drive
            if d is None:
                effort += self._hold_effort(st)
                continue
            if d.after and any(self._moving(self._m[a]) for a in d.after):
                continue
            d.after = ()
            effort += self._step_motor(m, st, d, dt)
        if self._table is not None:
            self._advance_table(dt)
            for m in FINGER_MOTORS:
                self._strain(m, self._m[m])
        self._temp_c += (effort * self.params.heat_c_per_s
                         - (self._temp_c - self.params.ambient_c) / self.params.cool_tau_s) * dt
        self._peak_c = max(self._peak_c, self._temp_c)
        self._check_overtemp()

    def _step_motor(self, m: int, st: _MotorState, d: _Drive, dt: float) -> float:
        """Advance one motor by dt; returns its effort (0..1) for the heat model."""
        q_new, v, v_des = self._kinematics(m, st, d, dt)
        # Blocks: joint stops, objects, the outer-link stop, an injected stall.
        lo, hi = 0.0, self._q_max(m)
        if m != SPREAD and q_new > st.q:
            hi = min(hi, self._closing_block(m, st))
        if m in self._stall_q and q_new > st.q and st.q <= self._stall_q[m] + 1e-9:
            hi = min(hi, self._stall_q[m])
        blocked = False
        if q_new > hi:
            q_new, v, blocked = max(st.q, hi), 0.0, v_des > 0
        elif q_new < lo:
            q_new, v, blocked = min(st.q, lo), 0.0, v_des < 0
        if blocked and abs(q_new - st.q) > 1e-9:
            blocked = False  # it still moved this step; stalled from the next one
        st.odometer += abs(q_new - st.q)
        st.q, st.v = q_new, v
        if m != SPREAD:
            self._strain(m, st, closing=v_des > 0)
        effort = max(0.2 if abs(v) > 0 else 0.0, st.strain_frac, 1.0 if blocked else 0.0)
        # HI: push onto the open stop, then zero the encoder there.
        if d.kind == "hi":
            if blocked or st.q <= lo:
                d.settle_s += dt
                if d.settle_s >= self.params.hi_settle_s:
                    st.zero = st.q
                    st.bd, st.bp, st.bp_mech = False, 0.0, None
                    self._finish(m, "goal")
            return effort
        # Strain-gauge limits (commanded moves).
        if d.strain_stop and m != SPREAD:
            sg = self._sg(m, st)
            hsg, lsg = st.props.get("HSG", 256), st.props.get("LSG", 0)
            if (v_des > 0 and self.spec.hsg_enabled(hsg) and sg > hsg) or (v_des < 0 and sg < lsg):
                self._finish(m, "strain")
                return effort
        # Goal.
        if d.kind == "pos" and st.q == d.target and v == 0.0:
            self._finish(m, "goal")
            return effort
        # Stall.
        if blocked and d.kind in ("pos", "vel"):
            st.stall_t += dt
            tstop = st.props.get("TSTOP", 0)
            if tstop == 0 and self.spec.tstop_zero_never:
                return effort
            if st.stall_t * 1000.0 >= tstop - 1e-9:
                self._finish(m, "stall")
        else:
            st.stall_t = 0.0
        return effort

    def _kinematics(self, m: int, st: _MotorState, d: _Drive,
                    dt: float) -> tuple[float, float, float]:
        """Unobstructed motion over dt, integrated exactly: (new q, new v, desired v).

        Position moves accelerate at ACCEL toward the top speed and brake at the constant
        deceleration that stops them on the target; velocity and torque modes ramp toward
        their commanded velocity.
        """
        q, v, a = st.q, st.v, d.accel
        if d.kind in ("pos", "follow"):
            dist = d.target - q
            if dist == 0.0:
                return q, 0.0, 0.0
            s = math.copysign(1.0, dist)
            v_des = s * d.vel
            if v * s > 0.0 and v * v >= 2.0 * a * abs(dist) - 1e-6:
                brake = v * v / (2.0 * abs(dist))  # stops exactly on the target
                if dt * brake >= abs(v):
                    return d.target, 0.0, v_des
                v_new = v - s * brake * dt
                return q + 0.5 * (v + v_new) * dt, v_new, v_des
        elif d.kind == "torque":
            mt = max(1, st.props.get("MT", 1))
            v_des = max(-1.0, min(1.0, st.props.get("T", 0) / mt)) * self._speed(m, "MCV")
        else:
            v_des = d.vel
        gap = v_des - v
        if abs(gap) <= a * dt:  # reaches v_des within the step
            t1 = abs(gap) / a
            q_new = q + 0.5 * (v + v_des) * t1 + v_des * (dt - t1)
            v_new = v_des
        else:
            v_new = v + math.copysign(a * dt, gap)
            q_new = q + 0.5 * (v + v_new) * dt
        if d.kind in ("pos", "follow") and (d.target - q_new) * (d.target - q) <= 0.0:
            return d.target, 0.0, v_des  # never overshoot the goal
        return q_new, v_new, v_des

    def _advance_table(self, dt: float) -> None:
        """Drive the physical world over ``dt``: each finger's link toward the extension of
        its inner joint (after a breakaway the inner joint stays where the clutch slipped)."""
        if self._table is None or dt <= 0.0:
            return
        cpd = self.scale.finger_counts_per_deg
        top = min(self.links.monotone_max_deg, self.spec.finger_max_deg)
        ext = {m: self.links.extension_mm(min(top, max(0.0, self._inner_q(self._m[m]) / cpd)))
               for m in FINGER_MOTORS}
        self._table.advance(dt, self._spread_deg(), ext)

    def _closing_block(self, m: int, st: _MotorState) -> float:
        """Highest q a closing finger can reach now (object squeeze or outer-link stop)."""
        cpd = self.scale.finger_counts_per_deg
        if st.bp_mech is not None and st.q >= st.bp_mech:
            coupled_deg = st.bp_mech / cpd * self.links.coupling
            remaining = max(0.0, self.params.distal_max_deg - coupled_deg)
            return st.bp_mech + remaining * cpd * 93.75 / 125.0
        if self._table is not None:
            # The motor stalls when its link presses with the stall force on the fingertip.
            tip = self._table.tip(m)
            if tip.object_index < 0:
                return math.inf
            p = self._table.params
            stall_n = p.full_scale_n * self.params.squeeze_stall_deg / self.params.squeeze_full_deg
            ext = tip.extension_mm - stall_n / p.stiffness_n_per_mm
            ext = min(self.links.max_extension_mm, max(self.links.min_extension_mm, ext))
            return self.links.inner_deg(ext) * cpd
        qc = self._contact_q(m, st)
        if qc is None:
            return math.inf
        return qc + self.params.squeeze_stall_deg * cpd

    def _strain(self, m: int, st: _MotorState, closing: bool = False) -> None:
        """Update the strain of finger ``m`` from its squeeze, and the breakaway."""
        if st.bp_mech is not None and st.q <= st.bp_mech:
            st.bp_mech = None  # opened back: the clutch has re-engaged
        if self._table is not None:
            tip = self._table.tip(m)
            st.contact_obj = tip.object_index
            st.strain_frac = min(1.0, tip.force_n / self._table.params.full_scale_n)
            if closing and st.bp_mech is None and st.strain_frac >= self.params.breakaway_frac:
                st.bp_mech = st.q
                st.bd, st.bp = True, st.q - st.zero
            return
        if not closing and st.strain_frac == 0.0 and st.contact_obj < 0:
            return  # free and not closing: nothing can touch it
        qc = self._contact_q(m, st)
        if qc is None:
            st.strain_frac, st.contact_obj = 0.0, -1
            return
        if st.bp_mech is not None:
            return  # slipping: the inner link keeps its strain
        squeeze_deg = (st.q - qc) / self.scale.finger_counts_per_deg
        st.strain_frac = max(0.0, min(1.0, squeeze_deg / self.params.squeeze_full_deg))
        if closing and st.strain_frac >= self.params.breakaway_frac:
            st.bp_mech = st.q
            st.bd, st.bp = True, st.q - st.zero

    def _contact_q(self, m: int, st: _MotorState) -> float | None:
        """q where the finger's tip meets material (cached per world version and spread)."""
        if self.world is None:
            return None
        q_inner = self._inner_q(st)
        # The thumb's line does not depend on the spread; F1/F2 use the spread exactly, or
        # rounded to 5 deg while it moves (a spreading hand does not sweep every step; contacts
        # made while the spread is still moving are placed that coarsely).
        spread = 0.0
        if m != 3:
            sp = self._m[SPREAD]
            moving = sp.drive is not None and sp.v != 0.0
            spread = 5.0 * round(self._spread_deg() / 5.0) if moving else round(
                self._spread_deg(), 9)
        key = (self.world.version, spread)
        c = st.contact
        if c is not None and c.key == key and c.from_q <= q_inner + 1e-6:
            st.contact_obj = c.obj
            return c.q_contact
        start = q_inner
        if c is not None and c.q_contact is not None and q_inner > c.q_contact:
            start = c.q_contact
        cpd = self.scale.finger_counts_per_deg
        top_deg = min(self.links.monotone_max_deg, self.spec.finger_max_deg)
        start_deg = min(max(0.0, start / cpd), top_deg)
        hit = self.world.first_contact(m, key[1], self.links.extension_mm(start_deg),
                                       self.links.extension_mm(top_deg))
        if hit is None:
            st.contact = _ContactCache(key, start, None, -1)
        else:
            ext = min(self.links.max_extension_mm, max(self.links.min_extension_mm,
                                                         hit.extension_mm))
            st.contact = _ContactCache(key, start, self.links.inner_deg(ext) * cpd,
                                       hit.object_index)
        st.contact_obj = st.contact.obj
        return st.contact.q_contact


def replace_params(params: SimParams, **changes: object) -> SimParams:
    """A copy of ``params`` with some fields changed (convenience for tests and configs)."""
    return replace(params, **changes)  # type: ignore[arg-type]
