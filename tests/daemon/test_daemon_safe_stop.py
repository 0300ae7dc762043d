"""The ExecStopPost safe stop: the exact bytes on a pty, the exact frame on a CAN bus."""

from __future__ import annotations

import os
import pty
import select
from pathlib import Path

import can
import pytest

from graspd.config import load_config
from graspd.daemon.safe_stop import main, safe_stop


@pytest.mark.pty
def test_bh262_gets_ctrl_c_then_t_on_its_port() -> None:
    master, slave = pty.openpty()
    name = os.ttyname(slave)
    try:
        cfg = load_config(None, {"hand.model": "bh8-262", "hand.serial.port": name})
        assert "sent Ctrl-C, T" in safe_stop(cfg)
        got = b""
        while select.select([master], [], [], 0.2)[0]:
            got += os.read(master, 64)
        assert got == b"\x03T\r"  # pyserial puts the port in raw mode: bytes as sent
    finally:
        os.close(master)
        os.close(slave)


def test_bh280_gets_mode_idle_on_the_hand_group() -> None:
    rx = can.Bus(interface="virtual", channel="safe-stop-test", receive_own_messages=False)
    try:
        cfg = load_config(None, {"hand.model": "bh8-280", "hand.can.interface": "virtual",
                                 "hand.can.channel": "safe-stop-test"})
        safe_stop(cfg)
        msg = rx.recv(1.0)
        assert msg is not None
        # Group 5 (the hand) from host node 0: 0x405; SET MODE (id 8) = 0: 88 00 00 00.
        assert msg.arbitration_id == 0x405
        assert bytes(msg.data) == bytes.fromhex("88000000")
    finally:
        rx.shutdown()


def test_fake_hand_needs_nothing_and_a_missing_port_is_one_line(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[hand]\nfake = true\n')
    assert main(["--config", str(cfg)]) == 0
    assert "nothing to stop" in capsys.readouterr().out
    cfg.write_text('[hand.serial]\nport = "/dev/nonexistent-tty"\n')
    assert main(["--config", str(cfg)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("graspd safe stop: error: safe stop: cannot open /dev/nonexistent-tty")
    assert err.count("\n") == 1
