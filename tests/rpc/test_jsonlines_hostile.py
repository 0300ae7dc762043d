"""A JSON-lines peer (the arm controller's link) survives lines it cannot parse."""

from __future__ import annotations

import asyncio
import json
import socket
from typing import Any

from graspd.rpc.jsonlines import JsonLinesPeer


async def test_unparseable_lines_are_skipped_and_the_reply_still_matched() -> None:
    ours, theirs = socket.socketpair()
    reader, writer = await asyncio.open_connection(sock=ours, limit=2**20)
    other_r, other_w = await asyncio.open_connection(sock=theirs, limit=2**20)
    seen: list[dict[str, Any]] = []
    peer = JsonLinesPeer(reader, writer, seen.append)
    try:
        pending = asyncio.create_task(peer.request({"op": "pose"}, timeout_s=10.0))
        sent = json.loads(await other_r.readline())
        other_w.write(b"[" * 100_000 + b"]" * 100_000 + b"\n")  # past the recursion limit
        other_w.write(b'{"id": ' + b"9" * 5000 + b"}\n")  # past the int-string limit
        other_w.write(json.dumps({"id": sent["id"], "ok": True}).encode() + b"\n")
        await other_w.drain()
        assert await pending == {"id": sent["id"], "ok": True}
        assert peer.closed is None
    finally:
        other_w.close()
        await peer.close()
