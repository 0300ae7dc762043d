"""Simulated time for asyncio: an event loop whose clock jumps instead of sleeping.

:class:`VirtualTimeLoop` is an ordinary selector event loop whose ``time()`` is a virtual clock.
When the loop would block waiting for its next timer (``asyncio.sleep``, ``asyncio.timeout``,
a deadline) and nothing else is ready, the clock jumps to that timer instead: an hour of
``asyncio.sleep`` takes no wall time. Work handed to threads through ``run_in_executor`` is
waited for in real time with the clock stopped, so a driver that does its blocking I/O on a
worker thread (the BH8-280 driver) runs unchanged and deterministically: nothing can time out
while a thread is busy. With ``inline_executor`` that work runs on the loop's own thread at
once (for I/O that never blocks, e.g. :mod:`graspd.fake.can_loopback`): no thread at all.
Give the fake hand ``clock=loop.time`` and the fakes, the drivers, the
executor and the fake arm all live on one simulated time line (``graspd trials``).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import selectors
import threading
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

T = TypeVar("T")


class _JumpingSelector(selectors.BaseSelector):
    """Wraps the loop's real selector: polls it, and turns a timed wait into a clock jump."""

    def __init__(self, real: selectors.BaseSelector, loop: VirtualTimeLoop) -> None:
        self._real = real
        self._loop = loop

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def get_map(self) -> Any:
        return self._real.get_map()

    def close(self) -> None:
        self._real.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        ready = self._real.select(timeout=0)
        if ready or timeout == 0:
            return ready
        if self._loop.threads_busy():
            return self._real.select(timeout=None)  # the worker thread will wake us
        if timeout is None:
            raise RuntimeError("virtual time: the loop would wait forever (no timer, no thread)")
        self._loop.advance(timeout)
        return []


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """An event loop on a virtual clock (see the module doc)."""

    def __init__(self, start_s: float = 0.0, *, inline_executor: bool = False) -> None:
        super().__init__()
        self._now = start_s
        self.inline_executor = inline_executor
        self._busy = 0
        self._busy_lock = threading.Lock()
        self._selector = _JumpingSelector(self._selector, self)  # type: ignore[has-type]

    def time(self) -> float:
        return self._now

    def advance(self, dt_s: float) -> None:
        """Move the clock forward (the loop does this itself when it would sleep)."""
        if dt_s > 0:
            self._now += dt_s

    def threads_busy(self) -> bool:
        with self._busy_lock:
            return self._busy > 0

    def run_in_executor(self, executor: Any, func: Callable[..., T],  # type: ignore[override]
                        *args: Any) -> asyncio.Future[T]:
        if self.inline_executor:
            # A simulated world has no parallelism: run the blocking call here and now (the
            # caller still awaits a future, so its code path is the threaded one).
            fut: asyncio.Future[T] = self.create_future()
            try:
                fut.set_result(func(*args))
            except BaseException as err:  # handed to the awaiting caller
                fut.set_exception(err)
            return fut
        with self._busy_lock:
            self._busy += 1
        try:
            fut = super().run_in_executor(executor, func, *args)
        except BaseException:  # e.g. the executor was shut down: nothing will run
            with self._busy_lock:
                self._busy -= 1
            raise

        def done(_: Any) -> None:
            with self._busy_lock:
                self._busy -= 1

        fut.add_done_callback(done)
        return fut


def run(coro: Coroutine[Any, Any, T], start_s: float = 0.0, *,
        inline_executor: bool = False) -> T:
    """``asyncio.run`` on a fresh :class:`VirtualTimeLoop`."""
    loop = VirtualTimeLoop(start_s, inline_executor=inline_executor)
    try:
        asyncio.set_event_loop(loop)
        return loop.run_until_complete(coro)
    finally:
        try:
            loop.run_until_complete(loop.shutdown_asyncgens())
            executor = getattr(loop, "_default_executor", None)
            if isinstance(executor, concurrent.futures.ThreadPoolExecutor):
                executor.shutdown(wait=True)
        finally:
            asyncio.set_event_loop(None)
            loop.close()
