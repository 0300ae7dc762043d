"""The ``hand`` and ``frame`` topics, the ``hand.state`` and ``frame`` methods (fake hand)."""

from __future__ import annotations

import asyncio
import base64

import cv2
import numpy as np
import pytest
from helpers.daemon_helpers import action_notes, daemon

from graspd.rpc.client import RemoteError, RpcClient
from graspd.rpc.jsonrpc import Code

pytestmark = [pytest.mark.pty]  # the daemon on the fake BH8-262


def decode(r: dict[str, object]) -> np.ndarray:
    data = base64.b64decode(str(r["data"]))
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img is not None
    return np.asarray(img)


async def note(client: RpcClient, method: str) -> dict[str, object]:
    async with asyncio.timeout(10):
        while True:
            n = await client.notification()
            if n["method"] == method:
                return dict(n["params"])


async def test_frame_method_returns_the_latest_frame_losslessly_as_png() -> None:
    async with daemon("bh8-262") as (svc, c):
        assert {"hand", "frame"} <= set(c.hello["topics"])
        r = await c.call("frame", {"format": "png"})
        frame = svc.frames.latest
        assert frame is not None and r["frame_id"] <= frame.id
        img = decode(r)
        assert r["annotated"] is False and r["plan_frame_id"] is None
        assert img.shape == (r["height"], r["width"])
        if r["frame_id"] == frame.id:
            assert np.array_equal(img, frame.image)  # PNG: exactly the frame
        jpeg = decode(await c.call("frame", {}))
        assert jpeg.ndim == 2 and float(np.abs(jpeg.astype(int) - img.astype(int)).mean()) < 8
        with pytest.raises(RemoteError) as e:
            await c.call("frame", {"format": "gif"})
        assert e.value.code == Code.INVALID_PARAMS


async def test_annotated_frame_draws_the_plan_and_the_executing_configuration() -> None:
    async with daemon("bh8-262") as (_, c):
        plain = await c.call("frame", {"annotate": True, "format": "png"})
        assert plain["annotated"] is False  # no plan yet: nothing to draw
        plan = await c.call("plan")
        drawn = await c.call("frame", {"annotate": True, "format": "png"})
        assert drawn["annotated"] is True and drawn["plan_frame_id"] == plan["frame_id"]
        img = decode(drawn)
        assert img.ndim == 3  # colour: the plan drawn in colours
        b, g, r = (img[..., i].astype(int) for i in range(3))
        assert np.count_nonzero((g > 150) & (g - r > 80) & (g - b > 80)) > 100  # regions
        await c.call("subscribe", {"topics": ["action"]})
        started = await c.call("execute", {"rank": 1})
        await action_notes(c, started["action"])
        held = await c.call("frame", {"annotate": True, "format": "png"})
        assert held["executing_rank"] == 1
        img = decode(held)
        b, g, r = (img[..., i].astype(int) for i in range(3))
        assert np.count_nonzero((r > 200) & (g > 200) & (b < 80)) > 50  # executed: yellow


async def test_frame_topic_announces_new_ids() -> None:
    async with daemon("bh8-262") as (_, c):
        await c.call("subscribe", {"topics": ["frame"]})
        first = await note(c, "frame")
        second = await note(c, "frame")
        assert int(str(second["frame_id"])) > int(str(first["frame_id"]))
        r = await c.call("frame", {})
        assert r["frame_id"] >= second["frame_id"]


async def test_hand_state_and_topic_follow_the_hand() -> None:
    async with daemon("bh8-262") as (svc, c):
        assert svc.telemetry.samples == 0  # no subscriber, no request: the link is left alone
        r = await c.call("hand.state")
        assert r["stale"] is False and r["state"] == "IDLE"
        assert set(r["positions_deg"]) == {"F1", "F2", "F3", "SPREAD"}
        assert set(r["strain"]) == {"F1", "F2", "F3"}
        assert all(abs(v) < 2.0 for v in r["positions_deg"].values())  # HI leaves it open
        assert "hand" in r["temperature_c"]
        await c.call("subscribe", {"topics": ["hand", "action"]})
        live = await note(c, "hand")
        assert live["stale"] is False and live["positions_deg"].keys() == r["positions_deg"].keys()
        await c.call("plan")
        started = await c.call("execute", {"rank": 1})
        notes = await action_notes(c, started["action"])
        holding = next(s for s in notes[-1]["steps"] if s["state"] == "HOLDING")
        # Once HELD, the readings are the hand's again: where the fingers closed on the object.
        async with asyncio.timeout(10):
            while True:
                h = await note(c, "hand")
                if not h["stale"] and h["state"] == "HELD":
                    break
        for f, deg in holding["detail"]["position_deg"].items():
            assert abs(h["positions_deg"][f] - deg) < 1.0
        await c.call("unsubscribe", {"topics": ["hand"]})
        assert svc.server.subscribers("hand") == 0
