"""An asyncio client of the control socket: what ``graspctl`` and the tests use.

``await RpcClient.connect(path)`` reads the hello banner; ``call`` sends one request and waits
for its reply (raising :class:`RemoteError` with the daemon's code and message);
``notification`` returns the next notification (``state``, ``plan``, ``action``) in arrival
order; a reply that answers no call of this client (the error for a malformed line, the answer
to ``send_raw`` bytes) comes out there too, as ``{"method": "_reply", "params": reply}``.
Notifications wait in a bounded queue: when the client's user does not take them, the oldest
are dropped (counted in ``dropped``), never the replies.
"""

from __future__ import annotations

import asyncio
import collections
import json
from pathlib import Path
from typing import Any, cast

from graspd.rpc import jsonrpc
from graspd.rpc.jsonlines import JsonLinesPeer, LinkLost


class DaemonUnavailable(Exception):
    """No daemon answers at the socket path."""


class RemoteError(Exception):
    """The daemon answered with an error."""

    def __init__(self, code: int, message: str, data: Any = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.data = data


class RpcClient:
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                 hello: dict[str, Any], max_notifications: int = 10000) -> None:
        self.hello = hello
        self.dropped = 0
        self._notes: collections.deque[jsonrpc.Notification] = collections.deque()
        self._max_notes = max_notifications
        self._note_ready = asyncio.Event()
        self._peer = JsonLinesPeer(reader, writer, self._on_message, name="rpc-client")

    @classmethod
    async def connect(cls, path: str | Path, timeout_s: float = 5.0,
                      limit: int = 16 * 1024 * 1024) -> RpcClient:
        """Connect and read the hello; DaemonUnavailable with a one-line reason otherwise."""
        try:
            async with asyncio.timeout(timeout_s):
                reader, writer = await asyncio.open_unix_connection(str(path), limit=limit)
                line = await reader.readline()
        except FileNotFoundError:
            raise DaemonUnavailable(f"graspd is not running (no socket at {path})") from None
        except ConnectionRefusedError:
            raise DaemonUnavailable(
                f"graspd is not running (nobody listens at {path})") from None
        except PermissionError:
            raise DaemonUnavailable(
                f"no permission to use {path} (join the daemon's group)") from None
        except TimeoutError:
            raise DaemonUnavailable(f"graspd at {path} did not greet within {timeout_s:g} s") \
                from None
        except OSError as err:
            raise DaemonUnavailable(f"cannot connect to {path}: {err.strerror or err}") from None
        try:
            hello = json.loads(line)
        except ValueError:
            hello = None
        if not isinstance(hello, dict) or hello.get("method") != "hello":
            writer.close()
            raise DaemonUnavailable(f"{path} is not a graspd control socket")
        return cls(reader, writer, hello.get("params", {}))

    async def call(self, method: str, params: dict[str, Any] | None = None,
                   timeout_s: float = 30.0) -> Any:
        """Send a request and wait for its result; RemoteError for an error reply."""
        body: dict[str, Any] = {"jsonrpc": "2.0", "method": method}
        if params:
            body["params"] = params
        try:
            reply = await self._peer.request(body, timeout_s)
        except TimeoutError:
            raise RemoteError(int(jsonrpc.Code.TIMEOUT),
                              f"no reply to {method} within {timeout_s:g} s") from None
        except LinkLost as err:
            raise DaemonUnavailable(f"connection closed: {err}") from None
        if "error" in reply:
            e = reply["error"]
            raise RemoteError(int(e.get("code", 0)), str(e.get("message", "")), e.get("data"))
        return reply.get("result")

    async def send_raw(self, data: bytes) -> None:
        """Write bytes as they are (tests of malformed input)."""
        await self._peer.send_raw(data)

    async def notification(self, timeout_s: float | None = None) -> jsonrpc.Notification:
        """The next notification ``{"method", "params"}``; TimeoutError if none comes."""
        async with asyncio.timeout(timeout_s):
            while not self._notes:
                if self._peer.closed:
                    raise DaemonUnavailable(f"connection closed: {self._peer.closed}")
                self._note_ready.clear()
                await self._note_ready.wait()
        return self._notes.popleft()

    @property
    def closed(self) -> str | None:
        """Why the connection ended, or None while it is open."""
        return self._peer.closed

    async def wait_closed(self, timeout_s: float = 5.0) -> str:
        await self._peer.wait_closed(timeout_s)
        return self._peer.closed or "closed"

    async def close(self) -> None:
        await self._peer.close()

    def _on_message(self, msg: dict[str, Any]) -> None:
        if "_closed" not in msg:
            note: jsonrpc.Notification
            if "method" in msg and "id" not in msg:
                note = cast(jsonrpc.Notification, msg)  # the daemon's, as documented
            else:
                # A reply to no call of ours: a parse error, a limit, a raw request.
                note = {"method": "_reply", "params": msg}
            if len(self._notes) >= self._max_notes:
                self._notes.popleft()
                self.dropped += 1
            self._notes.append(note)
        self._note_ready.set()
