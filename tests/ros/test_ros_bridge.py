"""``graspd ros-bridge`` end to end: the daemon on the fake hand, the bridge, and a test node,
all inside a private network namespace that the test creates (``unshare --net``, loopback
only), so no ROS traffic reaches the machine's interfaces. The scenario is
tests/ros/ros_scenario.py; here its report is checked against the daemon's own answers."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers.daemon_helpers import short_tmpdir

from graspd.config.sections import BHAND_JOINT_NAMES, HandLinksConfig

pytestmark = [pytest.mark.ros, pytest.mark.subprocess, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = Path(__file__).with_name("ros_scenario.py")


def private_network() -> None:
    """Skip, saying why, where no network namespace can be made."""
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} is not installed (util-linux / iproute2): no private network")
    probe = subprocess.run(["unshare", "--net", "ip", "link", "set", "lo", "up"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot make a private network namespace: {probe.stderr.strip()}")


@pytest.fixture(scope="module")
def scenario() -> tuple[dict[str, Any], str]:
    """One run of the scenario: its report and the bridge's log."""
    private_network()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    with short_tmpdir() as d:
        proc = subprocess.run(["unshare", "--net", sys.executable, str(SCENARIO), str(d)],
                              capture_output=True, text=True, timeout=300, env=env)
        bridge_log = (d / "bridge.log").read_text()
        logs = "".join(f"\n--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(d.glob("*.log")))
    assert proc.returncode == 0, proc.stderr[-3000:] + logs
    return json.loads(proc.stdout.splitlines()[-1]), bridge_log


def test_bridge_serves_the_daemon_to_a_ros_node(scenario: tuple[dict[str, Any], str]) -> None:
    out, bridge_log = scenario
    assert out["first_joint_state"] and out["joint_names"] == BHAND_JOINT_NAMES
    assert out["joint_states_hz"] > 5  # the daemon's hand topic runs at 20 Hz here
    assert out["link_ok"] and out["markers"]
    assert out["images"][0][0] == "jpeg" and out["images"][0][1] > 1000
    ok, msg = out["plan"]
    assert ok and msg.startswith("frame ") and "best rank" in msg
    ok, msg = out["execute_best"]
    assert ok and msg.startswith("action ") and " started: rank " in msg
    assert out["held"]

    # The held hand's joint_states are the daemon's reading in radians, tips coupled.
    reading, joints = out["held_reading"], out["held_joints"]
    coupling = HandLinksConfig().coupling
    deg = reading["positions_deg"]
    expect = [math.radians(deg["F1"]), coupling * math.radians(deg["F1"]),
              math.radians(deg["F2"]), coupling * math.radians(deg["F2"]),
              math.radians(deg["F3"]), coupling * math.radians(deg["F3"]),
              math.radians(deg["SPREAD"]), math.radians(deg["SPREAD"])]
    assert joints["positions"] == pytest.approx(expect, abs=1e-9)
    assert min(joints["positions"][0:6:2]) > 0.1  # the fingers are closed on the object
    full = reading["strain_full_scale"]
    assert joints["efforts"][0:6:2] == pytest.approx(
        [reading["strain"][f] / full for f in ("F1", "F2", "F3")])

    assert out["rank_1_while_held"] == [False, "INVALID_STATE: cannot execute in HELD"]
    ok, msg = out["estop"]
    assert ok and msg.startswith("state ESTOP") and out["estopped"]
    ok, msg = out["open_in_estop"]
    assert not ok and msg.startswith("ESTOP_LATCHED: ")

    # The daemon went away and came back: said on /diagnostics, nothing replayed.
    assert out["link_error_reported"]
    assert out["link_error_message"][0].endswith("; retrying")
    ok, msg = out["open_while_away"]
    assert not ok and msg.endswith("(not sent)")
    assert out["reconnected"]
    assert out["after_reconnect"]["action"] is None  # neither the open nor anything else ran
    assert out["bridge_alive"] and out["bridge_exit"] == 0
    if importlib.util.find_spec("control_msgs") is None:
        assert "gripper_command action skipped: control_msgs is not importable" in bridge_log


def test_a_bridge_of_a_non_operator_may_stop_but_not_move(
        scenario: tuple[dict[str, Any], str]) -> None:
    out, _ = scenario
    if out.get("guest_unavailable"):
        pytest.skip(f"the scenario could not run a bridge as uid 65534: "
                    f"{out['guest_unavailable']}")
    ok, msg = out["guest_open"]
    assert not ok and msg.startswith("NOT_PERMITTED: ")
    ok, msg = out["estop"]  # sent through the guest's bridge
    assert ok and "uid 65534" in msg
    assert out["guest_exit"] == 0
