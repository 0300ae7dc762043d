"""The one mapping from exceptions to socket error codes (docs/socket-protocol.md's table)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, cast

import pytest

from graspd.config import Config
from graspd.daemon.executor import State
from graspd.daemon.methods import SocketMethods
from graspd.daemon.service import Service
from graspd.errors import (
    ArmTimeoutError,
    CameraError,
    CommunicationError,
    GraspdError,
    HandFaultError,
    HandTimeoutError,
    InputError,
    Refusal,
    Refused,
)
from graspd.rpc.jsonrpc import Code


def methods_in(state: State) -> SocketMethods:
    svc: Any = SimpleNamespace(cfg=Config(), executor=SimpleNamespace(state=state))
    return SocketMethods(cast(Service, svc))


@pytest.mark.parametrize(("err", "code", "message"), [
    (Refused(Refusal.ESTOP, "E-stop latched"), Code.ESTOP_LATCHED, "E-stop latched"),
    (Refused(Refusal.BUSY, "busy: CLOSING"), Code.BUSY, "busy: CLOSING"),
    (Refused(Refusal.TARGET, "not reachable"), Code.NO_PLAN, "not reachable"),
    (Refused(Refusal.STATE, "cannot open"), Code.INVALID_STATE, "cannot open"),
    (CameraError("no new frame"), Code.CAMERA_FAULT, "camera fault: no new frame"),
    (HandFaultError("ERR 16"), Code.HAND_FAULT, "ERR 16"),
    (CommunicationError("port closed"), Code.HAND_FAULT, "port closed"),
    (HandTimeoutError("no answer to HI"), Code.TIMEOUT, "no answer to HI"),
    (InputError("bad value"), Code.INVALID_PARAMS, "bad value"),
    (GraspdError("planning failed: x"), Code.INTERNAL_ERROR, "planning failed: x"),
])
def test_each_error_has_its_documented_code(err: Exception, code: Code, message: str) -> None:
    reply = methods_in(State.IDLE).error_reply(err)
    assert reply is not None and (reply.code, reply.message) == (code, message)


def test_a_state_refusal_in_fault_is_a_hand_fault() -> None:
    reply = methods_in(State.FAULT).error_reply(Refused(Refusal.STATE, "reset first"))
    assert reply is not None and reply.code == Code.HAND_FAULT


@pytest.mark.parametrize("err", [TimeoutError(), HandTimeoutError(""),
                                 ArmTimeoutError("arm"), KeyError("bug")])
def test_timeouts_and_bugs_are_left_to_the_server(err: Exception) -> None:
    assert methods_in(State.IDLE).error_reply(err) is None
