"""The virtual-time event loop: sleeps jump the clock, threads are waited for with it stopped."""

from __future__ import annotations

import asyncio
import time

import pytest

from graspd.fake.virtual_time import VirtualTimeLoop, run


def test_an_hour_of_sleeping_takes_no_wall_time_and_keeps_order() -> None:
    order: list[tuple[str, float]] = []

    async def sleeper(name: str, s: float) -> None:
        await asyncio.sleep(s)
        order.append((name, asyncio.get_running_loop().time()))

    async def main() -> float:
        await asyncio.gather(sleeper("b", 3600.0), sleeper("a", 1.5), sleeper("c", 7200.0))
        return asyncio.get_running_loop().time()

    t0 = time.perf_counter()
    assert run(main()) == pytest.approx(7200.0)
    assert time.perf_counter() - t0 < 5.0  # generous: no real sleeping at all
    assert order == [("a", 1.5), ("b", 3600.0), ("c", 7200.0)]


def test_a_busy_worker_thread_stops_the_clock() -> None:
    """A 50 ms blocking call on a thread, under a 10 ms (virtual) timeout: the timeout does
    not fire, because virtual time does not pass while a thread works."""

    async def main() -> tuple[str, float]:
        loop = asyncio.get_running_loop()
        async with asyncio.timeout(0.01):
            got = await loop.run_in_executor(None, lambda: time.sleep(0.05) or "done")
        return got, loop.time()

    assert run(main()) == ("done", 0.0)


def test_timeouts_fire_on_the_virtual_clock() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        with pytest.raises(TimeoutError):
            async with asyncio.timeout(2.0):
                await asyncio.Event().wait()
        return loop.time()

    assert run(main(), start_s=10.0) == pytest.approx(12.0)


def test_waiting_forever_is_an_error_not_a_hang() -> None:
    loop = VirtualTimeLoop()
    try:
        with pytest.raises(RuntimeError, match="wait forever"):
            loop.run_until_complete(asyncio.Event().wait())
    finally:
        loop.close()
