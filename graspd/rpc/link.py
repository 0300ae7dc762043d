"""A client of the control socket that keeps one connection up: the core of every daemon link.

:class:`ReconnectingLink` connects, hands each connection to its user's :meth:`_serve`
(subscriptions, the notification loop), and when the daemon goes away tries again, pausing
:meth:`_retry_s` between tries, until :meth:`stop` or cancellation. Its :meth:`call` is sent
once, when asked, on the connection that is up; while there is none it fails at once with
DaemonUnavailable and the reason, and after a reconnect nothing that was asked is replayed.
Domain-free: topics are its users' strings. The view (``graspd.view.backend``) and the ROS
bridge (``graspd.ros.link``) subclass it.
"""

from __future__ import annotations

import abc
import asyncio
from pathlib import Path
from typing import Any

from graspd.rpc.client import DaemonUnavailable, RemoteError, RpcClient


class ReconnectingLink(abc.ABC):
    """One live :class:`RpcClient` at a time (``client``), or the reason there is none."""

    refusal = "graspd is not reachable: {}"  # what call() says while down ({} the reason)

    def __init__(self, socket: str | Path) -> None:
        self.socket = socket
        self.client: RpcClient | None = None
        self.error: str | None = "not connected yet"
        self.connects = 0
        self.connected = asyncio.Event()
        self._stopping = asyncio.Event()

    async def run(self) -> None:
        """Keep a connection up until :meth:`stop` (returns) or cancellation (raises)."""
        loop = asyncio.create_task(self._reconnect(), name="daemon-link")
        stop = asyncio.create_task(self._stopping.wait())
        try:
            await asyncio.wait({loop, stop}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            loop.cancel()
            stop.cancel()
            await asyncio.wait({loop, stop})
        if not loop.cancelled():
            loop.result()  # a failure of the user's code ends the link: raise it

    def stop(self) -> None:
        self._stopping.set()

    async def call(self, method: str, params: dict[str, Any] | None = None,
                   timeout_s: float = 30.0) -> Any:
        """Send one request now on the live connection; DaemonUnavailable (not sent) if none.

        A connection lost while waiting raises DaemonUnavailable too: the request may have
        run, and it is not sent again.
        """
        client = self.client
        if client is None or client.closed:
            raise DaemonUnavailable(self.refusal.format(self.error or "not connected"))
        return await client.call(method, params, timeout_s=timeout_s)

    async def _reconnect(self) -> None:
        failures = 0  # tries in a row that found no daemon
        while not self._stopping.is_set():
            try:
                client = await RpcClient.connect(self.socket, timeout_s=5.0)
            except DaemonUnavailable as err:
                failures += 1
                self._down(str(err))
                await asyncio.sleep(self._retry_s(failures))
                continue
            failures = 0
            try:
                why = await self._serve(client)
            except (DaemonUnavailable, RemoteError, TimeoutError) as err:
                why = str(err)
            finally:
                self.client = None
                self.connected.clear()
                await client.close()
            self._down(self._lost(why))
            await asyncio.sleep(self._retry_s(0))

    def _up(self, client: RpcClient) -> None:
        """The user's :meth:`_serve` found the connection usable."""
        self.client = client
        self.error = None
        self.connects += 1
        self.connected.set()

    def _down(self, why: str) -> None:
        changed = why != self.error
        self.error = why
        self._went_down(why, changed)

    @abc.abstractmethod
    async def _serve(self, client: RpcClient) -> str:
        """Use one connection until it ends: why it ended (or DaemonUnavailable, RemoteError,
        TimeoutError); call :meth:`_up` once it is usable."""

    @abc.abstractmethod
    def _went_down(self, why: str, changed: bool) -> None:
        """No daemon (or the connection ended); ``changed``: another reason than before."""

    @abc.abstractmethod
    def _retry_s(self, failures: int) -> float:
        """The pause before the next try: after ``failures`` in a row, 0 after a loss."""

    def _lost(self, why: str) -> str:
        """The error to record for a connection that ended because of ``why``."""
        return why
