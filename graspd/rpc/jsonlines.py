"""One JSON-lines connection whose replies are matched to requests by ``id``.

Both clients graspd has -- of its own control socket (:mod:`graspd.rpc.client`) and of an
external arm controller (:mod:`graspd.drivers.arm`) -- send objects with an integer ``id`` and
wait for the line that carries the same ``id``; every other line goes to ``on_message``
(notifications,
controller events). When the connection ends, every waiting request fails with the reason.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
from collections.abc import Callable
from typing import Any


class LinkLost(Exception):
    """The connection ended while a request waited (or before it was sent)."""


class JsonLinesPeer:
    """Requests with replies matched by id over one stream; see the module doc."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                 on_message: Callable[[dict[str, Any]], None], name: str = "peer") -> None:
        self.closed: str | None = None  # why the connection ended
        self._reader, self._writer = reader, writer
        self._on_message = on_message
        self._ids = itertools.count(1)
        self._pending: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._task = asyncio.create_task(self._read_loop(), name=f"{name}-reader")

    async def request(self, body: dict[str, Any], timeout_s: float) -> dict[str, Any]:
        """Send ``body`` with a fresh ``id``; the reply, TimeoutError, or LinkLost."""
        if self.closed:
            raise LinkLost(self.closed)
        rid = next(self._ids)
        fut: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self._pending[rid] = fut
        try:
            self._writer.write(json.dumps({**body, "id": rid}, separators=(",", ":"),
                                          allow_nan=False).encode() + b"\n")
            async with asyncio.timeout(timeout_s):
                await self._writer.drain()
                return await fut
        except (ConnectionError, OSError) as err:
            raise LinkLost(f"connection lost: {err}") from None
        finally:
            self._pending.pop(rid, None)
            if fut.done() and not fut.cancelled():
                fut.exception()  # retrieved: no "never retrieved" warning when we left early

    async def send_raw(self, data: bytes) -> None:
        self._writer.write(data)
        await self._writer.drain()

    def fail_all(self, reason: str) -> None:
        """Fail every waiting request with ``reason`` (the connection stays as it is)."""
        for fut in self._pending.values():
            if not fut.done():
                fut.set_exception(LinkLost(reason))

    async def wait_closed(self, timeout_s: float) -> None:
        async with asyncio.timeout(timeout_s):
            await asyncio.shield(self._task)

    async def close(self) -> None:
        self._writer.close()
        with contextlib.suppress(ConnectionError, OSError):
            await self._writer.wait_closed()
        self._task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._task

    async def _read_loop(self) -> None:
        reason = "the other side closed the connection"
        try:
            while line := await self._reader.readline():
                try:
                    msg = json.loads(line)
                except (ValueError, RecursionError):  # not JSON, or nested past the limit
                    continue
                if not isinstance(msg, dict):
                    continue
                rid = msg.get("id")
                fut = self._pending.get(rid) if isinstance(rid, int) and not isinstance(
                    rid, bool) else None
                if fut is not None and not fut.done() and "method" not in msg:
                    fut.set_result(msg)
                else:
                    self._on_message(msg)
        except (ConnectionError, OSError, ValueError) as err:
            reason = f"connection lost: {err}"
        self.closed = reason
        self.fail_all(reason)
        self._on_message({"_closed": reason})
