"""`graspd view` and `graspd metrics` as commands: serve loopback, stop on SIGTERM."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytestmark = [pytest.mark.subprocess]


def start(*argv: str) -> tuple[subprocess.Popen[str], str]:
    proc = subprocess.Popen([sys.executable, "-m", "graspd", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    m = re.search(r"http://127\.0\.0\.1:(\d+)/\S*", line)
    if m is None:
        proc.kill()
        raise AssertionError(f"no URL in {line!r}: {proc.communicate(timeout=10)}")
    return proc, m.group(0)


def stop(proc: subprocess.Popen[str]) -> int:
    proc.send_signal(signal.SIGTERM)
    return proc.wait(10)


@pytest.mark.parametrize("command", ["view", "metrics"])
def test_serves_loopback_and_stops_on_sigterm(command: str, tmp_path: Path) -> None:
    extra = ["--token-file", str(tmp_path / "token")] if command == "view" else []
    proc, url = start(command, "--socket", str(tmp_path / "none.sock"), "--port", "0", *extra)
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            body = r.read().decode()
        assert ("E-STOP" in body) if command == "view" else ("graspd_up 0.0" in body)
        if command == "view":
            token = (tmp_path / "token").read_text().strip()
            assert len(token) >= 24 and (tmp_path / "token").stat().st_mode & 0o777 == 0o640
    finally:
        assert stop(proc) == 0


def test_metrics_textfile_only(tmp_path: Path) -> None:
    """--no-http --textfile: the node exporter's file, replaced atomically, and a clean stop."""
    from prometheus_client.parser import text_string_to_metric_families

    prom = tmp_path / "graspd.prom"
    proc = subprocess.Popen([sys.executable, "-m", "graspd", "metrics", "--no-http",
                             "--textfile", str(prom), "--interval", "0.1", "--socket",
                             str(tmp_path / "none.sock")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().startswith(f"graspd metrics: writing {prom}")
        while not prom.exists():
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.02)
        names = {f.name for f in text_string_to_metric_families(prom.read_text())}
        assert {"graspd_up", "graspd_exporter_scrape_seconds"} <= names
    finally:
        assert stop(proc) == 0


def test_an_open_event_stream_does_not_hold_the_stop(tmp_path: Path) -> None:
    """SIGTERM ends the event streams (aiohttp would wait a minute for them per stop)."""
    proc, url = start("view", "--socket", str(tmp_path / "none.sock"), "--port", "0",
                      "--token-file", str(tmp_path / "token"))
    try:
        stream = urllib.request.urlopen(url + "events", timeout=10)
        assert stream.readline().startswith(b"event: link")
        assert stop(proc) == 0  # within stop()'s 10 s; aiohttp's default would wait 60 s
        stream.read()  # to its end: this raises a timeout if the stream stayed open
        stream.close()
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize("command", ["view", "metrics"])
def test_other_interfaces_need_allow_remote(command: str, tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "graspd", command, "--host", "0.0.0.0",
                           "--socket", str(tmp_path / "s")], capture_output=True, text=True,
                          timeout=60, env={**os.environ, "HOME": str(tmp_path)})
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1] == (
        "graspd: error: --host: '0.0.0.0' is not a loopback address; set allow_remote = true "
        "to serve other interfaces")
