"""Clocks for the simulated hand: any monotonic seconds function works (``time.monotonic``
for real time); these two give tests simulated time."""

from __future__ import annotations

import threading
import time


class ManualClock:
    """A clock that only moves when told to (deterministic unit tests)."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._now = start_s
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            return self._now

    def advance(self, dt_s: float) -> None:
        with self._lock:
            self._now += dt_s


class ScaledClock:
    """Simulated time running ``speed`` times faster than ``time.monotonic``."""

    def __init__(self, speed: float = 1.0) -> None:
        if speed <= 0:
            raise ValueError("clock speed must be positive")
        self.speed = speed
        self._t0 = time.monotonic()

    def __call__(self) -> float:
        return (time.monotonic() - self._t0) * self.speed
