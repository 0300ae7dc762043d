"""The rclpy node of ``graspd ros-bridge``: topics, services and the gripper action.

``docs/ros.md`` lists them with their types and QoS: names under ``ros.namespace`` (default
``bhand``) but ``/diagnostics``; sensor data (``joint_states``, ``image/compressed``) best
effort; state, action progress, plan markers and diagnostics reliable and transient local, so a
node that starts later gets the latest at once. Every service is a std_srvs/Trigger that sends
its request once (``execute_rank_<N>`` for a given rank: std_srvs has no integer request, and a
type of our own would need a compiled interface package that a pip extra cannot ship).
"""

from __future__ import annotations

import array
import asyncio
import base64
import importlib
import json
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from graspd import logs
from graspd.calibration import Calibration
from graspd.config import Config
from graspd.errors import GraspdError
from graspd.ros import convert
from graspd.ros.link import DaemonLink
from graspd.rpc.client import DaemonUnavailable, RemoteError
from graspd.rpc.jsonrpc import Code

log = logs.get("ros.node")

INSTALL_HINT = ("pip install 'graspd[ros]' (ROS 2 wheels), or source a ROS 2 installation "
                "(/opt/ros/DISTRO/setup.bash)")
MODULES = ("rclpy", "std_msgs.msg", "std_srvs.srv", "sensor_msgs.msg", "diagnostic_msgs.msg",
           "visualization_msgs.msg", "geometry_msgs.msg", "builtin_interfaces.msg")
CAMERA_FRAME = "graspd_camera"


def import_ros() -> dict[str, Any]:
    """The ROS modules the bridge uses; GraspdError with the install hint when one is missing."""
    out = {}
    for name in MODULES:
        try:
            out[name] = importlib.import_module(name)
        except ImportError as err:
            raise GraspdError(f"ros-bridge needs ROS 2's Python packages ({err.name or name} "
                              f"is missing): {INSTALL_HINT}") from None
    return out


def describe(method: str, result: Any) -> str:
    """A daemon result as the one line of a Trigger reply."""
    if not isinstance(result, dict):
        return json.dumps(result)
    if method == "plan":
        configs = result["plan"].get("configurations") or []
        best = convert.chosen_configuration(result["plan"], None)
        reachable = sum(1 for c in configs if c.get("feasible") and c.get("reachable"))
        head = (f"frame {result['frame_id']}: {len(configs)} configurations, "
                f"{reachable} reachable")
        return head + (f", best rank {best['rank']} (object {best['object']}, "
                       f"Q {best['quality']['Q']:.3f})" if best else "")
    if method == "execute":
        return (f"action {result['action']} started: rank {result['rank']} on object "
                f"{result['object']} (frame {result['frame_id']})")
    reason = result.get("reason")
    return f"state {result.get('state')}" + (f": {reason}" if reason else "")


def refusal(err: Exception) -> str:
    """A refusal as the one line of a Trigger reply."""
    if isinstance(err, RemoteError):
        try:
            name = Code(err.code).name
        except ValueError:
            name = str(err.code)
        return f"{name}: {err.message}"
    return str(err)


class Bridge:
    """The node, its publishers and services, and the link thread feeding them."""

    def __init__(self, cfg: Config, socket_path: str) -> None:
        self.cfg = cfg
        self.rcfg = cfg.ros
        self.socket_path = socket_path
        self.ros = import_ros()
        self.cal = Calibration.from_config(cfg.calibration)
        self.loop = asyncio.new_event_loop()
        self.link = DaemonLink(socket_path, self, self.rcfg.status_interval_s,
                               self.rcfg.reconnect_interval_s)
        self._status: dict[str, Any] | None = None
        self._reading: dict[str, Any] | None = None
        self._plan: dict[str, Any] | None = None
        self._image_busy = False
        self._image_last = 0.0
        self._done: dict[int, dict[str, Any]] = {}
        self._waiting: dict[int, Future[dict[str, Any]]] = {}
        self._lock = threading.Lock()
        self.crashed: str | None = None

    # -- setup ----------------------------------------------------------------------------

    def run(self) -> int:
        rclpy = self.ros["rclpy"]
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

        rclpy.init()
        node = rclpy.create_node(self.rcfg.node_name, namespace=self.rcfg.namespace)
        self.node = node
        try:
            self._make_publishers()
            group = ReentrantCallbackGroup()
            self._make_services(group)
            self._make_action(group)
            thread = threading.Thread(target=self._link_thread, name="graspd-link",
                                      daemon=True)
            thread.start()
            executor = MultiThreadedExecutor(num_threads=4)
            executor.add_node(node)
            log.info("ros bridge up", node=node.get_fully_qualified_name(),
                     socket=self.socket_path)
            try:
                executor.spin()
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
            finally:
                self.loop.call_soon_threadsafe(self.link.stop)
                thread.join(timeout=5.0)
                executor.shutdown(timeout_sec=1.0)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        return 1 if self.crashed else 0

    def _link_thread(self) -> None:
        asyncio.set_event_loop(self.loop)
        try:
            self.loop.run_until_complete(self.link.run())
        except Exception as err:  # a bug: end the node rather than serve without a link
            self.crashed = f"{type(err).__name__}: {err}"
            log.error("daemon link failed; the bridge stops", error=self.crashed)
            self.ros["rclpy"].try_shutdown()
        finally:
            self.loop.close()

    def _make_publishers(self) -> None:
        from rclpy.qos import (
            DurabilityPolicy,
            HistoryPolicy,
            QoSProfile,
            ReliabilityPolicy,
            qos_profile_sensor_data,
        )

        def latched(depth: int) -> Any:
            return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)

        sm, dm = self.ros["sensor_msgs.msg"], self.ros["diagnostic_msgs.msg"]
        vm, std = self.ros["visualization_msgs.msg"], self.ros["std_msgs.msg"]
        n = self.node
        self.pub_joints = n.create_publisher(sm.JointState, "joint_states",
                                             qos_profile_sensor_data)
        self.pub_image = n.create_publisher(sm.CompressedImage, "image/compressed",
                                            qos_profile_sensor_data)
        self.pub_diag = n.create_publisher(dm.DiagnosticArray, "/diagnostics", latched(1))
        self.pub_state = n.create_publisher(std.String, "state", latched(1))
        self.pub_action = n.create_publisher(std.String, "action", latched(10))
        self.pub_markers = n.create_publisher(vm.MarkerArray, "plan_markers", latched(1))

    def _make_services(self, group: Any) -> None:
        trigger = self.ros["std_srvs.srv"].Trigger
        services: list[tuple[str, str, dict[str, Any] | None]] = [
            ("initialize", "reset", None), ("reset", "reset", None), ("open", "open", None),
            ("stop", "stop", None), ("estop", "estop", None), ("plan", "plan", None),
            ("execute_best", "execute", None),
            *((f"execute_rank_{r}", "execute", {"rank": r})
              for r in range(1, self.rcfg.rank_services + 1))]
        for name, method, params in services:
            self.node.create_service(trigger, name, self._trigger(method, params),
                                     callback_group=group)

    def _trigger(self, method: str, params: dict[str, Any] | None) -> Callable[[Any, Any], Any]:
        def callback(_request: Any, response: Any) -> Any:
            log.info("service called", method=method, params=params)
            ok, result = self.request(method, params)
            response.success = ok
            try:
                response.message = describe(method, result) if ok else str(result)
            except (KeyError, TypeError):  # a result of another shape: say it as it came
                response.message = json.dumps(result)
            if ok and method == "plan":
                self._plan = result["plan"]
                self._publish_markers(None)
            elif ok and method == "execute":
                self._publish_markers(int(result["rank"]))
            return response
        return callback

    def request(self, method: str, params: dict[str, Any] | None = None) -> tuple[bool, Any]:
        """One daemon request from a ROS thread: (True, result) or (False, one-line refusal)."""
        try:
            fut = asyncio.run_coroutine_threadsafe(
                self.link.call(method, params, self.rcfg.call_timeout_s), self.loop)
        except RuntimeError:  # the link's loop has ended: the bridge is stopping
            return False, "the bridge is stopping (not sent)"
        try:
            return True, fut.result(self.rcfg.call_timeout_s + 5.0)
        except (RemoteError, DaemonUnavailable) as err:
            return False, refusal(err)
        except TimeoutError:
            fut.cancel()
            return False, f"no reply to {method} within {self.rcfg.call_timeout_s:g} s"

    # -- gripper action (control_msgs is not a dependency of the extra) ------------------------

    def _make_action(self, group: Any) -> None:
        try:
            control = importlib.import_module("control_msgs.action")
            from rclpy.action import ActionServer, CancelResponse
        except ImportError as err:
            log.info("gripper_command action skipped: control_msgs is not importable",
                     missing=err.name)
            return

        def execute(goal: Any) -> Any:
            method = convert.gripper_method(float(goal.request.command.position))
            result = control.GripperCommand.Result()
            ok, started = self.request(method)
            done = self.wait_done(int(started["action"])) if ok else None
            result.reached_goal, result.stalled = convert.gripper_outcome(
                done.get("verdict") if done else None)
            if result.reached_goal:
                goal.succeed()
            else:
                log.warning("gripper_command failed", method=method,
                            why=started if not ok else (done or {}).get("reason"))
                goal.abort()
            return result

        def cancel(_goal: Any) -> Any:
            self.request("stop")  # the only way to end a running action: it then needs reset
            return CancelResponse.ACCEPT

        self.action_server = ActionServer(self.node, control.GripperCommand, "gripper_command",
                                          execute, cancel_callback=cancel,
                                          callback_group=group)

    def wait_done(self, action: int) -> dict[str, Any] | None:
        """The ``done`` event of an action (None when the link drops or the deadline passes)."""
        with self._lock:
            if action in self._done:
                return self._done[action]
            fut: Future[dict[str, Any]] = Future()
            self._waiting[action] = fut
        try:
            return fut.result(self.cfg.executor.step_deadline_s * 8)
        except Exception:
            return None
        finally:
            with self._lock:
                self._waiting.pop(action, None)

    # -- the link's sink (called on the link's loop) ---------------------------------------

    def link_changed(self, error: str | None, hello: dict[str, Any] | None) -> None:
        if error is not None:
            self._status = None
            with self._lock:
                for fut in self._waiting.values():
                    fut.set_exception(DaemonUnavailable(error))
                self._waiting.clear()
        elif hello is not None:
            self._publish_state({"state": hello.get("state"), "previous": None, "reason": None,
                                 "action": None, "time": time.time()})
        self._publish_diagnostics(error)

    def status(self, status: dict[str, Any]) -> None:
        self._status = status
        self._publish_diagnostics(None)

    def notified(self, method: str, params: dict[str, Any]) -> None:
        if method == "hand":
            self._reading = params
            self._publish_joints(params)
        elif method == "state":
            self._publish_state(params)
        elif method == "action":
            self._on_action(params)
        elif method == "plan":
            self.loop.create_task(self._fetch_plan())
        elif method == "frame":
            self._maybe_fetch_image()

    def _on_action(self, params: dict[str, Any]) -> None:
        self.pub_action.publish(self.ros["std_msgs.msg"].String(data=json.dumps(params)))
        if params.get("event") == "done":
            with self._lock:
                action = int(params["action"])
                self._done[action] = params
                for old in sorted(self._done)[:-16]:
                    del self._done[old]
                fut = self._waiting.pop(action, None)
            if fut is not None:
                fut.set_result(params)

    async def _fetch_plan(self) -> None:
        try:
            result = await self.link.call("plan", {"fresh": False}, self.rcfg.call_timeout_s)
        except (RemoteError, DaemonUnavailable) as err:
            log.warning("plan fetch failed", error=str(err))
            return
        self._plan = result["plan"]
        self._publish_markers(None)

    def _maybe_fetch_image(self) -> None:
        rate = self.rcfg.image_rate_hz
        now = time.monotonic()
        if (rate <= 0 or self._image_busy or now - self._image_last < 1.0 / rate
                or self.pub_image.get_subscription_count() == 0):
            return
        self._image_busy, self._image_last = True, now
        self.loop.create_task(self._fetch_image())

    async def _fetch_image(self) -> None:
        try:
            frame = await self.link.call("frame", {"annotate": True}, self.rcfg.call_timeout_s)
        except (RemoteError, DaemonUnavailable) as err:
            log.warning("frame fetch failed", error=str(err))
            return
        finally:
            self._image_busy = False
        msg = self.ros["sensor_msgs.msg"].CompressedImage()
        self._header(msg.header, float(frame["frame_time"]), CAMERA_FRAME)
        msg.format = str(frame["format"])
        msg.data = array.array("B", base64.b64decode(frame["data"]))
        self.pub_image.publish(msg)

    # -- messages -------------------------------------------------------------------------

    def _header(self, header: Any, t_s: float, frame_id: str) -> None:
        sec, nanosec = convert.stamp(t_s)
        header.stamp = self.ros["builtin_interfaces.msg"].Time(sec=sec, nanosec=nanosec)
        header.frame_id = frame_id

    def _publish_joints(self, reading: dict[str, Any]) -> None:
        values = convert.joint_values(reading, self.rcfg.joint_names,
                                      self.cfg.hand.links.coupling, self.rcfg.effort_poly)
        if values is None:
            return
        msg = self.ros["sensor_msgs.msg"].JointState()
        self._header(msg.header, values.stamp_s, "")
        msg.name = values.names
        msg.position = values.positions_rad
        msg.effort = values.efforts
        self.pub_joints.publish(msg)

    def _publish_state(self, params: dict[str, Any]) -> None:
        self.pub_state.publish(self.ros["std_msgs.msg"].String(data=json.dumps(params)))

    def _publish_diagnostics(self, error: str | None) -> None:
        dm = self.ros["diagnostic_msgs.msg"]
        arr = dm.DiagnosticArray()
        self._header(arr.header, time.time(), "")
        for d in convert.diagnostics(self._status, self._reading, error):
            arr.status.append(dm.DiagnosticStatus(
                level=bytes([d.level]), name=d.name, message=d.message,
                hardware_id=d.hardware_id or "graspd",
                values=[dm.KeyValue(key=k, value=v) for k, v in d.values]))
        self.pub_diag.publish(arr)

    def _publish_markers(self, rank: int | None) -> None:
        if self._plan is None:
            return
        vm, gm, std = (self.ros["visualization_msgs.msg"], self.ros["geometry_msgs.msg"],
                       self.ros["std_msgs.msg"])
        kinds = {"line_strip": vm.Marker.LINE_STRIP, "line_list": vm.Marker.LINE_LIST,
                 "sphere_list": vm.Marker.SPHERE_LIST, "arrow": vm.Marker.ARROW}
        out = vm.MarkerArray()
        out.markers.append(vm.Marker(action=vm.Marker.DELETEALL))
        now = time.time()
        for spec in convert.plan_markers(self._plan, self.cal, rank):
            m = vm.Marker(ns=spec.ns, id=spec.id, type=kinds[spec.kind], action=vm.Marker.ADD)
            self._header(m.header, now, self.rcfg.plan_frame)
            m.pose.orientation.w = 1.0
            m.points = [gm.Point(x=x, y=y, z=z) for x, y, z in spec.points]
            m.color = std.ColorRGBA(r=spec.rgba[0], g=spec.rgba[1], b=spec.rgba[2],
                                    a=spec.rgba[3])
            m.scale = gm.Vector3(x=spec.scale[0], y=spec.scale[1], z=spec.scale[2])
            out.markers.append(m)
        self.pub_markers.publish(out)
