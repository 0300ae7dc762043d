"""The core of the daemon links against a bare ControlServer: it refuses calls unsent while no
server is up, serves each connection it gets, replays nothing after a reconnect, and ends on
stop() or with the failure of its user's code."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest
from helpers.daemon_helpers import short_tmpdir

from graspd.rpc.client import DaemonUnavailable, RpcClient
from graspd.rpc.link import ReconnectingLink
from graspd.rpc.server import Call, ControlServer, Method


class Recording(ReconnectingLink):
    """Subscribes, then waits for the end; records every report and pause."""

    def __init__(self, socket: Path) -> None:
        super().__init__(socket)
        self.downs: list[tuple[str, bool]] = []
        self.retries: list[int] = []
        self.bug: Exception | None = None

    async def _serve(self, client: RpcClient) -> str:
        if self.bug is not None:
            raise self.bug
        await client.call("subscribe", {"topics": ["state"]})
        self._up(client)
        while True:
            await client.notification()

    def _went_down(self, why: str, changed: bool) -> None:
        self.downs.append((why, changed))

    def _retry_s(self, failures: int) -> float:
        self.retries.append(failures)
        return 0.01


async def server(path: Path, asked: list[str]) -> ControlServer:
    async def bump(call: Call, params: dict[str, Any]) -> int:
        asked.append("bump")
        return len(asked)

    srv = ControlServer(path, {"bump": Method(bump)}, hello=lambda: {"proto_major": 1},
                        authorize=lambda peer: True)
    await srv.start()
    return srv


async def until(pred: Any, timeout_s: float = 10.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not pred():
            await asyncio.sleep(0.005)


async def test_calls_go_only_to_the_live_connection_and_are_never_replayed() -> None:
    with short_tmpdir() as d:
        link = Recording(d / "ctl.sock")
        task = asyncio.create_task(link.run())
        await until(lambda: len(link.retries) >= 3)
        assert link.retries[:3] == [1, 2, 3]  # tries in a row without a server
        assert [changed for _, changed in link.downs[:2]] == [True, False]
        with pytest.raises(DaemonUnavailable, match=r"^graspd is not reachable: graspd is not "):
            await link.call("bump")
        first: list[str] = []
        srv = await server(d / "ctl.sock", first)
        await until(lambda: link.connected.is_set())
        assert (link.error, link.connects, await link.call("bump")) == (None, 1, 1)
        await srv.close()
        await until(lambda: 0 in link.retries)  # the pause after a loss
        assert link.client is None and not link.connected.is_set()
        with pytest.raises(DaemonUnavailable):
            await link.call("bump")
        again: list[str] = []
        srv = await server(d / "ctl.sock", again)
        try:
            await until(lambda: link.connected.is_set())
            assert link.connects == 2 and again == []  # nothing asked before was sent again
            assert first == ["bump"]
            link.stop()
            await asyncio.wait_for(task, 5.0)
            assert link.client is None and not link.connected.is_set()
        finally:
            await srv.close()


async def test_a_failure_of_the_users_code_ends_the_link() -> None:
    with short_tmpdir() as d:
        srv = await server(d / "ctl.sock", [])
        try:
            link = Recording(d / "ctl.sock")
            link.bug = ValueError("a bug in _serve")
            with pytest.raises(ValueError, match="a bug in _serve"):
                await asyncio.wait_for(link.run(), 5.0)
            assert link.client is None and link.connects == 0
        finally:
            await srv.close()
