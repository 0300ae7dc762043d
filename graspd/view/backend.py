"""One connection to the daemon, shared by every browser of ``graspd view`` and by ``metrics``.

The view and the exporter are ordinary clients of the control socket: the daemon keeps no HTTP
and its own hardened unit. ``DaemonLink``, a :class:`~graspd.rpc.link.ReconnectingLink`,
connects (and reconnects, with a back-off, after the daemon restarts), subscribes to the topics
the daemon offers, keeps the latest ``status``, and fans every notification out to bounded
listener queues: a listener that does not keep up loses its oldest events (counted), never the
daemon's connection.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from graspd import logs
from graspd.rpc.client import DaemonUnavailable, RemoteError, RpcClient
from graspd.rpc.link import ReconnectingLink

log = logs.get("view.link")

WANTED_TOPICS = ("state", "plan", "action", "hand", "frame")
# Subscribed only while a listener (an open page) wants them: the hand topic makes the daemon
# read the hand, which a serial BH8-262 link pays for.
ON_DEMAND_TOPICS = frozenset({"hand"})
RECONNECT_MAX_S = 5.0


class Listener:
    """A bounded queue of ``(event, params)``; the oldest are dropped when it is full."""

    def __init__(self, maxlen: int) -> None:
        self.events: collections.deque[tuple[str, dict[str, Any]]] = collections.deque()
        self.maxlen = maxlen
        self.dropped = 0
        self.ready = asyncio.Event()

    def put(self, event: str, params: dict[str, Any]) -> None:
        if len(self.events) >= self.maxlen:
            self.events.popleft()
            self.dropped += 1
        self.events.append((event, params))
        self.ready.set()

    async def get(self, timeout_s: float | None = None) -> tuple[str, dict[str, Any]]:
        async with asyncio.timeout(timeout_s):
            while not self.events:
                self.ready.clear()
                await self.ready.wait()
        return self.events.popleft()


class DaemonLink(ReconnectingLink):
    """The daemon's socket as seen by the view: calls, the latest status, fanned-out events."""

    def __init__(self, socket: str | Path, topics: Iterable[str] = WANTED_TOPICS,
                 listener_queue_max: int = 256, call_timeout_s: float = 30.0) -> None:
        super().__init__(Path(socket))
        self.topics = tuple(topics)
        self.listener_queue_max = listener_queue_max
        self.call_timeout_s = call_timeout_s
        self.hello: dict[str, Any] = {}
        self.subscribed: list[str] = []
        self.status: dict[str, Any] | None = None
        self.listeners: set[Listener] = set()
        self._task: asyncio.Task[None] | None = None
        self._demands: set[asyncio.Task[None]] = set()

    def start(self) -> None:
        self._task = asyncio.create_task(self.run(), name="daemon-link")

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        if self.client is not None:
            await self.client.close()

    def listen(self) -> Listener:
        lst = Listener(self.listener_queue_max)
        self.listeners.add(lst)
        if len(self.listeners) == 1:
            self._demand("subscribe")
        return lst

    def unlisten(self, lst: Listener) -> None:
        if lst in self.listeners:
            self.listeners.discard(lst)
            if not self.listeners:
                self._demand("unsubscribe")

    def _demand(self, method: str) -> None:
        """(Un)subscribe the on-demand topics as the first listener comes, the last goes."""
        topics = [t for t in self.subscribed if t in ON_DEMAND_TOPICS]
        client = self.client
        if topics and client is not None and not client.closed:
            task = asyncio.create_task(self._quietly(client, method, topics))
            self._demands.add(task)
            task.add_done_callback(self._demands.discard)

    @staticmethod
    async def _quietly(client: RpcClient, method: str, topics: list[str]) -> None:
        with contextlib.suppress(DaemonUnavailable, RemoteError, TimeoutError):
            await client.call(method, {"topics": topics}, timeout_s=5.0)

    def publish(self, event: str, params: dict[str, Any]) -> None:
        for lst in list(self.listeners):
            lst.put(event, params)

    async def call(self, method: str, params: dict[str, Any] | None = None,
                   timeout_s: float | None = None) -> Any:
        """One request to the daemon; DaemonUnavailable while it is away, else RemoteError."""
        return await super().call(method, params, timeout_s or self.call_timeout_s)

    def _retry_s(self, failures: int) -> float:
        """At once after a loss; then 0.1 s, doubling to RECONNECT_MAX_S."""
        return min(RECONNECT_MAX_S, 0.1 * 2.0 ** min(failures - 1, 10)) if failures else 0.0

    def _went_down(self, why: str, changed: bool) -> None:
        if changed:
            log.warning("daemon_unavailable", socket=str(self.socket), error=why)
            self.publish("link", {"connected": False, "error": why})

    async def _serve(self, client: RpcClient) -> str:
        self.client = client  # already now: a first listener meanwhile subscribes its topics
        self.hello = client.hello
        offered = client.hello.get("topics") or []
        self.subscribed = [t for t in self.topics if t in offered]
        now = [t for t in self.subscribed if t not in ON_DEMAND_TOPICS or self.listeners]
        if now:
            await client.call("subscribe", {"topics": now})
        self.status = await client.call("status")
        self._up(client)
        log.info("daemon_connected", socket=str(self.socket), topics=self.subscribed)
        self.publish("link", {"connected": True, "error": None, "hello": self.hello})
        self.publish("status", self.status)
        while True:
            note = await client.notification()
            method, params = str(note.get("method")), note.get("params") or {}
            if method == "_reply":
                continue
            params = {**params, "_received": time.time()}
            if method == "state" and self.status is not None:
                self.status = {**self.status, "state": params.get("state"),
                               "reason": params.get("reason")}
            self.publish(method, params)

