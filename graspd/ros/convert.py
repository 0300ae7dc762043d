"""Pure conversions from what the daemon sends to what the ROS messages carry (no rclpy here).

The bridge's node (:mod:`graspd.ros.node`) copies these plain values into messages, so the
units and the joint mapping are tested without ROS installed.

Joints follow Robotnik's ``bhand_node`` (github.com/RobotnikAutomation/barrett_hand,
``bhand_controller/config/bhand.yaml`` and ``bhand_node.py``): per finger the inner joint
(``bh_jX2``) and the fingertip (``bh_jX3``, coupled to the inner one), and both spread joints
(``bh_j11``, ``bh_j21``) at the spread angle. The daemon reads only the inner joints, so a tip
is ``coupling`` x its inner joint (``[hand.links] coupling``, the URDF's mimic ratio); the
fixed 42 deg offset of the distal link is in the URDF's link transform, not in the joint.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspd.calibration import Calibration

# Order of ``ros.joint_names``: which daemon joint each name shows, and whether it is a tip.
JOINT_SOURCES = (("F1", False), ("F1", True), ("F2", False), ("F2", True), ("F3", False),
                 ("F3", True), ("SPREAD", False), ("SPREAD", False))
FINGERS = ("F1", "F2", "F3")

# diagnostic_msgs/DiagnosticStatus levels.
OK, WARN, ERROR, STALE = 0, 1, 2, 3
ERROR_STATES = frozenset({"FAULT", "ESTOP", "DISCONNECTED"})
WARN_STATES = frozenset({"INITIALIZING"})


def effort_from_strain(strain: float, full_scale: float, poly: Sequence[float]) -> float:
    """``poly`` (highest power first) at the strain as a fraction of the gauge's full scale."""
    x = float(strain) / float(full_scale)
    out = 0.0
    for c in poly:  # Horner
        out = out * x + float(c)
    return out


@dataclass(frozen=True)
class JointValues:
    """A sensor_msgs/JointState's content: stamp (wall-clock s), names, radians, efforts."""

    stamp_s: float
    names: list[str]
    positions_rad: list[float]
    efforts: list[float]


def joint_values(reading: Mapping[str, Any], names: Sequence[str], coupling: float,
                 effort_poly: Sequence[float]) -> JointValues | None:
    """A ``hand.state`` reading as joint values; None for a stale one (nothing new was read)."""
    if reading.get("stale"):
        return None
    deg = reading["positions_deg"]
    strain = reading.get("strain") or {}
    full_scale = reading.get("strain_full_scale") or 1
    positions, efforts = [], []
    for joint, tip in JOINT_SOURCES:
        rad = math.radians(float(deg[joint]))
        positions.append(coupling * rad if tip else rad)
        efforts.append(effort_from_strain(strain[joint], full_scale, effort_poly)
                       if joint in strain else 0.0)
    return JointValues(float(reading["time"]), list(names), positions, efforts)


def stamp(t_s: float) -> tuple[int, int]:
    """Wall-clock seconds as builtin_interfaces/Time (sec, nanosec)."""
    sec = math.floor(t_s)
    ns = round((t_s - sec) * 1e9)  # the fraction alone: t_s * 1e9 would lose nanoseconds
    return (sec + 1, 0) if ns >= 1_000_000_000 else (sec, ns)


@dataclass(frozen=True)
class DiagStatus:
    """A diagnostic_msgs/DiagnosticStatus's content."""

    level: int
    name: str
    message: str
    hardware_id: str = ""
    values: list[tuple[str, str]] = field(default_factory=list)


def _text(v: Any) -> str:
    return "" if v is None else v if isinstance(v, str) else json.dumps(v)


def diagnostics(status: Mapping[str, Any] | None, reading: Mapping[str, Any] | None,
                link_error: str | None) -> list[DiagStatus]:
    """The bridge's diagnostics: the daemon link, and (while linked) executor, hand, camera."""
    if link_error is not None or status is None:
        why = link_error or "no status yet"
        return [DiagStatus(ERROR, "graspd: daemon link", f"{why}; retrying")]
    out = [DiagStatus(OK, "graspd: daemon link", "connected",
                      values=[("version", _text(status.get("version"))),
                              ("uptime_s", _text(status.get("uptime_s"))),
                              ("clients", _text(status.get("clients")))])]
    state = str(status.get("state"))
    level = ERROR if state in ERROR_STATES else WARN if state in WARN_STATES else OK
    reason = status.get("reason")
    out.append(DiagStatus(level, "graspd: executor", state + (f": {reason}" if reason else ""),
                          values=[("state", state), ("reason", _text(reason)),
                                  ("estop", _text(status.get("estop")))]))
    hand = str(status.get("hand"))
    values = [("model", hand), ("fake", _text(status.get("fake")))]
    hand_level, hand_msg = level, state
    if reading is not None:
        for where, t in (reading.get("temperature_c") or {}).items():
            values.append((f"temperature_c.{where}", _text(t)))
        if reading.get("why"):
            values.append(("reading", _text(reading["why"])))
        hand_msg = "reading stale" if reading.get("stale") else "reading fresh"
    out.append(DiagStatus(hand_level, "graspd: hand", hand_msg, hardware_id=hand,
                          values=values))
    camera = status.get("camera") or {}
    fault = camera.get("fault")
    out.append(DiagStatus(ERROR if fault else OK, "graspd: camera", fault or "delivering",
                          values=[("source", _text(camera.get("source"))),
                                  ("frames", _text(camera.get("frames"))),
                                  ("age_s", _text(camera.get("age_s")))]))
    return out


@dataclass(frozen=True)
class MarkerSpec:
    """A visualization_msgs/Marker's content; points in metres in the plan frame."""

    ns: str
    id: int
    kind: str  # "line_strip", "line_list", "sphere_list" or "arrow"
    points: list[tuple[float, float, float]]
    rgba: tuple[float, float, float, float]
    scale: tuple[float, float, float]


def _metres(cal: Calibration, pts_px: Any) -> list[tuple[float, float, float]]:
    mm = cal.px_to_mm(np.asarray(pts_px, dtype=float).reshape(-1, 2))
    return [(float(x) / 1000.0, float(y) / 1000.0, 0.0) for x, y in mm]


def chosen_configuration(plan: Mapping[str, Any], rank: int | None) -> dict[str, Any] | None:
    """The configuration of ``rank``, else the best feasible and reachable one (the daemon's
    choice for ``execute`` without a rank)."""
    configs = plan.get("configurations") or []
    if rank is not None:
        return next((c for c in configs if c["rank"] == rank), None)
    ok = [c for c in configs if c.get("feasible") and c.get("reachable")]
    return min(ok, key=lambda c: c["rank"]) if ok else None


def plan_markers(plan: Mapping[str, Any], cal: Calibration,
                 rank: int | None = None) -> list[MarkerSpec]:
    """Outlines, grasp regions, and the chosen configuration's contacts and wrist."""
    out: list[MarkerSpec] = []
    for o in plan.get("objects") or []:
        for c in o["contours"]:
            pts = _metres(cal, c["points_px"])
            out.append(MarkerSpec("outlines", len(out), "line_strip", [*pts, pts[0]],
                                  (0.6, 0.6, 0.6, 1.0), (0.001, 0.0, 0.0)))
        segments = [p for r in o["regions"] for p in _metres(cal, [r["start_px"], r["end_px"]])]
        if segments:
            out.append(MarkerSpec("regions", len(out), "line_list", segments,
                                  (0.1, 0.5, 1.0, 1.0), (0.002, 0.0, 0.0)))
    c = chosen_configuration(plan, rank)
    if c is not None:
        out.append(MarkerSpec("contacts", len(out), "sphere_list",
                              _metres(cal, c["contacts_px"]), (1.0, 0.2, 0.1, 1.0),
                              (0.006, 0.006, 0.006)))
        w = c["wrist"]
        x, y, th = w["x_mm"] / 1000.0, w["y_mm"] / 1000.0, math.radians(w["theta_deg"])
        out.append(MarkerSpec("wrist", len(out), "arrow",
                              [(x, y, 0.0), (x + 0.03 * math.cos(th), y + 0.03 * math.sin(th),
                                             0.0)],
                              (0.1, 0.8, 0.2, 1.0), (0.004, 0.008, 0.01)))
    return out


def gripper_method(position_m: float) -> str:
    """The daemon method for a GripperCommand goal: a gap above 0 opens, 0 grasps (the best
    plan; the hand closes until contact, so no target gap applies)."""
    return "open" if position_m > 0.0 else "execute"


def gripper_outcome(verdict: str | None) -> tuple[bool, bool]:
    """(reached_goal, stalled) of a GripperCommand result from the action's verdict: held or
    released reached the goal; held also means the fingers stalled on the object."""
    return verdict in ("held", "released"), verdict == "held"
