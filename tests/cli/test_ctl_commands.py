"""graspctl against a live in-process daemon: output, exit codes, one-line refusals."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

import pytest
from helpers.daemon_helpers import daemon, rig_of, short_tmpdir, wait_state

from graspd.cli import ctl


async def graspctl(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = await asyncio.to_thread(ctl.main, list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_no_daemon_is_a_clear_one_liner(capsys: pytest.CaptureFixture[str]) -> None:
    with short_tmpdir() as d:
        assert ctl.main(["--socket", str(d / "none.sock"), "status"]) == ctl.EXIT_UNAVAILABLE
        err = capsys.readouterr().err
        assert err == f"graspctl: graspd is not running (no socket at {d / 'none.sock'})\n"
        (d / "plain").write_text("")
        assert ctl.main(["--socket", str(d / "plain"), "estop"]) == ctl.EXIT_UNAVAILABLE
        assert "nobody listens" in capsys.readouterr().err


def test_socket_from_config_and_environment(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = tmp_path / "g.toml"
    cfg.write_text('[daemon]\nsocket = "/tmp/from-config.sock"\n')
    assert ctl.default_socket(str(cfg)) == "/tmp/from-config.sock"
    monkeypatch.setenv("GRASPD_SOCKET", "/tmp/from-env.sock")
    assert ctl.default_socket(None) == "/tmp/from-env.sock"


@pytest.mark.pty
@pytest.mark.slow
async def test_status_plan_execute_open(capsys: pytest.CaptureFixture[str]) -> None:
    async with daemon("bh8-262") as (svc, _):
        sock = ["--socket", str(svc.socket)]
        code, out, _ = await graspctl(capsys, *sock, "status")
        assert code == 0 and out.startswith("state:   IDLE\nhand:    bh8-262 (fake)\n")
        code, out, _ = await graspctl(capsys, *sock, "plan")
        assert code == 0 and "1 configurations" in out and "rank  1  object 0" in out
        code, out, _ = await graspctl(capsys, *sock, "plan", "--json", "--cached")
        assert code == 0 and json.loads(out)["version"] == 1
        code, out, err = await graspctl(capsys, *sock, "execute", "1")
        assert code == 0, err
        lines = out.splitlines()
        assert lines[0].startswith("action #1 started: rank 1 on object 0")
        assert [ln.split()[3] for ln in lines[1:7]] == ["PRESHAPING", "APPROACHING", "CLOSING",
                                                         "HOLDING", "LIFTING", "done:"]
        assert lines[-1] == "verdict: held"
        code, out, _ = await graspctl(capsys, *sock, "status")
        assert "state:   HELD" in out and "action:  #1 grasp rank 1: held" in out
        code, out, _ = await graspctl(capsys, *sock, "open")
        assert code == 0 and out.splitlines()[-1] == "verdict: released"


@pytest.mark.pty
async def test_refusals_name_the_reason(capsys: pytest.CaptureFixture[str]) -> None:
    async with daemon("bh8-262") as (svc, _):
        sock = ["--socket", str(svc.socket)]
        code, _, err = await graspctl(capsys, *sock, "execute", "1")
        assert code == 1
        assert err == "graspctl: execute refused (NO_PLAN): no plan yet: call plan first\n"
        code, out, _ = await graspctl(capsys, *sock, "estop")
        assert code == 0 and out.startswith("estop: state ESTOP")
        await graspctl(capsys, *sock, "plan")
        code, _, err = await graspctl(capsys, *sock, "execute")
        assert code == 1 and err.startswith("graspctl: execute refused (ESTOP_LATCHED)")
        code, out, _ = await graspctl(capsys, *sock, "reset")
        assert code == 0 and out == "reset: state IDLE\n"
        code, out, _ = await graspctl(capsys, *sock, "get", "TSTOP", "--motor", "2")
        assert code == 0 and int(out) == rig_of(svc).sim.get(2, "TSTOP")
        code, _, err = await graspctl(capsys, *sock, "raw", '{"method": "fly"}')
        assert code == 1 and "(METHOD_NOT_FOUND)" in err


@pytest.mark.pty
@pytest.mark.subprocess
async def test_watch_prints_live_state_changes() -> None:
    async with daemon("bh8-262") as (svc, c):
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "graspd.cli.ctl", "--socket", str(svc.socket), "watch",
            stdout=asyncio.subprocess.PIPE)
        try:
            assert proc.stdout is not None
            first = await asyncio.wait_for(proc.stdout.readline(), 20.0)
            assert first.startswith(b"watching ")
            await c.call("subscribe", {"topics": ["state"]})
            await c.call("estop")
            await wait_state(c, "ESTOP")
            line = await asyncio.wait_for(proc.stdout.readline(), 10.0)
            assert b"state IDLE -> ESTOP (E-stop by pid" in line
        finally:
            proc.terminate()
            try:
                await asyncio.wait_for(proc.wait(), 10.0)
            except TimeoutError:
                proc.kill()
                await proc.wait()
