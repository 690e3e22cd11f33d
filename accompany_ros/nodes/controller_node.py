"""``controller``: the accompanying controller as a ROS 2 node.

Subscribes the person pose (PoseStamped; AmfiTrack in the robot frame or VICON in the
odom/world frame, told apart by ``header.frame_id``), odometry and obstacles (PoseArray
of centres, optionally a LaserScan); runs the core controller on a timer at ``rate_hz``
from the latest valid inputs and publishes ``cmd_vel``, markers and diagnostics.

The node only converts messages and reads the clock; everything from the input gates to
the safety limiter is one :class:`~accompany_ros.runtime.pipeline.Pipeline`, the same
object the fault sweep and ``accompany run --sensing`` drive.
"""

from __future__ import annotations

import collections
import math
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseArray, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from numpy.typing import NDArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import Marker, MarkerArray

from accompany_ros.core.accompany import Pose
from accompany_ros.core.controller import NO_OBSTACLES
from accompany_ros.core.geometry import quaternion_from_yaw, to_world, yaw_from_quaternion
from accompany_ros.core.metrics import COMFORT_BAND
from accompany_ros.core.params import ControllerConfig, ParameterError, build
from accompany_ros.nodes.common import RELIABLE_QOS, declare, declare_specs, run, sec_to_stamp, stamp_to_sec, values
from accompany_ros.runtime.estimator import EstimatorParams
from accompany_ros.runtime.perception import PerceptionParams
from accompany_ros.runtime.pipeline import Pipeline
from accompany_ros.runtime.safety import SafetyParams
from accompany_ros.runtime.supervisor import REASONS, State, SupervisorParams

FRAME_MODES = ("auto", "robot", "world")
#: markers are for people watching: 10 Hz is plenty (Hz)
MARKER_HZ = 10.0
DIAG_HZ = 1.0
WARN_THROTTLE = 2.0  # s


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__("controller")
        self.cfg_names = declare_specs(self, ControllerConfig)
        self.sup_names = declare_specs(self, SupervisorParams)
        self.est_names = declare_specs(self, EstimatorParams, "estimator.")
        self.safety_names = declare_specs(self, SafetyParams, "safety.")
        self.scan_names = declare_specs(self, PerceptionParams, "scan.")
        person_topic = declare(self, "person_topic", "/human/pose", "person pose topic (PoseStamped)")
        odom_topic = declare(self, "odom_topic", "/odom", "odometry topic (Odometry)")
        obstacles_topic = declare(self, "obstacles_topic", "/obstacles", "obstacle centres (PoseArray)")
        scan_topic = declare(self, "scan_topic", "", "optional LaserScan obstacle source, e.g. scan ('' = off)")
        cmd_topic = declare(self, "cmd_vel_topic", "/cmd_vel", "velocity command topic")
        self.stamped = bool(declare(self, "cmd_vel_stamped", False, "publish TwistStamped instead of Twist"))
        self.base_frame = str(declare(self, "base_frame", "base_link", "robot base frame (AmfiTrack poses)"))
        self.odom_frame = str(declare(self, "odom_frame", "odom", "odometry frame"))
        self.world_frame = str(declare(self, "world_frame", "world", "motion-capture frame, taken as the odom frame"))
        self.frame_mode = str(declare(self, "person_frame_mode", "auto",
                                      "which person frames to accept: auto (robot or world), robot, world"))
        if self.frame_mode not in FRAME_MODES:
            raise ParameterError(f"person_frame_mode: {self.frame_mode!r} is not one of {', '.join(FRAME_MODES)}")

        self.cfg, sup_p, est_p, safety_p = self._candidate([])
        self.pipe = Pipeline(self.cfg, sup_p, est_p, safety_p, build(PerceptionParams, values(self, self.scan_names, "scan.")))
        self._warned: dict[str, float] = {}  # monotonic time of the last warning per reason
        self.centres: NDArray[np.float64] = NO_OBSTACLES
        self.ticks = 0
        self.tick_times: collections.deque[float] = collections.deque(maxlen=200)
        self.step_ms: collections.deque[float] = collections.deque(maxlen=2000)

        self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist, cmd_topic, RELIABLE_QOS)
        self.marker_pub = self.create_publisher(MarkerArray, "~/markers", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(PoseStamped, person_topic, self._on_person, qos_profile_sensor_data)
        self.create_subscription(Odometry, odom_topic, self._on_odom, RELIABLE_QOS)
        self.create_subscription(PoseArray, obstacles_topic, self._on_obstacles, qos_profile_sensor_data)
        if scan_topic:
            self.create_subscription(LaserScan, scan_topic, self._on_scan, qos_profile_sensor_data)
        # registered after the declarations: rclpy runs on-set callbacks while declaring
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.timer = self.create_timer(1.0 / self.cfg.rate_hz, self._tick)
        self.get_logger().info(
            f"controller ready: {self.cfg.method}/{self.cfg.avoidance}, side {self.cfg.side}, "
            f"rho_d {self.cfg.rho_d} m, {self.cfg.rate_hz} Hz, person on {person_topic}")

    # --- clocks and helpers -------------------------------------------------------
    def now(self) -> float:
        return float(self.get_clock().now().nanoseconds) * 1e-9

    def _reject(self, reason: str, what: str, counted: bool = False) -> None:
        key = f"{what}_{reason}"
        if not counted:
            self.pipe.rejects[key] += 1
        # throttled per reason: one call site's throttle let a start-up refusal hide a
        # beacon glitch seconds later
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= WARN_THROTTLE:
            self._warned[key] = now
            self.get_logger().warning(f"{what} refused: {reason} ({self.pipe.rejects[key]} so far)")

    # --- inputs ---------------------------------------------------------------------
    def _on_person(self, msg: PoseStamped) -> None:
        t = stamp_to_sec(msg.header.stamp)
        frame = msg.header.frame_id
        in_robot = frame == self.base_frame and self.frame_mode in ("auto", "robot")
        in_world = frame in (self.odom_frame, self.world_frame) and self.frame_mode in ("auto", "world")
        if not (in_robot or in_world):
            self._reject("frame", "person")
            return
        p = msg.pose.position
        reason = self.pipe.on_person(t, p.x, p.y, in_robot, self.now())
        if reason is not None:
            self._reject(reason, "person", counted=True)

    def _on_odom(self, msg: Odometry) -> None:
        t = stamp_to_sec(msg.header.stamp)
        if msg.header.frame_id not in (self.odom_frame, self.world_frame):
            self._reject("frame", "odom")
            return
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        if not all(math.isfinite(c) for c in (q.x, q.y, q.z, q.w)):
            self._reject("non_finite", "odom")
            return
        pose = Pose(p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
        reason = self.pipe.on_odom(t, pose, msg.twist.twist.linear.x, msg.twist.twist.angular.z, self.now())
        if reason is not None:
            self._reject(reason, "odom", counted=True)

    def _on_obstacles(self, msg: PoseArray) -> None:
        frame = msg.header.frame_id
        pts = [(p.position.x, p.position.y) for p in msg.poses]
        if frame == self.base_frame:
            robot = self.pipe.robot_at(stamp_to_sec(msg.header.stamp)) or self.pipe.robot
            if robot is None:
                return
            pts = [(robot.x + to_world(x, y, robot.th)[0], robot.y + to_world(x, y, robot.th)[1]) for x, y in pts]
        elif frame not in (self.odom_frame, self.world_frame):
            self._reject("frame", "obstacles")
            return
        self.centres = np.array([(x, y, self.cfg.obstacle_radius) for x, y in pts]).reshape(-1, 3)
        self._update_obstacles()

    def _on_scan(self, msg: LaserScan) -> None:
        """Walls as point sets, small clusters as tracked discs, the person left out
        (:mod:`accompany_ros.runtime.perception`, run by the pipeline)."""
        reason = self.pipe.on_scan(stamp_to_sec(msg.header.stamp), np.asarray(msg.ranges, dtype=float),
                                   msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max, self.now())
        if reason is not None:
            self._reject(reason, "scan", counted=True)

    def _update_obstacles(self) -> None:
        self.pipe.set_obstacles(self.centres)

    # --- control loop -------------------------------------------------------------
    def _tick(self) -> None:
        now = self.now()
        self.ticks += 1
        self.tick_times.append(now)
        t0 = time.perf_counter()
        cmd = self.pipe.tick(now)
        if cmd.output is not None:
            self.step_ms.append((time.perf_counter() - t0) * 1e3)
        if cmd.state_changed:
            self.get_logger().info(f"state: {cmd.state.value}")
        self._publish_cmd(cmd.v, cmd.w, now)
        self._periodic(now)

    def _publish_cmd(self, v: float, w: float, now: float) -> None:
        tw = Twist()
        tw.linear.x, tw.angular.z = float(v), float(w)
        if self.stamped:
            msg = TwistStamped()
            sec_to_stamp(now, msg.header.stamp)
            msg.header.frame_id = self.base_frame
            msg.twist = tw
            self.cmd_pub.publish(msg)
        else:
            self.cmd_pub.publish(tw)

    def _periodic(self, now: float) -> None:
        every = max(int(round(self.cfg.rate_hz / MARKER_HZ)), 1)
        if self.ticks % every == 0:
            self._publish_markers(now)
        if self.ticks % max(int(round(self.cfg.rate_hz / DIAG_HZ)), 1) == 0:
            self._publish_diagnostics(now)

    def publish_zero(self) -> None:
        self._publish_cmd(0.0, 0.0, self.now())

    # --- markers and diagnostics ---------------------------------------------------
    def _publish_markers(self, now: float) -> None:
        person = self.pipe.person(now)
        if person is None:
            return
        arr = MarkerArray()
        for i, (radius, rgba) in enumerate([(COMFORT_BAND[0], (1.0, 0.5, 0.0, 0.8)), (COMFORT_BAND[1], (1.0, 0.5, 0.0, 0.8)),
                                            (self.cfg.rho_d, (0.2, 0.6, 1.0, 0.8))]):
            arr.markers.append(self._circle("comfort_band" if i < 2 else "force_zone", i, person.x, person.y, radius, rgba, now))
        for i, obs in enumerate(self.pipe.obstacles):
            reach = float(obs[2]) + self.cfg.robot_radius + self.cfg.bd.d_s
            arr.markers.append(self._circle("obstacle_influence", i, float(obs[0]), float(obs[1]), reach, (1.0, 0.0, 0.0, 0.6), now))
        last = self.pipe.last_out
        if last is not None:
            arr.markers.append(self._arrow("desired", 0, last.desired, (0.0, 1.0, 0.0, 1.0), now))
            arr.markers.append(self._arrow("reference", 0, last.reference, (1.0, 0.0, 1.0, 1.0), now))
        self.marker_pub.publish(arr)

    def _marker(self, ns: str, i: int, kind: int, rgba: tuple[float, float, float, float], now: float) -> Marker:
        m = Marker()
        m.header.frame_id = self.odom_frame
        sec_to_stamp(now, m.header.stamp)
        m.ns, m.id, m.type, m.action = ns, i, kind, Marker.ADD
        m.color.r, m.color.g, m.color.b, m.color.a = rgba
        m.pose.orientation.w = 1.0
        return m

    def _circle(self, ns: str, i: int, x: float, y: float, r: float, rgba: tuple[float, float, float, float],
                now: float) -> Marker:
        m = self._marker(ns, i, Marker.LINE_STRIP, rgba, now)
        m.scale.x = 0.02
        for a in np.linspace(0.0, 2.0 * math.pi, 49):
            m.points.append(Point(x=x + r * math.cos(a), y=y + r * math.sin(a), z=0.0))
        return m

    def _arrow(self, ns: str, i: int, pose: Pose, rgba: tuple[float, float, float, float], now: float) -> Marker:
        m = self._marker(ns, i, Marker.ARROW, rgba, now)
        m.scale.x, m.scale.y, m.scale.z = 0.4, 0.05, 0.05
        m.pose.position.x, m.pose.position.y = pose.x, pose.y
        qx, qy, qz, qw = quaternion_from_yaw(pose.th)
        m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = qx, qy, qz, qw
        return m

    def diagnostics(self, now: float) -> dict[str, str]:
        ages = {"person_age": self.pipe.t_person, "odom_age": self.pipe.t_odom}
        out = {k: ("inf" if t is None else f"{now - t:.3f}") for k, t in ages.items()}
        ts = self.tick_times
        out["loop_rate"] = f"{(len(ts) - 1) / (ts[-1] - ts[0]):.1f}" if len(ts) > 1 and ts[-1] > ts[0] else "0.0"
        if self.step_ms:
            out["step_ms_p50"] = f"{float(np.percentile(self.step_ms, 50)):.3f}"
            out["step_ms_p99"] = f"{float(np.percentile(self.step_ms, 99)):.3f}"
        rejects = self.pipe.rejects
        for what in ("person", "odom", "obstacles"):
            for reason in REASONS:
                out[f"rejected_{what}_{reason}"] = str(rejects[f"{what}_{reason}"])
        out["estimator_rejected"] = str(self.pipe.estimator.rejected)
        out["rejected_scan"] = str(sum(n for k, n in rejects.items() if k.startswith("scan_")))
        st = self.pipe.safety.status
        out["safety_v_cap"] = f"{st.v_cap:.3f}"
        out["safety_limiting"] = st.limiting or "-"
        out["safety_clearance_person"] = f"{st.clearance_person:.3f}"
        out["safety_clearance_obstacle"] = f"{st.clearance_obstacle:.3f}"
        out["safety_scaled_steps"] = str(self.pipe.safety.scaled_steps)
        return out

    def _publish_diagnostics(self, now: float) -> None:
        st = DiagnosticStatus()
        st.name, st.hardware_id = "accompany_ros/controller", self.get_name()
        state = self.pipe.sup.state
        st.level = DiagnosticStatus.OK if state in (State.ACCOMPANYING, State.AVOIDING) else DiagnosticStatus.WARN
        st.message = state.value
        st.values = [KeyValue(key=k, value=v) for k, v in [("state", state.value), *self.diagnostics(now).items()]]
        arr = DiagnosticArray()
        sec_to_stamp(now, arr.header.stamp)
        arr.status = [st]
        self.diag_pub.publish(arr)

    # --- run-time parameter changes -------------------------------------------------
    def _candidate(self, params: list[Parameter]) -> tuple[ControllerConfig, SupervisorParams, EstimatorParams,
                                                           SafetyParams]:
        changed = {p.name: p.value for p in params}

        def merged(names: list[str], prefix: str = "") -> dict[str, Any]:
            cur = values(self, names, prefix)
            cur.update({k[len(prefix):]: v for k, v in changed.items() if k in names})
            return cur

        return (build(ControllerConfig, merged(self.cfg_names)), build(SupervisorParams, merged(self.sup_names)),
                build(EstimatorParams, merged(self.est_names, "estimator.")),
                build(SafetyParams, merged(self.safety_names, "safety.")))

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        try:
            self._candidate(params)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply(self, params: list[Parameter]) -> None:
        cfg, sup_p, est_p, safety_p = self._candidate([])
        rate_changed = cfg.rate_hz != self.cfg.rate_hz
        self.cfg = cfg
        self.pipe.reconfigure(cfg, sup_p, est_p, safety_p)
        if rate_changed:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / cfg.rate_hz, self._tick)
        self.get_logger().info("parameters applied: " + ", ".join(p.name for p in params))


def _on_exit(node: Node) -> None:
    if isinstance(node, ControllerNode):
        node.publish_zero()


def main(args: list[str] | None = None) -> int:
    return run("controller", ControllerNode, on_exit=_on_exit, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
