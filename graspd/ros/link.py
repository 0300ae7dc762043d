"""The bridge's side of the control socket: connect, subscribe, poll ``status``, reconnect.

:class:`DaemonLink` runs on an asyncio loop of its own (the ROS executor has the main thread)
and hands what the daemon sends to a :class:`Sink`. It follows the socket's rules: a command is
sent once, when asked, on the connection that is up; while the daemon is away a command fails at
once with the reason, and after a reconnect the link only subscribes again: nothing that was
asked before is ever replayed. It needs no ROS, so it is tested without rclpy.
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any, Protocol

from graspd import logs
from graspd.rpc.client import DaemonUnavailable, RpcClient

log = logs.get("ros.link")

TOPICS = ("state", "plan", "action", "hand", "frame")
PROTO_MAJOR = 1


class Sink(Protocol):
    """Where the link delivers; called on the link's loop (keep it quick)."""

    def link_changed(self, error: str | None, hello: dict[str, Any] | None) -> None:
        """Connected (error None, with the hello) or lost / unreachable (why)."""

    def notified(self, method: str, params: dict[str, Any]) -> None:
        """A notification of a subscribed topic."""

    def status(self, status: dict[str, Any]) -> None:
        """A fresh ``status`` result (every ``status_interval_s``)."""


class DaemonLink:
    def __init__(self, socket_path: str, sink: Sink, status_interval_s: float = 1.0,
                 reconnect_interval_s: float = 1.0) -> None:
        self.socket_path = socket_path
        self.sink = sink
        self.status_interval_s = status_interval_s
        self.reconnect_interval_s = reconnect_interval_s
        self.error: str | None = "not connected yet"
        self.connects = 0
        self._client: RpcClient | None = None
        self._stopping = asyncio.Event()

    async def run(self) -> None:
        """Keep a connection up until :meth:`stop`; say on the sink whenever it changes."""
        last_error: str | None = None
        while not self._stopping.is_set():
            try:
                client = await RpcClient.connect(self.socket_path)
            except DaemonUnavailable as err:
                self._down(str(err), report=str(err) != last_error)
                last_error = str(err)
                await self._rest()
                continue
            last_error = None
            why = await self._serve(client)
            self._client = None
            await client.close()
            if not self._stopping.is_set():
                log.warning("daemon link lost", reason=why)
                self._down(f"connection to graspd lost: {why}")
                await self._rest()

    def stop(self) -> None:
        self._stopping.set()

    async def call(self, method: str, params: dict[str, Any] | None = None,
                   timeout_s: float = 30.0) -> Any:
        """Send one request now on the live connection; DaemonUnavailable (not sent) if none.

        A connection lost while waiting raises DaemonUnavailable too: the request may have
        run, and it is not sent again.
        """
        client = self._client
        if client is None or client.closed:
            raise DaemonUnavailable(f"{self.error or 'not connected'} (not sent)")
        return await client.call(method, params, timeout_s=timeout_s)

    async def _serve(self, client: RpcClient) -> str:
        proto = client.hello.get("proto_major")
        if proto != PROTO_MAJOR:
            return f"graspd speaks protocol {proto}, the bridge {PROTO_MAJOR}"
        topics = [t for t in TOPICS if t in client.hello.get("topics", TOPICS)]
        try:
            await client.call("subscribe", {"topics": topics})
        except Exception as err:  # RemoteError or DaemonUnavailable: the link is not usable
            return f"subscribe failed: {err}"
        self._client = client
        self.error = None
        self.connects += 1
        log.info("daemon link up", socket=self.socket_path, topics=topics)
        self.sink.link_changed(None, dict(client.hello))
        poller = asyncio.create_task(self._poll(client))
        try:
            while not self._stopping.is_set():
                waiter = asyncio.create_task(client.notification())
                stopper = asyncio.create_task(self._stopping.wait())
                done, _ = await asyncio.wait({waiter, stopper},
                                             return_when=asyncio.FIRST_COMPLETED)
                stopper.cancel()
                if waiter not in done:
                    waiter.cancel()
                    return "bridge stopping"
                try:
                    note = waiter.result()
                except DaemonUnavailable as err:
                    return str(err)
                if note["method"] in TOPICS:
                    self.sink.notified(note["method"], dict(note.get("params") or {}))
            return "bridge stopping"
        finally:
            poller.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await poller

    async def _poll(self, client: RpcClient) -> None:
        while True:
            try:
                self.sink.status(await client.call("status", timeout_s=5.0))
            except DaemonUnavailable:
                return
            except Exception as err:  # a slow or failing status is reported, not fatal
                log.warning("status failed", error=str(err))
            await asyncio.sleep(self.status_interval_s)

    def _down(self, why: str, report: bool = True) -> None:
        self.error = why
        if report:
            log.warning("daemon unreachable", reason=why)
        self.sink.link_changed(why, None)

    async def _rest(self) -> None:
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._stopping.wait(), self.reconnect_interval_s)
