"""Fault-plan spec parsing."""

import pytest

from graspd.errors import InputError
from graspd.fake.faults import ExchangeFaults, FaultPlan


def test_full_spec_parses() -> None:
    plan = FaultPlan.parse("drop@2, delay_ms=300@3 garbage@4,unplug=5,busoff@6,errorframe@7,"
                           "nowake=13,stall=2@40deg,overtemp@9,drop=8")
    assert plan.drop == {2, 8}
    assert plan.delay_s == {3: 0.3}
    assert plan.garbage == {4} and plan.unplug == 5 and plan.busoff == 6
    assert plan.errorframe == {7} and plan.nowake == {13} and plan.overtemp == 9
    assert plan.stall_deg == {2: 40.0}
    assert plan.at(2) == ExchangeFaults(drop=True)
    assert plan.at(3) == ExchangeFaults(delay_s=0.3)
    assert plan.at(5).unplug and plan.at(9).overtemp
    assert not plan.at(1).any


def test_empty_plan() -> None:
    for spec in (None, "", "   "):
        plan = FaultPlan.parse(spec)
        assert not plan and not plan.at(1).any


@pytest.mark.parametrize("spec", [
    "drop", "drop@0", "drop@x", "drop=1@2", "explode@1", "delay_ms=5", "delay_ms=-1@2",
    "nowake=3", "stall=5@10", "stall=1@200deg", "stall=1", "unplug@1,unplug@2", "delay_ms=nan@1",
])
def test_bad_specs_are_one_line_input_errors(spec: str) -> None:
    with pytest.raises(InputError) as info:
        FaultPlan.parse(spec)
    assert "\n" not in str(info.value) and str(info.value).startswith("fault spec")
