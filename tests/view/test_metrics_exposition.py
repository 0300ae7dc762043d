"""``graspd metrics``: the exposition text parsed back, against the daemon on the fake hand."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
from aiohttp.test_utils import TestClient, TestServer
from helpers.daemon_helpers import action_notes, daemon
from prometheus_client.parser import text_string_to_metric_families

from graspd.view.backend import DaemonLink
from graspd.view.metrics import Exporter, make_app


def samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    out = {}
    for fam in text_string_to_metric_families(text):
        for s in fam.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


@pytest.mark.pty
async def test_exposition_after_a_grasp_a_stop_and_an_estop() -> None:
    async with daemon("bh8-262") as (svc, c):
        exporter = Exporter(DaemonLink(svc.socket, topics=("state", "plan", "action")))
        client = TestClient(TestServer(make_app(exporter), host="127.0.0.1"))
        await client.start_server()
        try:
            async with asyncio.timeout(10):
                await exporter.link.connected.wait()
            await c.call("subscribe", {"topics": ["action"]})
            plan = await c.call("plan")
            started = await c.call("execute", {"rank": 1})
            await action_notes(c, started["action"])
            assert (await c.call("stop"))["state"] == "FAULT"  # stop while held
            await c.call("estop")
            # The exporter's plan histogram comes from its own notification stream.
            async with asyncio.timeout(10):
                while not exporter.plan_seconds._sum.get():
                    await asyncio.sleep(0.02)
            r = await client.get("/metrics")
            assert r.status == 200 and r.headers["Content-Type"].startswith("text/plain")
            m = samples(await r.text())
            assert m[("graspd_up", ())] == 1.0
            assert m[("graspd_state", (("state", "ESTOP"),))] == 1.0
            assert m[("graspd_plan_seconds_count", ())] == 1.0
            assert m[("graspd_plan_seconds_sum", ())] == plan["compute_ms"] / 1000.0
            assert m[("graspd_actions_total", (("kind", "grasp"), ("verdict", "held")))] == 1.0
            assert m[("graspd_estops_total", ())] == 1.0
            assert m[("graspd_clients", ())] == 2.0  # the test's client and the exporter
            assert m[("graspd_frames_total", ())] >= plan["frame_id"]
            assert m[("graspd_frame_age_seconds", ())] >= 0.0
            assert ("graspd_event_loop_lag_seconds", (("which", "max"),)) in m
            assert m[("graspd_faults_total", (("kind", "stop"),))] == 1.0
            assert sum(v for k, v in m.items() if k[0] == "graspd_faults_total") == 1.0
            assert m[("graspd_hand_exchange_timeouts_total", ())] == 0.0
        finally:
            await client.close()


async def test_daemon_away_is_up_zero(tmp_path: Any) -> None:
    exporter = Exporter(DaemonLink(tmp_path / "none.sock"))
    client = TestClient(TestServer(make_app(exporter), host="127.0.0.1"))
    await client.start_server()
    try:
        m = samples(await (await client.get("/metrics")).text())
        assert m[("graspd_up", ())] == 0.0
        assert ("graspd_clients", ()) not in m
    finally:
        await client.close()


