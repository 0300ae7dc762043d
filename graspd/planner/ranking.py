"""Ranking of hand configurations: by Q, lower first, among the feasible and reachable ones."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from graspd.plan import Configuration


def ranked_order(usable: Sequence[bool], feasible: Sequence[bool], q: Sequence[float],
                 tolerance_mm: Sequence[float], obj: Sequence[int], source: Sequence[str],
                 index: Sequence[int], thumb: Sequence[int]) -> list[int]:
    """Positions of configurations (given as columns) best first: the usable ones by Q, ties
    to the larger positioning tolerance, then to source order, so the ranking is
    deterministic; then the discarded ones, feasible (unreachable) ones first, by Q. Equal
    keys keep their input order."""
    neg_tol = [-t for t in tolerance_mm]
    by_q = zip(q, neg_tol, obj, source, index, thumb, strict=True)
    if all(usable):  # the usual case: one group, its keys without the group's flag
        keys: list[tuple[float | int | str, ...]] = list(by_q)
    else:
        discarded = zip([float(not f) for f in feasible], q, obj, source, index, thumb,
                        strict=True)
        keys = [(0, *u) if ok else (1, *d)
                for ok, u, d in zip(usable, by_q, discarded, strict=True)]
    return sorted(range(len(keys)), key=keys.__getitem__)


def rank(configurations: Sequence[Configuration]) -> list[Configuration]:
    """Usable configurations sorted best first with ranks 1..n, then the discarded (rank 0)."""
    cs = list(configurations)
    usable = [c.feasible and c.reachable for c in cs]
    order = ranked_order(usable, [c.feasible for c in cs], [c.Q for c in cs],
                         [c.tolerance_mm for c in cs], [c.object for c in cs],
                         [c.source for c in cs], [c.index for c in cs], [c.thumb for c in cs])
    n = sum(usable)
    return [dataclasses.replace(cs[i], rank=r + 1 if r < n else 0) for r, i in enumerate(order)]
