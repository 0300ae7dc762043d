"""The planner worker loads the compiled kernels before its first plan when
``planner.kernels`` allows it, and not otherwise (the daemon's long-lived process); a first
compile ("auto") goes on while it plans on numpy, and the daemon says when they are in."""

from __future__ import annotations

import asyncio
import threading

import pytest
from structlog.testing import capture_logs

from graspd.bench.run import sample_image
from graspd.config import Config
from graspd.daemon import planning
from graspd.daemon.planning import PlannerWorker, _warm_up, default_plan_function
from graspd.planner import kernels


@pytest.mark.parametrize(("choice", "loaded"), [("auto", True), ("numpy", False)])
def test_the_process_worker_warms_up_with_the_kernels_the_config_asks_for(
        choice: str, loaded: bool) -> None:
    pytest.importorskip("numba")
    worker = PlannerWorker("process", default_plan_function, kernels=choice)
    worker.start()
    try:
        assert worker._pool is not None
        status = worker._pool.submit(kernels.status).result(120)
    finally:
        worker.close()
    assert status.loaded is loaded
    if loaded:
        assert status.describe().startswith("numba kernels loaded in")


def test_warm_up_says_numpy_when_the_config_says_so() -> None:
    assert _warm_up("numpy").describe() == "numpy (planner.kernels)"


async def test_a_first_compile_does_not_hold_up_the_plans(
        monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("numba")
    monkeypatch.setattr(kernels, "_status", None)
    monkeypatch.setattr(kernels, "_loader", None)
    go = threading.Event()
    monkeypatch.setattr(kernels, "compile_all", lambda: go.wait(30) or None)
    monkeypatch.setattr(planning, "KERNELS_WAIT_S", 0.05)
    monkeypatch.setattr(planning, "KERNELS_POLL_S", 0.05)
    image, cfg = sample_image("triangle", Config())
    worker = PlannerWorker("thread", default_plan_function, kernels="auto")
    with capture_logs() as logs:
        worker.start()
        try:
            plan, _ = await worker.plan(image, cfg)  # while the kernels still compile
            assert plan.configurations
            assert kernels.status().loading
            await asyncio.sleep(0.2)
            events = [e["event"] for e in logs]
            assert "planner_ready" in events and "planner_kernels" not in events
            go.set()
            for _ in range(200):
                if any(e["event"] == "planner_kernels" for e in logs):
                    break
                await asyncio.sleep(0.05)
        finally:
            go.set()
            worker.close()
            if kernels._loader is not None:  # no loader outlives the test
                kernels._loader.join(30)
    ready = next((e for e in logs if e["event"] == "planner_ready"), None)
    assert ready is not None, logs
    assert ready["kernels"] == "numpy (the numba kernels are loading in the background)"
    done = next((e for e in logs if e["event"] == "planner_kernels"), None)
    assert done is not None, logs
    assert done["kernels"].startswith("numba kernels loaded in") and done["log_level"] == "info"
    assert kernels.use("auto")
