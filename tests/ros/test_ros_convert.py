"""The bridge's pure conversions against hand-computed values (no rclpy needed)."""

from __future__ import annotations

import math

import pytest

from graspd.calibration import Calibration
from graspd.cli.main import main
from graspd.config import Config, RosConfig
from graspd.config.sections import BHAND_JOINT_NAMES
from graspd.errors import ConfigError, GraspdError
from graspd.ros import convert, node
from graspd.rpc.client import DaemonUnavailable, RemoteError

READING = {"time": 1765990000.25, "stale": False, "why": None, "state": "IDLE",
           "positions_deg": {"F1": 90.0, "F2": 45.0, "F3": 0.0, "SPREAD": 180.0},
           "strain": {"F1": 51, "F2": 255, "F3": 0}, "strain_full_scale": 255,
           "temperature_c": {"hand": 25.1}, "read_ms": 14.2}


def test_strain_to_effort_is_the_polynomial_of_the_full_scale_fraction() -> None:
    assert convert.effort_from_strain(51, 255, [1.0, 0.0]) == pytest.approx(0.2)
    assert convert.effort_from_strain(51, 255, [2.0, 1.0, 0.5]) == pytest.approx(
        2 * 0.04 + 0.2 + 0.5)
    # Robotnik bhand_node's strain_to_nm on raw 12-bit counts: at 2000 counts
    # 2.754e-10*2000^3 - 1.708e-6*2000^2 + 0.003764*2000 - 2.85 = 2.2032 - 6.832 + 7.528 - 2.85
    rescaled = [2.754e-10 * 4095**3, -1.708e-06 * 4095**2, 0.003764 * 4095, -2.85]
    assert convert.effort_from_strain(2000, 4095, rescaled) == pytest.approx(0.0492, abs=1e-9)
    documented = [18.911, -28.641, 15.414, -2.85]  # the rounded form in the config's doc
    assert convert.effort_from_strain(2000, 4095, documented) == pytest.approx(0.0492,
                                                                                abs=1e-3)


def test_joint_values_in_radians_with_tips_coupled_and_both_spread_joints() -> None:
    v = convert.joint_values(READING, BHAND_JOINT_NAMES, 1 / 3, [1.0, 0.0])
    assert v is not None
    assert v.stamp_s == 1765990000.25
    assert v.names == BHAND_JOINT_NAMES
    # F1 inner 90 deg, tip 30 deg; F2 45 / 15; F3 0 / 0; spread 180 deg on j11 and j21.
    expected = [math.pi / 2, math.pi / 6, math.pi / 4, math.pi / 12, 0.0, 0.0, math.pi, math.pi]
    assert v.positions_rad == pytest.approx(expected)
    assert v.efforts == pytest.approx([0.2, 0.2, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])


def test_a_stale_reading_publishes_nothing() -> None:
    stale = {**READING, "stale": True, "why": "an action holds the hand"}
    assert convert.joint_values(stale, BHAND_JOINT_NAMES, 1 / 3, [1.0, 0.0]) is None


def test_stamp_splits_seconds() -> None:
    assert convert.stamp(1.5) == (1, 500_000_000)
    assert convert.stamp(1765990000.25) == (1765990000, 250_000_000)


def test_diagnostics_say_when_the_daemon_is_away_and_what_faulted() -> None:
    (away,) = convert.diagnostics(None, None, "graspd is not running (no socket at /x)")
    assert (away.level, away.name) == (convert.ERROR, "graspd: daemon link")
    assert away.message == "graspd is not running (no socket at /x); retrying"
    status = {"state": "ESTOP", "reason": "estop requested", "estop": True, "hand": "bh8-262",
              "fake": True, "version": "0.1.0", "uptime_s": 3.0, "clients": 2,
              "camera": {"source": "scene nut", "fault": "no frame for 2.0 s", "frames": 9,
                         "age_s": 2.5}}
    by_name = {d.name: d for d in convert.diagnostics(status, READING, None)}
    assert by_name["graspd: daemon link"].level == convert.OK
    assert by_name["graspd: executor"].level == convert.ERROR
    assert by_name["graspd: executor"].message == "ESTOP: estop requested"
    assert ("temperature_c.hand", "25.1") in by_name["graspd: hand"].values
    assert by_name["graspd: hand"].hardware_id == "bh8-262"
    assert (by_name["graspd: camera"].level, by_name["graspd: camera"].message) == (
        convert.ERROR, "no frame for 2.0 s")
    idle = {**status, "state": "IDLE", "reason": None, "camera": {"fault": None}}
    assert all(d.level == convert.OK for d in convert.diagnostics(idle, None, None))


PLAN = {
    "objects": [{"id": 0, "contours": [{"id": 0, "hole": False, "points_px": [
        [0, 0], [100, 0], [100, 100], [0, 100]]}],
        "regions": [{"id": 0, "start_px": [0, 0], "end_px": [100, 0]}]}],
    "configurations": [
        {"rank": 1, "object": 0, "feasible": False, "reachable": True,
         "contacts_px": [[0, 0]], "wrist": {"x_mm": 0.0, "y_mm": 0.0, "theta_deg": 0.0}},
        {"rank": 2, "object": 0, "feasible": True, "reachable": True,
         "contacts_px": [[50, 0], [50, 100]], "quality": {"Q": 0.5},
         "wrist": {"x_mm": 25.0, "y_mm": 25.0, "theta_deg": 90.0}}],
}


def flat(points: list[tuple[float, float, float]]) -> list[float]:
    return [c for p in points for c in p]


def approx_points(points: list[tuple[float, float, float]]) -> object:
    return pytest.approx(flat(points))


def test_plan_markers_in_metres_with_the_configuration_the_daemon_would_execute() -> None:
    cal = Calibration.from_scale(0.5)  # 100 px = 50 mm = 0.05 m
    outline, regions, contacts, wrist = convert.plan_markers(PLAN, cal)
    assert outline.kind == "line_strip"
    assert flat(outline.points) == approx_points([(0, 0, 0), (0.05, 0, 0), (0.05, 0.05, 0),
                                            (0, 0.05, 0), (0, 0, 0)])
    assert flat(regions.points) == approx_points([(0, 0, 0), (0.05, 0, 0)])
    # rank 1 is not feasible: the best executable is rank 2
    assert flat(contacts.points) == approx_points([(0.025, 0, 0), (0.025, 0.05, 0)])
    assert wrist.kind == "arrow"
    assert flat(wrist.points) == approx_points([(0.025, 0.025, 0), (0.025, 0.055, 0)])
    assert len({m.id for m in (outline, regions, contacts, wrist)}) == 4
    *_, contacts1, _ = convert.plan_markers(PLAN, cal, rank=1)
    assert flat(contacts1.points) == approx_points([(0, 0, 0)])
    assert len(convert.plan_markers(PLAN, cal, rank=7)) == 2  # no such rank: outlines only


def test_trigger_messages_are_one_line() -> None:
    refused = RemoteError(-32003, "execute needs an operator (uid 1000)")
    assert node.refusal(refused) == "NOT_PERMITTED: execute needs an operator (uid 1000)"
    assert node.refusal(DaemonUnavailable("graspd is not running (not sent)")) == \
        "graspd is not running (not sent)"
    started = {"action": 3, "rank": 2, "frame_id": 12, "object": 0, "state": "PRESHAPING"}
    assert node.describe("execute", started) == \
        "action 3 started: rank 2 on object 0 (frame 12)"
    assert node.describe("estop", {"state": "ESTOP", "reason": "estop requested"}) == \
        "state ESTOP: estop requested"
    assert node.describe("plan", {"frame_id": 4, "plan": PLAN}) == \
        "frame 4: 2 configurations, 1 reachable, best rank 2 (object 0, Q 0.500)"


def test_joint_names_must_be_eight() -> None:
    with pytest.raises(ConfigError, match=r"^config: ros\.joint_names needs 8 names"):
        RosConfig(joint_names=["a"]).validate()
    assert Config().ros.joint_names == BHAND_JOINT_NAMES


def test_without_rclpy_the_command_says_how_to_install(monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    monkeypatch.setattr(node, "MODULES", ("graspd_no_such_ros_module",))
    with pytest.raises(GraspdError, match=r"pip install 'graspd\[ros\]'"):
        node.import_ros()
    assert main(["ros-bridge", "--socket", "/nonexistent.sock"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("graspd: error: ros-bridge needs ROS 2's Python packages "
                          "(graspd_no_such_ros_module is missing): pip install 'graspd[ros]'")


def test_gripper_command_maps_to_open_or_the_best_grasp() -> None:
    assert convert.gripper_method(0.085) == "open"
    assert convert.gripper_method(0.0) == "execute"
    assert convert.gripper_outcome("held") == (True, True)
    assert convert.gripper_outcome("released") == (True, False)
    for failed in ("failed", "dropped", "aborted", None):
        assert convert.gripper_outcome(failed) == (False, False)
