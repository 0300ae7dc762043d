"""Planning off the event loop: one worker process (default) or one worker thread.

A thread keeps the loop responsive only as far as the planner lets go of the GIL; a single
long C call (numpy on small arrays, scipy) holds it for tens of milliseconds, and so delays an
``estop`` by as much. A worker process runs the planner on the other core with its own GIL: the
loop only pickles a frame out and a plan back. The process is spawned (no fork of a threaded
daemon), warmed up at start (imports done before the first plan), ignores SIGINT (the daemon
handles Ctrl-C and stops it) and is replaced if it dies.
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
from typing import Any

import numpy as np

from graspd import logs
from graspd.config import Config
from graspd.errors import GraspdError
from graspd.plan import Plan

log = logs.get("planner")

PlanFunction = Callable[[np.ndarray, Config], Plan]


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


def _warm_up() -> bool:
    import graspd.planner.pipeline  # noqa: F401

    return True


class PlannerWorker:
    """Runs ``fn(image, cfg)`` in its worker (``fn`` must be picklable: a module-level
    function); at most one plan at a time."""

    def __init__(self, kind: str, fn: PlanFunction) -> None:
        if kind not in ("process", "thread"):
            raise GraspdError(f"planner worker must be process or thread, not {kind!r}")
        self.kind = kind
        self.fn = fn
        self._pool: concurrent.futures.Executor | None = None

    def start(self) -> None:
        self._pool = self._new_pool()
        if self.kind == "process":
            self._pool.submit(_warm_up)

    def _new_pool(self) -> concurrent.futures.Executor:
        if self.kind == "thread":
            return concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="planner")
        return concurrent.futures.ProcessPoolExecutor(
            1, mp_context=multiprocessing.get_context("spawn"), initializer=_child_init)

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
        if pool is None:
            return
        pool.shutdown(wait=False, cancel_futures=True)
        processes: dict[Any, Any] = getattr(pool, "_processes", None) or {}
        for proc in list(processes.values()):  # CPython detail: the pool's worker processes
            with contextlib.suppress(OSError, ValueError):
                proc.terminate()
