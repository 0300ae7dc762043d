"""Value checks shared by the config loader and the control socket's parameters.

Both read numbers from JSON-like documents (TOML, JSON-RPC params), where ``true`` is not a
number, and both bound them by an inclusive ``lo``..``hi``: the rules live here once, and each
caller words its own message (config keys and socket parameters are named differently).
"""

from __future__ import annotations

import enum
from typing import Any


class Bound(enum.StrEnum):
    """Which side of its range a number is on."""

    BELOW = "below"
    ABOVE = "above"


def is_number(value: Any) -> bool:
    """An int or a float, not a bool (JSON and TOML keep them apart; Python does not)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def out_of_range(value: Any, lo: float | None, hi: float | None) -> Bound | None:
    """Where a number falls outside ``lo``..``hi`` (inclusive, None: unbounded); None if
    inside or not a number."""
    if not is_number(value):
        return None
    if lo is not None and value < lo:
        return Bound.BELOW
    if hi is not None and value > hi:
        return Bound.ABOVE
    return None
