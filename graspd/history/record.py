"""One execution as a log row, from plain data (the daemon, the demo and trials all use it).

Takes the action's JSON (``Action.to_json()``: steps with durations and details), the plan and
the configuration that was executed, and what only the fake world knows (actual contacts,
``mu``, the injected error); returns a :data:`~graspd.history.schema.Row`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from graspd.history.schema import VERDICTS, Row
from graspd.plan import Configuration, Plan
from graspd.planner.learned import features


def execution_row(source: str, plan: Plan, c: Configuration, action: Mapping[str, Any], *,
                  object_name: str | None = None, frame_id: int | None = None,
                  actual_contacts: Sequence[Mapping[str, Any]] | None = None,
                  mu: float | None = None, pose_error: Mapping[str, float] | None = None,
                  noise: Mapping[str, float] | None = None, seed: int | None = None) -> Row:
    """The row of one grasp action (see docs/history.md for the columns)."""
    eps = plan.source_epsilon(c)
    verdict = str(action.get("verdict") or "aborted")
    if verdict not in VERDICTS:
        verdict = "aborted"
    steps = action.get("steps", [])
    timings = {s["state"]: s["duration_ms"] for s in steps if s.get("duration_ms") is not None}
    lifting = next((s["detail"] for s in steps if s["state"] == "LIFTING"), None)
    holding: Mapping[str, Any] = next((s["detail"] for s in steps if s["state"] == "HOLDING"),
                                      {})
    readings = lifting if lifting and "strain" in lifting else holding
    return {
        "source": source, "frame_id": frame_id if frame_id is not None else action.get(
            "frame_id"),
        "object": object_name or f"object {c.object}", "rank": c.rank, "kind": c.source,
        "source_index": c.index, "thumb": c.thumb, "spread_deg": round(c.spread_deg, 4),
        "extensions": [round(float(d), 4) for d in c.extensions_mm],
        "fl": c.FL, "fe": c.FE, "cd": c.CD, "q": c.Q, "epsilon": eps,
        "tolerance_mm": c.tolerance_mm, "features": features(c, eps),
        "planned_contacts": [[round(float(x), 3), round(float(y), 3)] for x, y in c.contacts_mm],
        "actual_contacts": list(actual_contacts) if actual_contacts is not None else None,
        "mu": mu, "pose_error": dict(pose_error) if pose_error is not None else None,
        "timings": timings, "positions": readings.get("position_deg"),
        "strains": readings.get("strain"), "verdict": verdict,
        "reason": action.get("reason"), "noise": dict(noise) if noise is not None else None,
        "seed": seed,
    }


def contact_json(contacts: Sequence[Any]) -> list[dict[str, Any]]:
    """The fake world's ContactForce records as JSON (finger, point, inward normal, forces)."""
    return [{"finger": c.finger, "object": c.object_index,
             "point_mm": [round(c.point_mm[0], 3), round(c.point_mm[1], 3)],
             "normal": [round(c.normal[0], 5), round(c.normal[1], 5)],
             "normal_n": round(c.normal_n, 4), "tangential_n": round(c.tangential_n, 4)}
            for c in contacts]
