"""``graspd fake-hand`` as its own process: prints a pty path, serves it, exits 0 on SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import can
import pytest
import serial
from helpers.bh262_helpers import read_to_prompt, sync

pytestmark = pytest.mark.subprocess

GRASPD = [sys.executable, "-m", "graspd"]


def start(*args: str) -> tuple[subprocess.Popen[str], str]:
    proc = subprocess.Popen([*GRASPD, "fake-hand", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    path = proc.stdout.readline().strip()
    return proc, path


def stop(proc: subprocess.Popen[str]) -> int | None:
    """SIGTERM and its exit status; None (after a kill, so nothing is left behind) if it
    does not exit within 10 s."""
    proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None


def test_bh262_process_serves_pyserial() -> None:
    proc, path = start("--model", "bh8-262", "--baud", "115200", "--object", "box",
                       "--speed", "20")
    try:
        assert path.startswith("/dev/") and Path(path).exists()
        with serial.Serial(path, 115200, timeout=2.0) as port:
            sync(port)  # the power-up banner may still be arriving: drop it
            port.write(b"RESET\r")  # prints the power-up banner again
            assert b"BarrettHand Firmware\x20" in read_to_prompt(port).split(b"RESET", 1)[1]
            port.write(b"123FSET HSG 60\r")
            read_to_prompt(port)
            port.write(b"GC\r")
            assert read_to_prompt(port).endswith(b"ERR 16\n\r=> ")  # stopped on the box
            port.write(b"1FGET SG\r")
            reply = read_to_prompt(port)
            assert int(reply.split(b"\n\r")[1]) > 60
    finally:
        assert stop(proc) == 0
    assert proc.stdout is not None and proc.stdout.read() == ""


def test_bh280_process_serves_slcan() -> None:
    proc, path = start("--model", "bh8-280")
    try:
        assert Path(path).exists()
        # no 2 s sleep after opening (python-can's default, for real adapters): the pty is ready
        bus = can.Bus(interface="slcan", channel=path, bitrate=1000000, sleep_after_open=0)
        try:
            bus.send(can.Message(arbitration_id=0x00B, data=[5], is_extended_id=False))
            reply = bus.recv(timeout=2.0)
            assert reply is not None and reply.arbitration_id == 0x566  # F1's property reply
            assert bytes(reply.data[:2]) == b"\x85\x00"  # SET layout of STAT (id 5)
        finally:
            bus.shutdown()
    finally:
        assert stop(proc) == 0


@pytest.mark.slow
def test_bad_arguments_are_one_line_errors() -> None:
    for args in (["--model", "bh8-262", "--fault", "explode@1"],
                 ["--model", "bh8-262", "--baud", "1234"]):
        res = subprocess.run([*GRASPD, "fake-hand", *args], capture_output=True, text=True,
                             timeout=30, env={**os.environ})
        assert res.returncode == 1
        assert res.stderr.startswith("graspd: error: ") and res.stderr.count("\n") == 1
