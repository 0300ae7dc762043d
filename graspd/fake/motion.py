"""Motor physics of the simulated hand: drives, trapezoids, stalls, strain, breakaway, heat.

:class:`Motion` holds the four motors' mechanical state and integrates it lazily up to the
clock; :class:`~graspd.fake.hand_sim.HandSim` builds the firmware-facing property store and
commands on it. The rules are described in docs/fake-hand.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from graspd.fake.hand_spec import FINGER_MOTORS, MOTORS, SPREAD, ModelSpec
from graspd.fake.physical_world import PhysicalWorld
from graspd.fake.physics import Tip
from graspd.fake.world import World
from graspd.kinematics import LinkModel
from graspd.protocol.bh280 import Mode


@dataclass(frozen=True)
class SimParams:
    """Tunables of the physical model (not properties of the hand)."""

    step_s: float = 0.001  # integration step around events, simulated seconds
    max_step_s: float = 0.5  # longest step across an uneventful stretch
    # Step while a finger presses on a physical object (PhysicalWorld): the strain is the
    # engine's link force, whose dynamics are slow (link period 2 pi sqrt(m / k), 40 ms), so
    # 2 ms (a twentieth of it) keeps the verdicts; without physics strain follows position.
    press_step_s: float = 0.002
    # Longest step while a finger closes or presses near objects that can move (a touch can
    # come sooner than the sweep predicts, and what it pushes must be integrated).
    near_step_s: float = 0.004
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
class Drive:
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
    mode: int = Mode.TRAPEZOIDAL  # 280 MODE reported while it runs
    settle_s: float = 0.0  # HI: time pushed onto the stop so far


@dataclass
class ContactCache:
    key: tuple[int, float]
    from_q: float  # inner-joint q the sweep started at
    q_contact: float | None  # inner-joint q of the first contact
    obj: int
    to_q: float = math.inf  # ... and ended at (None: no contact up to here)


@dataclass
class MotorState:
    q: float  # joint (motor) position in counts from the open stop
    zero: float = 0.0  # encoder offset: P = q - zero
    v: float = 0.0  # counts/s
    drive: Drive | None = None
    mode_after: int = Mode.IDLE  # 0 or 3 once stopped
    stall_t: float = 0.0
    bd: bool = False  # reported breakaway flag
    bp: float = 0.0  # reported breakaway P
    bp_mech: float | None = None  # q where the clutch slipped (mechanical state)
    strain_frac: float = 0.0
    contact: ContactCache | None = None
    contact_obj: int = -1
    err16: bool = False
    reason: str | None = None
    odometer: float = 0.0
    effort: float = 0.0
    props: dict[str, int] = field(default_factory=dict)


class Motion:
    """Mechanical state of the four motors, advanced in simulated time (see docs/fake-hand.md)."""

    def __init__(self, spec: ModelSpec, params: SimParams, links: LinkModel,
                 world: World | None, clock: Callable[[], float],
                 stall_deg: dict[int, float]) -> None:
        self.spec = spec
        self.model = spec.model
        self.scale = spec.scale
        self.params = params
        self.links = links
        self.world = world
        # A physical world is driven every step; its fingertips give strain and blocking.
        self._table = world if isinstance(world, PhysicalWorld) else None
        self._clock = clock
        self._t = clock()
        self._t0 = self._t
        self._temp_c = params.ambient_c
        self._peak_c = self._temp_c
        self._overtemp = False
        self._stall_q = {m: deg * self.scale.per_deg(m) for m, deg in stall_deg.items()}
        self._m: dict[int, MotorState] = {}
        self._q_top = {m: (spec.spread_max_deg if m == SPREAD else spec.finger_max_deg)
                       * self.scale.per_deg(m) for m in MOTORS}
        # Per finger: the tip extension the last stall block was computed for, and the block.
        self._block_at: dict[int, tuple[float, float]] = {}
        # The table's fingertips as last read; only a table step (or a move of the palm, which
        # happens between advances) changes them.
        self._tips: dict[int, Tip] = {}

    def _speed(self, m: int, name: str) -> float:
        props = self._m[m].props
        single = self.spec.speed_property
        raw = props[name] if single is None else props.get(single, props.get(name, 100))
        return max(1.0, abs(raw) * self.spec.vel_counts_s_per_unit)

    def _accel(self, m: int) -> float:
        return max(1.0, self._m[m].props.get("ACCEL", 1) * self.spec.accel_counts_s2_per_unit)

    def _clamp_velocity(self, m: int, v: float) -> float:
        top = self._speed(m, "MCV" if v >= 0 else "MOV")
        return max(-top, min(top, v))

    def _q_max(self, m: int) -> float:
        return self._q_top[m]

    def _clamp_q(self, m: int, q: float) -> float:
        return max(0.0, min(self._q_max(m), q))

    def _start_move(self, m: int, cmd: str, target_q: float, after: tuple[int, ...] = ()) -> None:
        st = self._m[m]
        lo, hi = st.props.get("OT", 0) + st.zero, st.props.get("CT", 0) + st.zero
        if hi > lo:
            target_q = max(lo, min(hi, target_q))
        closing = target_q >= st.q
        speed = self._speed(m, "MCV" if closing else "MOV")
        self._begin(m, Drive(cmd, "pos", target=target_q, vel=speed, accel=self._accel(m),
                              err16=cmd in self.params.err16_commands,
                              strain_stop=True, after=after))

    def _begin(self, m: int, drive: Drive) -> None:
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
        st.mode_after = Mode.PID if hold else Mode.IDLE

    def _mode(self, st: MotorState) -> int:
        if st.drive is not None:
            return st.drive.mode
        return st.mode_after

    @staticmethod
    def _moving(st: MotorState) -> bool:
        return st.drive is not None and st.drive.ends

    def _overtemp_limit(self) -> float:
        prop = self.spec.overtemp_property
        if prop is not None:
            return float(min([st.props.get(prop, 60) for st in self._m.values()]))
        return self.params.overtemp_c

    def _check_overtemp(self) -> None:
        limit = self._overtemp_limit()
        if not self._overtemp and self._temp_c >= limit:
            self._overtemp = True
            for m, st in self._m.items():
                if st.drive is not None:
                    self._finish(m, "overtemp", off=True)
                st.mode_after = Mode.IDLE
        elif self._overtemp and self._temp_c < limit - self.params.overtemp_hysteresis_c:
            self._overtemp = False

    def _sg(self, m: int, st: MotorState) -> int:
        if m == SPREAD:
            return self.spec.spread_sg
        full = self.spec.sg_full_scale
        rest = self.params.sg_rest_frac * full
        return min(full, round(rest + st.strain_frac * (full - rest)))

    def _inner_q(self, st: MotorState) -> float:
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
        self._tips.clear()
        fine = self.params.step_s
        motors = self._m
        table = self._table
        while True:
            for st in motors.values():
                if not self._quiescent(st):
                    break
            else:
                self._idle_to(now)
                return
            remaining = now - self._t
            if remaining < fine:
                return
            dt = fine
            horizon = min([self._time_to_event(m, st) for m, st in motors.items()])
            near = self.params.near_step_s
            if table is not None and horizon > near and any(
                    motors[m].drive is not None and (motors[m].v > 0.0
                                                     or motors[m].strain_frac > 0.0)
                    for m in FINGER_MOTORS) and table.within_reach():
                # A finger closes or presses near objects that move: a touch can come sooner
                # than the sweep predicts, and what it pushes must be integrated.
                horizon = near
            if horizon > fine:
                dt = min(remaining, horizon, self.params.max_step_s)
                dt = max(fine, fine * math.floor(dt / fine))
            self._step(dt)
            self._t += dt

    def _time_to_event(self, m: int, st: MotorState) -> float:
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
        if d.kind == "hi" and st.v == 0.0 and st.q <= 0.0:
            return max(fine, self.params.hi_settle_s - d.settle_s)  # on the stop: a wait
        if st.strain_frac > 0.0 and self._table is not None and d.kind in ("pos", "vel"):
            return self.params.press_step_s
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
                until = math.inf
                if self._table is not None and v > 0.0:
                    # A touch farther than the table's step away cannot shorten the horizon:
                    # with a finger closing near reachable objects, _advance caps it at that
                    # step. So the sweep looks 0.1 s of travel ahead (at least that step),
                    # not to the stop: fewer edges to test, and the answer lasts many steps.
                    ahead_s = max(0.1, 1.01 * (self.params.near_step_s + fine))
                    until = st.q + speed * ahead_s + 1.0
                qc = self._contact_q(m, st, until)
                if qc is not None and st.q < qc:
                    hi = min(hi, qc)  # the touch itself is an event: strain starts there
            t = min(t, (hi - st.q) / speed - fine)
        if v < 0.0 or v_des < 0.0:
            t = min(t, st.q / speed - fine)
        return t

    def _quiescent(self, st: MotorState) -> bool:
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
    def _hold_effort(st: MotorState) -> float:
        return st.strain_frac if st.mode_after == Mode.PID else 0.0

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

    def _step_motor(self, m: int, st: MotorState, d: Drive, dt: float) -> float:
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

    def _kinematics(self, m: int, st: MotorState, d: Drive,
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
        extension = self.links.extension_mm
        ext = {}
        for m in FINGER_MOTORS:
            st = self._m[m]
            q = st.bp_mech if st.bp_mech is not None and st.q > st.bp_mech else st.q
            ext[m] = extension(min(top, max(0.0, q / cpd)))
        self._tips.clear()
        self._table.advance(dt, self._spread_deg(), ext)

    def _tip(self, m: int) -> Tip:
        tip = self._tips.get(m)
        if tip is None:
            assert self._table is not None
            tip = self._tips[m] = self._table.tip(m)
        return tip

    def _closing_block(self, m: int, st: MotorState) -> float:
        """Highest q a closing finger can reach now (object squeeze or outer-link stop)."""
        cpd = self.scale.finger_counts_per_deg
        if st.bp_mech is not None and st.q >= st.bp_mech:
            coupled_deg = st.bp_mech / cpd * self.links.coupling
            remaining = max(0.0, self.params.distal_max_deg - coupled_deg)
            return st.bp_mech + remaining * cpd * 93.75 / 125.0
        if self._table is not None:
            # The motor stalls when its link presses with the stall force on the fingertip.
            tip = self._tip(m)
            if tip.object_index < 0:
                return math.inf
            last = self._block_at.get(m)
            if last is not None and last[0] == tip.extension_mm:
                return last[1]
            p = self._table.params
            stall_n = p.full_scale_n * self.params.squeeze_stall_deg / self.params.squeeze_full_deg
            ext = tip.extension_mm - stall_n / p.stiffness_n_per_mm
            ext = min(self.links.max_extension_mm, max(self.links.min_extension_mm, ext))
            block = self.links.inner_deg(ext) * cpd
            self._block_at[m] = (tip.extension_mm, block)
            return block
        qc = self._contact_q(m, st)
        if qc is None:
            return math.inf
        return qc + self.params.squeeze_stall_deg * cpd

    def _strain(self, m: int, st: MotorState, closing: bool = False) -> None:
        """Update the strain of finger ``m`` from its squeeze, and the breakaway."""
        if st.bp_mech is not None and st.q <= st.bp_mech:
            st.bp_mech = None  # opened back: the clutch has re-engaged
        if self._table is not None:
            tip = self._tip(m)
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

    def _contact_q(self, m: int, st: MotorState, until_q: float = math.inf) -> float | None:
        """q where the finger's tip meets material (cached per world version and spread);
        None also when it meets nothing before ``until_q``."""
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
        if c is not None and c.key == key and c.from_q <= q_inner + 1e-6 and (
                c.q_contact is not None or until_q <= c.to_q):
            st.contact_obj = c.obj
            return c.q_contact
        start = q_inner
        if c is not None and c.q_contact is not None and q_inner > c.q_contact:
            start = c.q_contact
        cpd = self.scale.finger_counts_per_deg
        top_deg = min(self.links.monotone_max_deg, self.spec.finger_max_deg)
        start_deg = min(max(0.0, start / cpd), top_deg)
        end_deg = min(top_deg, max(start_deg, until_q / cpd))
        hit = self.world.first_contact(m, key[1], self.links.extension_mm(start_deg),
                                       self.links.extension_mm(end_deg))
        if hit is None:
            st.contact = ContactCache(key, start, None, -1,
                                      math.inf if end_deg >= top_deg else until_q)
        else:
            ext = min(self.links.max_extension_mm, max(self.links.min_extension_mm,
                                                         hit.extension_mm))
            st.contact = ContactCache(key, start, self.links.inner_deg(ext) * cpd,
                                       hit.object_index)
        st.contact_obj = st.contact.obj
        return st.contact.q_contact
