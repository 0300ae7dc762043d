"""The whole daemon's control socket under hypothesis-generated and hostile messages.

For every message: a documented reply or a close; then the same connection's ``status``
probe is answered (or the connection was closed), so the daemon still serves. At the end: no
traceback in the daemon's log and the descriptor count back to its baseline. The daemon runs
all-fake in a thread of this process (its own event loop), so descriptors are counted here.
"""

from __future__ import annotations

import asyncio
import collections
import io
import json
import os
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers.daemon_helpers import daemon_overrides, oracle_plan, short_tmpdir
from helpers.hostile import HOSTILE
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspd import logs
from graspd.config import load_config
from graspd.daemon.service import Service
from graspd.rpc.jsonrpc import Code

DOCUMENTED = {int(c) for c in Code}
DAEMON_HOSTILE = [
    b'{"jsonrpc":"2.0","id":1,"method":"plan","params":{"near_px":[' + b"7" * 400 + b",1]}}",
    b'{"jsonrpc":"2.0","id":1,"method":"hand.get","params":{"name":"P\\n","motor":1}}',
    b'{"jsonrpc":"2.0","id":1,"method":"hand.get","params":{"name":"\\ud800","motor":1}}',
    b'{"jsonrpc":"2.0","id":1,"method":"plan","params":{"object":' + b"9" * 900 + b"}}",
    b'{"jsonrpc":"2.0","id":1,"method":"subscribe","params":{"topics":[[[[]]]]}}',
]
# Methods that do not move anything (execute, open, reset, hand.set, estop would).
METHODS = ["status", "plan", "hand.get", "subscribe", "unsubscribe", "stop", "no.such"]
PARAM_NAMES = ["object", "near_px", "fresh", "name", "motor", "topics", "rank", "x"]
PROBE = b'{"jsonrpc":"2.0","id":"probe","method":"status"}\n'
KINDS: collections.Counter[str] = collections.Counter()

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=4),
    max_leaves=12)
ids = st.none() | st.integers() | st.floats() | st.text(max_size=10) | st.booleans() \
    | st.lists(st.integers(), max_size=2)
params = st.dictionaries(st.sampled_from(PARAM_NAMES) | st.text(max_size=8), json_values,
                         max_size=3)


def dumps(obj: Any) -> bytes:
    return json.dumps(obj).encode()  # NaN / Infinity allowed: hostile on purpose


requests = st.builds(lambda i, m, p: ("request", dumps(
    {"jsonrpc": "2.0", "id": i, "method": m, "params": p})), ids, st.sampled_from(METHODS), params)
notifications = st.builds(lambda m, p: ("notification", dumps(
    {"jsonrpc": "2.0", "method": m, "params": p})), st.sampled_from(METHODS), params)
envelopes = st.builds(lambda d: ("envelope", dumps(d)), st.dictionaries(
    st.sampled_from(["jsonrpc", "id", "method", "params", "extra"]), json_values, max_size=5))
scalars = st.builds(lambda v: ("not-an-object", dumps(v)), json_values)
raw = st.builds(lambda b: ("raw-bytes", b.replace(b"\n", b" ")), st.binary(max_size=200))
hostile = st.sampled_from([("hostile", line) for line in HOSTILE + DAEMON_HOSTILE])
messages = st.one_of(requests, notifications, envelopes, scalars, raw, hostile)


class DaemonThread:
    """An all-fake daemon (BH8-280 fake on a virtual CAN bus) in a thread; its log kept."""

    def __init__(self, d: Path) -> None:
        self.log = io.StringIO()
        self.socket = d / "g.sock"
        self._cfg = load_config(None, daemon_overrides(self.socket, "bh8-280"))
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fuzzed-daemon", daemon=True)
        self.exit_code: int | None = None
        self.baseline_fds = 0

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self.svc = Service(self._cfg, plan_function=oracle_plan)
        self._ready.set()
        self.exit_code = self._loop.run_until_complete(self.svc.run())

    def start(self) -> None:
        logs.setup("info", json_lines=True, stream=self.log)
        self._thread.start()
        self._ready.wait(10.0)
        end = time.monotonic() + 20.0
        while time.monotonic() < end:
            if self.socket.exists() and self.svc.executor.state.value == "IDLE":
                return
            time.sleep(0.02)
        raise AssertionError("daemon did not come up")

    def stop(self) -> None:
        self._loop.call_soon_threadsafe(self.svc.request_stop)
        self._thread.join(20.0)


@pytest.fixture(scope="module")
def fuzzed() -> Iterator[DaemonThread]:
    with short_tmpdir() as d:
        daemon = DaemonThread(d)
        daemon.start()
        converse(daemon.socket, b"")
        daemon.baseline_fds = fds()
        try:
            yield daemon
        finally:
            daemon.stop()
            logs.setup("info")
    assert daemon.exit_code == 0


def fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def expected_id(line: bytes) -> Any:
    """The id a reply to ``line`` will carry, if it looks like a request with one (else None)."""
    try:
        obj = json.loads(line)
    except (ValueError, RecursionError):
        return None
    rid = obj.get("id") if isinstance(obj, dict) else None
    return rid if isinstance(rid, int | float | str) and not isinstance(rid, bool) else None


def converse(path: Path, line: bytes) -> tuple[list[dict[str, Any]], bool]:
    """Send ``line`` and the status probe; the replies (no notifications) and if it closed.

    Requests run concurrently, so the reply to ``line`` may come after the probe's: when
    ``line`` has an id, both are waited for (a reply with a null id counts as line's).
    """
    want = expected_id(line)
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(20.0)
        s.connect(str(path))
        s.sendall(line + b"\n" + PROBE)
        f = s.makefile("rb")
        replies: list[dict[str, Any]] = []
        probed = answered = False
        for raw_line in f:
            msg = json.loads(raw_line)
            if "method" in msg:
                continue  # hello, state notifications
            replies.append(msg)
            probed = probed or msg.get("id") == "probe"
            answered = answered or want is None or msg.get("id") in (want, None)
            if probed and answered:
                replies.sort(key=lambda m: m.get("id") == "probe")  # the probe's last
                return replies, False
        return replies, True


def check_reply(msg: dict[str, Any]) -> None:
    assert msg.get("jsonrpc") == "2.0"
    if "error" in msg:
        assert msg["error"]["code"] in DOCUMENTED, msg
        assert isinstance(msg["error"]["message"], str) and "\n" not in msg["error"]["message"]
    else:
        assert "result" in msg, msg


@pytest.mark.parametrize("line", HOSTILE + DAEMON_HOSTILE,
                         ids=lambda b: b[:40].decode("latin-1"))
def test_each_hostile_literal_gets_a_documented_reply(fuzzed: DaemonThread, line: bytes) -> None:
    KINDS["hostile"] += 1
    replies, closed = converse(fuzzed.socket, line)
    assert replies, "no reply at all"
    for msg in replies:
        check_reply(msg)
    assert closed or replies[-1]["id"] == "probe"


@pytest.mark.parametrize("line", DAEMON_HOSTILE, ids=lambda b: b[:48].decode("latin-1"))
def test_bad_parameters_get_invalid_params_not_an_internal_error(fuzzed: DaemonThread,
                                                                 line: bytes) -> None:
    """A 400-digit near_px, a property name "P\\n" (``$`` matched before it), a lone surrogate
    as a name, a 900-digit object, nested topics: -32602 each, and nothing reaches the hand."""
    replies, _ = converse(fuzzed.socket, line)
    assert replies[0]["error"]["code"] == Code.INVALID_PARAMS, replies


@settings(max_examples=400, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(message=messages)
def test_every_message_gets_a_documented_reply_or_a_close(
        fuzzed: DaemonThread, message: tuple[str, bytes]) -> None:
    kind, line = message
    KINDS[kind] += 1
    replies, closed = converse(fuzzed.socket, line)
    for msg in replies:
        check_reply(msg)
    if not closed:
        assert replies[-1]["id"] == "probe" and "result" in replies[-1]
    else:  # closed: the daemon must still serve everybody else
        again, _ = converse(fuzzed.socket, b"")
        assert again and again[-1]["id"] == "probe"


def test_after_the_fuzzing_no_traceback_and_no_descriptor_left(fuzzed: DaemonThread) -> None:
    replies, _ = converse(fuzzed.socket, b"")
    assert replies[-1]["id"] == "probe"
    end = time.monotonic() + 10.0
    while fds() > fuzzed.baseline_fds and time.monotonic() < end:
        time.sleep(0.01)
    assert fds() <= fuzzed.baseline_fds  # (earlier tests' leftovers may close meanwhile)
    assert set(KINDS) == {"request", "notification", "envelope", "not-an-object", "raw-bytes",
                          "hostile"}, KINDS
    text = fuzzed.log.getvalue()
    assert "Traceback" not in text
    failures = [ln for ln in text.splitlines() if '"exception"' in ln or "_failed" in ln]
    assert failures == []
    print(f"fuzzed {sum(KINDS.values())} messages: {dict(KINDS)}; "
          f"descriptors {fuzzed.baseline_fds} before, {fds()} after")
