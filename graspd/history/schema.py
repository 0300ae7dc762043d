"""The execution log's schema, version 1 (documented in ``docs/history.md``).

One table ``executions``, one row per execution (a grasp from the daemon, ``graspd demo`` or
``graspd trials``); scalar facts are columns, nested ones (contacts, timings, readings) JSON
text. ``meta`` holds ``schema_version``; a database written by a newer graspd is refused.
"""

from __future__ import annotations

from typing import Any, Final, Literal

SCHEMA_VERSION: Final = 1

Verdict = Literal["held", "dropped", "failed", "aborted"]
VERDICTS: Final[tuple[Verdict, ...]] = ("held", "dropped", "failed", "aborted")

# (column, SQL type, what it holds). JSON columns end in _json.
COLUMNS: Final[tuple[tuple[str, str, str], ...]] = (
    ("time_utc", "TEXT NOT NULL", "when the execution finished, ISO 8601 UTC"),
    ("source", "TEXT NOT NULL", "daemon | demo | trials"),
    ("frame_id", "INTEGER", "camera frame the plan was made on"),
    ("object", "TEXT NOT NULL", "object name (the sample, or 'object N' of the plan)"),
    ("rank", "INTEGER", "the configuration's rank in its plan"),
    ("kind", "TEXT", "pair | triplet (the configuration's source)"),
    ("source_index", "INTEGER", "index of the pair or triplet in the plan"),
    ("thumb", "INTEGER", "which contact of the source the thumb takes"),
    ("spread_deg", "REAL", "planned spread"),
    ("extensions_json", "TEXT", "planned extensions F1, F2, F3 (mm)"),
    ("fl", "REAL", "quality FL"),
    ("fe", "REAL", "quality FE"),
    ("cd", "REAL", "quality CD"),
    ("q", "REAL", "quality Q = FL/N_FL + FE/N_FE + CD/N_CD"),
    ("epsilon", "REAL", "Ferrari-Canny epsilon of the source pair or triplet"),
    ("tolerance_mm", "REAL", "positioning tolerance of the configuration"),
    ("features_json", "TEXT", "the learned model's feature vector, by name"),
    ("planned_contacts_json", "TEXT", "planned contacts F1, F2, F3, table mm"),
    ("actual_contacts_json", "TEXT",
     "actual contacts: [{finger, point_mm, normal, normal_n, tangential_n}] (fake world)"),
    ("mu", "REAL", "finger-object friction coefficient (fake world; NULL on hardware)"),
    ("pose_error_json", "TEXT", "injected error {x_mm, y_mm, theta_deg} (arm + calibration)"),
    ("timings_json", "TEXT", "per-step durations {state: ms}"),
    ("positions_json", "TEXT", "measured finger joint degrees {F1, F2, F3} after lifting"),
    ("strains_json", "TEXT", "measured strains {F1, F2, F3} (raw counts) after lifting"),
    ("verdict", "TEXT NOT NULL", "held | dropped | failed | aborted"),
    ("reason", "TEXT", "why, when not held"),
    ("noise_json", "TEXT", "trials: the noise setting {pose_mm, angle_deg} (standard deviations)"),
    ("seed", "INTEGER", "trial seed (trials), else NULL"),
)
COLUMN_NAMES: Final = tuple(c[0] for c in COLUMNS)

DDL: Final = (
    "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
    "CREATE TABLE IF NOT EXISTS executions (id INTEGER PRIMARY KEY AUTOINCREMENT, "
    + ", ".join(f"{name} {kind}" for name, kind, _ in COLUMNS)
    + ", CHECK (verdict IN ('held', 'dropped', 'failed', 'aborted')))",
    "CREATE INDEX IF NOT EXISTS executions_object ON executions (object)",
    "CREATE INDEX IF NOT EXISTS executions_time ON executions (time_utc)",
)

Row = dict[str, Any]
"""One execution: keys from COLUMN_NAMES (JSON columns as Python values, without _json)."""


def json_key(column: str) -> str:
    """The row key of a column: ``timings_json`` is ``timings`` in a Row."""
    return column[:-5] if column.endswith("_json") else column
