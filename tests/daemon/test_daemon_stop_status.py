"""The exit says what happened: STOPPING's status does not claim a stop before it is done,
and a stop that failed is in STATUS and in the exit code (1)."""

from __future__ import annotations

import asyncio
import socket
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers.daemon_helpers import GeometricHand, daemon_overrides, oracle_plan, short_tmpdir

from graspd import logs
from graspd.config import load_config
from graspd.daemon.service import Service
from graspd.errors import CommunicationError


class StuckHand(GeometricHand):
    """A hand whose stop fails once the daemon has started (a cable pulled at exit)."""

    fail_stop = False

    async def stop(self) -> None:
        if self.fail_stop:
            raise CommunicationError("BH8-262 on /dev/ttyUSB0: port closed during stop")
        await super().stop()


async def run_and_stop(d: Path, monkeypatch: pytest.MonkeyPatch, fail: bool
                       ) -> tuple[int, list[str]]:
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(d / "notify"))
    notify.setblocking(False)
    monkeypatch.setenv("NOTIFY_SOCKET", str(d / "notify"))
    logs.setup("info", json_lines=True, stream=sys.__stderr__)
    cfg = load_config(None, {**daemon_overrides(d / "g.sock", "bh8-280"), "hand.fake": False})
    hands: list[StuckHand] = []

    def factory(cfg: Any, world: Any) -> StuckHand:
        hands.append(StuckHand(world))
        return hands[-1]

    svc = Service(cfg, plan_function=oracle_plan, hand_factory=factory)
    task = asyncio.create_task(svc.run())
    async with asyncio.timeout(15.0):
        while svc.executor.state.value != "IDLE":
            await asyncio.sleep(0.01)
    hands[0].fail_stop = fail
    svc.request_stop()
    code = await asyncio.wait_for(task, 15.0)
    messages = []
    while True:
        try:
            messages.append(notify.recv(4096).decode())
        except BlockingIOError:
            break
    notify.close()
    return code, messages


async def test_a_failed_stop_is_reported_and_exits_1(monkeypatch: pytest.MonkeyPatch) -> None:
    with short_tmpdir() as d:
        code, messages = await run_and_stop(d, monkeypatch, fail=True)
    assert code == 1
    i = messages.index("STOPPING=1\nSTATUS=stopping: stopping the hand and the arm")
    assert messages[-1] == ("STATUS=stopping: STOP FAILED (hand: BH8-262 on /dev/ttyUSB0: "
                            "port closed during stop), socket closing")
    assert not any("hand and arm stopped" in m for m in messages[i:])


async def test_a_clean_stop_says_so_after_it_is_done(monkeypatch: pytest.MonkeyPatch) -> None:
    with short_tmpdir() as d:
        code, messages = await run_and_stop(d, monkeypatch, fail=False)
    assert code == 0
    i = messages.index("STOPPING=1\nSTATUS=stopping: stopping the hand and the arm")
    assert messages[-1] == "STATUS=stopping: hand and arm stopped, socket closing"
    assert i < len(messages) - 1
