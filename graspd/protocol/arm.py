"""The arm protocol's vocabulary (``docs/arm-protocol.md``): version, pose, errors, interface.

Shared by both ends: :class:`~graspd.drivers.arm.ExternalArm` (the host's client), the fake
arm and the reference controller (:mod:`graspd.fake.arm`, :mod:`graspd.fake.arm_controller`).
Pure: no I/O.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import Any

from graspd.errors import ArmError, ArmTimeoutError

__all__ = ["ARM_PROTOCOL_VERSION", "Arm", "ArmError", "ArmTimeoutError", "Pose", "angle_diff_deg"]

ARM_PROTOCOL_VERSION = 1


@dataclass(frozen=True)
class Pose:
    """Palm pose in the table frame: centre (mm), wrist angle (deg), height above the table."""

    x_mm: float
    y_mm: float
    z_mm: float
    theta_deg: float = 0.0

    def to_json(self) -> dict[str, float]:
        return {"x_mm": self.x_mm, "y_mm": self.y_mm, "z_mm": self.z_mm,
                "theta_deg": self.theta_deg}

    @classmethod
    def from_json(cls, obj: Any) -> Pose:
        """Parse ``{"x_mm", "y_mm", "z_mm", "theta_deg"}``; ArmError naming what is wrong."""
        if not isinstance(obj, dict):
            raise ArmError(f"arm: pose must be an object, not {obj!r}")
        values = []
        for key in ("x_mm", "y_mm", "z_mm", "theta_deg"):
            v = obj.get(key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ArmError(f"arm: pose.{key} must be a finite number, not {v!r}")
            values.append(float(v))
        return cls(*values)

    def with_(self, **changes: float) -> Pose:
        d = self.to_json()
        d.update(changes)
        return Pose(d["x_mm"], d["y_mm"], d["z_mm"], d["theta_deg"])


def angle_diff_deg(a: float, b: float) -> float:
    """b - a wrapped to [-180, 180)."""
    return (b - a + 180.0) % 360.0 - 180.0


class Arm(abc.ABC):
    """What the executor needs of an arm."""

    @abc.abstractmethod
    async def connect(self) -> None:
        """Reach the arm (no motion)."""

    @abc.abstractmethod
    async def close(self) -> None:
        """Stop any motion and let go of the link."""

    @abc.abstractmethod
    async def move_to(self, pose: Pose, deadline_s: float) -> None:
        """Move the palm to ``pose``; return when there; ArmTimeoutError past ``deadline_s``."""

    @abc.abstractmethod
    async def stop(self) -> None:
        """Halt at once; the move in progress fails. Safe to call at any time."""

    @abc.abstractmethod
    async def pose(self) -> Pose:
        """Where the palm is now."""
