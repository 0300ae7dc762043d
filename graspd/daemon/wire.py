"""The shapes of what the daemon sends on the control socket, as ``docs/socket-protocol.md``
documents them: the hello, method results, and the ``state`` / ``plan`` / ``action``
notifications' params.

Types only (no behaviour), so that the daemon that builds these and ``graspctl`` that reads
them agree on the keys. The JSON-RPC envelope around them is :mod:`graspd.rpc.jsonrpc`'s.
Executor states and verdicts travel as their StrEnum values (plain strings on the wire).
"""

from __future__ import annotations

from typing import Any, Literal, NotRequired, TypedDict


class Hello(TypedDict):
    """The ``hello`` notification's params, sent on connect."""

    server: str
    version: str
    proto_major: int
    proto_minor: int
    state: str
    hand: str
    topics: list[str]


class StepJson(TypedDict):
    """One executor step of an action."""

    state: str
    started_ms: float
    duration_ms: float | None
    detail: dict[str, Any]


class ActionJson(TypedDict):
    """An action (``status.action``, and the ``done`` notification's body)."""

    action: int
    kind: str
    done: bool
    verdict: str | None
    reason: str | None
    steps: list[StepJson]
    rank: NotRequired[int]
    frame_id: NotRequired[int | None]
    object: NotRequired[int]


class ActionStep(TypedDict):
    """An ``action`` notification: a step began."""

    action: int
    state: str
    event: Literal["step"]
    t_ms: float
    detail: dict[str, Any]


class ActionDone(ActionJson):
    """An ``action`` notification: the action ended (with its verdict and all steps)."""

    state: str
    event: Literal["done"]
    t_ms: float


ActionEvent = ActionStep | ActionDone


class StateChange(TypedDict):
    """A ``state`` notification (``camera`` is added by the service: the fault text or null)."""

    state: str
    previous: str | None
    reason: str | None
    action: int | None
    camera: NotRequired[str | None]


class BestConfiguration(TypedDict):
    rank: int
    object: int
    Q: float


class PlanSummary(TypedDict):
    """A ``plan`` notification, and ``status.plan``."""

    frame_id: int
    frame_time: float
    planned_at: float
    age_s: float
    compute_ms: float
    objects: int
    configurations: int
    reachable: int
    best: BestConfiguration | None


class CameraStatus(TypedDict):
    source: str
    fault: str | None
    frames: int
    latest: int | None
    age_s: float | None


class PlanningStatus(TypedDict):
    mode: str
    computing: bool


class LoopLag(TypedDict):
    last: float
    max: float
    max_while_planning: float


class ExecutorStatus(TypedDict):
    """The executor's part of ``status``."""

    state: str
    reason: str | None
    estop: bool
    hand: str
    action: ActionJson | None


class Status(ExecutorStatus):
    """The ``status`` result."""

    version: str
    uptime_s: float
    fake: bool
    camera: CameraStatus
    plan: PlanSummary | None
    planning: PlanningStatus
    loop_lag_ms: LoopLag
    clients: int


class PlanResult(TypedDict):
    """The ``plan`` result; ``plan`` is the plan JSON (:meth:`graspd.plan.Plan.to_json`)."""

    frame_id: int
    frame_time: float
    age_s: float
    compute_ms: float
    object: int | None
    plan: dict[str, Any]


class ExecuteResult(TypedDict):
    action: int
    rank: int
    frame_id: int
    object: int
    state: str


class OpenResult(TypedDict):
    action: int
    state: str


class StateResult(TypedDict):
    """The result of ``stop``, ``estop`` and ``reset``."""

    state: str
    reason: str | None


class PropertyResult(TypedDict):
    """The result of ``hand.get`` and ``hand.set``."""

    name: str
    motor: int | None
    value: int
