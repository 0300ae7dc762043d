"""What the daemon shows its clients beyond the state machine: hand readings and frames.

* :class:`HandTelemetry` samples the hand (joint positions, strain, temperature) for the
  ``hand`` topic at ``rate_hz`` while at least one client subscribes, and answers
  ``hand.state``. It reads only between actions (IDLE or HELD; after a health check or a
  property access that holds the hand): an action's exchanges come first, and its own readings
  reach clients in its ``action`` notifications. After each reading it rests at least as long
  as the reading took, so telemetry never takes more than half of a slow serial link; the
  temperature, which changes slowly, is read once a second.
* :func:`encode_frame` makes the ``frame`` method's image: the latest frame as JPEG (or PNG),
  optionally with the latest plan and the executing configuration drawn on it; the last few
  encodings are cached by what they show, so many viewers cost one encoding.
"""

from __future__ import annotations

import asyncio
import base64
import collections
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from graspd import logs
from graspd.daemon.executor import Executor, State
from graspd.daemon.wire import HandReading
from graspd.drivers.api import FINGERS, Motor
from graspd.errors import GraspdError, Refused
from graspd.plan import Configuration, Plan

log = logs.get("telemetry")

READABLE = (State.IDLE, State.HELD)
TEMPERATURE_PERIOD_S = 1.0
FRAME_CACHE = 4


class HandTelemetry:
    """The ``hand`` topic's sampler and the ``hand.state`` reading (see the module doc)."""

    def __init__(self, executor: Executor, publish: Callable[[HandReading], object],
                 subscribers: Callable[[], int], rate_hz: float,
                 strain_full_scale: int) -> None:
        self.executor = executor
        self.strain_full_scale = strain_full_scale
        self.publish = publish
        self.subscribers = subscribers
        self.period_s = 1.0 / rate_hz
        self.last: HandReading | None = None
        self.samples = 0

    async def reading(self) -> HandReading:
        """One reading now if the hand is free, else the last one marked stale."""
        ex = self.executor
        if ex.state not in READABLE or ex.busy:
            return self._stale(f"the hand is busy ({ex.state.value})")
        t0 = time.monotonic()
        try:
            async with ex.hand_reading():
                pos = await ex.hand.read_positions()
                strain = await ex.hand.read_strain()
                temp_c = await ex.read_temperature(max_age_s=TEMPERATURE_PERIOD_S)
        except Refused as err:  # an action took the hand between the check and the read
            return self._stale(str(err))
        except (GraspdError, TimeoutError) as err:
            return self._stale(f"reading failed: {err}")
        self.samples += 1
        reading: HandReading = {
            "time": time.time(), "stale": False, "why": None, "state": ex.state.value,
            "positions_deg": {m.name: round(float(pos[m]), 2) for m in (*FINGERS, Motor.SPREAD)
                              if m in pos},
            "strain": {m.name: int(strain[m]) for m in FINGERS if m in strain},
            "strain_full_scale": self.strain_full_scale,
            "temperature_c": {"hand": round(float(temp_c), 1)},
            "read_ms": round((time.monotonic() - t0) * 1000.0, 2)}
        self.last = reading
        return reading

    def _stale(self, why: str) -> HandReading:
        state = self.executor.state.value
        if self.last is None:
            return {"time": None, "stale": True, "why": why, "state": state,
                    "positions_deg": {}, "strain": {}, "temperature_c": {},
                    "strain_full_scale": self.strain_full_scale, "read_ms": None}
        return {**self.last, "stale": True, "why": why, "state": state}

    async def run(self) -> None:
        """Publish readings at the configured rate while anyone subscribes to ``hand``."""
        last_why: str | None = None
        while True:
            if not self.subscribers():
                await asyncio.sleep(0.2)
                continue
            t0 = time.monotonic()
            r = await self.reading()
            if not r["stale"] or r["why"] != last_why:
                self.publish(r)  # a stale reading once per reason, not at the full rate
            last_why = r["why"]
            took = time.monotonic() - t0
            await asyncio.sleep(max(self.period_s - took, took, 0.005))


class FrameEncoder:
    """The ``frame`` method's images, cached by what they show."""

    def __init__(self) -> None:
        self._cache: collections.OrderedDict[tuple[Any, ...], bytes] = collections.OrderedDict()

    async def encode(self, key: tuple[Any, ...], image: np.ndarray, fmt: str,
                     plan: Plan | None, executing: Configuration | None) -> bytes:
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        data = await asyncio.to_thread(encode_frame, image, fmt, plan, executing)
        self._cache[key] = data
        while len(self._cache) > FRAME_CACHE:
            self._cache.popitem(last=False)
        return data


def encode_frame(image: np.ndarray, fmt: str, plan: Plan | None,
                 executing: Configuration | None) -> bytes:
    """JPEG or PNG bytes of the frame, with the plan drawn when one is given."""
    canvas: np.ndarray = image
    if plan is not None:
        from graspd.draw.plan import draw_plan

        canvas = draw_plan(image, plan, executed=executing)
    params = [int(cv2.IMWRITE_JPEG_QUALITY), 85] if fmt == "jpeg" else []
    ok, data = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", canvas, params)
    if not ok:
        raise GraspdError(f"frame: cannot encode a {canvas.shape} image as {fmt}")
    return bytes(data.tobytes())


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")
