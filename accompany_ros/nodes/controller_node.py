"""``controller``: the accompanying controller as a ROS 2 node.

Subscribes the person pose (PoseStamped; AmfiTrack in the robot frame or VICON in the
odom/world frame, told apart by ``header.frame_id``), odometry and obstacles (PoseArray
of centres, optionally a LaserScan); runs the core controller on a timer at ``rate_hz``
from the latest valid inputs and publishes ``cmd_vel``, markers and diagnostics.

The node only converts messages and reads the clock; validation, watchdogs and the stop
ramp live in :mod:`accompany_ros.supervisor`, the person tracker in
:mod:`accompany_ros.estimator`, the control law in :mod:`accompany_ros.controller`.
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

from ..accompany import Pose
from ..controller import NO_OBSTACLES, AccompanyController, ControlOutput
from ..estimator import EstimatorParams, PersonEstimator
from ..geometry import quaternion_from_yaw, to_world, yaw_from_quaternion
from ..metrics import COMFORT_BAND
from ..params import ControllerConfig, ParameterError, build
from ..safety import SafetyLimiter, SafetyParams
from ..supervisor import REASONS, OdomHistory, StampGate, State, Supervisor, SupervisorParams
from .common import RELIABLE_QOS, declare, declare_specs, run, sec_to_stamp, stamp_to_sec, values

FRAME_MODES = ("auto", "robot", "world")
#: markers are for people watching: 10 Hz is plenty (Hz)
MARKER_HZ = 10.0
DIAG_HZ = 1.0
#: a scan point cluster breaks where neighbours are further apart than this (m)
SCAN_CLUSTER_GAP = 0.15
WARN_THROTTLE = 2.0  # s


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__("controller")
        self.cfg_names = declare_specs(self, ControllerConfig)
        self.sup_names = declare_specs(self, SupervisorParams)
        self.est_names = declare_specs(self, EstimatorParams, "estimator.")
        self.safety_names = declare_specs(self, SafetyParams, "safety.")
        person_topic = declare(self, "person_topic", "/human/pose", "person pose topic (PoseStamped)")
        odom_topic = declare(self, "odom_topic", "/odom", "odometry topic (Odometry)")
        obstacles_topic = declare(self, "obstacles_topic", "/obstacles", "obstacle centres (PoseArray)")
        scan_topic = declare(self, "scan_topic", "", "optional LaserScan obstacle source ('' = off)")
        cmd_topic = declare(self, "cmd_vel_topic", "/cmd_vel", "velocity command topic")
        self.stamped = bool(declare(self, "cmd_vel_stamped", False, "publish TwistStamped instead of Twist"))
        self.base_frame = str(declare(self, "base_frame", "base_link", "robot base frame (AmfiTrack poses)"))
        self.odom_frame = str(declare(self, "odom_frame", "odom", "odometry frame"))
        self.world_frame = str(declare(self, "world_frame", "world", "motion-capture frame, taken as the odom frame"))
        self.frame_mode = str(declare(self, "person_frame_mode", "auto",
                                      "which person frames to accept: auto (robot or world), robot, world"))
        if self.frame_mode not in FRAME_MODES:
            raise ParameterError(f"person_frame_mode: {self.frame_mode!r} is not one of {', '.join(FRAME_MODES)}")

        self.cfg = build(ControllerConfig, values(self, self.cfg_names))
        sup_p = build(SupervisorParams, values(self, self.sup_names))
        est_p = build(EstimatorParams, values(self, self.est_names, "estimator."))
        # the safety limiter sits after the control law and the stop ramp: every command passes it
        self.safety = SafetyLimiter(build(SafetyParams, values(self, self.safety_names, "safety.")),
                                    self.cfg.limits, self.cfg.robot_radius)
        self.ctrl = AccompanyController(self.cfg)
        self.sup = Supervisor(sup_p, self.cfg.limits)
        self.estimator = PersonEstimator(est_p)
        self.person_gate = StampGate(sup_p.max_future)
        self.odom_gate = StampGate(sup_p.max_future)
        self.rejects: collections.Counter[str] = collections.Counter()
        self._warned: dict[str, float] = {}  # monotonic time of the last warning per reason
        self.history = OdomHistory()
        self.robot: Pose | None = None
        self.robot_vel = (0.0, 0.0)
        self.t_odom: float | None = None
        self.t_person: float | None = None
        self.obstacles: NDArray[np.float64] = NO_OBSTACLES
        self.scan_obstacles: NDArray[np.float64] = NO_OBSTACLES
        self.last_tick: float | None = None
        self.ticks = 0
        self.tick_times: collections.deque[float] = collections.deque(maxlen=200)
        self.step_ms: collections.deque[float] = collections.deque(maxlen=2000)
        self.last_out: ControlOutput | None = None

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

    def _reject(self, reason: str, what: str) -> None:
        key = f"{what}_{reason}"
        self.rejects[key] += 1
        # throttled per reason: one call site's throttle let a start-up refusal hide a
        # beacon glitch seconds later
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= WARN_THROTTLE:
            self._warned[key] = now
            self.get_logger().warning(f"{what} refused: {reason} ({self.rejects[key]} so far)")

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
        reason = self.person_gate.check(t, self.now(), (p.x, p.y))
        if reason is not None:
            self._reject(reason, "person")
            return
        x, y = p.x, p.y
        if in_robot:
            robot = self.history.at(t)
            if robot is None:
                self._reject("no_odom_at_stamp", "person")
                return
            dx, dy = to_world(x, y, robot.th)
            x, y = robot.x + dx, robot.y + dy
        if not self.estimator.initialised:
            # until the person walks, assume they face the way the robot does: a track
            # started before the first odometry faced 0 rad and, with the robot facing
            # the other way, put the desired pose on the person's other side
            if self.robot is None:
                self._reject("no_odom_at_stamp", "person")
                return
            self.estimator.reset(initial_heading=self.robot.th)
        if not self.estimator.update(t, x, y):
            self._reject("jump", "person")
            return
        self.t_person = t

    def _on_odom(self, msg: Odometry) -> None:
        t = stamp_to_sec(msg.header.stamp)
        if msg.header.frame_id not in (self.odom_frame, self.world_frame):
            self._reject("frame", "odom")
            return
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        v, w = msg.twist.twist.linear.x, msg.twist.twist.angular.z
        reason = self.odom_gate.check(t, self.now(), (p.x, p.y, q.x, q.y, q.z, q.w, v, w))
        if reason is None and self.robot is not None and math.hypot(p.x - self.robot.x, p.y - self.robot.y) > self.sup.p.odom_jump:
            reason = "jump"
        if reason is not None:
            self._reject(reason, "odom")
            return
        self.robot = Pose(p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
        self.robot_vel = (v, w)
        self.t_odom = t
        self.history.add(t, self.robot, v, w)

    def _on_obstacles(self, msg: PoseArray) -> None:
        frame = msg.header.frame_id
        pts = [(p.position.x, p.position.y) for p in msg.poses]
        if frame == self.base_frame:
            robot = self.history.at(stamp_to_sec(msg.header.stamp)) or self.robot
            if robot is None:
                return
            pts = [(robot.x + to_world(x, y, robot.th)[0], robot.y + to_world(x, y, robot.th)[1]) for x, y in pts]
        elif frame not in (self.odom_frame, self.world_frame):
            self._reject("frame", "obstacles")
            return
        arr = np.array([(x, y, self.cfg.obstacle_radius) for x, y in pts if math.isfinite(x) and math.isfinite(y)])
        self.obstacles = arr.reshape(-1, 3)

    def _on_scan(self, msg: LaserScan) -> None:
        """Each cluster of scan points becomes one circle (centre, half its extent)."""
        robot = self.robot
        if robot is None:
            return
        r = np.asarray(msg.ranges, dtype=float)
        a = msg.angle_min + msg.angle_increment * np.arange(len(r))
        ok = np.isfinite(r) & (r >= msg.range_min) & (r <= msg.range_max)
        xs = robot.x + r[ok] * np.cos(a[ok] + robot.th)
        ys = robot.y + r[ok] * np.sin(a[ok] + robot.th)
        circles = []
        if len(xs):
            breaks = np.flatnonzero(np.hypot(np.diff(xs), np.diff(ys)) > SCAN_CLUSTER_GAP) + 1
            for cx, cy in zip(np.split(xs, breaks), np.split(ys, breaks), strict=True):
                mx, my = float(cx.mean()), float(cy.mean())
                circles.append((mx, my, max(float(np.hypot(cx - mx, cy - my).max()), 0.05)))
        self.scan_obstacles = np.array(circles).reshape(-1, 3)

    # --- control loop -------------------------------------------------------------
    def _tick(self) -> None:
        now = self.now()
        dt = 1.0 / self.cfg.rate_hz if self.last_tick is None else max(now - self.last_tick, 0.0)
        if self.last_tick is not None and now < self.last_tick:  # clock went back (bag loop, sim restart)
            self.ctrl.reset()
        self.last_tick = now
        self.ticks += 1
        self.tick_times.append(now)
        dec = self.sup.tick(now, self.t_person, self.t_odom)
        if dec.changed:
            self.get_logger().info(f"state: {dec.state.value}")
        obstacles = self.obstacles if len(self.scan_obstacles) == 0 else np.vstack([self.obstacles, self.scan_obstacles])
        if not dec.run or self.robot is None:
            v, w = self._safe(*self.sup.stop_command(dt), dt, now, obstacles)
            self.sup.published(v, w)
            self._publish_cmd(v, w, now)
            self._periodic(now)
            return
        if dec.reset:
            self.ctrl.reset()
        robot = self.history.at(now) or self.robot
        person = self.estimator.state(now)
        t0 = time.perf_counter()
        out = self.ctrl.step(now, robot, self.robot_vel, person, obstacles)
        v, w = self.safety(out.v, out.w, dt, robot, person, obstacles)
        self.step_ms.append((time.perf_counter() - t0) * 1e3)
        self.last_out = out
        self.sup.published(v, w)
        if self.sup.set_avoiding(out.avoiding, now):
            self.get_logger().info(f"state: {self.sup.state.value}")
        self._publish_cmd(v, w, now)
        self._periodic(now)

    def _safe(self, v: float, w: float, dt: float, now: float, obstacles: NDArray[np.float64]) -> tuple[float, float]:
        """The stop ramp through the safety limiter too (it only ever lowers |v|)."""
        robot = None if self.robot is None else (self.history.at(now) or self.robot)
        if robot is None:
            return self.safety.limiter(v, w, dt)
        person = self.estimator.state(now) if self.estimator.initialised else None
        return self.safety(v, w, dt, robot, person, obstacles)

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
        if not self.estimator.initialised:
            return
        person = self.estimator.state(now)
        arr = MarkerArray()
        for i, (radius, rgba) in enumerate([(COMFORT_BAND[0], (1.0, 0.5, 0.0, 0.8)), (COMFORT_BAND[1], (1.0, 0.5, 0.0, 0.8)),
                                            (self.cfg.rho_d, (0.2, 0.6, 1.0, 0.8))]):
            arr.markers.append(self._circle("comfort_band" if i < 2 else "force_zone", i, person.x, person.y, radius, rgba, now))
        for i, obs in enumerate(self.obstacles):
            reach = float(obs[2]) + self.cfg.robot_radius + self.cfg.bd.d_s
            arr.markers.append(self._circle("obstacle_influence", i, float(obs[0]), float(obs[1]), reach, (1.0, 0.0, 0.0, 0.6), now))
        if self.last_out is not None:
            arr.markers.append(self._arrow("desired", 0, self.last_out.desired, (0.0, 1.0, 0.0, 1.0), now))
            arr.markers.append(self._arrow("reference", 0, self.last_out.reference, (1.0, 0.0, 1.0, 1.0), now))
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
        ages = {"person_age": self.t_person, "odom_age": self.t_odom}
        out = {k: ("inf" if t is None else f"{now - t:.3f}") for k, t in ages.items()}
        ts = self.tick_times
        out["loop_rate"] = f"{(len(ts) - 1) / (ts[-1] - ts[0]):.1f}" if len(ts) > 1 and ts[-1] > ts[0] else "0.0"
        if self.step_ms:
            out["step_ms_p50"] = f"{float(np.percentile(self.step_ms, 50)):.3f}"
            out["step_ms_p99"] = f"{float(np.percentile(self.step_ms, 99)):.3f}"
        rejects = self.rejects
        for what in ("person", "odom", "obstacles"):
            for reason in REASONS:
                out[f"rejected_{what}_{reason}"] = str(rejects[f"{what}_{reason}"])
        out["estimator_rejected"] = str(self.estimator.rejected)
        st = self.safety.status
        out["safety_v_cap"] = f"{st.v_cap:.3f}"
        out["safety_limiting"] = st.limiting or "-"
        out["safety_clearance_person"] = f"{st.clearance_person:.3f}"
        out["safety_clearance_obstacle"] = f"{st.clearance_obstacle:.3f}"
        out["safety_scaled_steps"] = str(self.safety.scaled_steps)
        return out

    def _publish_diagnostics(self, now: float) -> None:
        st = DiagnosticStatus()
        st.name, st.hardware_id = "accompany_ros/controller", self.get_name()
        state = self.sup.state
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
        self.ctrl = AccompanyController(cfg)  # starts from the measured velocity: no jump
        self.sup.p, self.sup.limits = sup_p, cfg.limits
        self.estimator.p = est_p
        prev = self.safety.limiter.prev
        self.safety = SafetyLimiter(safety_p, cfg.limits, cfg.robot_radius)
        if prev is not None:
            self.safety.reset(*prev)  # limits keep counting from the last published command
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
