"""The daemon's planning: the latest plan, continuous planning, and the worker that computes.

:class:`Planning` keeps the latest plan with its frame; concurrent requests for a fresh plan
share the one computation running (the only place plan futures are coalesced);
``daemon.planning = "continuous"`` plans every new frame while the executor is idle.

:class:`PlannerWorker` runs the planner off the event loop: one worker process (default) or
one worker thread. A thread keeps the loop responsive only as far as the planner lets go of the
GIL; a single long C call (numpy on small arrays, scipy) holds it for tens of milliseconds, and
so delays an ``estop`` by as much. A worker process runs the planner on the other core with its
own GIL: the loop only pickles a frame out and a plan back. The process is spawned (no fork of
a threaded daemon), warmed up at start (imports done before the first plan), ignores SIGINT
(the daemon handles Ctrl-C and stops it) and is replaced if it dies.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspd import logs
from graspd.config import Config
from graspd.daemon.wire import PlanSummary
from graspd.drivers.camera import Frame, FrameSource
from graspd.errors import CameraError, GraspdError
from graspd.plan import Plan
from graspd.planner.kernels import KernelStatus
from graspd.planner.kernels import status as kernel_status

log = logs.get("planner")

PlanFunction = Callable[[np.ndarray, Config], Plan]


def default_plan_function(image: np.ndarray, cfg: Config) -> Plan:
    """``pipeline.plan_image``: imported in the worker, where the planning runs."""
    from graspd.planner.pipeline import plan_image

    return plan_image(image, cfg)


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

    def summary(self) -> PlanSummary:
        configs = self.plan.configurations
        ok = [c for c in configs if c.feasible and c.reachable]
        best = min(ok, key=lambda c: c.rank) if ok else None
        return {"frame_id": self.frame_id, "frame_time": self.frame_time,
                "planned_at": self.planned_at, "age_s": round(self.age_s(), 3),
                "compute_ms": round(self.compute_ms, 2), "objects": len(self.plan.objects),
                "configurations": len(configs), "reachable": len(ok),
                "best": None if best is None else {"rank": best.rank, "object": best.object,
                                                   "Q": round(best.Q, 6)}}


class Planning:
    """The latest plan and how it is renewed: on demand, or on every new frame while idle.

    ``on_plan`` is told of every plan computed (the service publishes it); ``idle`` says
    whether continuous planning may run now.
    """

    def __init__(self, cfg: Config, frames: FrameSource, worker: PlannerWorker,
                 on_plan: Callable[[PlanRecord], None], idle: Callable[[], bool]) -> None:
        self.cfg = cfg
        self.frames = frames
        self.worker = worker
        self.latest: PlanRecord | None = None
        self._on_plan = on_plan
        self._idle = idle
        self._running: asyncio.Future[PlanRecord] | None = None

    @property
    def computing(self) -> bool:
        return self._running is not None and not self._running.done()

    async def plan_latest(self, fresh: bool = True) -> PlanRecord:
        """Plan on the latest frame (sharing a computation already running).

        A camera in fault is the CameraError of the wait for a frame.
        """
        if not fresh and self.latest is not None:
            return self.latest
        if self.computing:
            assert self._running is not None
            return await asyncio.shield(self._running)
        frame = self.frames.latest
        if self.frames.fault or frame is None:
            frame = await self.frames.wait_frame(newer_than=frame.id if frame else 0)
        return await self._shared(frame)

    async def continuous(self) -> None:
        """Plan every new frame while idle (``daemon.planning = "continuous"``), forever."""
        if self.cfg.daemon.planning != "continuous":
            return
        last = 0
        while True:
            if not self._idle():
                await asyncio.sleep(0.1)
                continue
            try:
                frame = await self.frames.wait_frame(newer_than=last)
            except CameraError:  # the supervisor announces the camera's fault
                await asyncio.sleep(min(1.0, self.cfg.camera.frame_timeout_s))
                continue
            last = frame.id
            try:
                if not self.computing:
                    await self._shared(frame)
            except GraspdError as err:
                log.warning("plan_failed", frame=frame.id, error=str(err))
            finally:
                await asyncio.sleep(self.cfg.daemon.plan_interval_s)

    async def _shared(self, frame: Frame) -> PlanRecord:
        """Compute the plan of ``frame`` as the one computation later requests wait for."""
        fut: asyncio.Future[PlanRecord] = asyncio.get_running_loop().create_future()
        self._running = fut
        try:
            record = await self._compute(frame)
        except BaseException as err:
            fut.set_exception(err)
            fut.exception()  # retrieved: nobody may be waiting
            raise
        fut.set_result(record)
        return record

    async def _compute(self, frame: Frame) -> PlanRecord:
        t0 = time.perf_counter()
        try:
            plan, plan_json = await self.worker.plan(frame.image, self.cfg)
        except GraspdError as err:
            raise GraspdError(f"planning failed: {err}") from err
        ms = (time.perf_counter() - t0) * 1000.0
        record = PlanRecord(plan, plan_json, frame.id, frame.wall_time, frame.time, time.time(),
                            ms)
        self.latest = record
        log.info("planned", frame=frame.id, ms=round(ms, 1),
                 configurations=len(plan.configurations))
        self._on_plan(record)
        return record


def _child_init() -> None:
    """In the worker: ignore SIGINT, and exit once the daemon is gone (SIGKILL included).

    Its exit also frees multiprocessing's resource tracker, which lives while any process
    holds its pipe open.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), name="parent-watch",
                     daemon=True).start()


PARENT_POLL_S = 0.5  # how soon a worker notices its daemon died


def _exit_with_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(0)


def _plan_and_json(fn: PlanFunction, image: np.ndarray, cfg: Config
                   ) -> tuple[Plan, dict[str, Any]]:
    """The plan and its JSON, both made in the worker (the JSON is not free for big plans)."""
    plan = fn(image, cfg)
    return plan, plan.to_json()


KERNELS_WAIT_S = 5.0  # how long a worker's warm-up waits for the kernels ("auto"): a load
# from numba's disk cache takes ~0.5 s; a first compile (~50 s) goes on while it plans on numpy
KERNELS_POLL_S = 2.0  # how often the daemon asks a worker whose kernels are still loading


def _warm_up(kernels: str = "numpy") -> KernelStatus:
    """Imports, and the compiled kernels unless ``planner.kernels`` is numpy: done in the
    worker before its first plan. Says which the planner will run ("auto": numpy while a
    first compile is still going on, the kernels from the next plan after it)."""
    import graspd.planner.pipeline  # noqa: F401
    from graspd.planner import kernels as compiled  # (numba itself only where loaded)

    if kernels == "numpy":
        return compiled.KernelStatus(False, why_not="planner.kernels")
    if kernels == "numba":  # always: the plans wait for them
        return compiled.load()
    return compiled.load_in_background(KERNELS_WAIT_S)


class PlannerWorker:
    """Runs ``fn(image, cfg)`` in its worker (``fn`` must be picklable: a module-level
    function); at most one plan at a time."""

    def __init__(self, kind: str, fn: PlanFunction, kernels: str = "numpy") -> None:
        if kind not in ("process", "thread"):
            raise GraspdError(f"planner worker must be process or thread, not {kind!r}")
        self.kind = kind
        self.fn = fn
        self.kernels = kernels  # planner.kernels: whether the warm-up loads them
        self._pool: concurrent.futures.Executor | None = None
        self._watch: asyncio.Task[None] | None = None  # _kernels_loaded, while it waits

    def start(self) -> None:
        self._pool = self._new_pool()

    def _new_pool(self) -> concurrent.futures.Executor:
        """A new worker, warming up (imports, kernels) before its first plan."""
        pool: concurrent.futures.Executor
        if self.kind == "thread":
            pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="planner")
        else:
            pool = concurrent.futures.ProcessPoolExecutor(
                1, mp_context=multiprocessing.get_context("spawn"), initializer=_child_init)
        warm = pool.submit(_warm_up, self.kernels)
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:  # no event loop here: nobody to tell
            return pool
        asyncio.wrap_future(warm, loop=loop).add_done_callback(lambda f: self._warmed(pool, f))
        return pool

    def _warmed(self, pool: concurrent.futures.Executor,
                done: asyncio.Future[KernelStatus]) -> None:
        """Log what the worker runs (in the loop's thread; not for a worker already gone)."""
        if pool is not self._pool or done.cancelled():
            return
        err = done.exception()
        if err is not None:
            log.error("planner_warm_up_failed", error=str(err))
            return
        got = done.result()
        log.info("planner_ready", kernels=got.describe())
        if got.loading:
            self._watch = asyncio.get_running_loop().create_task(self._kernels_loaded(pool))

    async def _kernels_loaded(self, pool: concurrent.futures.Executor) -> None:
        """Log once the kernels that ``pool``'s worker loads in the background are in (or
        could not be): from its next plan on it runs them."""
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(KERNELS_POLL_S)
            if pool is not self._pool:
                return
            try:
                got = await loop.run_in_executor(pool, kernel_status)
            except RuntimeError:  # BrokenProcessPool (died) or shut down (replaced, closed)
                return
            if not got.loading:
                (log.info if got.loaded else log.warning)("planner_kernels",
                                                          kernels=got.describe())
                return

    async def plan(self, image: np.ndarray, cfg: Config) -> tuple[Plan, dict[str, Any]]:
        """The plan of ``image`` and its JSON form."""
        if self._pool is None:
            self.start()
        assert self._pool is not None
        loop = asyncio.get_running_loop()
        try:
            return await loop.run_in_executor(self._pool, _plan_and_json, self.fn, image, cfg)
        except BrokenProcessPool:
            log.error("planner_worker_died")
            self.close()
            self._pool = self._new_pool()
            raise GraspdError("planner: the worker process died; it was restarted") from None

    def close(self) -> None:
        """Drop queued work and end the worker now (a plan in progress is abandoned)."""
        pool, self._pool = self._pool, None
        if self._watch is not None:
            self._watch.cancel()
            self._watch = None
        if pool is None:
            return
        pool.shutdown(wait=False, cancel_futures=True)
        processes: dict[Any, Any] = getattr(pool, "_processes", None) or {}
        for proc in list(processes.values()):  # CPython detail: the pool's worker processes
            with contextlib.suppress(OSError, ValueError):
                proc.terminate()
