"""No client can lock the control socket: idle slots time out, estop gets through, no fd leaks.

Runs the real ControlServer (a two-method table) on loopback Unix sockets. Descriptor counts
are this process's (/proc/self/fd): client and server ends both live here.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import resource
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
from helpers.daemon_helpers import short_tmpdir
from helpers.hostile import HOSTILE

from graspd.rpc.jsonrpc import Code
from graspd.rpc.server import Call, ControlServer, Limits, Method

DOCUMENTED = {int(c) for c in Code}


async def status(call: Call, params: dict[str, Any]) -> Any:
    return {"state": "IDLE"}


class Estops:
    def __init__(self) -> None:
        self.count = 0

    async def __call__(self, call: Call, params: dict[str, Any]) -> Any:
        self.count += 1
        return {"state": "ESTOP"}


@pytest.fixture
async def served() -> AsyncIterator[tuple[ControlServer, Estops]]:
    estop = Estops()
    with short_tmpdir() as d:
        server = ControlServer(
            d / "s.sock", {"status": Method(status), "estop": Method(estop, changes_state=True),
                           "stop": Method(estop, changes_state=True)},
            hello=lambda: {"server": "test"}, authorize=lambda peer: True,
            limits=Limits(max_clients=128, first_request_timeout_s=0.5, estop_reserve=4))
        await server.start()
        try:
            yield server, estop
        finally:
            await server.close()


def fds() -> int:
    return len(os.listdir("/proc/self/fd"))


async def settle_fds(baseline: int, timeout_s: float = 10.0) -> int:
    """The descriptor count once it is back to ``baseline`` (or what it is at the cap)."""
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(timeout_s):
            while fds() > baseline:
                await asyncio.sleep(0.01)
    return fds()


async def exchange(path: Path, line: bytes) -> list[dict[str, Any]]:
    """Send one line; everything the server sends until it closes or answers (hello skipped)."""
    reader, writer = await asyncio.open_unix_connection(str(path), limit=2**20)
    got: list[dict[str, Any]] = []
    try:
        writer.write(line + b"\n")
        await writer.drain()
        async with asyncio.timeout(10.0):
            while raw := await reader.readline():
                msg = json.loads(raw)
                if msg.get("method") == "hello":
                    continue
                got.append(msg)
                break
    finally:
        writer.close()
        with contextlib.suppress(ConnectionError):
            await writer.wait_closed()
    return got


@pytest.mark.parametrize("line", HOSTILE, ids=lambda b: b[:40].decode("latin-1"))
async def test_every_hostile_line_gets_a_documented_reply_and_leaks_nothing(
        served: tuple[ControlServer, Estops], line: bytes) -> None:
    server, _ = served
    assert (await exchange(server.path, b'{"jsonrpc":"2.0","id":0,"method":"status"}'))
    baseline = await settle_fds(fds())
    replies = await exchange(server.path, line)
    assert replies, "no reply: the connection was left hanging"
    reply = replies[0]
    assert "result" in reply or reply["error"]["code"] in DOCUMENTED
    assert await settle_fds(baseline) == baseline


async def test_documented_codes_for_the_corner_cases(served: tuple[ControlServer, Estops]
                                                     ) -> None:
    server, _ = served
    by_line = {line: (await exchange(server.path, line))[0] for line in HOSTILE}
    assert by_line[b'{"jsonrpc":"2.0","id":1.5,"method":"status"}'] == {
        "jsonrpc": "2.0", "id": 1.5, "result": {"state": "IDLE"}}
    assert by_line[b'{"jsonrpc":"2.0","id":1,"method":"status","params":7}']["error"][
        "code"] == Code.INVALID_PARAMS
    assert by_line[b'{"jsonrpc":"2.0","id":NaN,"method":"status"}']["error"][
        "code"] == Code.PARSE_ERROR


async def test_a_thousand_hostile_lines_under_a_low_descriptor_limit_leave_estop_working(
        served: tuple[ControlServer, Estops]) -> None:
    server, estop = served
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (min(hard, fds() + 64), hard))
    try:
        baseline = fds()
        for i in range(1000):
            await exchange(server.path, HOSTILE[i % 4])
        assert await settle_fds(baseline) == baseline
        reply = await exchange(server.path, b'{"jsonrpc":"2.0","id":9,"method":"estop"}')
        assert reply == [{"jsonrpc": "2.0", "id": 9, "result": {"state": "ESTOP"}}]
        assert estop.count == 1  # HOSTILE[2], a valid estop with a surrogate id, never ran
    finally:
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


async def test_idle_connections_do_not_keep_estop_out(served: tuple[ControlServer, Estops]
                                                      ) -> None:
    server, estop = served
    idle = [await asyncio.open_unix_connection(str(server.path)) for _ in range(140)]
    try:
        async with asyncio.timeout(10.0):
            while len(server.clients) < 128 + 4:
                await asyncio.sleep(0.01)
        # Every slot and the reserve are held by connections that send nothing.
        reply = await exchange(server.path, b'{"jsonrpc":"2.0","id":1,"method":"estop"}')
        assert reply == [{"jsonrpc": "2.0", "id": 1, "result": {"state": "ESTOP"}}]
        assert estop.count == 1
        refused = await exchange(server.path, b'{"jsonrpc":"2.0","id":2,"method":"status"}')
        assert refused[0]["error"]["code"] == Code.BUSY
        # ... and the idle ones are closed once their first-request time is up.
        for reader, _ in idle:
            async with asyncio.timeout(10.0):
                while await reader.readline():
                    pass
        async with asyncio.timeout(10.0):
            while server.clients:
                await asyncio.sleep(0.01)
    finally:
        for _, writer in idle:
            writer.close()
