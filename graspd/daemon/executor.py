"""Grasp execution: the executor's state machine over a Hand and an Arm.

The socket's view of it (states, verdicts, refusals) is ``docs/socket-protocol.md``.

::

    DISCONNECTED -> INITIALIZING -> IDLE -> PRESHAPING -> APPROACHING -> CLOSING -> HOLDING
                                     ^        -> LIFTING -> HELD -> RELEASING -> IDLE
                                     |
    FAULT / ESTOP --- reset ---------+  (INITIALIZING again: the hand is re-initialised)

* PRESHAPING: spread to the plan's spread angle, each finger to the joint angle whose
  extension is the planned one plus the planner's ``barrett.preshape_clearance_mm`` (where
  the planner checked the fingertip is clear of material).
* APPROACHING: the arm takes the palm above the wrist pose at ``approach_height_mm``, turned
  to the wrist angle, then down to ``grasp_height_mm``.
* CLOSING: close-until-contact; then the contacts are checked against the plan: every finger
  must have stopped on something (strain or stall, not its limit) at an extension within the
  tolerance of the planned one. A mismatch (the object is not where the plan said) fails the
  action: the hand opens, the arm retracts, the verdict says which finger and where.
* HOLDING: the fingers servo where they stopped; every finger must press (strain).
* LIFTING: the arm lifts by ``lift_mm``; the grip is checked: each finger's strain stays at or
  above ``hold_strain_min`` and no finger moved more than ``slip_tolerance_deg``. A failed check
  is the verdict "dropped" (the hand opens, the arm retracts).
* HELD: done, verdict "held"; ``release`` (the socket's ``open``) puts the object back down,
  opens and retracts (RELEASING) and returns to IDLE.

Every step runs under a deadline. A hand or arm error or a missed deadline stops the hand and
the arm and enters FAULT with the reason. ``estop`` stops at once from any state and latches
ESTOP; ``stop`` stops at once and, if anything was moving, enters FAULT. Only ``reset`` leaves
FAULT or ESTOP, and it re-initialises the hand (INITIALIZING) and goes to IDLE: nothing that was
running resumes, after a reconnect or otherwise.

The executor reports through one listener, ``(topic, params)`` with topic "state" or "action"
and JSON-ready params, which the service publishes on the socket and the demo prints.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import itertools
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

from graspd import logs
from graspd.config import ArmConfig, ExecutorConfig, HandConfig
from graspd.daemon.wire import (
    ActionDone,
    ActionEvent,
    ActionJson,
    Counters,
    ExecutorStatus,
    StateChange,
    StepJson,
)
from graspd.drivers.api import (
    FINGERS,
    CloseParams,
    FingerResult,
    Hand,
    Motor,
    Reading,
    StopReason,
)
from graspd.drivers.arm import Arm, Pose
from graspd.errors import (
    ArmError,
    CommunicationError,
    GraspdError,
    HandError,
    HandFaultError,
    HandTimeoutError,
    InputError,
    ProtocolError,
    Refusal,
    Refused,
)
from graspd.plan import Configuration

log = logs.get("executor")


def _now() -> float:
    """The running loop's clock: time.monotonic under asyncio.run, simulated time in trials."""
    return asyncio.get_running_loop().time()


T = TypeVar("T")


class State(enum.StrEnum):
    """The executor's states (the module doc); the values are the socket's state names."""

    DISCONNECTED = "DISCONNECTED"
    INITIALIZING = "INITIALIZING"
    IDLE = "IDLE"
    PRESHAPING = "PRESHAPING"
    APPROACHING = "APPROACHING"
    CLOSING = "CLOSING"
    HOLDING = "HOLDING"
    LIFTING = "LIFTING"
    HELD = "HELD"
    RELEASING = "RELEASING"
    FAULT = "FAULT"
    ESTOP = "ESTOP"


class Kind(enum.StrEnum):
    """What an action does."""

    GRASP = "grasp"
    RELEASE = "release"


class Verdict(enum.StrEnum):
    """How an action ended (``docs/socket-protocol.md``, ``execute`` and ``open``)."""

    HELD = "held"  # the object is held up
    DROPPED = "dropped"  # the grip was lost while lifting
    FAILED = "failed"  # contacts or grip did not match the plan, or a fault
    ABORTED = "aborted"  # stopped or E-stopped while running
    RELEASED = "released"  # put down and opened


# A pose read back at the approach height may differ from it by float noise (an external
# controller's JSON); below by more than this, the arm rises first.
RISE_TOLERANCE_MM = 1e-6

MOVING = frozenset({State.INITIALIZING, State.PRESHAPING, State.APPROACHING, State.CLOSING,
                    State.HOLDING, State.LIFTING, State.RELEASING})


class StepFailed(GraspdError):
    """A step could not be completed (deadline, unexpected hand answer)."""


# A fault's kind, from what raised it (first match wins): the counters of ``status``.
FAULT_KINDS: tuple[tuple[type[BaseException], str], ...] = (
    (HandTimeoutError, "hand_timeout"), (CommunicationError, "hand_link"),
    (ProtocolError, "hand_protocol"), (HandFaultError, "hand_fault"), (HandError, "hand"),
    (ArmError, "arm"), (StepFailed, "deadline"), (TimeoutError, "deadline"),
    (InputError, "input"))


def fault_kind(err: BaseException) -> str:
    """The kind of a fault; a step deadline hit while the hand did not answer is the hand's."""
    if isinstance(err, StepFailed) and isinstance(err.__context__, HandTimeoutError):
        return "hand_timeout"
    return next((kind for cls, kind in FAULT_KINDS if isinstance(err, cls)), "internal")


@dataclass(frozen=True)
class Target:
    """What to execute: a configuration of a plan, and where it came from."""

    configuration: Configuration
    rank: int
    frame_id: int | None = None


@dataclass
class Step:
    state: State
    started_ms: float
    duration_ms: float | None = None
    detail: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> StepJson:
        return {"state": self.state.value, "started_ms": round(self.started_ms, 2),
                "duration_ms": None if self.duration_ms is None else round(self.duration_ms, 2),
                "detail": self.detail}


@dataclass
class Action:
    """One grasp or release and how it went."""

    id: int
    kind: Kind
    target: Target | None
    started: float  # the event loop's clock (time.monotonic, or simulated time)
    steps: list[Step] = field(default_factory=list)
    verdict: Verdict | None = None
    reason: str | None = None

    @property
    def done(self) -> bool:
        return self.verdict is not None

    def elapsed_ms(self) -> float:
        return (_now() - self.started) * 1000.0

    def to_json(self) -> ActionJson:
        out: ActionJson = {"action": self.id, "kind": self.kind.value, "done": self.done,
                           "verdict": None if self.verdict is None else self.verdict.value,
                           "reason": self.reason, "steps": [s.to_json() for s in self.steps]}
        if self.target is not None:
            out["rank"] = self.target.rank
            out["frame_id"] = self.target.frame_id
            out["object"] = self.target.configuration.object
        return out


Listener = Callable[[str, StateChange | ActionEvent], None]
"""``(topic, params)``: topic "state" with a StateChange, "action" with an ActionEvent."""


class Executor:
    """Runs one action at a time on ``hand`` and ``arm`` (see the module doc)."""

    def __init__(self, hand: Hand, arm: Arm, cfg: ExecutorConfig, arm_cfg: ArmConfig,
                 hand_cfg: HandConfig, *, preshape_clearance_mm: float = 15.0,
                 listener: Listener | None = None) -> None:
        self.hand = hand
        self.arm = arm
        self.cfg = cfg
        self.arm_cfg = arm_cfg
        self.hand_cfg = hand_cfg
        self.link = hand_cfg.link_model()
        self.preshape_clearance_mm = preshape_clearance_mm  # the planner's (barrett section)
        self.hold_strain_min = round(cfg.hold_strain_frac * hand_cfg.strain_full_scale())
        self.listener = listener
        self.state = State.DISCONNECTED
        self.reason: str | None = None  # why we are in FAULT / ESTOP
        self.action: Action | None = None  # the running or last action
        self.last_contacts: dict[str, Any] = {}
        self._ids = itertools.count(1)
        self._task: asyncio.Task[None] | None = None
        self._hand_lock = asyncio.Lock()  # actions, property access, health checks
        self._connected_once = False
        self.counters: Counters = {"faults": {}, "hand_timeouts": 0, "estops": 0,
                                   "actions": {}}
        self._fault_kind: str | None = None  # what the next entry into FAULT is counted as
        self._last_health: float | None = None  # loop clock of the last health question
        self.temperature: tuple[float, float] | None = None  # (loop clock, deg C), last read

    # -- status -----------------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        return self.state in MOVING or (self._task is not None and not self._task.done())

    def status(self) -> ExecutorStatus:
        return {"state": self.state.value, "reason": self.reason,
                "estop": self.state is State.ESTOP, "hand": self.hand.model,
                "action": self.action.to_json() if self.action else None,
                "counters": {**self.counters, "faults": dict(self.counters["faults"]),
                             "actions": dict(self.counters["actions"])}}

    def home(self) -> Pose:
        h = [*self.arm_cfg.home_mm, 0.0, 0.0, 0.0][:3]
        return Pose(h[0], h[1], h[2], 0.0)

    # -- lifecycle --------------------------------------------------------------------------

    async def start(self) -> bool:
        """Connect and initialise the hand, reach the arm: IDLE, or FAULT with the reason.

        Runs as the executor's task, so an E-stop during initialisation cancels it.
        """
        self._refuse(estop=False)
        self._set(State.INITIALIZING)
        task = asyncio.create_task(self._run(self._initialize()), name="executor-init")
        self._task = task
        await asyncio.wait({task})
        return self.state is State.IDLE

    async def _initialize(self) -> None:
        if self._connected_once:
            await self._reconnect_hand()
        else:
            await self.hand.connect()
            self._connected_once = True
        await self.hand.initialize(self.hand_cfg.init_deadline_s)
        with contextlib.suppress(ArmError, TimeoutError):
            async with asyncio.timeout(self.cfg.stop_timeout_s):
                await self.arm.close()
        await self.arm.connect()
        await self._rise_to_approach()
        await self.arm.move_to(self.home(), self.cfg.step_deadline_s)
        if self.state is State.INITIALIZING:
            self._set(State.IDLE)

    async def _reconnect_hand(self) -> None:
        """Open the link afresh (a reset after a fault may follow an unplug)."""
        await self.hand.reconnect()  # every exchange in it has the driver's own deadline

    async def shutdown(self) -> list[str]:
        """Stop everything and close the links (service exit); what failed to stop, if any."""
        await self._cancel_task()
        failed = await self._stop_all()
        with contextlib.suppress(HandError, ArmError, TimeoutError):
            async with asyncio.timeout(self.cfg.stop_timeout_s):
                await self.hand.disconnect()
        with contextlib.suppress(ArmError, TimeoutError):
            async with asyncio.timeout(self.cfg.stop_timeout_s):
                await self.arm.close()
        self._set(State.DISCONNECTED, "shut down")
        return failed

    # -- requests ---------------------------------------------------------------------------

    def check_target(self, target: Target) -> None:
        """Refuse a configuration this hand cannot execute (before anything moves)."""
        c = target.configuration
        if c.hand != "barrett":
            raise Refused(Refusal.TARGET, f"configuration {target.rank} is for a {c.hand} "
                                          "gripper, not the Barrett Hand")
        if not (c.feasible and c.reachable):
            raise Refused(Refusal.TARGET, f"configuration {target.rank} is not "
                                          f"{'feasible' if not c.feasible else 'reachable'}"
                                          f"{': ' + c.reason if c.reason else ''}")
        if len(c.extensions_mm) != 3:
            raise Refused(Refusal.TARGET, f"configuration {target.rank} has "
                                          f"{len(c.extensions_mm)} fingers, not 3")
        lo, hi = self.link.min_extension_mm, self.link.max_extension_mm
        for m, d in zip(FINGERS, c.extensions_mm, strict=True):
            if not lo <= d <= hi:
                raise Refused(Refusal.TARGET, f"configuration {target.rank}: {m.name} extension "
                                              f"{d:.1f} mm is outside the finger's {lo:.1f}.."
                                              f"{hi:.1f} mm")

    def execute(self, target: Target) -> Action:
        """Start a grasp; returns at once with the action (progress goes to the listener)."""
        self._require_idle("execute")
        self.check_target(target)
        action = Action(next(self._ids), Kind.GRASP, target, _now())
        self.action = action
        self._start(self._grasp(action), State.PRESHAPING)
        return action

    def release(self) -> Action:
        """Open the hand: from HELD put the object down first; from IDLE just open."""
        self._refuse(busy=False)
        if self.state not in (State.HELD, State.IDLE):
            self._refuse(estop=False, then="; stop first")
            raise Refused(Refusal.STATE, f"cannot open in {self.state.value}; reset first")
        held = self.state is State.HELD
        action = Action(next(self._ids), Kind.RELEASE, None, _now())
        self.action = action
        self._start(self._release(action, put_down=held), State.RELEASING)
        return action

    async def estop(self, source: str = "request") -> None:
        """Stop the hand and the arm at once, from any state, and latch ESTOP."""
        previous = self.state
        self._set(State.ESTOP, f"E-stop by {source} in {previous.value}")
        # Stop first: the cancelled action must not get to send another motion command.
        self._cancel_nowait()
        await asyncio.sleep(0)  # let the cancelled task unwind out of the driver
        await self._stop_all()
        await self._cancel_task()
        self._finish_running(Verdict.ABORTED, f"E-stop in {previous.value}")

    async def stop(self, source: str = "request") -> None:
        """Stop at once; a running action is aborted and the executor enters FAULT."""
        previous = self.state
        running = self.busy
        self._cancel_nowait()
        await asyncio.sleep(0)
        await self._stop_all()
        await self._cancel_task()
        if self.state is State.ESTOP:
            return
        if running or previous is State.HELD:
            self._fault_kind = "stop"
            self._set(State.FAULT, f"stopped by {source} in {previous.value}")
            self._finish_running(Verdict.ABORTED, f"stopped in {previous.value}")

    async def reset(self) -> bool:
        """Leave FAULT / ESTOP (or re-initialise from IDLE): INITIALIZING, then IDLE or FAULT."""
        self._refuse(estop=False, then="; stop first")
        if self.state is State.HELD:
            raise Refused(Refusal.STATE, "holding an object: open first")
        self.reason = None
        return await self.start()

    async def check_health(self) -> None:
        """Between actions, ask the hand (its temperature) and the arm; a failure enters FAULT.

        Skipped while the hand lock is taken; property reads run it themselves when it is
        overdue (``_between_actions``), so a flood of ``hand.get`` cannot starve it.
        """
        if self.state not in (State.IDLE, State.HELD) or self._hand_lock.locked():
            return
        async with self._hand_lock:
            await self._health_locked()

    async def _health_locked(self) -> None:
        what = "hand"
        try:
            await self._check_temperature()
            what = "arm"
            async with asyncio.timeout(self.cfg.stop_timeout_s):
                await self.arm.pose()
        except HandFaultError as err:
            await self._stop_all()
            self._set(State.FAULT, f"hand fault while {self.state.value}: {_why(err)}")
        except (HandError, ArmError, TimeoutError) as err:
            if self.state in (State.IDLE, State.HELD):
                self._fault_kind = fault_kind(err)
                await self._stop_all()
                self._set(State.FAULT, f"{what} lost while {self.state.value}: {_why(err)}")

    def _health_due(self) -> bool:
        interval = self.cfg.health_interval_s  # 0: never
        if self._last_health is None:  # the interval runs from the first question
            self._last_health = _now()
        return bool(interval) and _now() - self._last_health >= interval

    async def get_property(self, motor: Motor | None, name: str) -> int:
        """Read a property between actions (waits for a health check, not for an action)."""
        self._refuse(estop=False)
        async with self._between_actions():
            return await self._guard_link(self.hand.get_property(motor, name))

    async def set_property(self, motor: Motor | None, name: str, value: int) -> None:
        """Write a property, only in IDLE."""
        self._refuse(busy=False)
        if self.state is not State.IDLE:
            raise Refused(Refusal.BUSY if self.busy else Refusal.STATE,
                          f"properties are written only in IDLE, not {self.state.value}")
        async with self._between_actions():
            if self.state is not State.IDLE:
                raise Refused(Refusal.STATE, f"properties are written only in IDLE, not "
                                             f"{self.state.value}")
            await self._guard_link(self.hand.set_property(motor, name, value))

    @contextlib.asynccontextmanager
    async def hand_reading(self) -> AsyncIterator[None]:
        """The hand for a telemetry read between actions (IDLE or HELD; after a health check
        or property access that holds it); Refused(BUSY) while an action runs. Bounded by the
        stop deadline (TimeoutError)."""
        if self.busy or self.state not in (State.IDLE, State.HELD):
            raise Refused(Refusal.BUSY, f"the hand is busy ({self.state.value})")
        async with self._between_actions():
            if self.state not in (State.IDLE, State.HELD):
                raise Refused(Refusal.BUSY, f"the hand is busy ({self.state.value})")
            async with asyncio.timeout(self.cfg.stop_timeout_s):
                yield

    @contextlib.asynccontextmanager
    async def _between_actions(self) -> AsyncIterator[None]:
        """The hand lock, once a health check holding it is done; BUSY if an action got it."""
        try:
            async with asyncio.timeout(self.cfg.stop_timeout_s + 1.0):
                await self._hand_lock.acquire()
        except TimeoutError:
            raise self._busy() from None
        try:
            self._refuse(estop=False)
            if self._health_due() and self.state in (State.IDLE, State.HELD):
                await self._health_locked()
                if self.state not in (State.IDLE, State.HELD):
                    raise Refused(Refusal.STATE, f"{self.state.value}: {self.reason}")
            yield
        finally:
            self._hand_lock.release()

    # -- the actions ------------------------------------------------------------------------

    async def _grasp(self, action: Action) -> None:
        assert action.target is not None
        c = action.target.configuration
        arm_cfg = self.arm_cfg
        preshape = {m: self._inner_deg(d + self.preshape_clearance_mm)
                    for m, d in zip(FINGERS, c.extensions_mm, strict=True)}

        await self._step(action, State.PRESHAPING, self._do_preshape(c.spread_deg, preshape),
                         {"spread_deg": round(c.spread_deg, 2),
                          "finger_deg": {m.name: round(v, 2) for m, v in preshape.items()}})

        above = Pose(c.wrist_x_mm, c.wrist_y_mm, arm_cfg.approach_height_mm, c.theta_deg)
        down = above.with_(z_mm=arm_cfg.grasp_height_mm)
        await self._step(action, State.APPROACHING, self._do_approach(above, down),
                         {"wrist": down.to_json()})

        results = await self._step(action, State.CLOSING, self._do_close(), {})
        contacts, problems = self._check_contacts(c, results, action.target.rank)
        action.steps[-1].detail["fingers"] = contacts
        self.last_contacts = contacts
        if problems:
            await self._give_up(action, Verdict.FAILED, "contacts do not match the plan: "
                                + "; ".join(problems))
            return

        held_at = await self._step(action, State.HOLDING, self._do_hold(), {})
        action.steps[-1].detail.update(_readings(held_at))
        weak = [f"{m.name} strain {held_at.strains[m]} < {self.hold_strain_min}"
                for m in FINGERS if held_at.strains[m] < self.hold_strain_min]
        if weak:
            await self._give_up(action, Verdict.FAILED, "no grip after closing: " + "; ".join(weak))
            return

        lifted = await self._step(action, State.LIFTING, self._do_lift(down), {})
        action.steps[-1].detail.update(_readings(lifted))
        slips = self._check_grip(held_at, lifted)
        if slips:
            await self._give_up(action, Verdict.DROPPED,
                                "grip lost while lifting: " + "; ".join(slips))
            return
        self._set(State.HELD, action=action)
        self._finish(action, Verdict.HELD, None)

    async def _release(self, action: Action, put_down: bool) -> None:
        pose = await self.arm.pose()
        await self._step(action, State.RELEASING, self._do_release(pose, put_down),
                         {"put_down": put_down})
        self._set(State.IDLE, action=action)
        self._finish(action, Verdict.RELEASED, None)

    async def _give_up(self, action: Action, verdict: Verdict, reason: str) -> None:
        """A grasp that did not work: open, retract, IDLE, and say why."""
        log.warning("grasp_" + verdict.value, action=action.id, reason=reason)
        action.reason = reason
        pose = await self.arm.pose()
        await self._step(action, State.RELEASING, self._do_release(pose, put_down=False),
                         {"after": verdict.value})
        self._set(State.IDLE, action=action)
        self._finish(action, verdict, reason)

    # -- the steps --------------------------------------------------------------------------

    async def _do_preshape(self, spread_deg: float, finger_deg: dict[Motor, float]) -> None:
        await self.hand.preshape(spread_deg, finger_deg, self.hand_cfg.preshape_deadline_s)

    async def _do_approach(self, above: Pose, down: Pose) -> None:
        await self._rise_to_approach()
        await self.arm.move_to(above, self.cfg.step_deadline_s)
        await self.arm.move_to(down, self.cfg.step_deadline_s)

    async def _do_close(self) -> dict[Motor, FingerResult]:
        h = self.hand_cfg
        params = CloseParams(velocity_deg_s={m: h.close_velocity_deg_s for m in FINGERS},
                             strain_threshold=h.strain_threshold_counts(), tstop_ms=h.tstop_ms,
                             deadline_s=h.close_deadline_s)
        return await self.hand.close_until_contact(params)

    async def _do_hold(self) -> Reading:
        await self.hand.hold(True)
        return await self.hand.read()

    async def _do_lift(self, down: Pose) -> Reading:
        await self.arm.move_to(down.with_(z_mm=down.z_mm + self.arm_cfg.lift_mm),
                               self.cfg.step_deadline_s)
        if self.cfg.settle_s:
            await asyncio.sleep(self.cfg.settle_s)
        return await self.hand.read()

    async def _do_release(self, pose: Pose, put_down: bool) -> None:
        if put_down and pose.z_mm > self.arm_cfg.grasp_height_mm:
            await self.arm.move_to(pose.with_(z_mm=self.arm_cfg.grasp_height_mm),
                                   self.cfg.step_deadline_s)
        await self.hand.open(self.hand_cfg.open_deadline_s)
        await self._rise_to_approach()
        await self.arm.move_to(self.home(), self.cfg.step_deadline_s)

    # -- checks -----------------------------------------------------------------------------

    def _check_contacts(self, c: Configuration, results: dict[Motor, FingerResult],
                        rank: int) -> tuple[dict[str, Any], list[str]]:
        """Per finger: did it touch, and at what extension against the planned one."""
        tol = max(self.cfg.contact_tolerance_mm, c.tolerance_mm)
        fingers: dict[str, Any] = {}
        problems: list[str] = []
        for m, planned in zip(FINGERS, c.extensions_mm, strict=True):
            r = results.get(m)
            if r is None:
                problems.append(f"{m.name} did not report")
                continue
            ext = self.link.extension_mm(r.position_deg)
            touched = r.reason in (StopReason.CONTACT, StopReason.STALL)
            fingers[m.name] = {"reason": r.reason.value, "position_deg": round(r.position_deg, 2),
                               "extension_mm": round(ext, 2), "planned_mm": round(planned, 2),
                               "error_mm": round(ext - planned, 2), "strain": r.strain}
            if not touched:
                problems.append(f"{m.name} closed to its limit without contact "
                                f"(at {ext:.1f} mm, planned {planned:.1f} mm)")
            elif abs(ext - planned) > tol:
                problems.append(f"{m.name} stopped at {ext:.1f} mm, planned {planned:.1f} mm "
                                f"(tolerance {tol:.1f} mm)")
        return fingers, problems

    def _check_grip(self, before: Reading, after: Reading) -> list[str]:
        slips = []
        for m in FINGERS:
            moved = abs(after.positions_deg[m] - before.positions_deg[m])
            if after.strains[m] < self.hold_strain_min:
                slips.append(f"{m.name} strain fell to {after.strains[m]} "
                             f"(< {self.hold_strain_min})")
            elif moved > self.cfg.slip_tolerance_deg:
                slips.append(f"{m.name} slipped {moved:.1f} deg")
        return slips

    async def _rise_to_approach(self) -> None:
        """Straight up to the approach height when below it: the arm never moves sideways
        near the table."""
        now = await self.arm.pose()
        if now.z_mm < self.arm_cfg.approach_height_mm - RISE_TOLERANCE_MM:
            await self.arm.move_to(now.with_(z_mm=self.arm_cfg.approach_height_mm),
                                   self.cfg.step_deadline_s)

    def _inner_deg(self, extension_mm: float) -> float:
        lo, hi = self.link.min_extension_mm, self.link.max_extension_mm
        return self.link.inner_deg(min(hi, max(lo, extension_mm)))

    # -- machinery --------------------------------------------------------------------------

    def _refuse(self, *, estop: bool = True, busy: bool = True, then: str = "") -> None:
        """The one guard before a request: refuse while the E-stop is latched (``estop``) or
        while something moves (``busy``; ``then`` ends the message). Nothing has moved."""
        if estop and self.state is State.ESTOP:
            raise Refused(Refusal.ESTOP, f"E-stop latched ({self.reason}); reset first")
        if busy and self.busy:
            raise self._busy(then)

    def _busy(self, then: str = "") -> Refused:
        return Refused(Refusal.BUSY, f"busy: {self.state.value}{then}")

    def _require_idle(self, what: str) -> None:
        self._refuse()
        if self.state is not State.IDLE:
            extra = f" ({self.reason})" if self.reason else ""
            raise Refused(Refusal.STATE, f"cannot {what} in {self.state.value}{extra}")

    def _start(self, coro: Awaitable[None], first: State) -> None:
        self._set(first, action=self.action)  # synchronously: a second request sees BUSY
        self._task = asyncio.create_task(self._run(coro), name="executor-action")

    async def _run(self, coro: Awaitable[None]) -> None:
        try:
            async with self._hand_lock:
                await coro
        except asyncio.CancelledError:
            raise  # estop / stop / shutdown: they report
        except (HandError, InputError, ArmError, StepFailed, TimeoutError) as err:
            self._fault_kind = fault_kind(err)
            await self._fault(_why(err))
        except Exception as err:  # a bug must still leave the hand stopped
            log.exception("executor_bug")
            self._fault_kind = "internal"
            await self._fault(f"internal error: {err}")

    async def _step(self, action: Action, state: State, coro: Awaitable[T],
                    detail: dict[str, Any]) -> T:
        if state is not self.state:
            self._set(state, action=action)
        step = Step(state, action.elapsed_ms(), detail=detail)
        action.steps.append(step)
        self._emit("action", {"action": action.id, "state": state.value, "event": "step",
                              "t_ms": round(step.started_ms, 2), "detail": detail})
        t0 = _now()
        try:
            async with asyncio.timeout(self.cfg.step_deadline_s) as deadline:
                value = await coro
        except TimeoutError:
            if not deadline.expired():
                raise  # the driver's own (HandTimeoutError): it says which command failed
            raise StepFailed(f"{state.value} did not finish within "
                             f"{self.cfg.step_deadline_s:g} s") from None
        step.duration_ms = (_now() - t0) * 1000.0
        await self._check_temperature()
        return value

    async def read_temperature(self, max_age_s: float = 0.0) -> float:
        """The hand's temperature, read now unless a read is at most ``max_age_s`` old (the
        health check and the telemetry share it, so neither asks the hand twice in a row)."""
        last = self.temperature
        if last is not None and _now() - last[0] <= max_age_s:
            return last[1]
        temp_c = await self.hand.read_temperature()
        self.temperature = (_now(), temp_c)
        return temp_c

    async def _check_temperature(self) -> None:
        """A hand at or above ``hand.max_temp_c`` is a fault (its motors stop on their own)."""
        self._last_health = _now()
        async with asyncio.timeout(self.cfg.stop_timeout_s):
            temp_c = await self.read_temperature()
        limit_c = self.hand_cfg.max_temp_c
        if temp_c >= limit_c:
            raise HandFaultError(f"{self.hand.model}: over temperature, {temp_c:.1f} C "
                                 f"(hand.max_temp_c = {limit_c:g} C)")

    async def _fault(self, reason: str) -> None:
        failed_in = self.state
        if failed_in is State.ESTOP:
            return
        await self._stop_all()
        if self.state is State.ESTOP:
            return
        if failed_in is State.INITIALIZING:
            self._set(State.FAULT, f"initialisation failed: {reason}")
            return
        self._set(State.FAULT, f"{failed_in.value}: {reason}", action=self.action)
        self._finish_running(Verdict.FAILED, f"fault in {failed_in.value}: {reason}")

    async def _stop_all(self) -> list[str]:
        """Stop hand and arm concurrently, each under the stop deadline; never raises.

        Returns what failed ("hand: why", "arm: why"), empty when both stopped.
        """
        async def one(what: str, call: Callable[[], Awaitable[None]]) -> str | None:
            try:
                async with asyncio.timeout(self.cfg.stop_timeout_s):
                    await call()
            except (GraspdError, TimeoutError, OSError) as err:
                log.error("stop_failed", what=what, error=_why(err))
                return f"{what}: {_why(err) if str(err) else 'no answer in time'}"
            return None

        results = await asyncio.gather(one("hand", self.hand.stop), one("arm", self.arm.stop))
        return [r for r in results if r is not None]

    def _cancel_nowait(self) -> None:
        if self._task is not None and not self._task.done():
            self._task.cancel()

    async def _cancel_task(self) -> None:
        task = self._task
        if task is None:
            return
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await asyncio.wait({task}, timeout=self.cfg.stop_timeout_s)
        self._task = None

    async def _guard_link(self, coro: Awaitable[T]) -> T:
        try:
            async with asyncio.timeout(self.cfg.stop_timeout_s + 1.0):
                return await coro
        except CommunicationError as err:
            self._fault_kind = fault_kind(err)
            await self._stop_all()
            self._set(State.FAULT, f"hand lost: {_why(err)}")
            raise

    def _finish_running(self, verdict: Verdict, reason: str) -> None:
        if self.action is not None and not self.action.done:
            self._finish(self.action, verdict, reason)

    def _finish(self, action: Action, verdict: Verdict, reason: str | None) -> None:
        action.verdict = verdict
        action.reason = reason
        step = action.steps[-1] if action.steps else None
        if step is not None and step.duration_ms is None:
            step.duration_ms = action.elapsed_ms() - step.started_ms
        log.info("action_done", action=action.id, kind=action.kind.value, verdict=verdict.value,
                 reason=reason, elapsed_ms=round(action.elapsed_ms(), 1))
        key = f"{action.kind.value}:{verdict.value}"
        self.counters["actions"][key] = self.counters["actions"].get(key, 0) + 1
        done: ActionDone = {"action": action.id, "state": self.state.value, "event": "done",
                            "t_ms": round(action.elapsed_ms(), 2), **action.to_json()}
        self._emit("action", done)

    def _set(self, state: State, reason: str | None = None, action: Action | None = None) -> None:
        previous = self.state
        self.state = state
        self._count(previous, state)
        if state in (State.FAULT, State.ESTOP, State.DISCONNECTED):
            self.reason = reason
        elif state in (State.IDLE, State.INITIALIZING):
            self.reason = None
        level = "warning" if state in (State.FAULT, State.ESTOP) else "info"
        getattr(log, level)("state", state=state.value, previous=previous.value, reason=reason)
        self._emit("state", {"state": state.value, "previous": previous.value,
                             "reason": reason if reason is not None else self.reason,
                             "action": action.id if action else None})

    def _count(self, previous: State, state: State) -> None:
        """Entries into FAULT (by kind) and ESTOP, for ``status.counters``."""
        c = self.counters
        if state is State.FAULT and previous is not State.FAULT:
            kind = self._fault_kind or "other"
            c["faults"][kind] = c["faults"].get(kind, 0) + 1
            if kind == "hand_timeout":
                c["hand_timeouts"] += 1
        if state is not State.FAULT:
            self._fault_kind = None
        if state is State.ESTOP and previous is not State.ESTOP:
            c["estops"] += 1

    def _emit(self, topic: str, params: StateChange | ActionEvent) -> None:
        if self.listener is not None:
            try:
                self.listener(topic, params)
            except Exception:  # a listener bug must not break the state machine
                log.exception("listener_failed", topic=topic)


def _readings(r: Reading) -> dict[str, Any]:
    return {"position_deg": {m.name: round(r.positions_deg[m], 2) for m in FINGERS},
            "strain": {m.name: int(r.strains[m]) for m in FINGERS}}


def _why(err: BaseException) -> str:
    return str(err) or type(err).__name__
