"""The control socket with a dummy method table: framing, errors, limits, slow clients."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import socket
import stat
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers.daemon_helpers import short_tmpdir

from graspd.rpc import jsonrpc
from graspd.rpc.client import RemoteError, RpcClient
from graspd.rpc.jsonrpc import Code, Param, RpcError
from graspd.rpc.server import BindError, Call, ControlServer, Limits, Method, Peer


class DeviceFailed(Exception):
    """What a domain would raise; the server knows it only through the mapper it is given."""


def map_error(err: Exception) -> RpcError | None:
    return RpcError(Code.HAND_FAULT, str(err)) if isinstance(err, DeviceFailed) else None


class Dummy:
    """A method table that records what it was asked and who asked."""

    def __init__(self) -> None:
        self.peers: list[Peer] = []
        self.release = asyncio.Event()
        self.estops = 0
        self.slow_running = 0  # slow handlers entered and not yet released

    def methods(self) -> dict[str, Method]:
        async def status(call: Call, params: dict[str, Any]) -> Any:
            return {"state": "IDLE", "client": call.peer.client}

        async def echo(call: Call, params: dict[str, Any]) -> Any:
            return params

        async def slow(call: Call, params: dict[str, Any]) -> Any:
            self.slow_running += 1
            await self.release.wait()
            self.slow_running -= 1
            return "released"

        async def estop(call: Call, params: dict[str, Any]) -> Any:
            self.peers.append(call.peer)
            self.estops += 1
            return {"state": "ESTOP"}

        async def move(call: Call, params: dict[str, Any]) -> Any:
            return "moved"

        async def broken(call: Call, params: dict[str, Any]) -> Any:
            raise DeviceFailed("hand: ERR 16 from F1")

        async def bug(call: Call, params: dict[str, Any]) -> Any:
            raise KeyError("oops")

        async def hang(call: Call, params: dict[str, Any]) -> Any:
            await asyncio.sleep(3600)

        return {
            "status": Method(status),
            "echo": Method(echo, {"rank": Param(int, required=True, lo=0),
                                  "near_px": Param(list), "flag": Param(bool)}),
            "slow": Method(slow),
            "estop": Method(estop, changes_state=True),
            "move": Method(move, operator=True, changes_state=True),
            "broken": Method(broken),
            "bug": Method(bug),
            "hang": Method(hang),
        }


@pytest.fixture
async def served() -> AsyncIterator[tuple[ControlServer, Dummy, Path]]:
    with short_tmpdir() as d:
        dummy = Dummy()
        path = d / "ctl.sock"
        srv = ControlServer(path, dummy.methods(), hello=lambda: {"proto_major": 1,
                                                                   "state": "IDLE"},
                            authorize=lambda peer: False, errors=map_error,
                            limits=Limits(max_line_bytes=1024, client_queue_max=16,
                                          client_write_timeout_s=0.3, max_inflight=4,
                                          max_errors_per_client=5, request_timeout_s=0.5))
        await srv.start()
        try:
            yield srv, dummy, path
        finally:
            await srv.close()


async def until(condition: Callable[[], bool], timeout_s: float = 10.0) -> None:
    """Poll ``condition`` (bounded) instead of sleeping for a guessed time."""
    async with asyncio.timeout(timeout_s):
        while not condition():
            await asyncio.sleep(0.005)


async def _reply(c: RpcClient) -> dict[str, Any]:
    n = await c.notification(2.0)
    assert n["method"] == "_reply", n
    return dict(n["params"])


async def test_hello_and_a_call(served: Any) -> None:
    _, _, path = served
    c = await RpcClient.connect(path)
    assert c.hello == {"proto_major": 1, "state": "IDLE"}
    result = await c.call("status")
    assert result["state"] == "IDLE"
    await c.close()


async def test_socket_is_mode_0660(served: Any) -> None:
    _, _, path = served
    assert stat.S_ISSOCK(os.stat(path).st_mode)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o660


async def test_malformed_lines_get_the_documented_errors(served: Any) -> None:
    _, _, path = served
    c = await RpcClient.connect(path)
    await c.send_raw(b'{"jsonrpc": "2.0", "id": 1, "method": \n')
    r = await _reply(c)
    assert r["id"] is None and r["error"]["code"] == Code.PARSE_ERROR
    await c.send_raw(b"\xff\xfe\n")
    assert (await _reply(c))["error"]["code"] == Code.PARSE_ERROR
    await c.send_raw(b'{"id": 7, "method": "status"}\n')  # no "jsonrpc": "2.0"
    r = await _reply(c)
    assert r["id"] == 7 and r["error"]["code"] == Code.INVALID_REQUEST
    await c.send_raw(b'[{"jsonrpc": "2.0", "id": 8, "method": "status"}]\n')
    assert (await _reply(c))["error"]["code"] == Code.INVALID_REQUEST
    # Still served after four malformed lines (the cap is five).
    assert (await c.call("status"))["state"] == "IDLE"
    await c.close()


async def test_unknown_method_and_bad_params(served: Any) -> None:
    _, _, path = served
    c = await RpcClient.connect(path)
    with pytest.raises(RemoteError) as e:
        await c.call("fly")
    assert e.value.code == Code.METHOD_NOT_FOUND
    cases: list[tuple[dict[str, Any], str]] = [
        ({}, "needs 'rank'"), ({"rank": "1"}, "must be an integer"),
        ({"rank": True}, "must be an integer"), ({"rank": -1}, "out of range"),
        ({"rank": 1, "colour": 3}, "no parameter 'colour'")]
    for params, word in cases:
        with pytest.raises(RemoteError) as e:
            await c.call("echo", params)
        assert e.value.code == Code.INVALID_PARAMS
        assert word in e.value.message
    await c.send_raw(b'{"jsonrpc": "2.0", "id": 3, "method": "echo", "params": [1]}\n')
    assert (await _reply(c))["error"]["code"] == Code.INVALID_PARAMS
    await c.send_raw(b'{"jsonrpc": "2.0", "id": true, "method": "status"}\n')
    assert (await _reply(c))["error"]["code"] == Code.INVALID_REQUEST
    # Eight errors, two of them malformed lines: still served (the cap of five counts those).
    assert await c.call("echo", {"rank": 2, "flag": False}) == {"rank": 2, "flag": False}
    await c.close()


async def test_notifications_get_no_reply(served: Any) -> None:
    _, dummy, path = served
    c = await RpcClient.connect(path)
    await c.send_raw(b'{"jsonrpc": "2.0", "method": "estop"}\n')
    assert (await c.call("status"))["state"] == "IDLE"
    assert dummy.estops == 1
    with pytest.raises(TimeoutError):
        await c.notification(0.1)
    await c.close()


async def test_over_long_line_is_answered_then_closed(served: Any) -> None:
    _, _, path = served
    other = await RpcClient.connect(path)
    c = await RpcClient.connect(path)
    await c.send_raw(b'{"jsonrpc": "2.0", "id": 1, "method": "echo", "params": {"x": "'
                     + b"a" * 5000 + b'"}}\n')
    r = await _reply(c)
    assert r["error"]["code"] == Code.PARSE_ERROR and "longer than 1024" in r["error"]["message"]
    await c.wait_closed()
    assert (await other.call("status"))["state"] == "IDLE"
    await other.close()


async def test_a_long_line_in_pieces_is_also_refused(served: Any) -> None:
    _, _, path = served
    c = await RpcClient.connect(path)
    with contextlib.suppress(ConnectionError):  # the daemon closes as soon as it is over
        for _ in range(6):
            await c.send_raw(b"x" * 400)
            await asyncio.sleep(0.01)
    r = await _reply(c)
    assert r["error"]["code"] == Code.PARSE_ERROR
    await c.wait_closed()


async def test_too_many_bad_requests_close_the_connection(served: Any) -> None:
    _, _, path = served
    c = await RpcClient.connect(path)
    for _ in range(5):
        await c.send_raw(b"nonsense\n")
    for _ in range(5):
        assert (await _reply(c))["error"]["code"] == Code.PARSE_ERROR
    await c.wait_closed()


async def test_operator_methods_are_refused_to_others(served: Any) -> None:
    _, dummy, path = served
    c = await RpcClient.connect(path)
    with pytest.raises(RemoteError) as e:
        await c.call("move")
    assert e.value.code == Code.NOT_PERMITTED
    assert (await c.call("estop"))["state"] == "ESTOP"  # estop is open to every peer
    peer = dummy.peers[0]
    assert (peer.pid, peer.uid, peer.gid) == (os.getpid(), os.getuid(), os.getgid())
    await c.close()


async def test_estop_is_served_while_a_slow_request_runs(served: Any) -> None:
    _, dummy, path = served
    c = await RpcClient.connect(path)
    slow = asyncio.create_task(c.call("slow"))
    await until(lambda: dummy.slow_running == 1)  # the server is inside the slow handler
    assert (await c.call("estop"))["state"] == "ESTOP"
    assert not slow.done()
    dummy.release.set()
    assert await slow == "released"
    await c.close()


async def test_requests_in_flight_are_bounded(served: Any) -> None:
    _, dummy, path = served
    c = await RpcClient.connect(path)
    slows = [asyncio.create_task(c.call("slow")) for _ in range(4)]
    await until(lambda: dummy.slow_running == 4)  # all four are in flight in the server
    with pytest.raises(RemoteError) as e:
        await c.call("status")
    assert e.value.code == Code.BUSY
    dummy.release.set()
    assert await asyncio.gather(*slows) == ["released"] * 4
    await c.close()


async def test_handler_errors_map_to_codes(served: Any) -> None:
    _, _, path = served
    c = await RpcClient.connect(path)
    expect = {"broken": (Code.HAND_FAULT, "ERR 16"), "bug": (Code.INTERNAL_ERROR, "oops"),
              "hang": (Code.TIMEOUT, "hang")}
    for method, (code, word) in expect.items():
        with pytest.raises(RemoteError) as e:
            await c.call(method)
        assert e.value.code == code and word in e.value.message
    assert (await c.call("status"))["state"] == "IDLE"
    await c.close()


async def test_subscriptions_and_publish(served: Any) -> None:
    srv, _, path = served
    a = await RpcClient.connect(path)
    b = await RpcClient.connect(path)
    assert await a.call("subscribe", {"topics": ["state", "action"]}) == {
        "topics": ["action", "state"]}
    with pytest.raises(RemoteError) as e:
        await b.call("subscribe", {"topics": ["weather"]})
    assert e.value.code == Code.INVALID_PARAMS
    assert srv.publish("state", "state", {"state": "CLOSING"}) == 1
    n = await a.notification(1.0)
    assert n == {"jsonrpc": "2.0", "method": "state", "params": {"state": "CLOSING"}}
    assert await a.call("unsubscribe", {"topics": ["state"]}) == {"topics": ["action"]}
    assert srv.publish("state", "state", {"state": "IDLE"}) == 0
    await a.close()
    await b.close()


async def test_a_client_that_never_reads_is_dropped(served: Any) -> None:
    srv, _, path = served
    with non_reader(path) as sock:
        sock.sendall(jsonrpc.encode(jsonrpc.request(1, "subscribe", {"topics": ["plan"]})))
        reader = await RpcClient.connect(path)
        await until(lambda: any("plan" in c.topics for c in srv.clients))  # subscribed
        blob = {"data": "x" * 8000}
        for _ in range(200):  # ~1.6 MB: far beyond the socket buffers and the 16-message queue
            srv.publish("plan", "plan", blob)
            await asyncio.sleep(0)
        await until(lambda: len(srv.clients) == 1)
        assert [c.id for c in srv.clients] == [2]  # only the reading client is left
        assert (await reader.call("status"))["state"] == "IDLE"
        await reader.close()


async def test_a_blocked_write_times_out(served: Any) -> None:
    srv, _, path = served
    with non_reader(path) as sock:
        sock.sendall(jsonrpc.encode(jsonrpc.request(1, "subscribe", {"topics": ["plan"]})))
        await until(lambda: any("plan" in c.topics for c in srv.clients))  # subscribed
        assert srv.publish("plan", "plan", {"data": "x" * 2_000_000}) == 1  # queue not full
        await until(lambda: not srv.clients)  # dropped after the 0.3 s write timeout


@contextlib.contextmanager
def non_reader(path: Path) -> Iterator[socket.socket]:
    """A raw client with a tiny receive buffer that never reads (closed however it ends)."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.connect(str(path))
        yield sock
    finally:
        sock.close()


async def test_fifty_concurrent_clients_are_all_served(served: Any) -> None:
    _, _, path = served

    async def one(i: int) -> list[int]:
        c = await RpcClient.connect(path)
        got = [(await c.call("echo", {"rank": i * 10 + k}))["rank"] for k in range(5)]
        await c.close()
        return got

    results = await asyncio.gather(*(one(i) for i in range(50)))
    assert results == [[i * 10 + k for k in range(5)] for i in range(50)]


async def test_a_live_socket_is_not_taken_over_and_a_stale_one_is(served: Any) -> None:
    _, dummy, path = served
    second = ControlServer(path, dummy.methods(), hello=dict, authorize=lambda p: True)
    with pytest.raises(BindError, match="another graspd"):
        await second.start()
    with short_tmpdir() as d:
        stale = d / "stale.sock"
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.bind(str(stale))
        s.close()  # the file stays, nobody listens
        third = ControlServer(stale, dummy.methods(), hello=dict, authorize=lambda p: True)
        await third.start()
        c = await RpcClient.connect(stale)
        assert (await c.call("status"))["state"] == "IDLE"
        await c.close()
        await third.close()
        assert not stale.exists()


def test_codec_round_trip() -> None:
    line = jsonrpc.encode(jsonrpc.request(5, "execute", {"rank": 2}))
    assert line.endswith(b"\n") and b"\n" not in line[:-1]
    req = jsonrpc.parse_request(line)
    assert (req.id, req.method, req.params, req.notification) == (5, "execute", {"rank": 2},
                                                                  False)
    assert json.loads(jsonrpc.encode(jsonrpc.error(5, Code.BUSY, "busy"))) == {
        "jsonrpc": "2.0", "id": 5, "error": {"code": -32002, "message": "busy"}}
