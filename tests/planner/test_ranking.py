"""ranked_order and rank against the ranking rule written out as explicit sort keys."""

from __future__ import annotations

import random
from typing import Any

from graspd.plan import Configuration, Source
from graspd.planner.ranking import rank, ranked_order

Columns = dict[str, list[Any]]


def _columns(rng: random.Random, n: int, all_usable: bool) -> Columns:
    """Random columns with many ties (few distinct Q, tolerances, sources)."""
    feasible = [True if all_usable else rng.random() < 0.6 for _ in range(n)]
    return {
        "usable": [f and (all_usable or rng.random() < 0.7) for f in feasible],
        "feasible": feasible, "q": [rng.choice([0.5, 1.0, 1.5]) for _ in range(n)],
        "tolerance_mm": [rng.choice([0.0, 2.0]) for _ in range(n)],
        "obj": [rng.randrange(2) for _ in range(n)],
        "source": [rng.choice([Source.PAIR, Source.TRIPLET]) for _ in range(n)],
        "index": [rng.randrange(3) for _ in range(n)],
        "thumb": [rng.randrange(2) for _ in range(n)]}


def _expected(c: Columns) -> list[int]:
    """Usable first, by (Q, -tolerance, object, source, index, thumb); then the discarded,
    feasible ones first, by (Q, object, source, index, thumb); ties in input order."""
    def key(i: int) -> tuple[object, ...]:
        tail = (c["obj"][i], str(c["source"][i]), c["index"][i], c["thumb"][i])
        if c["usable"][i]:
            return (0, c["q"][i], -c["tolerance_mm"][i], *tail)
        return (1, not c["feasible"][i], c["q"][i], *tail)
    return sorted(range(len(c["q"])), key=key)


def test_ranked_order_follows_the_rule() -> None:
    rng = random.Random(7)
    mixed = 0
    for trial in range(300):
        c = _columns(rng, rng.randrange(0, 30), all_usable=trial % 2 == 0)
        assert ranked_order(**c) == _expected(c)
        mixed += not all(c["usable"]) and any(c["usable"])
    assert mixed > 50  # both groups together, not only one kind


def test_rank_numbers_the_usable_ones() -> None:
    rng = random.Random(3)
    c = _columns(rng, 40, all_usable=False)
    base = dict(spread_deg=0.0, extensions_mm=(1.0, 1.0, 1.0), wrist_x_mm=0.0, wrist_y_mm=0.0,
                theta_deg=0.0, contacts_mm=None, focus_mm=None, FL=0.0, FE=0.0, CD=0.0)
    confs = [Configuration(object=c["obj"][i], source=c["source"][i], index=c["index"][i],
                           thumb=c["thumb"][i], Q=c["q"][i], feasible=c["feasible"][i],
                           reachable=c["usable"][i] or not c["feasible"][i],
                           tolerance_mm=c["tolerance_mm"][i], **base)  # type: ignore[arg-type]
             for i in range(40)]
    c["usable"] = [x.feasible and x.reachable for x in confs]
    ranked = rank(confs)
    assert [(r.object, r.source, r.index, r.thumb, r.Q) for r in ranked] == [
        (confs[i].object, confs[i].source, confs[i].index, confs[i].thumb, confs[i].Q)
        for i in _expected(c)]
    n = sum(c["usable"])
    assert 0 < n < 40
    assert [r.rank for r in ranked] == list(range(1, n + 1)) + [0] * (40 - n)
