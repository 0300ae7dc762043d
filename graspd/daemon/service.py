"""The daemon's wiring: config -> frames, planner, hand, arm, executor, control socket.

This module wires the parts and runs their life and supervision; the socket methods and the
error mapping are in :mod:`graspd.daemon.methods`, the plan cache and continuous planning in
:mod:`graspd.daemon.planning`.

Life of ``graspd run`` (as ``systemd/graspd.service`` runs it: ``Type=notify``, watchdog)::

    bind the socket (0660) -> start the frame source -> initialise the hand (INITIALIZING)
    -> READY=1 (STATUS= says IDLE or FAULT) -> serve until SIGTERM / SIGINT
    -> STOPPING=1 -> stop and disconnect the hand and arm -> STATUS= says whether they stopped
    -> close the socket -> exit 0, or 1 when the hand or the arm did not stop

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
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

from graspd import logs
from graspd.calibration import Calibration
from graspd.config import Config
from graspd.daemon import sd_notify
from graspd.daemon.executor import Executor, State
from graspd.daemon.methods import SocketMethods
from graspd.daemon.planning import (
    PlanFunction,
    PlannerWorker,
    Planning,
    PlanRecord,
    default_plan_function,
)
from graspd.daemon.recorder import Recorder
from graspd.daemon.telemetry import FrameEncoder, HandTelemetry
from graspd.daemon.wire import ActionEvent, FrameAnnounce, LoopLag, StateChange
from graspd.drivers.api import Hand
from graspd.drivers.arm import Arm
from graspd.drivers.camera import Frame, FrameSource
from graspd.drivers.factory import World, fake_facts, make_arm, make_frames, make_scene
from graspd.errors import CameraError, GraspdError, InputError
from graspd.rpc.server import BindError, Client, ControlServer, Limits

log = logs.get("service")

HandFactory = Callable[[Config, World | None], Hand]

GIL_SWITCH_INTERVAL_S = 0.0005  # CPython's default is 0.005


def default_hand_factory(cfg: Config, world: World | None) -> Hand:
    from graspd.drivers.factory import make_hand

    return make_hand(cfg.hand, world)


UNIX_PATH_MAX_BYTES = 107  # sun_path holds 108 bytes with the terminating NUL


def socket_path(cfg: Config, override: str | None = None) -> Path:
    """The control socket's path (~ and $VARS expanded); a path no socket can have is refused."""
    text = os.path.expandvars(os.path.expanduser(override or cfg.daemon.socket))
    if "\0" in text:
        raise InputError("daemon: the socket path must not contain a NUL character")
    if len(os.fsencode(text)) > UNIX_PATH_MAX_BYTES:
        raise InputError(f"daemon: the socket path is {len(os.fsencode(text))} bytes; a Unix "
                         f"socket path has at most {UNIX_PATH_MAX_BYTES}")
    return Path(text)


class Service:
    """One daemon instance; ``await run()`` until a signal or ``request_stop``."""

    def __init__(self, cfg: Config, *, socket_override: str | None = None,
                 plan_function: PlanFunction = default_plan_function,
                 hand_factory: HandFactory = default_hand_factory) -> None:
        self.cfg = cfg
        self.socket = socket_path(cfg, socket_override)
        self.cal = Calibration.from_config(cfg.calibration)
        self.plan_function = plan_function
        self.world: World | None
        self.world, sample = make_scene(cfg, self.cal)
        self.sample = sample
        self.frames: FrameSource = make_frames(cfg, self.cal, self.world, sample)
        self.hand: Hand = hand_factory(cfg, self.world)
        self.arm: Arm = make_arm(cfg.arm, self.world)
        self.recorder = Recorder(cfg, "daemon", fake_facts(self.world, self.arm),
                                 sample.name if sample is not None else None)
        self.executor = Executor(self.hand, self.arm, cfg.executor, cfg.arm, cfg.hand,
                                 preshape_clearance_mm=cfg.barrett.preshape_clearance_mm,
                                 listener=self._on_executor)
        d = cfg.daemon
        self.methods = SocketMethods(self)
        self.server = ControlServer(
            self.socket, self.methods.table(), hello=self.methods.hello,
            authorize=self.methods.authorize, errors=self.methods.error_reply,
            limits=Limits(d.max_clients, d.max_line_bytes, d.client_queue_max,
                          d.client_write_timeout_s, d.max_inflight, d.max_errors_per_client,
                          d.request_timeout_s, d.first_request_timeout_s, d.estop_reserve))
        self.started = time.monotonic()
        self.loop_lag_ms: LoopLag = {"last": 0.0, "max": 0.0, "max_while_planning": 0.0}
        self.planner = PlannerWorker(d.planner_worker, plan_function, cfg.planner.kernels)
        self.planning = Planning(cfg, self.frames, self.planner, self._on_plan,
                                 idle=lambda: self.executor.state is State.IDLE)
        self.requesters: dict[int, Client] = {}  # who started each running action
        self._stop = asyncio.Event()
        self._last_tick = time.monotonic()
        self._camera_fault: str | None = None
        self.telemetry = HandTelemetry(
            self.executor, lambda r: self.server.publish("hand", "hand", r),
            lambda: self.server.subscribers("hand"), d.hand_rate_hz,
            cfg.hand.strain_full_scale())
        self.frame_encoder = FrameEncoder()

    # -- life -------------------------------------------------------------------------------

    def request_stop(self) -> None:
        self._stop.set()

    async def run(self) -> int:
        """Serve until SIGTERM/SIGINT; 0, or 1 if the final stop failed. A failed start raises
        its GraspdError."""
        loop = asyncio.get_running_loop()
        # The planner thread holds the GIL in its pure-Python stretches; a short switch
        # interval hands it back to the event loop sooner (loop lag while planning).
        switch_s = sys.getswitchinterval()
        sys.setswitchinterval(min(switch_s, GIL_SWITCH_INTERVAL_S))
        for signum in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(signum, self.request_stop)
        tasks: list[asyncio.Task[None]] = []
        failed: list[str] = []
        try:
            check_descriptors(self.cfg.daemon.max_clients + self.cfg.daemon.estop_reserve)
            await self._bind()
            self.planner.start()
            self.frames.start()
            # The watchdog runs from here: HI may take longer than WatchdogSec.
            tasks = [asyncio.create_task(self._supervise(), name="supervisor"),
                     asyncio.create_task(self._watchdog(), name="watchdog"),
                     asyncio.create_task(self._announce_frames(), name="frames")]
            sd_notify.status("initialising the hand")
            log.info("initialising_hand", hand=self.hand.model, fake=self.cfg.hand.fake,
                     deadline_s=self.cfg.hand.init_deadline_s)  # HI: ~20 s on a real BH8-262
            init = asyncio.create_task(self.executor.start(), name="initialise")
            stop = asyncio.create_task(self._stop.wait(), name="stop-requested")
            await asyncio.wait({init, stop}, return_when=asyncio.FIRST_COMPLETED)
            if not init.done():  # SIGTERM during HI: shutdown() below cancels it
                init.cancel()
            else:
                stop.cancel()
                if not init.result() and self.cfg.daemon.require_hand_at_start:
                    raise GraspdError(f"hand: {self.executor.reason}")
                tasks.append(asyncio.create_task(self.planning.continuous(), name="planner"))
                tasks.append(asyncio.create_task(self.telemetry.run(), name="hand-telemetry"))
                sd_notify.ready(self._status_line())
                log.info("ready", socket=str(self.socket), state=self.executor.state.value,
                         hand=self.hand.model, fake=self.cfg.hand.fake,
                         camera=self.frames.name, planning=self.cfg.daemon.planning)
                await self._stop.wait()
        except GraspdError as err:
            log.error("start_failed", error=str(err))
            raise
        finally:
            sd_notify.stopping("stopping: stopping the hand and the arm")
            log.info("stopping")
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            failed = await self.executor.shutdown()
            if failed:
                log.error("stop_incomplete", failed=failed)
                sd_notify.status("stopping: STOP FAILED (" + "; ".join(failed) + "), socket "
                                 "closing")
            else:
                log.info("hand_stopped", state=self.executor.state.value)
                sd_notify.status("stopping: hand and arm stopped, socket closing")
            self.frames.stop(join_s=0.5)
            await self.server.close()
            self.planner.close()
            self.recorder.close()
            for signum in (signal.SIGTERM, signal.SIGINT):
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    loop.remove_signal_handler(signum)
            sys.setswitchinterval(switch_s)
            log.info("stopped")
        return 1 if failed else 0

    async def _bind(self) -> None:
        """Start the control server; a socket that cannot be bound fails the start."""
        try:
            await self.server.start()
        except BindError as err:
            raise GraspdError(str(err)) from err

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
            if self.planning.computing:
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

    async def _announce_frames(self) -> None:
        """The ``frame`` topic: each new frame's id and time (subscribers fetch it by ``frame``)."""
        last = 0
        while True:
            frame = await self._next_frame(last)
            last = frame.id
            announce: FrameAnnounce = {"frame_id": frame.id, "frame_time": frame.wall_time}
            self.server.publish("frame", "frame", announce)

    async def _next_frame(self, newer_than: int) -> Frame:
        """The next frame, however long the camera takes (its faults are the supervisor's)."""
        while True:
            try:
                return await self.frames.wait_frame(newer_than=newer_than)
            except CameraError:
                await asyncio.sleep(min(1.0, self.cfg.camera.frame_timeout_s))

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

    def _on_plan(self, record: PlanRecord) -> None:
        self.server.publish("plan", "plan", record.summary())

    def _on_executor(self, topic: str, params: StateChange | ActionEvent) -> None:
        if topic == "state":
            self.server.publish("state", "state", {**params, "camera": self.frames.fault,
                                                   "time": time.time()})
            sd_notify.status(self._status_line())
            return
        self.recorder.on_event(topic, params)
        action = params.get("action")
        requester = self.requesters.get(action) if isinstance(action, int) else None
        self.server.publish("action", "action", params,
                            also=[requester] if requester is not None else [])
        if params.get("event") == "done" and isinstance(action, int):
            self.requesters.pop(action, None)

    def _state_params(self) -> StateChange:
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


DESCRIPTOR_HEADROOM = 64  # hand, camera, planner pipes, logs, the listening socket, ...


def check_descriptors(sockets: int) -> None:
    """Raise RLIMIT_NOFILE's soft limit as far as needed (up to the hard one), else refuse to
    start: ``sockets`` clients must never meet EMFILE (accept would fail, estop included)."""
    import resource

    need = sockets + DESCRIPTOR_HEADROOM
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft != resource.RLIM_INFINITY and soft < need:
        if hard != resource.RLIM_INFINITY and hard < need:
            raise GraspdError(f"daemon: {sockets} client sockets (max_clients + estop_reserve) "
                              f"need {need} descriptors; RLIMIT_NOFILE allows {hard} "
                              "(raise LimitNOFILE or lower daemon.max_clients)")
        resource.setrlimit(resource.RLIMIT_NOFILE, (need, hard))

