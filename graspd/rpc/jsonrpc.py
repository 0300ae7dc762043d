"""JSON-RPC 2.0 over JSON lines, sans-IO: parse one request line, build replies and notifications.

The socket server and the client (``graspctl``, tests) both use this module, so the wire format
lives in one place. ``docs/socket-protocol.md`` documents it; the codes below are that table.
"""

from __future__ import annotations

import enum
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, NotRequired, TypedDict

from graspd.checks import out_of_range

PROTOCOL_MAJOR = 1
PROTOCOL_MINOR = 0

RequestId = int | str | None


class ErrorObject(TypedDict):
    """The ``error`` member of an error reply."""

    code: int
    message: str
    data: NotRequired[Any]


class ResultMessage(TypedDict):
    jsonrpc: Literal["2.0"]
    id: RequestId
    result: Any


class ErrorMessage(TypedDict):
    jsonrpc: Literal["2.0"]
    id: RequestId
    error: ErrorObject


Reply = ResultMessage | ErrorMessage


class Notification(TypedDict):
    """A message without ``id`` (``hello``, ``state``, ``plan``, ``action``); ``params`` is
    the method's (graspd.daemon.wire has their shapes)."""

    jsonrpc: NotRequired[Literal["2.0"]]
    method: str
    params: dict[str, Any]


class RequestMessage(TypedDict):
    jsonrpc: Literal["2.0"]
    id: RequestId
    method: str
    params: NotRequired[dict[str, Any]]


class Code(enum.IntEnum):
    """Error codes: the JSON-RPC standard ones and graspd's application codes."""

    PARSE_ERROR = -32700  # not JSON, not UTF-8, or a line over the length cap
    INVALID_REQUEST = -32600  # JSON, but not a JSON-RPC 2.0 request object
    METHOD_NOT_FOUND = -32601
    INVALID_PARAMS = -32602
    INTERNAL_ERROR = -32603
    ESTOP_LATCHED = -32001  # E-stop is latched; only reset (operator) clears it
    BUSY = -32002  # an action is running, or too many requests in flight
    NOT_PERMITTED = -32003  # the peer is not in the operator group
    HAND_FAULT = -32004  # the hand (or arm) failed, or the executor is in FAULT
    TIMEOUT = -32005  # the request did not finish within its deadline
    INVALID_STATE = -32006  # the request does not apply in the present state
    NO_PLAN = -32007  # no plan yet, or no (reachable) configuration as asked
    CAMERA_FAULT = -32008  # the frame source is not delivering


class RpcError(Exception):
    """An error to send back as ``{"error": {"code", "message"[, "data"]}}``."""

    def __init__(self, code: Code | int, message: str, data: Any = None) -> None:
        super().__init__(message)
        self.code = int(code)
        self.message = message
        self.data = data


@dataclass(frozen=True)
class Request:
    """One parsed request; ``notification`` requests (no ``id``) get no reply."""

    id: RequestId
    method: str
    params: dict[str, Any]
    notification: bool


class BadRequest(RpcError):
    """A line that is not a valid request; ``request_id`` is its id when one could be read."""

    def __init__(self, code: Code, message: str, request_id: RequestId = None) -> None:
        super().__init__(code, message)
        self.request_id = request_id


def parse_request(line: bytes) -> Request:
    """Parse one line (without or with its newline) into a :class:`Request`.

    Raises :class:`BadRequest` with -32700 for bytes that are not JSON and -32600 for JSON that
    is not a single JSON-RPC 2.0 request. Array params are refused (-32602): every graspd method
    takes named parameters.
    """
    try:
        obj = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise BadRequest(Code.PARSE_ERROR, f"parse error: {err}") from None
    if isinstance(obj, list):
        raise BadRequest(Code.INVALID_REQUEST, "invalid request: batches are not supported")
    if not isinstance(obj, dict):
        raise BadRequest(Code.INVALID_REQUEST, "invalid request: expected a JSON object")
    rid = obj.get("id")
    if "id" in obj and (isinstance(rid, bool) or not isinstance(rid, int | str | None)):
        raise BadRequest(Code.INVALID_REQUEST, "invalid request: id must be a number or a string")
    if obj.get("jsonrpc") != "2.0":
        raise BadRequest(Code.INVALID_REQUEST, 'invalid request: "jsonrpc" must be "2.0"', rid)
    method = obj.get("method")
    if not isinstance(method, str) or not method:
        raise BadRequest(Code.INVALID_REQUEST, 'invalid request: "method" must be a string', rid)
    params = obj.get("params", {})
    if isinstance(params, list):
        raise BadRequest(Code.INVALID_PARAMS, "invalid params: pass params by name (an object)",
                         rid)
    if not isinstance(params, dict):
        raise BadRequest(Code.INVALID_REQUEST, 'invalid request: "params" must be an object', rid)
    return Request(rid, method, params, notification="id" not in obj)


def encode(message: Mapping[str, Any]) -> bytes:
    """One compact UTF-8 JSON line."""
    return json.dumps(message, separators=(",", ":"), ensure_ascii=False,
                      allow_nan=False).encode() + b"\n"


def result(request_id: RequestId, value: Any) -> ResultMessage:
    return {"jsonrpc": "2.0", "id": request_id, "result": value}


def error(request_id: RequestId, code: int, message: str, data: Any = None) -> ErrorMessage:
    err: ErrorObject = {"code": int(code), "message": message}
    if data is not None:
        err["data"] = data
    return {"jsonrpc": "2.0", "id": request_id, "error": err}


def notification(method: str, params: Mapping[str, Any]) -> Notification:
    return {"jsonrpc": "2.0", "method": method, "params": dict(params)}


def request(request_id: RequestId, method: str, params: Mapping[str, Any] | None = None
            ) -> RequestMessage:
    msg: RequestMessage = {"jsonrpc": "2.0", "id": request_id, "method": method}
    if params:
        msg["params"] = dict(params)
    return msg


@dataclass(frozen=True)
class Param:
    """One named parameter: its JSON type(s), whether it must be there, its allowed values."""

    kind: type | tuple[type, ...]
    required: bool = False
    lo: float | None = None
    hi: float | None = None
    choices: tuple[Any, ...] | None = None
    doc: str = ""


def check_params(method: str, params: Mapping[str, Any], spec: Mapping[str, Param]) -> None:
    """Raise -32602 naming the first unknown, missing, mistyped or out-of-range parameter."""
    for name in params:
        if name not in spec:
            raise RpcError(Code.INVALID_PARAMS,
                           f"invalid params: {method} has no parameter {name!r}")
    for name, p in spec.items():
        if name not in params:
            if p.required:
                raise RpcError(Code.INVALID_PARAMS, f"invalid params: {method} needs {name!r}")
            continue
        value = params[name]
        kinds = p.kind if isinstance(p.kind, tuple) else (p.kind,)
        ok = isinstance(value, kinds) and not (isinstance(value, bool) and bool not in kinds)
        if not ok:
            names = " or ".join(_json_type(k) for k in kinds)
            raise RpcError(Code.INVALID_PARAMS,
                           f"invalid params: {method} {name!r} must be {names}, not {value!r}")
        if p.choices is not None and value not in p.choices:
            raise RpcError(Code.INVALID_PARAMS,
                           f"invalid params: {method} {name!r} must be one of "
                           f"{', '.join(map(str, p.choices))}")
        if out_of_range(value, p.lo, p.hi) is not None:
            raise RpcError(Code.INVALID_PARAMS,
                           f"invalid params: {method} {name!r} = {value!r} is out of range")


def _json_type(kind: type) -> str:
    return {int: "an integer", float: "a number", str: "a string", bool: "true or false",
            list: "an array", dict: "an object"}.get(kind, kind.__name__)
