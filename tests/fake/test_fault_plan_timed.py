"""Fault plans aimed by time (``KIND@Ts``): the first exchange at or after T gets the fault."""

from __future__ import annotations

import can
import pytest

from graspd.errors import InputError
from graspd.fake.bh280 import FakePucks
from graspd.fake.faults import FaultPlan, TimedFault
from graspd.fake.hand_sim import HandSim


def test_timed_items_parse_next_to_exchange_items() -> None:
    plan = FaultPlan.parse("drop@2.5s, delay_ms=300@1s, overtemp@4s, drop@7")
    assert plan.timed == (TimedFault("drop", 2.5), TimedFault("delay_ms", 1.0, 0.3),
                          TimedFault("overtemp", 4.0))
    assert plan.drop == frozenset({7})


def test_a_timed_fault_hits_exactly_the_first_exchange_at_or_after_its_time() -> None:
    plan = FaultPlan.parse("drop@2.5s")
    times = [0.0, 1.0, 2.4, 2.5, 2.6, 9.0]
    hits = []
    previous = float("-inf")
    for n, t in enumerate(times, start=1):
        if plan.at(n, t, previous).drop:
            hits.append(t)
        previous = t
    assert hits == [2.5]


def test_a_timed_delay_carries_its_length() -> None:
    plan = FaultPlan.parse("delay_ms=250@1s")
    assert plan.at(1, 0.5).delay_s == 0.0
    assert plan.at(2, 1.2, 0.5).delay_s == 0.25
    assert plan.at(3, 1.3, 1.2).delay_s == 0.0


@pytest.mark.parametrize("spec", ["drop=1@2s", "delay_ms@2s", "drop@-1s", "drop@xs",
                                  "nowake=11@2s"])
def test_bad_timed_items_are_one_line_errors(spec: str) -> None:
    with pytest.raises(InputError, match="fault spec"):
        FaultPlan.parse(spec)


def test_a_timed_fault_reads_the_clock_and_leaves_the_hand_where_it_was(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # Reading the time must not integrate the sim: at a sped-up clock, one more advance per
    # exchange let simulated time run on between frames sent back to back (a close's last
    # finger started ~0.1 s late and the others pushed the object into it).
    now = [0.0]
    sim = HandSim("bh8-280", clock=lambda: now[0])
    advances: list[float] = []
    advance = sim._advance
    monkeypatch.setattr(sim, "_advance", lambda: (advances.append(now[0]), advance())[1])
    host = can.Bus(interface="virtual", channel="timed-fault-clock")
    fake_bus = can.Bus(interface="virtual", channel="timed-fault-clock")
    try:
        fake = FakePucks(fake_bus, sim, FaultPlan.parse("drop@1s"))
        replies = []
        for t_s in (0.5, 2.0):  # GET STAT: the puck's own state, nothing of the sim's
            now[0] = t_s
            fake.handle(11, bytes([5]))
            replies.append(host.recv(timeout=0.2))
        assert replies[0] is not None and replies[1] is None  # the drop hit at 2 s, not 0.5 s
        assert advances == []
    finally:
        fake_bus.shutdown()
        host.shutdown()
