"""The control socket: a Unix stream server speaking JSON-RPC 2.0, one object per line.

What it guarantees, whatever a client does (``docs/socket-protocol.md``):

* a ``hello`` notification with the protocol version on connect;
* every malformed line answered (-32700 / -32600), every unknown method (-32601) and bad
  parameter (-32602) too; a line over ``max_line_bytes`` answered and the connection closed;
  a client sending ``max_errors_per_client`` malformed lines is closed;
* each client has a bounded outgoing queue and a writer task of its own; a client that stops
  reading (queue full, or a write blocked past ``client_write_timeout_s``) is disconnected, so
  no client can stall the daemon or the others;
* each request runs as its own task, so an ``estop`` is served while a ``plan`` of the same
  client is still computing; at most ``max_inflight`` requests per client at once (-32002);
* the socket is created mode 0660 (umask around the bind); the peer's pid/uid/gid
  (SO_PEERCRED) are logged with every state-changing request; methods marked ``operator`` are
  refused (-32003) to peers ``authorize`` rejects.

The server knows nothing about hands: the service passes it a table of :class:`Method` and
one ``errors`` function that turns a handler's exception into the reply's code and message.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import itertools
import os
import socket
import struct
from collections.abc import Awaitable, Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict

from graspd import logs
from graspd.rpc import jsonrpc
from graspd.rpc.jsonrpc import Code, Param, RpcError

log = logs.get("server")

TOPICS = ("state", "plan", "action")


class Topics(TypedDict):
    """The result of ``subscribe`` and ``unsubscribe``."""

    topics: list[str]


class BindError(Exception):
    """The control socket cannot be bound; the message is one line naming the path."""


@dataclass(frozen=True)
class Peer:
    """Who is on the other end, from SO_PEERCRED (-1 where the kernel did not say)."""

    client: int
    pid: int
    uid: int
    gid: int

    def fields(self) -> dict[str, int]:
        return {"client": self.client, "peer_pid": self.pid, "peer_uid": self.uid,
                "peer_gid": self.gid}


@dataclass(frozen=True)
class Call:
    """What a method handler is given besides its params."""

    peer: Peer
    client: Client


Handler = Callable[[Call, dict[str, Any]], Awaitable[Any]]
ErrorMapper = Callable[[Exception], RpcError | None]
"""A handler's exception -> its error reply; None leaves it to the server (timeout or bug)."""


def _no_mapping(err: Exception) -> RpcError | None:
    return None


@dataclass(frozen=True)
class Method:
    """One socket method: its handler, its parameters, who may call it, whether it changes state."""

    handler: Handler
    params: Mapping[str, Param] = field(default_factory=dict)
    operator: bool = False
    changes_state: bool = False
    doc: str = ""


@dataclass(frozen=True)
class Limits:
    """The per-connection bounds (DaemonConfig's values)."""

    max_clients: int = 128
    max_line_bytes: int = 65536
    client_queue_max: int = 256
    client_write_timeout_s: float = 2.0
    max_inflight: int = 8
    max_errors_per_client: int = 10
    request_timeout_s: float = 60.0


class Client:
    """One connection: its subscriptions, its bounded outgoing queue and its writer task."""

    def __init__(self, cid: int, writer: asyncio.StreamWriter, peer: Peer, limits: Limits) -> None:
        self.id = cid
        self.peer = peer
        self.topics: set[str] = set()
        self.errors = 0
        self.closed = False
        self.close_reason = ""
        self._writer = writer
        self._limits = limits
        # None in the queue means: flush what is before it, then close.
        self._queue: asyncio.Queue[bytes | None] = asyncio.Queue(limits.client_queue_max)
        self._inflight: set[asyncio.Task[None]] = set()
        self._write_task = asyncio.create_task(self._write_loop(), name=f"client-{cid}-writer")

    def send(self, message: Mapping[str, Any] | bytes) -> bool:
        """Queue one message without waiting; a full queue drops this client. True if queued."""
        if self.closed:
            return False
        data = message if isinstance(message, bytes) else jsonrpc.encode(message)
        try:
            self._queue.put_nowait(data)
        except asyncio.QueueFull:
            self.abort("slow reader: outgoing queue full")
            return False
        return True

    def close_after_flush(self, reason: str) -> None:
        """Stop reading; send what is queued, then close."""
        if self.closed:
            return
        self.close_reason = reason
        try:
            self._queue.put_nowait(None)
        except asyncio.QueueFull:
            self.abort(reason)

    def abort(self, reason: str) -> None:
        """Close at once, dropping whatever is still queued."""
        if self.closed:
            return
        self.closed = True
        self.close_reason = self.close_reason or reason
        log.warning("client_dropped", reason=reason, **self.peer.fields())
        self._write_task.cancel()
        self._writer.transport.abort()

    async def _write_loop(self) -> None:
        try:
            while True:
                data = await self._queue.get()
                if data is None:
                    break
                self._writer.write(data)
                async with asyncio.timeout(self._limits.client_write_timeout_s):
                    await self._writer.drain()
        except TimeoutError:
            self.abort("slow reader: write blocked")
            return
        except (ConnectionError, OSError):
            self.abort("connection lost")
            return
        self.closed = True
        self._writer.close()

    async def finish_requests(self) -> None:
        """Wait for this client's running requests (each bounded by the request deadline).

        A request is never cancelled because its client went away: an ``estop`` sent just
        before EOF still stops the hand.
        """
        while self._inflight:
            await asyncio.wait(set(self._inflight))

    def cancel_requests(self) -> None:
        for task in list(self._inflight):
            task.cancel()

    async def wait_closed(self) -> None:
        with contextlib.suppress(asyncio.CancelledError, ConnectionError, OSError):
            await self._write_task
        with contextlib.suppress(ConnectionError, OSError):
            self._writer.close()
            await self._writer.wait_closed()


class ControlServer:
    """The Unix-socket JSON-RPC server; ``publish`` sends notifications to subscribers."""

    def __init__(self, path: str | Path, methods: Mapping[str, Method], *,
                 hello: Callable[[], Mapping[str, Any]],
                 authorize: Callable[[Peer], bool],
                 errors: ErrorMapper = _no_mapping,
                 limits: Limits | None = None) -> None:
        self.path = Path(path)
        self.limits = limits or Limits()
        self._methods: dict[str, Method] = dict(methods)
        self._methods.setdefault("subscribe", Method(self._subscribe, _TOPIC_PARAMS,
                                                     doc="receive notifications of topics"))
        self._methods.setdefault("unsubscribe", Method(self._unsubscribe, _TOPIC_PARAMS,
                                                       doc="stop notifications of topics"))
        self._hello = hello
        self._authorize = authorize
        self._errors = errors
        self._clients: dict[int, Client] = {}
        self._ids = itertools.count(1)
        self._server: asyncio.Server | None = None
        self._handlers: set[asyncio.Task[None]] = set()

    @property
    def clients(self) -> list[Client]:
        return list(self._clients.values())

    async def start(self) -> None:
        """Bind the socket (mode 0660) and accept; BindError beside a live socket, or when the
        path cannot be bound."""
        _remove_stale_socket(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        old = os.umask(0o117)
        try:
            self._server = await asyncio.start_unix_server(
                self._serve, path=str(self.path), limit=self.limits.max_line_bytes)
        except OSError as err:
            raise BindError(f"cannot bind control socket {self.path}: {err.strerror}") from err
        finally:
            os.umask(old)
        log.info("socket_listening", path=str(self.path))

    async def close(self) -> None:
        """Stop accepting, close every client, remove the socket file."""
        if self._server is not None:
            self._server.close()
        for c in self.clients:
            c.cancel_requests()
            c.abort("server closing")
        for task in list(self._handlers):
            task.cancel()
        await asyncio.gather(*self._handlers, return_exceptions=True)
        if self._server is not None:
            with contextlib.suppress(Exception):
                async with asyncio.timeout(1.0):
                    await self._server.wait_closed()
            self._server = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    def publish(self, topic: str, method: str, params: Mapping[str, Any],
                also: Iterable[Client] = ()) -> int:
        """Send a notification to the clients subscribed to ``topic`` (and ``also``); count sent."""
        data = jsonrpc.encode(jsonrpc.notification(method, params))
        targets = {c.id: c for c in self._clients.values() if topic in c.topics}
        targets.update({c.id: c for c in also if not c.closed})
        return sum(1 for c in targets.values() if c.send(data))

    # -- one connection -------------------------------------------------------------------

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is not None:
            self._handlers.add(task)
        cid = next(self._ids)
        peer = _peer(cid, writer)
        client = Client(cid, writer, peer, self.limits)
        try:
            if len(self._clients) >= self.limits.max_clients:
                client.send(jsonrpc.error(None, Code.BUSY, "too many clients"))
                client.close_after_flush("too many clients")
                return
            self._clients[cid] = client
            log.debug("client_connected", **peer.fields())
            client.send(jsonrpc.notification("hello", self._hello()))
            await self._read_loop(reader, client)
        except asyncio.CancelledError:
            client.abort("server closing")
        finally:
            self._clients.pop(cid, None)
            await client.wait_closed()
            log.debug("client_closed", reason=client.close_reason or "eof", **peer.fields())
            if task is not None:
                self._handlers.discard(task)

    async def _read_loop(self, reader: asyncio.StreamReader, client: Client) -> None:
        while not client.closed:
            try:
                line = await reader.readline()
            except ValueError:
                # Over the limit: the rest of the long line would come back as a line of its
                # own, so answer once and close (docs/socket-protocol.md, Limits).
                client.send(jsonrpc.error(
                    None, Code.PARSE_ERROR,
                    f"parse error: line longer than {self.limits.max_line_bytes} bytes"))
                client.close_after_flush("line too long")
                return
            except (ConnectionError, OSError):
                client.abort("connection lost")
                return
            if not line:
                await client.finish_requests()
                client.close_after_flush("eof")
                return
            if not line.strip():
                continue
            if not line.endswith(b"\n"):
                # EOF in the middle of a line: answer it like any other, then stop.
                self._handle_line(client, line)
                await client.finish_requests()
                client.close_after_flush("eof")
                return
            self._handle_line(client, line)

    def _handle_line(self, client: Client, line: bytes) -> None:
        try:
            req = jsonrpc.parse_request(line)
        except jsonrpc.BadRequest as err:
            self._malformed(client, err.request_id, err.code, err.message)
            return
        method = self._methods.get(req.method)
        if method is None:
            if not req.notification:
                client.send(jsonrpc.error(req.id, Code.METHOD_NOT_FOUND,
                                          f"method not found: {req.method}"))
            return
        try:
            jsonrpc.check_params(req.method, req.params, method.params)
        except RpcError as err:
            if not req.notification:
                client.send(jsonrpc.error(req.id, err.code, err.message))
            return
        if method.operator and not self._authorize(client.peer):
            log.warning("request_refused", method=req.method, reason="not operator",
                        **client.peer.fields())
            if not req.notification:
                client.send(jsonrpc.error(req.id, Code.NOT_PERMITTED,
                                          f"not permitted: {req.method} needs the operator group"))
            return
        if len(client._inflight) >= self.limits.max_inflight:
            if not req.notification:
                client.send(jsonrpc.error(req.id, Code.BUSY,
                                          "busy: too many requests in flight on this connection"))
            return
        if method.changes_state:
            log.info("request", method=req.method, params=req.params, **client.peer.fields())
        task = asyncio.create_task(self._run(client, req, method), name=f"rpc-{req.method}")
        client._inflight.add(task)
        task.add_done_callback(client._inflight.discard)

    def _malformed(self, client: Client, rid: jsonrpc.RequestId, code: int, message: str) -> None:
        """Answer a line that is not a request; a client sending many of them is closed."""
        client.errors += 1
        client.send(jsonrpc.error(rid, code, message))
        if client.errors >= self.limits.max_errors_per_client:
            client.close_after_flush("too many bad requests")

    async def _run(self, client: Client, req: jsonrpc.Request, method: Method) -> None:
        reply: jsonrpc.Reply
        try:
            async with asyncio.timeout(self.limits.request_timeout_s):
                value = await method.handler(Call(client.peer, client), req.params)
        except RpcError as err:
            reply = jsonrpc.error(req.id, err.code, err.message, err.data)
        except asyncio.CancelledError:
            raise
        except Exception as err:  # a handler bug must not take the daemon down
            reply = self._error_reply(req, err)
        else:
            reply = jsonrpc.result(req.id, value)
        if not req.notification:
            try:
                client.send(reply)
            except ValueError as err:  # a result that is not JSON (NaN, ...): a server bug
                log.error("unencodable_result", method=req.method, error=str(err))
                client.send(jsonrpc.error(req.id, Code.INTERNAL_ERROR,
                                          "internal error: result is not JSON"))

    def _error_reply(self, req: jsonrpc.Request, err: Exception) -> jsonrpc.ErrorMessage:
        """The reply for a handler's exception: the mapper's, else a timeout, else a bug."""
        mapped = self._errors(err)
        if mapped is not None:
            return jsonrpc.error(req.id, mapped.code, mapped.message, mapped.data)
        if isinstance(err, TimeoutError):
            return jsonrpc.error(req.id, Code.TIMEOUT,
                                 f"timeout: {req.method} did not finish in time")
        log.exception("handler_failed", method=req.method)
        return jsonrpc.error(req.id, Code.INTERNAL_ERROR, f"internal error: {err}")

    async def _subscribe(self, call: Call, params: dict[str, Any]) -> Topics:
        topics = _topics(params)
        call.client.topics.update(topics)
        return {"topics": sorted(call.client.topics)}

    async def _unsubscribe(self, call: Call, params: dict[str, Any]) -> Topics:
        call.client.topics.difference_update(_topics(params))
        return {"topics": sorted(call.client.topics)}


_TOPIC_PARAMS = {"topics": Param(list, required=True, doc=f"some of {', '.join(TOPICS)}")}


def _topics(params: Mapping[str, Any]) -> set[str]:
    topics = params["topics"]
    bad = [t for t in topics if t not in TOPICS]
    if bad:
        raise RpcError(Code.INVALID_PARAMS,
                       f"invalid params: unknown topic {bad[0]!r} (topics: {', '.join(TOPICS)})")
    return set(topics)


def _peer(cid: int, writer: asyncio.StreamWriter) -> Peer:
    sock = writer.get_extra_info("socket")
    try:
        raw = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
        pid, uid, gid = struct.unpack("3i", raw)
    except (OSError, AttributeError, struct.error):
        pid = uid = gid = -1
    return Peer(cid, pid, uid, gid)


def _remove_stale_socket(path: Path) -> None:
    """Remove a socket file no daemon listens on; refuse to start beside a live one."""
    if not path.exists() and not path.is_symlink():
        return
    if not path.is_socket():
        raise BindError(f"cannot bind control socket {path}: exists and is not a socket")
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        probe.settimeout(0.5)
        probe.connect(str(path))
    except OSError as err:
        if err.errno in (errno.ECONNREFUSED, errno.ENOENT):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
            return
        raise BindError(f"cannot bind control socket {path}: {err.strerror}") from err
    finally:
        probe.close()
    raise BindError(f"cannot bind control socket {path}: another graspd is listening there")
