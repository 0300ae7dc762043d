"""``graspd run`` as systemd runs it: notify socket, watchdog, SIGTERM, the hand left stopped.

The hand is a BH8-262 fake owned by this test (its own pty), and the daemon drives it through
the real serial driver with ``hand.fake = false``: so "the hand received a stop" is checked
on the fake's side, not taken from the daemon's word.
"""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers.daemon_helpers import short_tmpdir

from graspd.config import HandConfig, HandSimConfig, load_config
from graspd.drivers.factory import make_sim
from graspd.fake.bh262 import Fake262, Fake262Options
from graspd.fake.faults import FaultPlan
from graspd.fake.hand_sim import HandSim
from graspd.rpc.client import RpcClient


class Notify:
    """A datagram socket standing in for systemd's NOTIFY_SOCKET."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.2)
        self.messages: list[str] = []

    def wait_for(self, field: str, timeout_s: float = 20.0) -> list[str]:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                data = self.sock.recv(4096).decode()
            except TimeoutError:
                continue
            self.messages.append(data)
            if field in data.split("\n"):
                return self.messages
        raise AssertionError(f"no {field} within {timeout_s} s; got {self.messages}")


@pytest.fixture
def hand() -> Iterator[tuple[HandSim, str]]:
    sim = make_sim(HandConfig(model="bh8-262", sim=HandSimConfig(speed=25.0)))
    fake = Fake262(sim, FaultPlan(), Fake262Options(baud=9600))
    path = fake.open_pty()
    try:
        yield sim, path
    finally:
        fake.stop()


def sigterm(proc: subprocess.Popen[bytes], notify: Notify) -> int:
    """Stop the daemon as systemd does: SIGTERM, then STOPPING=1, then its exit status."""
    proc.send_signal(signal.SIGTERM)
    notify.wait_for("STOPPING=1")
    return proc.wait(20)


def reap(proc: subprocess.Popen[bytes]) -> None:
    """Kill the daemon if a failed assertion left it running."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def write_config(d: Path, serial_port: str) -> Path:
    cfg = d / "graspd.toml"
    cfg.write_text(f"""
[hand]
model = "bh8-262"
fake = false
[hand.serial]
port = "{serial_port}"
[camera]
source = "scene"
rate_hz = 10.0
[arm]
kind = "fake"
speed_mm_s = 3000.0
[daemon]
socket = "{d / 'g.sock'}"
""")
    return cfg


@pytest.mark.pty
@pytest.mark.slow
@pytest.mark.subprocess
def test_ready_watchdog_and_a_clean_sigterm(hand: tuple[HandSim, str]) -> None:
    sim, port = hand
    with short_tmpdir() as d:
        notify = Notify(d / "notify")
        env = {**os.environ, "NOTIFY_SOCKET": str(notify.path), "WATCHDOG_USEC": "200000",
               "INVOCATION_ID": "test"}
        env.pop("WATCHDOG_PID", None)
        proc = subprocess.Popen([sys.executable, "-m", "graspd", "run", "--config",
                                 str(write_config(d, port))],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            messages = notify.wait_for("READY=1")
            ready = next(m for m in messages if "READY=1" in m)
            assert "STATUS=IDLE, hand bh8-262" in ready
            assert stat_mode(d / "g.sock") == 0o660
            assert asyncio.run(status(d / "g.sock"))["state"] == "IDLE"
            plan = asyncio.run(call(d / "g.sock", "plan"))  # in the worker process
            assert plan["frame_id"] >= 1 and plan["plan"]["version"] == 1
            assert plan["plan"]["objects"], "the scene's nut was not seen"
            notify.wait_for("WATCHDOG=1")
            count = sum(m == "WATCHDOG=1" for m in notify.messages)
            notify.wait_for("WATCHDOG=1")
            assert sum(m == "WATCHDOG=1" for m in notify.messages) > count
            assert sigterm(proc, notify) == 0
        finally:
            reap(proc)
        err = proc.stderr.read().decode() if proc.stderr else ""
        # The fake saw a terminate (T) for every motor after the daemon's last command.
        assert [sim.stop_reason(m) for m in (1, 2, 3, 4)] == ["terminated"] * 4, err
        assert sim.all_stopped()
        assert not (d / "g.sock").exists()
        # Under systemd (INVOCATION_ID) the log is JSON lines with syslog priorities.
        lines = [ln for ln in err.splitlines() if ln.startswith("<")]
        assert lines and all(ln[1] in "234567" and ln[2] == ">" for ln in lines)
        events = [json.loads(ln[3:])["event"] for ln in lines]
        assert "ready" in events and "hand_stopped" in events and "stopped" in events
        assert events.index("stopping") < events.index("hand_stopped") < events.index("stopped")


@pytest.mark.slow
@pytest.mark.subprocess
def test_an_unreachable_hand_fails_the_start_with_one_line() -> None:
    with short_tmpdir() as d:
        notify = Notify(d / "notify")
        env = {**os.environ, "NOTIFY_SOCKET": str(notify.path)}
        proc = subprocess.run([sys.executable, "-m", "graspd", "run", "--config",
                               str(write_config(d, "/dev/nonexistent-tty9"))],
                              env=env, capture_output=True, timeout=30)
        assert proc.returncode == 1
        last = proc.stderr.decode().strip().splitlines()[-1]
        assert last.startswith("graspd: error: hand: initialisation failed")
        assert "READY=1" not in "\n".join(notify.messages)


def stat_mode(path: Path) -> int:
    return os.stat(path).st_mode & 0o777


async def call(path: Path, method: str) -> dict[str, Any]:
    c = await RpcClient.connect(path)
    try:
        return dict(await c.call(method))
    finally:
        await c.close()


async def status(path: Path) -> dict[str, Any]:
    return await call(path, "status")


UNIT = Path(__file__).resolve().parents[2] / "systemd" / "graspd.service"


def test_unit_file_is_what_systemd_needs() -> None:
    unit = UNIT.read_text()
    directives = {ln.split("=", 1)[0]: ln.split("=", 1)[1] for ln in unit.splitlines()
                  if "=" in ln and not ln.startswith("#")}
    assert directives["Type"] == "notify" and directives["NotifyAccess"] == "main"
    assert directives["WatchdogSec"] == "6s" and directives["KillMode"] == "mixed"
    assert directives["ExecStart"].endswith("graspd run --config "
                                            "${CONFIGURATION_DIRECTORY}/graspd.toml")
    assert "-m graspd.daemon.safe_stop --config" in directives["ExecStopPost"]
    assert directives["RuntimeDirectory"] == "graspd"
    assert directives["PrivateDevices"] == "no" and directives["DevicePolicy"] == "closed"
    assert "AF_CAN" in directives["RestrictAddressFamilies"]
    assert {"char-ttyS rw", "char-ttyUSB rw", "char-video4linux rw"} <= {
        ln.split("=", 1)[1] for ln in unit.splitlines() if ln.startswith("DeviceAllow=")}


@pytest.mark.subprocess
@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze here")
def test_unit_file_verifies_with_systemd_analyze(tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    assert analyze is not None
    unit = UNIT.read_text()
    venv_bin = Path(sys.executable).parent
    local = tmp_path / "graspd.service"
    local.write_text(unit.replace("/opt/graspd/.venv/bin", str(venv_bin)))
    proc = subprocess.run([analyze, "verify", str(local)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_demo_config_is_the_all_fake_daemon() -> None:
    cfg = load_config(Path(__file__).resolve().parents[2] / "config" / "demo.toml")
    assert cfg.hand.fake and cfg.arm.kind == "fake" and cfg.camera.source == "scene"
    assert cfg.daemon.socket.startswith("~/")


def test_notify_datagrams_and_the_watchdog_period(monkeypatch: pytest.MonkeyPatch) -> None:
    from graspd.daemon import sd_notify

    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    assert sd_notify.notify("READY=1") is False  # not under systemd: a no-op
    with short_tmpdir() as d:
        n = Notify(d / "n")
        monkeypatch.setenv("NOTIFY_SOCKET", str(n.path))
        assert sd_notify.ready("IDLE\nsecond line")
        assert n.sock.recv(100) == b"READY=1\nSTATUS=IDLE second line"
    abstract = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    abstract.bind(f"\0graspd-test-{os.getpid()}")
    abstract.settimeout(1.0)
    monkeypatch.setenv("NOTIFY_SOCKET", f"@graspd-test-{os.getpid()}")
    assert sd_notify.watchdog_ping()
    assert abstract.recv(100) == b"WATCHDOG=1"
    abstract.close()
    monkeypatch.setenv("WATCHDOG_USEC", "6000000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    assert sd_notify.watchdog_period_s() == 3.0
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid() + 1))
    assert sd_notify.watchdog_period_s() is None
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    monkeypatch.setenv("WATCHDOG_USEC", "garbage")
    assert sd_notify.watchdog_period_s() is None


def test_log_lines_for_people_and_for_journald() -> None:
    import io

    from graspd import logs

    out = io.StringIO()
    logs.setup("info", json_lines=True, stream=out)
    log = logs.get("test")
    log.warning("estop_latched", peer_uid=1000)
    log.debug("hidden")
    line = out.getvalue().strip()
    assert line.startswith("<4>{") and "\n" not in line
    event = json.loads(line[3:])
    assert (event["event"], event["level"], event["component"], event["peer_uid"]) == (
        "estop_latched", "warning", "test", 1000)
    out = io.StringIO()
    logs.setup("debug", json_lines=False, stream=out)
    log.info("ready", socket="/run/graspd/graspd.sock")
    text = out.getvalue()
    assert "ready" in text and "socket=/run/graspd/graspd.sock" in text and "{" not in text
    assert logs.under_systemd({"INVOCATION_ID": "x"}) and not logs.under_systemd({})


@pytest.mark.pty
@pytest.mark.slow
@pytest.mark.subprocess
def test_sigterm_during_hand_initialisation_stops_cleanly() -> None:
    sim = make_sim(HandConfig(model="bh8-262", sim=HandSimConfig(speed=0.02)))  # HI takes minutes
    fake = Fake262(sim, FaultPlan(), Fake262Options(baud=9600))
    port = fake.open_pty()
    try:
        with short_tmpdir() as d:
            notify = Notify(d / "notify")
            env = {**os.environ, "NOTIFY_SOCKET": str(notify.path), "WATCHDOG_USEC": "200000"}
            proc = subprocess.Popen([sys.executable, "-m", "graspd", "run", "--config",
                                     str(write_config(d, port))], env=env,
                                    stderr=subprocess.DEVNULL)
            try:
                notify.wait_for("STATUS=initialising the hand")
                notify.wait_for("WATCHDOG=1")  # pinged while HI runs
                assert sigterm(proc, notify) == 0
            finally:
                reap(proc)
            assert not any("READY=1" in m for m in notify.messages)
            assert [sim.stop_reason(m) for m in (1, 2, 3, 4)] == ["terminated"] * 4
    finally:
        fake.stop()


def test_unit_gives_numba_a_writable_cache() -> None:
    unit = UNIT.read_text()
    directives = {ln.split("=", 1)[0]: ln.split("=", 1)[1] for ln in unit.splitlines()
                  if "=" in ln and not ln.startswith("#")}
    assert directives["ProtectSystem"] == "strict"  # /opt (the __pycache__) is read-only
    assert directives["CacheDirectory"] == "graspd"
    assert "NUMBA_CACHE_DIR=/var/cache/graspd/numba" in directives["Environment"].split()


def test_a_notify_reader_that_falls_behind_never_blocks_the_sender(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The daemon pings WATCHDOG=1 every few tenths of a second from its event loop: with a
    reader that stopped reading, the socket's queue fills and a blocking send would stall the
    loop (and the E-stop with it). A full queue loses the datagram instead."""
    import threading

    from graspd.daemon import sd_notify

    with short_tmpdir() as d:
        n = Notify(d / "n")  # never read below
        monkeypatch.setenv("NOTIFY_SOCKET", str(n.path))
        results: list[bool] = []
        sender = threading.Thread(target=lambda: results.extend(
            sd_notify.watchdog_ping() for _ in range(500)), daemon=True)
        sender.start()
        sender.join(10.0)
        assert not sender.is_alive(), "a full notify queue blocked the sender"
        assert results[0] and not all(results)  # the first got through, later ones were lost
        assert n.sock.recv(100) == b"WATCHDOG=1"
