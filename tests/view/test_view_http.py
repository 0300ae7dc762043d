"""The view's HTTP and event endpoints against the daemon on the fake hand (loopback only)."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Any

import pytest
from aiohttp import ClientResponse
from aiohttp.test_utils import TestClient, TestServer
from helpers.daemon_helpers import daemon

from graspd.view.access import TOKEN_HEADER
from graspd.view.app import ViewSettings, host_names, make_app
from graspd.view.backend import DaemonLink

pytestmark = [pytest.mark.pty]  # the daemon on the fake BH8-262

TOKEN = "s3cret-token"


async def view_client(socket: Any) -> TestClient[Any, Any]:
    link = DaemonLink(socket)
    client = TestClient(TestServer(make_app(link, ViewSettings(TOKEN, host_names("127.0.0.1"))),
                                   host="127.0.0.1"))
    await client.start_server()
    async with asyncio.timeout(10):
        await link.connected.wait()
    return client


def origin(client: TestClient[Any, Any]) -> dict[str, str]:
    return {"Origin": f"http://127.0.0.1:{client.port}"}


async def sse(resp: ClientResponse) -> AsyncIterator[tuple[str, dict[str, Any]]]:
    """Parse a text/event-stream body into (event, data) pairs."""
    event, data = "message", ""
    async for raw in resp.content:
        line = raw.decode().rstrip("\n")
        if line.startswith("event: "):
            event = line[7:]
        elif line.startswith("data: "):
            data += line[6:]
        elif not line and data:
            yield event, json.loads(data)
            event, data = "message", ""


async def until(events: AsyncIterator[tuple[str, dict[str, Any]]], name: str,
                **match: Any) -> dict[str, Any]:
    async with asyncio.timeout(20):
        async for event, data in events:
            if event == name and all(data.get(k) == v for k, v in match.items()):
                return data
    raise AssertionError(f"the stream ended before a {name} event")


async def test_status_plan_execute_and_estop_over_http() -> None:
    async with daemon("bh8-262") as (svc, _):
        client = await view_client(svc.socket)
        try:
            r = await client.get("/")
            assert r.status == 200 and "E-STOP" in await r.text()
            assert (await client.get("/static/view.js")).status == 200
            st = await (await client.get("/api/status")).json()
            assert st["status"]["state"] == "IDLE" and st["status"]["fake"] is True
            assert (await client.get("/api/plan")).status == 404  # nothing planned yet

            stream = await client.get("/events")
            assert stream.headers["Content-Type"].startswith("text/event-stream")
            events = sse(stream)
            first = await until(events, "link")
            assert first["connected"] is True

            r = await client.post("/api/plan", headers=origin(client))
            plan = await r.json()
            assert r.status == 200 and len(plan["plan"]["configurations"]) == 1
            summary = await until(events, "plan")
            assert summary["frame_id"] == plan["frame_id"]
            latest = await (await client.get("/api/plan")).json()
            assert latest["frame_id"] == plan["frame_id"]

            # Motion without the token: refused, and the daemon never heard of it.
            r = await client.post("/api/execute", json={"rank": 1}, headers=origin(client))
            assert r.status == 403 and "token" in (await r.json())["error"]
            assert svc.executor.state.value == "IDLE"

            r = await client.post("/api/execute", json={"rank": 1},
                                  headers={**origin(client), TOKEN_HEADER: TOKEN})
            started = await r.json()
            assert r.status == 200 and started["rank"] == 1, started
            done = await until(events, "action", action=started["action"], event="done")
            assert done["verdict"] == "held", done["reason"]
            assert svc.executor.state.value == "HELD"

            # E-stop: no token needed, from any state.
            r = await client.post("/api/estop", headers=origin(client))
            assert r.status == 200 and (await r.json())["state"] == "ESTOP"
            await until(events, "state", state="ESTOP")
            r = await client.post("/api/execute", json={},
                                  headers={**origin(client), TOKEN_HEADER: TOKEN})
            assert r.status == 409 and (await r.json())["code"] == -32001
            r = await client.post("/api/reset", headers={**origin(client), TOKEN_HEADER: TOKEN})
            assert r.status == 200 and (await r.json())["state"] == "IDLE"
            stream.close()
        finally:
            await client.close()


@pytest.mark.parametrize("headers", [
    {},  # no Origin, no Referer
    {"Origin": "http://evil.example"},
    {"Origin": "http://127.0.0.1:1"},  # another port is another origin
    {"Referer": "http://evil.example/x"},
])
async def test_cross_origin_posts_are_refused_even_estop(headers: dict[str, str]) -> None:
    async with daemon("bh8-262") as (svc, _):
        client = await view_client(svc.socket)
        try:
            for name in ("estop", "execute", "plan"):
                r = await client.post(f"/api/{name}", headers={**headers, TOKEN_HEADER: TOKEN})
                assert r.status == 403 and "cross-origin" in (await r.json())["error"]
            assert svc.executor.state.value == "IDLE"
        finally:
            await client.close()


async def test_a_rebound_host_name_is_refused() -> None:
    """DNS rebinding: a foreign name that resolves to 127.0.0.1 gets nothing, not even GET."""
    async with daemon("bh8-262") as (svc, _):
        client = await view_client(svc.socket)
        try:
            host = f"evil.example:{client.port}"
            r = await client.get("/api/status", headers={"Host": host})
            assert r.status == 403
            r = await client.post("/api/estop", headers={"Host": host,
                                                         "Origin": f"http://{host}"})
            assert r.status == 403 and svc.executor.state.value == "IDLE"
        finally:
            await client.close()


async def test_no_daemon_is_a_503_with_the_reason(tmp_path: Any) -> None:
    link = DaemonLink(tmp_path / "none.sock")
    client = TestClient(TestServer(make_app(link, ViewSettings(TOKEN, host_names("127.0.0.1"))),
                                   host="127.0.0.1"))
    await client.start_server()
    try:
        r = await client.get("/api/status")
        assert r.status == 503 and "not running" in (await r.json())["error"]
        r = await client.post("/api/estop", headers=origin(client))
        assert r.status == 503
    finally:
        await client.close()


async def test_event_streams_are_bounded(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    import graspd.view.app as app_module

    monkeypatch.setattr(app_module, "MAX_STREAMS", 2)
    link = DaemonLink(tmp_path / "none.sock")
    client = TestClient(TestServer(make_app(link, ViewSettings(TOKEN, host_names("127.0.0.1"))),
                                   host="127.0.0.1"))
    await client.start_server()
    try:
        streams = [await client.get("/events") for _ in range(2)]
        for s in streams:
            assert s.status == 200 and (await s.content.readline()).startswith(b"event: link")
        r = await client.get("/events")
        assert r.status == 503 and "too many event streams" in (await r.json())["error"]
        for s in streams:
            s.close()
    finally:
        await client.close()


async def test_the_hand_topic_only_while_a_page_is_open() -> None:
    """The hand topic makes the daemon read the hand: the view asks for it only for a page."""
    async with daemon("bh8-262") as (svc, _):
        client = await view_client(svc.socket)
        try:
            assert svc.server.subscribers("state") == 1  # the view itself
            assert svc.server.subscribers("hand") == 0
            stream = await client.get("/events")
            events = sse(stream)
            reading = await until(events, "hand")
            assert reading["stale"] is False and "F1" in reading["positions_deg"]
            assert svc.server.subscribers("hand") == 1
            stream.close()
            async with asyncio.timeout(10):
                while svc.server.subscribers("hand"):
                    await asyncio.sleep(0.02)
        finally:
            await client.close()
