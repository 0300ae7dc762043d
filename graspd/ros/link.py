"""The bridge's side of the control socket: connect, subscribe, poll ``status``, reconnect.

:class:`DaemonLink` runs on an asyncio loop of its own (the ROS executor has the main thread)
and hands what the daemon sends to a :class:`Sink`. It keeps the socket's rules of
:class:`~graspd.rpc.link.ReconnectingLink`: a command is sent once, on the connection that is
up; while the daemon is away it fails at once with the reason ("... (not sent)"), and after a
reconnect the link only subscribes again. It needs no ROS, so it is tested without rclpy.
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any, Protocol

from graspd import logs
from graspd.rpc.client import DaemonUnavailable, RpcClient
from graspd.rpc.link import ReconnectingLink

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


class DaemonLink(ReconnectingLink):
    """Delivers to ``sink``; tries again every ``reconnect_interval_s``; ends on :meth:`stop`."""

    refusal = "{} (not sent)"

    def __init__(self, socket_path: str, sink: Sink, status_interval_s: float = 1.0,
                 reconnect_interval_s: float = 1.0) -> None:
        super().__init__(socket_path)
        self.sink = sink
        self.status_interval_s = status_interval_s
        self.reconnect_interval_s = reconnect_interval_s

    async def _serve(self, client: RpcClient) -> str:
        proto = client.hello.get("proto_major")
        if proto != PROTO_MAJOR:
            return f"graspd speaks protocol {proto}, the bridge {PROTO_MAJOR}"
        topics = [t for t in TOPICS if t in client.hello.get("topics", TOPICS)]
        try:
            await client.call("subscribe", {"topics": topics})
        except Exception as err:  # RemoteError or DaemonUnavailable: the link is not usable
            return f"subscribe failed: {err}"
        self._up(client)
        log.info("daemon link up", socket=self.socket, topics=topics)
        self.sink.link_changed(None, dict(client.hello))
        poller = asyncio.create_task(self._poll(client))
        try:
            while True:
                note = await client.notification()
                if note["method"] in TOPICS:
                    self.sink.notified(note["method"], dict(note.get("params") or {}))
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

    def _went_down(self, why: str, changed: bool) -> None:
        if changed:
            log.warning("daemon unreachable", reason=why)
        self.sink.link_changed(why, None)

    def _lost(self, why: str) -> str:
        log.warning("daemon link lost", reason=why)
        return f"connection to graspd lost: {why}"

    def _retry_s(self, failures: int) -> float:
        return self.reconnect_interval_s
