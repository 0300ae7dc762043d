"""Ranking of hand configurations: by Q, lower first, among the feasible and reachable ones."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from graspd.plan import Configuration


def rank(configurations: Sequence[Configuration]) -> list[Configuration]:
    """Usable configurations sorted best first with ranks 1..n, then the discarded (rank 0).

    Ties in Q go to the larger positioning tolerance, then to source order, so the ranking is
    deterministic.
    """
    usable = [c for c in configurations if c.feasible and c.reachable]
    discarded = [c for c in configurations if not (c.feasible and c.reachable)]
    usable.sort(key=lambda c: (c.Q, -c.tolerance_mm, c.object, c.source, c.index, c.thumb))
    discarded.sort(key=lambda c: (not c.feasible, c.Q, c.object, c.source, c.index, c.thumb))
    return ([dataclasses.replace(c, rank=i + 1) for i, c in enumerate(usable)]
            + [dataclasses.replace(c, rank=0) for c in discarded])
