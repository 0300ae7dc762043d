"""The planner worker loads the compiled kernels before its first plan when
``planner.kernels`` allows it, and not otherwise (the daemon's long-lived process)."""

from __future__ import annotations

import pytest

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
    assert _warm_up("numpy") == "numpy (planner.kernels)"
