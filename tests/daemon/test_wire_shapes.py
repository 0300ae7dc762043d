"""The TypedDicts of graspd.daemon.wire against docs/socket-protocol.md and a live daemon."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from helpers.daemon_helpers import action_notes, daemon

from graspd.daemon.wire import ActionDone, ActionJson, ActionStep, Hello, Status

DOC = Path(__file__).resolve().parents[2] / "docs" / "socket-protocol.md"


def keys(shape: Any) -> set[str]:
    return set(shape.__required_keys__) | set(shape.__optional_keys__)


def doc_example(after: str) -> dict[str, Any]:
    """The first JSON block after the heading or text ``after``, ``[...]`` / ``{...}`` elided."""
    text = DOC.read_text()
    block = re.search(r"```json\n(.*?)```", text[text.index(after):], re.S)
    assert block is not None
    return dict(json.loads(block.group(1).replace("[...]", "[]").replace("{...}", "{}")))


def test_the_documented_hello_and_status_have_the_typed_keys() -> None:
    assert set(doc_example("sends a `hello` notification")["params"]) == keys(Hello)
    status = doc_example("### `status`")
    assert set(status) == keys(Status)
    assert set(status["action"]) == keys(ActionJson)


@pytest.mark.pty
async def test_what_the_daemon_sends_has_the_typed_keys() -> None:
    async with daemon("bh8-262") as (_, c):
        assert set(c.hello) == keys(Hello)
        await c.call("plan")
        started = await c.call("execute", {})
        notes = await action_notes(c, started["action"])
        assert all(set(n) == keys(ActionStep) for n in notes[:-1])
        assert set(notes[-1]) == keys(ActionDone)
        status = await c.call("status")
        assert set(status) == keys(Status) and set(status["action"]) == keys(ActionJson)
