"""The daemon's wiring: config -> frames, planner, hand, arm, executor, control socket.

Life of ``graspd run`` (daemon-conventions section 3)::

    bind the socket (0660) -> start the frame source -> initialise the hand (INITIALIZING)
    -> READY=1 (STATUS= says IDLE or FAULT) -> serve until SIGTERM / SIGINT
    -> STOPPING=1 -> stop and disconnect the hand and arm -> close the socket -> exit 0

* Planning runs in one worker process (or thread: ``daemon.planner_worker``), so the event
  loop keeps serving (an ``estop`` included) while a plan is computed; concurrent ``plan``
  requests share the one computation. ``daemon.planning = "continuous"`` plans every new
  frame while IDLE, ``"on_demand"`` plans when asked. The latest plan is kept with its frame
  id and times.
* A supervisor task ticks a few times a second: it measures the event-loop lag, notices camera
  faults, checks the hand between actions; the systemd watchdog is pinged only while it ticks.
* ``execute`` uses the latest plan; it is refused when the camera is in fault, when the plan is
  older than ``daemon.plan_max_age_s`` or when the client names another ``frame_id``.
"""

from __future__ import annotations

import asyncio
import contextlib
import grp
import os
import pwd
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from graspd import __version__, logs
from graspd.calibration import Calibration
from graspd.config import Config
from graspd.daemon import sd_notify
from graspd.daemon.executor import Executor, Refusal, Refused, State, Target
from graspd.daemon.planning import PlanFunction, PlannerWorker
from graspd.drivers.api import Hand, Motor
from graspd.drivers.arm import Arm
from graspd.drivers.camera import CameraError, Frame, FrameSource
from graspd.drivers.factory import make_arm, make_frames
from graspd.errors import GraspdError
from graspd.fake.scene import build_world
from graspd.fake.world import World
from graspd.plan import Configuration, Plan
from graspd.rpc import jsonrpc
from graspd.rpc.jsonrpc import Code, Param, RpcError
from graspd.rpc.server import Call, Client, ControlServer, Limits, Method, Peer

log = logs.get("service")

HandFactory = Callable[[Config, World | None], Hand]

GIL_SWITCH_INTERVAL_S = 0.0005  # CPython's default is 0.005


@dataclass(frozen=True)
class PlanRecord:
    """A plan and the frame it was computed on."""

    plan: Plan
    json: dict[str, Any]
    frame_id: int
    frame_time: float  # wall clock of the frame
    frame_mono: float  # monotonic clock of the frame
    planned_at: float  # wall clock when the plan was ready
    compute_ms: float

    def age_s(self) -> float:
        return time.monotonic() - self.frame_mono

    def summary(self) -> dict[str, Any]:
        configs = self.plan.configurations
        ok = [c for c in configs if c.feasible and c.reachable]
        best = min(ok, key=lambda c: c.rank) if ok else None
        return {"frame_id": self.frame_id, "frame_time": self.frame_time,
                "planned_at": self.planned_at, "age_s": round(self.age_s(), 3),
                "compute_ms": round(self.compute_ms, 2), "objects": len(self.plan.objects),
                "configurations": len(configs), "reachable": len(ok),
                "best": None if best is None else {"rank": best.rank, "object": best.object,
                                                   "Q": round(best.Q, 6)}}


def default_plan_function(image: np.ndarray, cfg: Config) -> Plan:
    """``pipeline.plan_image``: imported in the worker, where the planning runs."""
    from graspd.planner.pipeline import plan_image

    return plan_image(image, cfg)


def default_hand_factory(cfg: Config, world: World | None) -> Hand:
    from graspd.drivers.factory import make_hand

    return make_hand(cfg.hand, world)


def needs_world(cfg: Config) -> bool:
    """The fake world exists when the fake hand, the fake arm or the scene camera need it."""
    return cfg.hand.fake or cfg.arm.kind == "fake" or cfg.camera.source == "scene"


def socket_path(cfg: Config, override: str | None = None) -> Path:
    return Path(os.path.expandvars(os.path.expanduser(override or cfg.daemon.socket)))


class Service:
    """One daemon instance; ``await run()`` until a signal or ``request_stop``."""

    def __init__(self, cfg: Config, *, socket_override: str | None = None,
                 plan_function: PlanFunction = default_plan_function,
                 hand_factory: HandFactory = default_hand_factory) -> None:
        self.cfg = cfg
        self.socket = socket_path(cfg, socket_override)
        self.cal = Calibration.from_config(cfg.calibration)
        self.plan_function = plan_function
        self.world: World | None = None
        sample = None
        if needs_world(cfg):
            self.world, sample = build_world(cfg.scene, self.cal)
        self.frames: FrameSource = make_frames(cfg, self.cal, self.world, sample)
        self.hand: Hand = hand_factory(cfg, self.world)
        self.arm: Arm = make_arm(cfg.arm, self.world)
        self.executor = Executor(self.hand, self.arm, cfg.executor, cfg.arm, cfg.hand,
                                 preshape_clearance_mm=cfg.barrett.preshape_clearance_mm,
                                 listener=self._on_executor)
        d = cfg.daemon
        self.server = ControlServer(
            self.socket, self._methods(), hello=self._hello, authorize=self.authorize,
            limits=Limits(d.max_clients, d.max_line_bytes, d.client_queue_max,
                          d.client_write_timeout_s, d.max_inflight, d.max_errors_per_client,
                          d.request_timeout_s))
        self.latest: PlanRecord | None = None
        self.started = time.monotonic()
        self.loop_lag_ms = {"last": 0.0, "max": 0.0, "max_while_planning": 0.0}
        self.planner = PlannerWorker(d.planner_worker, plan_function)
        self._planning: asyncio.Future[PlanRecord] | None = None
        self._stop = asyncio.Event()
        self._last_tick = time.monotonic()
        self._camera_fault: str | None = None
        self._requesters: dict[int, Client] = {}
        self._operator_gid, self._operator_members = _group(d.operator_group)

    # -- life -------------------------------------------------------------------------------

    def request_stop(self) -> None:
        self._stop.set()

    async def run(self) -> int:
        """Serve until SIGTERM/SIGINT and return 0; a failed start raises its GraspdError."""
        loop = asyncio.get_running_loop()
        # The planner thread holds the GIL in its pure-Python stretches; a short switch
        # interval hands it back to the event loop sooner (loop lag while planning).
        switch_s = sys.getswitchinterval()
        sys.setswitchinterval(min(switch_s, GIL_SWITCH_INTERVAL_S))
        for signum in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(signum, self.request_stop)
        tasks: list[asyncio.Task[None]] = []
        try:
            await self.server.start()
            self.planner.start()
            self.frames.start()
            # The watchdog runs from here: HI may take longer than WatchdogSec.
            tasks = [asyncio.create_task(self._supervise(), name="supervisor"),
                     asyncio.create_task(self._watchdog(), name="watchdog")]
            sd_notify.status("initialising the hand")
            init = asyncio.create_task(self.executor.start(), name="initialise")
            stop = asyncio.create_task(self._stop.wait(), name="stop-requested")
            await asyncio.wait({init, stop}, return_when=asyncio.FIRST_COMPLETED)
            if not init.done():  # SIGTERM during HI: shutdown() below cancels it
                init.cancel()
                return 0
            stop.cancel()
            if not init.result() and self.cfg.daemon.require_hand_at_start:
                raise GraspdError(f"hand: {self.executor.reason}")
            tasks.append(asyncio.create_task(self._continuous(), name="planner"))
            sd_notify.ready(self._status_line())
            log.info("ready", socket=str(self.socket), state=self.executor.state.value,
                     hand=self.hand.model, fake=self.cfg.hand.fake,
                     camera=self.frames.name, planning=self.cfg.daemon.planning)
            await self._stop.wait()
        except GraspdError as err:
            log.error("start_failed", error=str(err))
            raise
        finally:
            sd_notify.stopping("stopping: hand stopped, socket closing")
            log.info("stopping")
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            await self.executor.shutdown()
            log.info("hand_stopped", state=self.executor.state.value)
            self.frames.stop(join_s=0.5)
            await self.server.close()
            self.planner.close()
            for signum in (signal.SIGTERM, signal.SIGINT):
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    loop.remove_signal_handler(signum)
            sys.setswitchinterval(switch_s)
            log.info("stopped")
        return 0

    # -- planning ---------------------------------------------------------------------------

    async def plan_latest(self, fresh: bool = True) -> PlanRecord:
        """Plan on the latest frame (sharing a computation already running)."""
        if not fresh and self.latest is not None:
            return self.latest
        if self._planning is not None and not self._planning.done():
            return await asyncio.shield(self._planning)
        frame = self.frames.latest
        fault = self.frames.fault
        if fault or frame is None:
            try:
                frame = await self.frames.wait_frame(newer_than=frame.id if frame else 0)
            except CameraError as err:
                raise RpcError(Code.CAMERA_FAULT, f"camera fault: {err}") from None
        fut: asyncio.Future[PlanRecord] = asyncio.get_running_loop().create_future()
        self._planning = fut
        try:
            record = await self._compute(frame)
        except BaseException as err:
            fut.set_exception(err)
            fut.exception()
            raise
        fut.set_result(record)
        return record

    async def _compute(self, frame: Frame) -> PlanRecord:
        t0 = time.perf_counter()
        try:
            plan, plan_json = await self.planner.plan(frame.image, self.cfg)
        except GraspdError as err:
            raise RpcError(Code.INTERNAL_ERROR, f"planning failed: {err}") from err
        ms = (time.perf_counter() - t0) * 1000.0
        record = PlanRecord(plan, plan_json, frame.id, frame.wall_time, frame.time, time.time(),
                            ms)
        self.latest = record
        log.info("planned", frame=frame.id, ms=round(ms, 1),
                 configurations=len(plan.configurations))
        self.server.publish("plan", "plan", record.summary())
        return record

    async def _continuous(self) -> None:
        if self.cfg.daemon.planning != "continuous":
            return
        last = 0
        while True:
            if self.executor.state is not State.IDLE:
                await asyncio.sleep(0.1)
                continue
            try:
                frame = await self.frames.wait_frame(newer_than=last)
            except CameraError:
                await asyncio.sleep(min(1.0, self.cfg.camera.frame_timeout_s))
                continue
            last = frame.id
            try:
                if self._planning is None or self._planning.done():
                    fut: asyncio.Future[PlanRecord] = asyncio.get_running_loop().create_future()
                    self._planning = fut
                    try:
                        fut.set_result(await self._compute(frame))
                    except (RpcError, GraspdError) as err:
                        fut.set_exception(err)
                        fut.exception()
                        log.warning("plan_failed", frame=frame.id, error=str(err))
            finally:
                await asyncio.sleep(self.cfg.daemon.plan_interval_s)

    # -- supervision ------------------------------------------------------------------------

    async def _supervise(self) -> None:
        period = sd_notify.watchdog_period_s()
        tick = min(0.1, period / 2) if period else 0.1
        loop = asyncio.get_running_loop()
        next_health = loop.time() + self.cfg.executor.health_interval_s
        while True:
            t0 = loop.time()
            await asyncio.sleep(tick)
            lag_ms = max(0.0, (loop.time() - t0 - tick) * 1000.0)
            self.loop_lag_ms["last"] = round(lag_ms, 3)
            self.loop_lag_ms["max"] = max(self.loop_lag_ms["max"], round(lag_ms, 3))
            if self._planning is not None and not self._planning.done():
                self.loop_lag_ms["max_while_planning"] = max(
                    self.loop_lag_ms["max_while_planning"], round(lag_ms, 3))
            self._last_tick = time.monotonic()
            fault = self.frames.fault
            if fault != self._camera_fault:
                self._camera_fault = fault
                (log.error if fault else log.info)("camera", fault=fault)
                self.server.publish("state", "state", {**self._state_params(), "camera": fault})
                sd_notify.status(self._status_line())
            interval = self.cfg.executor.health_interval_s
            if interval and loop.time() >= next_health:
                next_health = loop.time() + interval
                await self.executor.check_health()

    async def _watchdog(self) -> None:
        period = sd_notify.watchdog_period_s()
        if period is None:
            return
        while True:
            await asyncio.sleep(period)
            if time.monotonic() - self._last_tick < period:
                sd_notify.watchdog_ping()
            else:
                log.error("watchdog_withheld", since_tick_s=time.monotonic() - self._last_tick)

    # -- events -----------------------------------------------------------------------------

    def _on_executor(self, topic: str, params: dict[str, Any]) -> None:
        if topic == "state":
            self.server.publish("state", "state", {**params, "camera": self.frames.fault})
            sd_notify.status(self._status_line())
            return
        action = params.get("action")
        requester = self._requesters.get(action) if isinstance(action, int) else None
        self.server.publish("action", "action", params,
                            also=[requester] if requester is not None else [])
        if params.get("event") == "done" and isinstance(action, int):
            self._requesters.pop(action, None)

    def _state_params(self) -> dict[str, Any]:
        ex = self.executor
        return {"state": ex.state.value, "previous": None, "reason": ex.reason,
                "action": ex.action.id if ex.action else None}

    def _status_line(self) -> str:
        ex = self.executor
        parts = [ex.state.value + (f": {ex.reason}" if ex.reason else "")]
        parts.append(f"hand {self.hand.model}{' (fake)' if self.cfg.hand.fake else ''}")
        if self.frames.fault:
            parts.append(f"camera fault: {self.frames.fault}")
        return ", ".join(parts)

    def _hello(self) -> dict[str, Any]:
        return {"server": "graspd", "version": __version__,
                "proto_major": jsonrpc.PROTOCOL_MAJOR, "proto_minor": jsonrpc.PROTOCOL_MINOR,
                "state": self.executor.state.value, "hand": self.hand.model,
                "topics": ["state", "plan", "action"]}

    def authorize(self, peer: Peer) -> bool:
        """Operator rights: uid 0, the daemon's own uid, or the operator group (primary or not)."""
        if peer.uid in (0, os.getuid()):
            return True
        if self._operator_gid is not None and peer.gid == self._operator_gid:
            return True
        try:
            name = pwd.getpwuid(peer.uid).pw_name
        except KeyError:
            return False
        return name in self._operator_members

    # -- socket methods ---------------------------------------------------------------------

    def _methods(self) -> dict[str, Method]:
        motor = Param((int, type(None)), lo=1, hi=4, doc="1-3 fingers, 4 spread, null global")
        return {
            "status": Method(self._m_status, doc="executor, hand, camera and plan state"),
            "plan": Method(self._m_plan, {"object": Param(int, lo=0), "near_px": Param(list),
                                          "fresh": Param(bool)},
                           doc="the plan (computed now when on demand)"),
            "execute": Method(self._m_execute, {"rank": Param(int, lo=0),
                                                "frame_id": Param(int, lo=0)},
                              operator=True, changes_state=True, doc="start a grasp"),
            "open": Method(self._m_open, operator=True, changes_state=True,
                           doc="release: put down, open, retract"),
            "stop": Method(self._m_stop, changes_state=True, doc="stop the hand and the arm"),
            "estop": Method(self._m_estop, changes_state=True, doc="stop at once and latch"),
            "reset": Method(self._m_reset, operator=True, changes_state=True,
                            doc="leave FAULT / ESTOP: re-initialise the hand"),
            "hand.get": Method(self._m_hand_get, {"name": Param(str, required=True),
                                                  "motor": motor}, doc="read a property"),
            "hand.set": Method(self._m_hand_set, {"name": Param(str, required=True),
                                                  "motor": motor,
                                                  "value": Param(int, required=True)},
                               operator=True, changes_state=True, doc="write a property"),
        }

    async def _m_status(self, call: Call, params: dict[str, Any]) -> Any:
        latest = self.frames.latest
        return {
            **self.executor.status(),
            "version": __version__, "uptime_s": round(time.monotonic() - self.started, 3),
            "fake": self.cfg.hand.fake,
            "camera": {"source": self.frames.name, "fault": self.frames.fault,
                       "frames": self.frames.frames,
                       "latest": None if latest is None else latest.id,
                       "age_s": None if latest is None else
                       round(time.monotonic() - latest.time, 3)},
            "plan": None if self.latest is None else self.latest.summary(),
            "planning": {"mode": self.cfg.daemon.planning,
                         "computing": self._planning is not None and not self._planning.done()},
            "loop_lag_ms": dict(self.loop_lag_ms),
            "clients": len(self.server.clients),
        }

    async def _m_plan(self, call: Call, params: dict[str, Any]) -> Any:
        if "object" in params and "near_px" in params:
            raise RpcError(Code.INVALID_PARAMS, "invalid params: give object or near_px, not both")
        near = params.get("near_px")
        if near is not None and (len(near) != 2 or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in near)):
            raise RpcError(Code.INVALID_PARAMS, "invalid params: near_px must be [x, y]")
        continuous = self.cfg.daemon.planning == "continuous"
        fresh = params.get("fresh", not continuous)
        record = await self.plan_latest(fresh=fresh)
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

    async def _m_execute(self, call: Call, params: dict[str, Any]) -> Any:
        record = self.latest
        if record is None:
            raise RpcError(Code.NO_PLAN, "no plan yet: call plan first")
        if self.frames.fault:
            raise RpcError(Code.CAMERA_FAULT, f"camera fault: {self.frames.fault}")
        if "frame_id" in params and params["frame_id"] != record.frame_id:
            raise RpcError(Code.NO_PLAN, f"the latest plan is of frame {record.frame_id}, not "
                                         f"{params['frame_id']}: plan again")
        max_age = self.cfg.daemon.plan_max_age_s
        if max_age and record.age_s() > max_age:
            raise RpcError(Code.NO_PLAN, f"the plan is {record.age_s():.0f} s old (more than "
                                         f"{max_age:g} s): plan again")
        config = pick_configuration(record.plan, params.get("rank"))
        try:
            action = self.executor.execute(Target(config, config.rank, record.frame_id))
        except Refused as err:
            raise self._refusal(err) from None
        self._requesters[action.id] = call.client
        log.info("execute", action=action.id, rank=config.rank, frame=record.frame_id,
                 **call.peer.fields())
        return {"action": action.id, "rank": config.rank, "frame_id": record.frame_id,
                "object": config.object, "state": self.executor.state.value}

    async def _m_open(self, call: Call, params: dict[str, Any]) -> Any:
        try:
            action = self.executor.release()
        except Refused as err:
            raise self._refusal(err) from None
        self._requesters[action.id] = call.client
        return {"action": action.id, "state": self.executor.state.value}

    async def _m_stop(self, call: Call, params: dict[str, Any]) -> Any:
        await self.executor.stop(_who(call.peer))
        return {"state": self.executor.state.value, "reason": self.executor.reason}

    async def _m_estop(self, call: Call, params: dict[str, Any]) -> Any:
        log.warning("estop", **call.peer.fields())
        await self.executor.estop(_who(call.peer))
        return {"state": self.executor.state.value, "reason": self.executor.reason}

    async def _m_reset(self, call: Call, params: dict[str, Any]) -> Any:
        try:
            await self.executor.reset()
        except Refused as err:
            raise self._refusal(err) from None
        return {"state": self.executor.state.value, "reason": self.executor.reason}

    async def _m_hand_get(self, call: Call, params: dict[str, Any]) -> Any:
        m = params.get("motor")
        try:
            value = await self.executor.get_property(Motor(m) if m else None, params["name"])
        except Refused as err:
            raise self._refusal(err) from None
        return {"name": params["name"], "motor": m, "value": value}

    async def _m_hand_set(self, call: Call, params: dict[str, Any]) -> Any:
        m = params.get("motor")
        try:
            await self.executor.set_property(Motor(m) if m else None, params["name"],
                                             params["value"])
        except Refused as err:
            raise self._refusal(err) from None
        return {"name": params["name"], "motor": m, "value": params["value"]}

    def _refusal(self, err: Refused) -> RpcError:
        if err.why is Refusal.ESTOP:
            return RpcError(Code.ESTOP_LATCHED, str(err))
        if err.why is Refusal.BUSY:
            return RpcError(Code.BUSY, str(err))
        if err.why is Refusal.TARGET:
            return RpcError(Code.NO_PLAN, str(err))
        if self.executor.state is State.FAULT:
            return RpcError(Code.HAND_FAULT, str(err))
        return RpcError(Code.INVALID_STATE, str(err))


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


def _group(name: str) -> tuple[int | None, frozenset[str]]:
    try:
        g = grp.getgrnam(name)
    except KeyError:
        return None, frozenset()
    return g.gr_gid, frozenset(g.gr_mem)


def _who(peer: Peer) -> str:
    return f"pid {peer.pid} uid {peer.uid}"
