"""``status.counters``: faults by what raised them, hand timeouts, E-stops, actions."""

from __future__ import annotations

from test_executor_grasp import box_configuration, started

from graspd.daemon.executor import State, StepFailed, Target, fault_kind
from graspd.errors import (
    ArmError,
    CommunicationError,
    HandFaultError,
    HandTimeoutError,
    InputError,
)


def test_fault_kinds_follow_the_error_types() -> None:
    assert fault_kind(HandTimeoutError("no reply")) == "hand_timeout"
    assert fault_kind(CommunicationError("unplugged")) == "hand_link"
    assert fault_kind(HandFaultError("ERR 3")) == "hand_fault"
    assert fault_kind(ArmError("refused")) == "arm"
    assert fault_kind(InputError("bad")) == "input"
    assert fault_kind(StepFailed("CLOSING did not finish")) == "deadline"
    assert fault_kind(ValueError("bug")) == "internal"
    try:  # a step deadline met because the hand did not answer is the hand's timeout
        try:
            raise HandTimeoutError("no reply to 'C'")
        except TimeoutError:
            raise StepFailed("CLOSING did not finish within 2 s") from None
    except StepFailed as err:
        assert fault_kind(err) == "hand_timeout"


async def test_counters_count_a_grasp_a_link_fault_a_stop_and_estops() -> None:
    rig = await started()
    ex = rig.ex
    assert ex.status()["counters"] == {"faults": {}, "hand_timeouts": 0, "estops": 0,
                                       "actions": {}}
    ex.execute(Target(box_configuration(), 1, 1))
    await rig.finished()
    assert ex.state is State.HELD
    await ex.stop()  # in HELD: FAULT, counted as a stop
    await ex.reset()
    rig.hand.unplug_in = "close"
    ex.execute(Target(box_configuration(), 1, 2))
    await rig.until(State.FAULT)
    await rig.finished()
    await ex.estop()
    await ex.estop()  # latched already: one entry into ESTOP
    c = ex.status()["counters"]
    assert c["faults"] == {"stop": 1, "hand_link": 1}
    assert c["hand_timeouts"] == 0 and c["estops"] == 1
    assert c["actions"] == {"grasp:held": 1, "grasp:failed": 1}
