"""The socket methods of ``docs/socket-protocol.md``, the plan queries they use, and the one
mapping from exceptions to the socket's error codes.

Handlers raise what happened (an executor :class:`Refused`, a :class:`CameraError`, a hand
error, ...); :meth:`SocketMethods.error_reply` is the only place that turns an exception into
a code and a message, and the control server calls it for every handler failure.
"""

from __future__ import annotations

import grp
import os
import pwd
import re
import time
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from graspd import __version__, logs
from graspd.checks import is_number
from graspd.daemon.executor import State, Target
from graspd.daemon.telemetry import b64
from graspd.daemon.wire import (
    ExecuteResult,
    FrameResult,
    HandReading,
    Hello,
    OpenResult,
    PlanResult,
    PropertyResult,
    StateResult,
    Status,
)
from graspd.drivers.api import Motor
from graspd.errors import (
    CameraError,
    GraspdError,
    HandError,
    HandTimeoutError,
    InputError,
    Refusal,
    Refused,
)
from graspd.plan import Configuration, Plan
from graspd.rpc import jsonrpc
from graspd.rpc.jsonrpc import Code, Param, RpcError
from graspd.rpc.server import TOPICS, Call, Method, Peer

if TYPE_CHECKING:
    from graspd.daemon.service import Service

log = logs.get("service")

class SocketMethods:
    """The method table, hello, access check and error mapping of one service."""

    def __init__(self, svc: Service) -> None:
        self.svc = svc

    def table(self) -> dict[str, Method]:
        motor = Param((int, type(None)), lo=1, hi=4, doc="1-3 fingers, 4 spread, null global")
        return {
            "status": Method(self.status, doc="executor, hand, camera and plan state"),
            "plan": Method(self.plan, {"object": Param(int, lo=0), "near_px": Param(list),
                                       "fresh": Param(bool)},
                           doc="the plan (computed now when on demand)"),
            "execute": Method(self.execute, {"rank": Param(int, lo=0),
                                             "frame_id": Param(int, lo=0)},
                              operator=True, changes_state=True, doc="start a grasp"),
            "open": Method(self.open, operator=True, changes_state=True,
                           doc="release: put down, open, retract"),
            "stop": Method(self.stop, changes_state=True, doc="stop the hand and the arm"),
            "estop": Method(self.estop, changes_state=True, doc="stop at once and latch"),
            "reset": Method(self.reset, operator=True, changes_state=True,
                            doc="leave FAULT / ESTOP: re-initialise the hand"),
            "history": Method(self.history, {"last": Param(int, lo=0, hi=10000)},
                              doc="the execution log: summary and the last executions"),
            "hand.get": Method(self.hand_get, {"name": Param(str, required=True),
                                               "motor": motor}, doc="read a property"),
            "hand.set": Method(self.hand_set, {"name": Param(str, required=True),
                                               "motor": motor,
                                               "value": Param(int, required=True)},
                               operator=True, changes_state=True, doc="write a property"),
            "hand.state": Method(self.hand_state,
                                 doc="one reading: joint positions, strain, temperature"),
            "frame": Method(self.frame, {"annotate": Param(bool), "format": Param(str)},
                            doc="the latest frame as base64 JPEG/PNG, optionally annotated"),
        }

    def hello(self) -> Hello:
        svc = self.svc
        return {"server": "graspd", "version": __version__,
                "proto_major": jsonrpc.PROTOCOL_MAJOR, "proto_minor": jsonrpc.PROTOCOL_MINOR,
                "state": svc.executor.state.value, "hand": svc.hand.model,
                "topics": list(TOPICS)}

    def authorize(self, peer: Peer) -> bool:
        """Operator rights: uid 0, the daemon's own uid, or the operator group (primary or not).

        The group is looked up on every call (only operator requests ask), so a user removed
        from it loses the rights at once, without a restart.
        """
        if peer.uid in (0, os.getuid()):
            return True
        gid, members = _group(self.svc.cfg.daemon.operator_group)
        if gid is not None and peer.gid == gid:
            return True
        try:
            name = pwd.getpwuid(peer.uid).pw_name
        except KeyError:
            return False
        return name in members

    def error_reply(self, err: Exception) -> RpcError | None:
        """The code and message for a handler's exception; None: not ours (the server's own).

        The server answers None with -32005 for a TimeoutError and -32603 (logged as a bug)
        for anything else.
        """
        if isinstance(err, TimeoutError):
            if isinstance(err, HandTimeoutError) and str(err):
                return RpcError(Code.TIMEOUT, str(err))
            return None
        if isinstance(err, Refused):
            return RpcError(self._refusal_code(err), str(err))
        if isinstance(err, CameraError):
            return RpcError(Code.CAMERA_FAULT, f"camera fault: {err}")
        if isinstance(err, HandError):
            return RpcError(Code.HAND_FAULT, str(err))
        if isinstance(err, InputError):
            return RpcError(Code.INVALID_PARAMS, str(err))
        if isinstance(err, GraspdError):
            return RpcError(Code.INTERNAL_ERROR, str(err))
        return None

    def _refusal_code(self, err: Refused) -> Code:
        if err.why is Refusal.ESTOP:
            return Code.ESTOP_LATCHED
        if err.why is Refusal.BUSY:
            return Code.BUSY
        if err.why is Refusal.TARGET:
            return Code.NO_PLAN
        if self.svc.executor.state is State.FAULT:
            return Code.HAND_FAULT
        return Code.INVALID_STATE

    # -- the methods ------------------------------------------------------------------------

    async def status(self, call: Call, params: dict[str, Any]) -> Status:
        svc = self.svc
        latest = svc.frames.latest
        record = svc.planning.latest
        return {
            **svc.executor.status(),
            "version": __version__, "uptime_s": round(time.monotonic() - svc.started, 3),
            "fake": svc.cfg.hand.fake,
            "camera": {"source": svc.frames.name, "fault": svc.frames.fault,
                       "frames": svc.frames.frames,
                       "latest": None if latest is None else latest.id,
                       "age_s": None if latest is None else
                       round(time.monotonic() - latest.time, 3)},
            "plan": None if record is None else record.summary(),
            "planning": {"mode": svc.cfg.daemon.planning,
                         "computing": svc.planning.computing},
            "loop_lag_ms": svc.loop_lag_ms.copy(),
            "clients": len(svc.server.clients),
        }

    async def plan(self, call: Call, params: dict[str, Any]) -> PlanResult:
        if "object" in params and "near_px" in params:
            raise RpcError(Code.INVALID_PARAMS, "invalid params: give object or near_px, not both")
        near = params.get("near_px")
        if near is not None and (len(near) != 2 or not all(map(is_number, near))):
            raise RpcError(Code.INVALID_PARAMS, "invalid params: near_px must be [x, y]")
        continuous = self.svc.cfg.daemon.planning == "continuous"
        fresh = params.get("fresh", not continuous)
        record = await self.svc.planning.plan_latest(fresh=fresh)
        plan_json = record.json
        selected = params.get("object")
        if near is not None:
            selected = nearest_object(record.plan, float(near[0]), float(near[1]))
            if selected is None:
                raise RpcError(Code.NO_PLAN, "no object in the plan")
        if selected is not None:
            if all(o.id != selected for o in record.plan.objects):
                raise RpcError(Code.NO_PLAN, f"no object {selected} in the plan of frame "
                                             f"{record.frame_id}")
            plan_json = only_object(plan_json, selected)
        return {"frame_id": record.frame_id, "frame_time": record.frame_time,
                "age_s": round(record.age_s(), 3), "compute_ms": round(record.compute_ms, 2),
                "object": selected, "plan": plan_json}

    async def execute(self, call: Call, params: dict[str, Any]) -> ExecuteResult:
        svc = self.svc
        record = svc.planning.latest
        if record is None:
            raise RpcError(Code.NO_PLAN, "no plan yet: call plan first")
        if svc.frames.fault:
            raise CameraError(svc.frames.fault)
        if "frame_id" in params and params["frame_id"] != record.frame_id:
            raise RpcError(Code.NO_PLAN, f"the latest plan is of frame {record.frame_id}, not "
                                         f"{params['frame_id']}: plan again")
        max_age = svc.cfg.daemon.plan_max_age_s
        if max_age and record.age_s() > max_age:
            raise RpcError(Code.NO_PLAN, f"the plan is {record.age_s():.0f} s old (more than "
                                         f"{max_age:g} s): plan again")
        config = pick_configuration(record.plan, params.get("rank"))
        action = svc.executor.execute(Target(config, config.rank, record.frame_id))
        svc.recorder.started(action.id, record.plan, config, record.frame_id)
        svc.requesters[action.id] = call.client
        log.info("execute", action=action.id, rank=config.rank, frame=record.frame_id,
                 **call.peer.fields())
        return {"action": action.id, "rank": config.rank, "frame_id": record.frame_id,
                "object": config.object, "state": svc.executor.state.value}

    async def history(self, call: Call, params: dict[str, Any]) -> dict[str, Any]:
        rec = self.svc.recorder
        if rec.log is None:
            raise RpcError(Code.INVALID_STATE, "the execution log is off ([history] enabled "
                                               "= false, or it could not be opened)")
        last = params.get("last", 20)
        return {"path": rec.path, "summary": rec.log.summary(),
                "rows": rec.log.rows(last=last) if last else []}

    async def open(self, call: Call, params: dict[str, Any]) -> OpenResult:
        action = self.svc.executor.release()
        self.svc.requesters[action.id] = call.client
        return {"action": action.id, "state": self.svc.executor.state.value}

    async def stop(self, call: Call, params: dict[str, Any]) -> StateResult:
        await self.svc.executor.stop(_who(call.peer))
        return self._state_reply()

    async def estop(self, call: Call, params: dict[str, Any]) -> StateResult:
        log.warning("estop", **call.peer.fields())
        await self.svc.executor.estop(_who(call.peer))
        return self._state_reply()

    async def reset(self, call: Call, params: dict[str, Any]) -> StateResult:
        await self.svc.executor.reset()
        return self._state_reply()

    async def hand_get(self, call: Call, params: dict[str, Any]) -> PropertyResult:
        m = params.get("motor")
        name = _property_name("hand.get", params)
        value = await self.svc.executor.get_property(Motor(m) if m else None, name)
        return {"name": params["name"], "motor": m, "value": value}

    async def hand_set(self, call: Call, params: dict[str, Any]) -> PropertyResult:
        m = params.get("motor")
        await self.svc.executor.set_property(Motor(m) if m else None,
                                             _property_name("hand.set", params), params["value"])
        return {"name": params["name"], "motor": m, "value": params["value"]}

    async def hand_state(self, call: Call, params: dict[str, Any]) -> HandReading:
        return await self.svc.telemetry.reading()

    async def frame(self, call: Call, params: dict[str, Any]) -> FrameResult:
        """The latest frame, encoded (and drawn on) in a worker thread, cached by content."""
        svc = self.svc
        fmt = params.get("format", "jpeg")
        if fmt not in ("jpeg", "png"):
            raise RpcError(Code.INVALID_PARAMS, "invalid params: format must be jpeg or png")
        frame = svc.frames.latest
        if frame is None:
            if svc.frames.fault:
                raise CameraError(svc.frames.fault)
            raise RpcError(Code.INVALID_STATE, "no frame yet")
        record = svc.planning.latest if params.get("annotate", False) else None
        action = svc.executor.action
        executing = None
        if (record is not None and action is not None and action.target is not None
                and action.kind == "grasp"
                and (not action.done or svc.executor.state is State.HELD)):
            executing = action.target.configuration
        plan_frame = None if record is None else record.frame_id
        key = (frame.id, fmt, plan_frame,
               None if executing is None or action is None else action.id)
        data = await svc.frame_encoder.encode(key, frame.image, fmt,
                                              None if record is None else record.plan,
                                              executing)
        return {"frame_id": frame.id, "frame_time": frame.wall_time,
                "age_s": round(time.monotonic() - frame.time, 3), "format": fmt,
                "width": int(frame.image.shape[1]), "height": int(frame.image.shape[0]),
                "annotated": record is not None, "plan_frame_id": plan_frame,
                "executing_rank": None if executing is None else executing.rank,
                "data": b64(data)}

    def _state_reply(self) -> StateResult:
        return {"state": self.svc.executor.state.value, "reason": self.svc.executor.reason}


# -- plan queries -----------------------------------------------------------------------------

def pick_configuration(plan: Plan, rank: int | None) -> Configuration:
    """The configuration of ``rank``, or the best feasible and reachable one when None."""
    if rank is None:
        ok = [c for c in plan.configurations if c.feasible and c.reachable]
        if not ok:
            why = "; ".join(f"{stage}: {', '.join(f'{k} {v}' for k, v in c.items())}"
                            for stage, c in plan.rejections.items())
            raise RpcError(Code.NO_PLAN, "no reachable configuration in the plan"
                                         + (f" ({why})" if why else ""))
        return min(ok, key=lambda c: c.rank)
    for c in plan.configurations:
        if c.rank == rank:
            return c
    raise RpcError(Code.NO_PLAN, f"no configuration of rank {rank} in the plan "
                                 f"({len(plan.configurations)} configurations)")


def nearest_object(plan: Plan, x_px: float, y_px: float) -> int | None:
    """The object whose outline holds the point, else the one with the nearest centroid."""
    best: tuple[float, int] | None = None
    for o in plan.objects:
        outer = o.contours[0].points_px.astype(np.float32).reshape(-1, 1, 2)
        if cv2.pointPolygonTest(outer, (x_px, y_px), False) >= 0:
            return o.id
        d = float(np.hypot(o.centroid_px[0] - x_px, o.centroid_px[1] - y_px))
        if best is None or d < best[0]:
            best = (d, o.id)
    return None if best is None else best[1]


def only_object(plan_json: dict[str, Any], object_id: int) -> dict[str, Any]:
    """The plan JSON restricted to one object.

    Ranks are unchanged (so ``execute`` still applies); each kept pair and triplet carries its
    ``index`` in the full plan, which is what a configuration's ``index`` refers to.
    """
    def keep(items: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return [{**x, "index": i} for i, x in enumerate(items) if x["object"] == object_id]

    return {**plan_json,
            "objects": [o for o in plan_json["objects"] if o["id"] == object_id],
            "pairs": keep(plan_json["pairs"]), "triplets": keep(plan_json["triplets"]),
            "configurations": [c for c in plan_json["configurations"]
                               if c["object"] == object_id]}


PROPERTY_NAME = re.compile(r"[A-Za-z][A-Za-z0-9]{0,7}")  # both hands' names: ASCII, <= 8


def _property_name(method: str, params: dict[str, Any]) -> str:
    """The ``name`` parameter, refused (-32602) unless it can be a property name at all."""
    name: str = params["name"]
    if not PROPERTY_NAME.fullmatch(name):
        raise RpcError(Code.INVALID_PARAMS, f"invalid params: {method} 'name' must be a "
                       "property name (a letter, then up to 7 letters or digits)")
    return name


def _group(name: str) -> tuple[int | None, frozenset[str]]:
    try:
        g = grp.getgrnam(name)
    except KeyError:
        return None, frozenset()
    return g.gr_gid, frozenset(g.gr_mem)


def _who(peer: Peer) -> str:
    return f"pid {peer.pid} uid {peer.uid}"
