"""Ranking of hand configurations: by Q, lower first, among the feasible and reachable ones."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from graspd.plan import Configuration

SortKey = tuple[float, float, int, str, int, int]


def usable_key(q: float, tolerance_mm: float, obj: int, source: str, index: int, thumb: int
               ) -> SortKey:
    """Where a usable configuration ranks: ties in Q go to the larger positioning tolerance,
    then to source order, so the ranking is deterministic."""
    return (q, -tolerance_mm, obj, source, index, thumb)


def discarded_key(feasible: bool, q: float, obj: int, source: str, index: int, thumb: int
                  ) -> SortKey:
    """Where a discarded configuration is listed: feasible (unreachable) ones first, by Q."""
    return (float(not feasible), q, obj, source, index, thumb)


def rank(configurations: Sequence[Configuration]) -> list[Configuration]:
    """Usable configurations sorted best first with ranks 1..n, then the discarded (rank 0)."""
    usable = [c for c in configurations if c.feasible and c.reachable]
    discarded = [c for c in configurations if not (c.feasible and c.reachable)]
    usable.sort(key=lambda c: usable_key(c.Q, c.tolerance_mm, c.object, c.source, c.index,
                                         c.thumb))
    discarded.sort(key=lambda c: discarded_key(c.feasible, c.Q, c.object, c.source, c.index,
                                               c.thumb))
    return ([dataclasses.replace(c, rank=i + 1) for i, c in enumerate(usable)]
            + [dataclasses.replace(c, rank=0) for c in discarded])
