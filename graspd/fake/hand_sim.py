"""The simulated Barrett Hand behind both fake front ends: the firmware-facing property store.

One :class:`HandSim` models four motors (F1, F2, F3 = 1..3, spread = 4) with a per-motor and a
global property store holding raw firmware values, over the motor physics of
:mod:`graspd.fake.motion` and the per-model tables of :mod:`graspd.fake.hand_spec`. It knows
nothing about bytes or frames; the front ends translate their protocol into its calls. The
API, the time model and the motion, termination, contact and temperature rules are in
docs/fake-hand.md.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from graspd.fake.faults import FaultPlan
from graspd.fake.hand_spec import MOTORS, SPECS, SPREAD, ModelSpec
from graspd.fake.motion import Drive, Motion, MotorState, SimParams
from graspd.fake.world import FingerPress, GripState, World
from graspd.kinematics import HandModel, LinkModel
from graspd.protocol.bh280 import Mode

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


# Properties computed from the motion state (get); some of them start motion when set.
_LIVE = frozenset({"P", "V", "SG", "BD", "BP", "BS", "S", "TEMP", "PTEMP", "MODE", "JP", "OD",
                   "UPSECS"})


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


class HandSim(Motion):
    """The simulated hand (API and rules: docs/fake-hand.md)."""

    def __init__(self, model: HandModel = HandModel.BH8_262, *,
                 clock: Callable[[], float] = time.monotonic, world: World | None = None,
                 faults: FaultPlan | None = None,
                 params: SimParams | None = None, links: LinkModel | None = None,
                 spec: ModelSpec | None = None) -> None:
        if spec is None:
            spec = SPECS[HandModel(model)]
        super().__init__(spec, params or SimParams(), links or LinkModel(), world, clock,
                         dict(faults.stall_deg) if faults else {})
        self._lock = threading.RLock()
        self._globals: dict[str, int] = dict(spec.global_defaults)
        self._live_names = _LIVE - spec.not_live
        for m in MOTORS:
            defaults = spec.spread_defaults if m == SPREAD else spec.finger_defaults
            props = dict(defaults)
            if spec.puck_identity:
                props.update({"SN": 1000 + m, "ID": 10 + m, "PIDX": m, "JIDX": 7 + m})
            q = self.scale.to_counts(m, self.params.start_deg[m - 1])
            self._m[m] = MotorState(q=float(q), zero=float(q), props=props)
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
                    self._begin(m, Drive("HI", "hi", vel=-self._speed(m, "MOV"),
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
            d = Drive("VEL", "vel", vel=self._clamp_velocity(motor, counts_per_s),
                       accel=self._accel(motor), mode=Mode.VELOCITY)
            self._begin(motor, d)

    def set_mode(self, motor: int, mode: int) -> None:
        """280 MODE write: 0 idle (off), 2 torque (T), 3 PID hold/follow P, 4 velocity (V),
        5 trapezoid to E."""
        self._check_motor(motor)
        with self._lock:
            self._advance()
            st = self._m[motor]
            if mode == Mode.IDLE:
                self._finish(motor, "idle", off=True)
                return
            if self._overtemp:
                raise SimFault("over temperature", ERR_OVERTEMP)
            acc = self._accel(motor)
            if mode == Mode.TORQUE:
                self._begin(motor, Drive("MODE", "torque", accel=acc, ends=False,
                                          mode=Mode.TORQUE))
            elif mode == Mode.PID:
                self._begin(motor, Drive("MODE", "follow", target=st.q, vel=self._speed(
                    motor, "MV"), accel=acc, ends=False, mode=Mode.PID))
                st.props["P"] = round(st.q - st.zero)
            elif mode == Mode.VELOCITY:
                v = st.props.get("V", 0) * self.spec.vel_counts_s_per_unit
                self._begin(motor, Drive("MODE", "vel", vel=self._clamp_velocity(motor, v),
                                          accel=acc, mode=Mode.VELOCITY))
            elif mode == Mode.TRAPEZOIDAL:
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

    def clock_s(self) -> float:
        """The simulated time now, read off the clock without integrating up to it.

        For front ends that only need the time (timed fault plans): an advance is real work
        (each step drives the physical table), and at a sped-up clock one more per exchange
        lets simulated time run on between frames sent back to back, so the last finger of a
        close would start late and the first ones push the object into it.
        """
        return self._clock()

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

    # ---- internals: live values -----------------------------------------------------------

    def _live(self, m: int, st: MotorState, name: str) -> int:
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
