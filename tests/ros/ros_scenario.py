"""The bridge's end-to-end scenario, run by tests/ros/test_ros_bridge.py inside a private network
namespace (``unshare --net``): it brings loopback up, starts ``graspd run`` on the fake hand and
``graspd ros-bridge``, and drives them from a test node. Prints one JSON object of what it saw.

Usage: python ros_scenario.py WORKDIR
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

PROCS: list[subprocess.Popen[bytes]] = []  # every process started, ended on the way out

CONFIG = """\
[daemon]
socket = "{socket}"
planner_worker = "thread"
hand_rate_hz = 20.0
[hand]
model = "bh8-262"
fake = true
[hand.sim]
speed = 25.0
[hand.serial]
baud = 115200
[scene]
sample = "rectangle"
[camera]
source = "scene"
rate_hz = 10.0
[arm]
kind = "fake"
speed_mm_s = 3000.0
turn_speed_deg_s = 3600.0
tick_s = 0.005
[executor]
settle_s = 0.05
[ros]
status_interval_s = 0.2
reconnect_interval_s = 0.2
rank_services = 3
"""


def main(workdir: Path) -> dict[str, Any]:
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_LOCALHOST_ONLY"] = "1"  # distributions before Iron
    socket = workdir / "g.sock"
    cfg = workdir / "graspd.toml"
    cfg.write_text(CONFIG.format(socket=socket))
    graspd = [sys.executable, "-m", "graspd"]

    def start_daemon() -> subprocess.Popen[bytes]:
        if socket.exists():
            socket.unlink()
        proc = subprocess.Popen([*graspd, "run", "--config", str(cfg)],
                                stderr=(workdir / "daemon.log").open("ab"))
        PROCS.append(proc)
        deadline = time.monotonic() + 30
        while not socket.exists():
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"daemon did not start: {(workdir / 'daemon.log').read_text()}")
            time.sleep(0.05)
        return proc

    daemon = start_daemon()
    bridge = subprocess.Popen([*graspd, "ros-bridge", "--config", str(cfg)],
                              stderr=(workdir / "bridge.log").open("wb"))
    PROCS.append(bridge)
    # A second bridge as a user who may reach the socket (its group) but is no operator.
    workdir.chmod(0o755)
    guest_cfg = workdir / "guest.toml"
    guest_cfg.write_text(CONFIG.format(socket=socket) + 'namespace = "guest"\n')
    (workdir / "guest").mkdir(mode=0o777)
    (workdir / "guest").chmod(0o777)
    as_guest = ["setpriv", "--reuid", "65534", "--regid", "0", "--clear-groups"]
    probe = subprocess.run([*as_guest, sys.executable, "-c", "import rclpy, graspd.ros.node"],
                           env=guest_env(workdir / "guest"), capture_output=True, text=True)
    guest: subprocess.Popen[bytes] | None = None
    if probe.returncode == 0:
        guest = subprocess.Popen([*as_guest, *graspd, "ros-bridge", "--config", str(guest_cfg)],
                                 env=guest_env(workdir / "guest"),
                                 stderr=(workdir / "guest.log").open("wb"))
        PROCS.append(guest)
    out: dict[str, Any] = {}
    try:
        out = drive(daemon, bridge, guest is not None, start_daemon,
                    [*graspd[:1], "-m", "graspd.cli.ctl", "--socket", str(socket)])
        if guest is None:
            out["guest_unavailable"] = (probe.stderr.strip().splitlines() or ["?"])[-1]
    finally:
        for p in PROCS:
            if p.poll() is None:
                p.send_signal(signal.SIGINT if p in (bridge, guest) else signal.SIGTERM)
        out["bridge_exit"] = bridge.wait(15)
        out["guest_exit"] = guest.wait(15) if guest else None
        for p in PROCS:
            p.wait(15)
    return out


def guest_env(home: Path) -> dict[str, str]:
    """Another user's environment: Fast DDS over UDP only. Its shared-memory transport, which
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST turns on, loses the replies between two users (the
    service is discovered, the call never answered). The namespace has only loopback anyway."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY")}
    return {**env, "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "HOME": str(home),
            "ROS_LOG_DIR": str(home)}


def drive(daemon: subprocess.Popen[bytes], bridge: subprocess.Popen[bytes], with_guest: bool,
          start_daemon: Callable[[], subprocess.Popen[bytes]], ctl: list[str]) -> dict[str, Any]:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import (
        DurabilityPolicy,
        QoSProfile,
        ReliabilityPolicy,
        qos_profile_sensor_data,
    )
    from sensor_msgs.msg import CompressedImage, JointState
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from visualization_msgs.msg import MarkerArray

    rclpy.init()
    node = rclpy.create_node("graspd_test")
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    joints: list[tuple[float, Any]] = []
    states: list[tuple[float, dict[str, Any]]] = []
    diags: list[list[tuple[int, str, str]]] = []
    markers: list[int] = []
    images: list[tuple[str, int]] = []
    node.create_subscription(JointState, "/bhand/joint_states",
                             lambda m: joints.append((time.time(), m)), qos_profile_sensor_data)
    node.create_subscription(String, "/bhand/state",
                             lambda m: states.append((time.time(), json.loads(m.data))), latched)
    node.create_subscription(
        DiagnosticArray, "/diagnostics",
        lambda m: diags.append([(s.level[0], s.name, s.message) for s in m.status]), latched)
    node.create_subscription(MarkerArray, "/bhand/plan_markers",
                             lambda m: markers.append(len(m.markers)), latched)
    node.create_subscription(CompressedImage, "/bhand/image/compressed",
                             lambda m: images.append((m.format, len(m.data))),
                             qos_profile_sensor_data)
    clients = {n: node.create_client(Trigger, f"/bhand/{n}")
               for n in ("plan", "execute_best", "estop", "open", "reset", "execute_rank_1")}
    if with_guest:
        clients |= {f"guest/{n}": node.create_client(Trigger, f"/guest/{n}")
                    for n in ("open", "estop")}

    def spin_until(pred: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not pred():
            if time.monotonic() > deadline:
                return False
            rclpy.spin_once(node, timeout_sec=0.02)
        return True

    def call(name: str) -> tuple[bool, str, float]:
        cli = clients[name]
        if not cli.wait_for_service(timeout_sec=20.0):
            raise RuntimeError(f"no service {name}")
        t0 = time.perf_counter()
        fut = cli.call_async(Trigger.Request())
        if not spin_until(fut.done, 60.0):
            raise RuntimeError(f"{name}: no reply")
        res = fut.result()
        return bool(res.success), str(res.message), (time.perf_counter() - t0) * 1000.0

    def seen_state(name: str) -> Callable[[], bool]:
        return lambda: any(s["state"] == name for _, s in states)

    def link_level(level: int) -> Callable[[], bool]:
        return lambda: bool(diags) and any(
            lv == level and n == "graspd: daemon link" for lv, n, _ in diags[-1])

    out: dict[str, Any] = {}
    out["first_joint_state"] = spin_until(lambda: len(joints) > 0, 30.0)
    n0, t0 = len(joints), time.monotonic()
    spin_until(lambda: False, 3.0)
    out["joint_states_hz"] = (len(joints) - n0) / (time.monotonic() - t0)
    if joints:
        m = joints[-1][1]
        out["joint_names"] = list(m.name)
        out["joint_positions"] = list(m.position)
        out["joint_efforts"] = list(m.effort)
    out["link_ok"] = spin_until(link_level(0), 10.0)

    out["plan"] = call("plan")[:2]
    out["markers"] = spin_until(lambda: bool(markers) and markers[-1] > 1, 10.0)
    out["image"] = spin_until(lambda: bool(images), 15.0)
    out["images"] = images[:1]
    out["execute_best"] = call("execute_best")[:2]
    out["held"] = spin_until(seen_state("HELD"), 60.0)
    held = next((at, s) for at, s in states if s["state"] == "HELD") if out["held"] else None
    lags = [(at - float(st["time"])) * 1000.0 for at, st in states if st.get("previous")]
    if lags:  # every state change of the grasp, daemon's change -> the test node's callback
        out["state_latency_ms"] = {"n": len(lags), "median": statistics.median(lags),
                                   "max": max(lags)}
    if held:
        # The joint_states of the held hand against the daemon's own reading of it.
        spin_until(lambda: joints[-1][1].header.stamp.sec > int(held[1]["time"]) + 1, 10.0)
        m = joints[-1][1]
        raw = subprocess.run([*ctl, "raw", json.dumps(
            {"jsonrpc": "2.0", "id": 1, "method": "hand.state"})], capture_output=True,
            check=True).stdout
        out["held_reading"] = json.loads(raw)
        out["held_joints"] = {"names": list(m.name), "positions": list(m.position),
                              "efforts": list(m.effort)}
    out["rank_1_while_held"] = call("execute_rank_1")[:2]  # the daemon refuses: busy / held
    if with_guest:
        out["guest_open"] = call("guest/open")[:2]  # not an operator: refused
    out["estop"] = call("guest/estop" if with_guest else "estop")[:2]  # E-stop from anyone
    out["estopped"] = spin_until(seen_state("ESTOP"), 10.0)
    rtts = [call("estop")[2] for _ in range(10)]
    out["estop_rtt_ms"] = {"median": statistics.median(rtts), "max": max(rtts)}
    out["open_in_estop"] = call("open")[:2]

    # The daemon goes away: diagnostics say so, commands fail unsent; it comes back:
    # the bridge reconnects by itself and has replayed nothing.
    daemon.send_signal(signal.SIGTERM)
    daemon.wait(15)
    out["link_error_reported"] = spin_until(link_level(2), 10.0)
    out["link_error_message"] = [m for _, n, m in diags[-1] if n == "graspd: daemon link"]
    out["open_while_away"] = call("open")[:2]
    states.clear()
    new_daemon = start_daemon()
    out["reconnected"] = spin_until(link_level(0), 20.0)
    status = json.loads(subprocess.run([*ctl, "status", "--json"], capture_output=True,
                                       check=True).stdout)
    out["after_reconnect"] = {"state": status["state"], "action": status["action"]}
    out["state_after_reconnect"] = [s["state"] for _, s in states][-1:]
    new_daemon.send_signal(signal.SIGTERM)
    new_daemon.wait(15)
    node.destroy_node()
    rclpy.try_shutdown()
    out["bridge_alive"] = bridge.poll() is None
    return out


if __name__ == "__main__":
    print(json.dumps(main(Path(sys.argv[1]))))
