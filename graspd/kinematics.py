"""Barrett finger kinematics: encoder counts <-> joint degrees, extension mm <-> inner joint deg.

Two small, pure models that the drivers, the fake hand and the world share:

* :class:`CountScale` converts motor encoder counts to joint degrees per hand model
  (reference section 1.9 and 3.1). The BH8-262 uses 125 counts per inner-joint degree and
  17.5 per spread degree (360 counts per motor revolution, gear ratios 125:1 and 17.5:1); the
  BH8-280 uses CTS counts per revolution, so CTS*125/360 and CTS*17.5/360 counts per degree
  (CTS = 4096 gives ~1422.2 and ~199.1).

* :class:`HandModel` names the two hand models and :data:`MODEL_FACTS` holds what differs
  between them for every layer (encoder counts, strain full scale).

* :class:`LinkModel` is the planar finger seen from the side, in the vertical plane of the
  finger's closing line (DESIGN section 4, reference section 3.3). From the finger's pivot the
  knuckle link (50 mm) runs horizontally along the closing line; the proximal link (70 mm)
  turns down by the inner joint angle t; the distal link (50 mm) is coupled to it and sits at
  ``coupling * t + distal_offset_deg`` relative to the proximal link (outer = inner/3 + 42 deg,
  the DH Phi3 offset). The fingertip contact is the distal link's tip, and the *extension* is
  its horizontal distance from the pivot::

      d(t) = knuckle + proximal*cos(t) + distal*cos(t + coupling*t + offset)

  d falls monotonically from ~157 mm (t = 0, finger flat) until the tip starts to curl back
  (t ~ 137 deg with the defaults); :meth:`LinkModel.inner_deg` inverts d on that range.
  After a breakaway the distal link no longer follows the coupling; the world model then only
  uses the inner joint, so these functions describe the coupled (pre-breakaway) finger.
"""

from __future__ import annotations

import bisect
import enum
import math
from dataclasses import dataclass
from functools import cached_property

SPREAD_MOTOR = 4  # motor number of the spread (1-3 are F1-F3)
FINGER_RATIO = 125.0  # motor revolutions per inner-joint revolution
SPREAD_RATIO = 17.5  # motor revolutions per spread revolution
BH262_COUNTS_PER_REV = 360  # BH8-262 encoder counts per motor revolution [D]
BH280_DEFAULT_CTS = 4096  # BH8-280 CTS default (pyHand)


class HandModel(enum.StrEnum):
    """The Barrett Hand models graspd drives (``hand.model`` in the config)."""

    BH8_262 = "bh8-262"  # RS-232, supervisory ASCII and RealTime
    BH8_280 = "bh8-280"  # CAN, Puck 2

    @property
    def facts(self) -> ModelFacts:
        return MODEL_FACTS[self]

    @classmethod
    def _missing_(cls, value: object) -> HandModel:
        raise ValueError(f"unknown hand model {value!r}")


@dataclass(frozen=True)
class ModelFacts:
    """What differs between the hand models, for the drivers, the fake and the config."""

    counts_per_rev: int  # encoder counts per motor revolution (280: the CTS default)
    strain_full_scale: int  # SG full scale: 8-bit on the 262, 12-bit on the 280 (ref. 1.7, 2.5)


MODEL_FACTS = {
    HandModel.BH8_262: ModelFacts(counts_per_rev=BH262_COUNTS_PER_REV, strain_full_scale=255),
    HandModel.BH8_280: ModelFacts(counts_per_rev=BH280_DEFAULT_CTS, strain_full_scale=4095),
}


@dataclass(frozen=True)
class CountScale:
    """Encoder counts per joint degree for the fingers and the spread of one hand model."""

    finger_counts_per_deg: float
    spread_counts_per_deg: float

    @classmethod
    def bh262(cls) -> CountScale:
        """125 counts/deg fingers, 17.5 counts/deg spread (reference section 1.9)."""
        return cls.from_counts_per_rev(BH262_COUNTS_PER_REV)

    @classmethod
    def bh280(cls, cts: int = BH280_DEFAULT_CTS) -> CountScale:
        """CTS*125/360 counts/deg fingers, CTS*17.5/360 spread (reference section 3.1)."""
        return cls.from_counts_per_rev(cts)

    @classmethod
    def for_model(cls, model: HandModel, cts: int | None = None) -> CountScale:
        """The scale of ``model`` (a BH8-280 with ``cts`` counts per revolution if given)."""
        facts = HandModel(model).facts
        return cls.from_counts_per_rev(cts if cts is not None else facts.counts_per_rev)

    @classmethod
    def from_counts_per_rev(cls, counts_per_rev: float) -> CountScale:
        return cls(counts_per_rev * FINGER_RATIO / 360.0, counts_per_rev * SPREAD_RATIO / 360.0)

    def per_deg(self, motor: int) -> float:
        """Counts per degree of ``motor`` (1-3 fingers, 4 spread)."""
        return self.spread_counts_per_deg if motor == SPREAD_MOTOR else self.finger_counts_per_deg

    def to_counts(self, motor: int, deg: float) -> int:
        """Joint degrees to the nearest whole encoder count."""
        return round(deg * self.per_deg(motor))

    def to_deg(self, motor: int, counts: float) -> float:
        """Encoder counts to joint degrees."""
        return counts / self.per_deg(motor)


@dataclass(frozen=True)
class LinkModel:
    """One finger's side view: link lengths (mm), distal coupling and offset (see module doc)."""

    knuckle_mm: float = 50.0
    proximal_mm: float = 70.0
    distal_mm: float = 50.0
    coupling: float = 1.0 / 3.0  # distal angle per inner-joint angle (before breakaway)
    distal_offset_deg: float = 42.0  # DH Phi3
    inner_max_deg: float = 140.0  # inner-joint range used by the model (OpenRAVE / pyHand)

    def __post_init__(self) -> None:
        if min(self.knuckle_mm, self.proximal_mm, self.distal_mm) <= 0:
            raise ValueError("link lengths must be positive")
        if not 0 < self.inner_max_deg <= 180:
            raise ValueError("inner_max_deg must be in (0, 180]")

    def extension_mm(self, inner_deg: float) -> float:
        """Horizontal pivot-to-fingertip distance at inner joint angle ``inner_deg``."""
        t = math.radians(inner_deg)
        outer = t * (1.0 + self.coupling) + math.radians(self.distal_offset_deg)
        return self.knuckle_mm + self.proximal_mm * math.cos(t) + self.distal_mm * math.cos(outer)

    def _slope(self, inner_deg: float) -> float:
        t = math.radians(inner_deg)
        k = 1.0 + self.coupling
        outer = t * k + math.radians(self.distal_offset_deg)
        return -self.proximal_mm * math.sin(t) - self.distal_mm * k * math.sin(outer)

    @cached_property
    def monotone_max_deg(self) -> float:
        """Largest inner angle up to which the extension keeps falling (the invertible range)."""
        if self._slope(self.inner_max_deg) < 0:
            return self.inner_max_deg
        lo, hi = 0.0, self.inner_max_deg
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self._slope(mid) < 0:
                lo = mid
            else:
                hi = mid
        return lo

    @cached_property
    def max_extension_mm(self) -> float:
        """Extension of the open (flat) finger."""
        return self.extension_mm(0.0)

    @cached_property
    def min_extension_mm(self) -> float:
        """Smallest extension on the invertible range."""
        return self.extension_mm(self.monotone_max_deg)

    @cached_property
    def _table(self) -> tuple[list[float], list[float], list[float]]:
        """Extension at every whole degree of the invertible range (falling), and its
        negation (rising, for bisection)."""
        degs = [float(d) for d in range(int(self.monotone_max_deg) + 1)] + [self.monotone_max_deg]
        exts = [self.extension_mm(d) for d in degs]
        return degs, exts, [-e for e in exts]

    def inner_deg(self, extension_mm: float) -> float:
        """Inner joint angle whose fingertip is at ``extension_mm`` (to ~1e-9 deg).

        A 1-degree table brackets the answer, then safeguarded Newton steps refine it.
        Raises ValueError outside [min_extension_mm, max_extension_mm].
        """
        hi_ext, lo_ext = self.max_extension_mm, self.min_extension_mm
        if not lo_ext - 1e-9 <= extension_mm <= hi_ext + 1e-9:
            raise ValueError(
                f"extension {extension_mm:.1f} mm outside the finger's reach "
                f"{lo_ext:.1f}..{hi_ext:.1f} mm")
        degs, exts, rising = self._table
        # The last whole degree still beyond extension_mm (the table falls; at most len - 2).
        i = min(len(exts) - 2, bisect.bisect_left(rising, -extension_mm, 1) - 1)
        lo, hi = degs[i], degs[i + 1]
        e_lo, e_hi = exts[i], exts[i + 1]
        t = lo if e_lo == e_hi else lo + (hi - lo) * (e_lo - extension_mm) / (e_lo - e_hi)
        for _ in range(50):
            err = self.extension_mm(t) - extension_mm
            if abs(err) < 1e-12:
                break
            if err > 0:
                lo = t
            else:
                hi = t
            slope = self._slope(t) * math.pi / 180.0  # mm per degree
            step = t - err / slope if slope < 0 else 0.5 * (lo + hi)
            t = step if lo < step < hi else 0.5 * (lo + hi)
        return max(0.0, min(self.monotone_max_deg, t))
