"""The bridge's socket side (no rclpy): it delivers what the daemon sends, says when the daemon
goes away, refuses commands unsent meanwhile, and after a reconnect has replayed nothing."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
from helpers.daemon_helpers import daemon, short_tmpdir

from graspd.ros.link import DaemonLink
from graspd.rpc.client import DaemonUnavailable


class Recorder:
    def __init__(self) -> None:
        self.links: list[str | None] = []
        self.notes: list[tuple[str, dict[str, Any]]] = []
        self.statuses: list[dict[str, Any]] = []

    def link_changed(self, error: str | None, hello: dict[str, Any] | None) -> None:
        self.links.append(error)

    def notified(self, method: str, params: dict[str, Any]) -> None:
        self.notes.append((method, params))

    def status(self, status: dict[str, Any]) -> None:
        self.statuses.append(status)


async def until(pred: Any, timeout_s: float = 15.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not pred():
            await asyncio.sleep(0.01)


@pytest.mark.pty
@pytest.mark.slow
async def test_link_reconnects_and_replays_nothing() -> None:
    sink = Recorder()
    with short_tmpdir() as d:
        sock = str(d / "g.sock")
        link = DaemonLink(sock, sink, status_interval_s=0.05, reconnect_interval_s=0.05)
        task = asyncio.create_task(link.run())
        try:
            await until(lambda: sink.links and sink.links[-1] is not None)
            with pytest.raises(DaemonUnavailable, match=r"graspd is not running .*\(not sent\)$"):
                await link.call("open")
            async with daemon("bh8-262", **{"daemon.socket": sock}):
                await until(lambda: sink.links[-1] is None and sink.statuses
                            and any(m == "hand" for m, _ in sink.notes))
                reading = next(p for m, p in sink.notes if m == "hand")
                assert set(reading["positions_deg"]) == {"F1", "F2", "F3", "SPREAD"}
                assert (await link.call("estop"))["state"] == "ESTOP"
                await until(lambda: any(m == "state" and p["state"] == "ESTOP"
                                        for m, p in sink.notes))
            await until(lambda: sink.links[-1] is not None)
            assert sink.links[-1].startswith("connection to graspd lost: ")
            with pytest.raises(DaemonUnavailable, match=r"\(not sent\)$"):
                await link.call("reset")
            sink.statuses.clear()
            async with daemon("bh8-262", **{"daemon.socket": sock}):
                await until(lambda: sink.links[-1] is None and sink.statuses
                            and sink.statuses[-1]["state"] == "IDLE")
                assert link.connects == 2
                # A fresh daemon: neither the open, the reset nor the estop reached it.
                status = sink.statuses[-1]
                assert (status["state"], status["estop"], status["action"]) == (
                    "IDLE", False, None)
        finally:
            link.stop()
            await asyncio.wait_for(task, 5.0)
