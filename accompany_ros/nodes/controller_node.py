"""``controller``: the accompanying controller as a ROS 2 node.

Subscribes the person pose (PoseStamped; AmfiTrack in the robot frame or VICON in the
odom/world frame, told apart by ``header.frame_id``), odometry and obstacles (PoseArray
of centres, optionally a LaserScan); runs the controller on a timer at ``rate_hz`` and
publishes ``cmd_vel``, markers and diagnostics. The node only converts messages and reads
the clock: everything from the input gates to the safety limiter is one
:class:`~accompany_ros.runtime.pipeline.Pipeline`, the object the benches drive too.

Topic names are relative, so ``--ros-args -r __ns:=/robot1`` puts a whole robot under a
namespace (``/diagnostics`` stays absolute). The safety-relevant parameters are read-only
after start (READ_ONLY; docs/robot.md lists what stays writable). A wall-time watchdog
publishes one zero command when a simulated /clock stops. ``cmd_vel`` is TwistStamped
unless ``cmd_vel_stamped`` is false; ``enabled`` (or ``~/enable``) hands the base to
teleop. The fixed frames come from ``frames.*``, or from tf2 where it is importable and
``use_tf2`` is on. docs/modules.md (the controller node) has the details.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseArray, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from numpy.typing import NDArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Header
from std_srvs.srv import SetBool
from visualization_msgs.msg import Marker, MarkerArray

from accompany_ros.core.behaviour import acted_names
from accompany_ros.core.controller import NO_OBSTACLES
from accompany_ros.core.frames import FrameParams, Frames
from accompany_ros.core.geometry import quaternion_from_yaw, yaw_from_quaternion
from accompany_ros.core.metrics import COMFORT_BAND
from accompany_ros.core.params import ControllerConfig, ParameterError, build
from accompany_ros.core.types import Pose
from accompany_ros.nodes.common import (
    RELIABLE_QOS,
    accept_ints_for_floats,
    declare,
    declare_specs,
    other_type_on_topic,
    refuse_unknown_parameters,
    run,
    sec_to_stamp,
    stamp_to_sec,
    values,
)
from accompany_ros.nodes.pose_array import CdrError, pose_array_xy
from accompany_ros.runtime.estimator import EstimatorParams
from accompany_ros.runtime.perception import PerceptionParams
from accompany_ros.runtime.pipeline import Pipeline
from accompany_ros.runtime.safety import SafetyParams
from accompany_ros.runtime.shapes import obstacle_shapes
from accompany_ros.runtime.supervisor import (
    REASONS,
    STALE_PERSON,
    ClockWatchdog,
    SupervisorParams,
    health,
    yaw_of,
)

FRAME_MODES = ("auto", "robot", "world")
#: markers are for people watching: 10 Hz is plenty (Hz)
MARKER_HZ = 10.0
DIAG_HZ = 1.0
WARN_THROTTLE = 2.0  # s
#: input stamps further than this from the node's clock mean mixed clocks (wall vs sim) (s)
CLOCK_MISMATCH = 5.0
#: how often the cmd_vel topic is checked for a node using the other message type (s)
TYPE_CHECK_PERIOD = 2.0
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
#: obstacles drawn as markers, nearest first (each is a 49-point line strip)
MARKER_OBSTACLES = 16
#: centres decoded from one PoseArray at most (the pipeline keeps max_obstacles of them)
MAX_CENTRES = 200_000
#: the loop rate is measured over this many steps (2 s at 100 Hz), judged once RATE_WINDOW are in
TICK_WINDOW = 200
RATE_WINDOW = 20
#: parameters a peer may not change once the node runs (prefixes; a full name is its own
#: prefix): the limits, the safety layer, and the geometry the safety limiter and the
#: controller's clearances are built on, and the rate (the limiter's stopping speed assumes
#: safety.reaction_time, 0.15 s, covers a control period; the floor is 1.9 Hz)
#: (docs/robot.md lists what stays writable and why)
READ_ONLY = ("limits.", "safety.", "give_way_bystander.", "give_way_companion.", "rules.", "robot_radius", "obstacle_radius", "intimate_radius", "rate_hz")


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__("controller")
        self.cfg_names = declare_specs(self, ControllerConfig, read_only=READ_ONLY)
        # the watchdogs and the person tracker: what the limiter's idea of the person and the
        # robot rests on, so read-only too (a peer's person_timeout 60 kept 'accompanying')
        self.sup_names = declare_specs(self, SupervisorParams, read_only=True)
        self.est_names = declare_specs(self, EstimatorParams, "estimator.", read_only=True)
        self.safety_names = declare_specs(self, SafetyParams, "safety.", read_only=True)
        self.frame_names = declare_specs(self, FrameParams, "frames.", read_only=True)
        self.scan_names = declare_specs(self, PerceptionParams, "scan.", read_only=True)
        person_topic = declare(self, "person_topic", "human/pose", "person pose topic (PoseStamped)")
        odom_topic = declare(self, "odom_topic", "odom", "odometry topic (Odometry)")
        obstacles_topic = declare(self, "obstacles_topic", "obstacles", "obstacle centres (PoseArray)")
        scan_topic = declare(self, "scan_topic", "", "optional LaserScan obstacle source, e.g. scan ('' = off)")
        robot_pose_topic = declare(self, "robot_pose_topic", "",
                                   "optional motion-capture robot pose (PoseStamped, world frame) replacing the "
                                   "odometry pose ('' = off)")
        cmd_topic = declare(self, "cmd_vel_topic", "cmd_vel", "velocity command topic")
        self.stamped = bool(declare(self, "cmd_vel_stamped", True, "publish TwistStamped (false: Twist)"))
        enabled = bool(declare(self, "enabled", True, "publish commands (false: silent, teleop drives; also ~/enable)",
                               read_only=False))
        publish_idle = bool(declare(self, "publish_idle", False,
                                    "keep publishing zeros while idle (a lockstep sim advances on each command)"))
        self.base_frame = str(declare(self, "base_frame", "base_link", "robot base frame (AmfiTrack poses)"))
        self.odom_frame = str(declare(self, "odom_frame", "odom", "odometry frame"))
        self.world_frame = str(declare(self, "world_frame", "world", "motion-capture (VICON) frame, placed in odom with frames.odom_*"))
        self.receiver_frame = str(declare(self, "receiver_frame", "amfitrack_receiver",
                                          "AmfiTrack receiver frame (poses in it or in base_frame are AmfiTrack)"))
        use_tf2 = bool(declare(self, "use_tf2", True, "read the receiver mounting and world->odom from tf2 where "
                               "tf2_ros is importable (else frames.*)"))
        self.frame_mode = str(declare(self, "person_frame_mode", "auto",
                                      "which person frames to accept: auto (robot or world), robot, world"))
        if self.frame_mode not in FRAME_MODES:
            raise ParameterError(f"person_frame_mode: {self.frame_mode!r} is not one of {', '.join(FRAME_MODES)}")

        self.cfg, sup_p, est_p, safety_p = self._candidate([])
        frames = build(FrameParams, values(self, self.frame_names, "frames."))
        self.pipe = Pipeline(self.cfg, sup_p, est_p, safety_p, frames, external_pose=bool(robot_pose_topic),
                             publish_idle=publish_idle,
                             perception=build(PerceptionParams, values(self, self.scan_names, "scan.")))
        self.pipe.set_enabled(enabled)
        self._clock_warned = False
        self._type_warned: set[str] = set()
        self._warned: dict[str, float] = {}  # monotonic time of the last warning per reason
        self.centres: NDArray[np.float64] = NO_OBSTACLES
        self.ticks = 0
        self.tick_times: collections.deque[float] = collections.deque(maxlen=TICK_WINDOW)
        self.step_ms: collections.deque[float] = collections.deque(maxlen=2000)

        self.cmd_topic = str(cmd_topic)
        self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist, cmd_topic, RELIABLE_QOS)
        self.marker_pub = self.create_publisher(MarkerArray, "~/markers", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # the formation state, stamped with the control time (frame_id carries the state
        # name: std_msgs has no stamped string); on change and at MARKER_HZ, for the
        # recorder and `accompany eval` (t_forced)
        self.formation_pub = self.create_publisher(Header, "~/formation", 10)
        self._formation = ""
        # the behaviour layer's mode and the rules that acted since the last message
        # (frame_id "mode rule,rule", core/behaviour.py), on a change of mode and at MARKER_HZ
        self.behaviour_pub = self.create_publisher(Header, "~/behaviour", 10)
        self._mode, self._acted, self._diag_acted = "", 0, 0
        self.create_subscription(PoseStamped, person_topic, self._on_person, qos_profile_sensor_data)
        self.create_subscription(Odometry, odom_topic, self._on_odom, RELIABLE_QOS)
        # raw: decoded with numpy in bounded time (nodes/pose_array.py), not one object per pose
        self.create_subscription(PoseArray, obstacles_topic, self._on_obstacles, qos_profile_sensor_data, raw=True)
        if scan_topic:
            self.create_subscription(LaserScan, scan_topic, self._on_scan, qos_profile_sensor_data)
        if robot_pose_topic:
            self.create_subscription(PoseStamped, robot_pose_topic, self._on_robot_pose, qos_profile_sensor_data)
        self.create_service(SetBool, "~/enable", self._on_enable)
        self.tf_buffer: Any = None
        if use_tf2:
            self._start_tf2()
        # graph checks run on the steady clock: with use_sim_time and no /clock yet they still run
        self.create_timer(TYPE_CHECK_PERIOD, self._check_cmd_vel_types, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # registered after the declarations: rclpy runs on-set callbacks while declaring
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        accept_ints_for_floats(self)
        self.timer = self.create_timer(1.0 / self.cfg.rate_hz, self._tick)
        refuse_unknown_parameters(self)  # before 'ready': a typo is the only line
        self.watchdog = ClockWatchdog(sup_p.clock_timeout)
        self.create_timer(min(sup_p.clock_timeout / 4.0, 0.1), self._watch,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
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
    def _check_clock(self, what: str, stamp: float) -> None:
        """One warning when input stamps and this node's clock are seconds apart."""
        if self._clock_warned:
            return
        off = stamp - self.now()
        if abs(off) > CLOCK_MISMATCH:
            self._clock_warned = True
            sim = bool(self.get_parameter("use_sim_time").value)
            self.get_logger().warning(
                f"{what} stamps are {abs(off):.0f} s {'ahead of' if off > 0 else 'behind'} this node's "
                f"{'sim' if sim else 'wall'} clock: give every node the same use_sim_time (true only with a sim "
                f"that publishes /clock: config/sim_lockstep.yaml with config/controller_sim_time.yaml)")

    def _check_cmd_vel_types(self) -> None:
        for line in other_type_on_topic(self, self.cmd_topic, TWIST_STAMPED if self.stamped else TWIST):
            if line not in self._type_warned:
                self._type_warned.add(line)
                self.get_logger().warning(line)

    def _start_tf2(self) -> None:
        try:
            import tf2_ros
        except ImportError:
            return  # PyPI wheels: the frames.* parameters stand
        self.tf_buffer = tf2_ros.Buffer()
        self._tf_listener = tf2_ros.TransformListener(self.tf_buffer, self)
        self._tf_error = tf2_ros.TransformException
        self.create_timer(1.0, self._frames_from_tf2, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _frames_from_tf2(self) -> None:
        from rclpy.time import Time

        found: dict[str, float] = {}
        for parent, child, prefix in ((self.base_frame, self.receiver_frame, "receiver_"),
                                      (self.world_frame, self.odom_frame, "odom_")):
            try:  # lookup_transform(target, source): the source frame's pose in the target
                tf = self.tf_buffer.lookup_transform(parent, child, Time())
            except self._tf_error:
                continue
            t, q = tf.transform.translation, tf.transform.rotation
            found.update({prefix + "x": t.x, prefix + "y": t.y, prefix + "yaw": yaw_from_quaternion(q.x, q.y, q.z, q.w)})
        new = dataclasses.replace(self.pipe.frames.p, **found)
        if new != self.pipe.frames.p:
            self.pipe.frames = Frames(new)
            self.get_logger().info(f"frames from tf2: {new}")

    def _on_enable(self, req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        result = self.set_parameters([Parameter("enabled", value=bool(req.data))])[0]
        resp.success = result.successful
        resp.message = ("enabled" if req.data else "disabled") if result.successful else result.reason
        return resp

    def _on_robot_pose(self, msg: PoseStamped) -> None:
        t = stamp_to_sec(msg.header.stamp)
        self._check_clock("robot pose", t)
        if msg.header.frame_id not in (self.world_frame, self.odom_frame):
            self._reject("frame", "robot_pose")
            return
        p, q = msg.pose.position, msg.pose.orientation
        yaw = yaw_of(q.x, q.y, q.z, q.w)
        if yaw is None:
            self._reject("quaternion", "robot_pose")
            return
        pose = Pose(p.x, p.y, yaw)
        in_world = msg.header.frame_id == self.world_frame and self.world_frame != self.odom_frame
        reason = self.pipe.on_robot_pose(t, pose, self.now(), in_world)
        if reason is not None:
            self._reject(reason, "robot_pose", counted=True)

    def _on_person(self, msg: PoseStamped) -> None:
        t = stamp_to_sec(msg.header.stamp)
        self._check_clock("person pose", t)
        frame = msg.header.frame_id
        in_robot = frame in (self.base_frame, self.receiver_frame) and self.frame_mode in ("auto", "robot")
        in_world = frame in (self.odom_frame, self.world_frame) and self.frame_mode in ("auto", "world")
        if not (in_robot or in_world):
            self._reject("frame", "person")
            return
        p = msg.pose.position
        seeds = sum(self.pipe.reseeds.values())
        in_world_frame = in_world and frame == self.world_frame and frame != self.odom_frame
        reason = self.pipe.on_person(t, p.x, p.y, in_robot, self.now(), in_world_frame)
        if reason is not None:
            self._reject(reason, "person", counted=True)
        self._note_reseed(seeds)

    def _on_odom(self, msg: Odometry) -> None:
        t = stamp_to_sec(msg.header.stamp)
        self._check_clock("odometry", t)
        if msg.header.frame_id not in (self.odom_frame, self.world_frame):
            self._reject("frame", "odom")
            return
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = yaw_of(q.x, q.y, q.z, q.w)
        if yaw is None:
            self._reject("quaternion", "odom")
            return
        pose = Pose(p.x, p.y, yaw)
        seeds = sum(self.pipe.reseeds.values())
        reason = self.pipe.on_odom(t, pose, msg.twist.twist.linear.x, msg.twist.twist.angular.z, self.now())
        if reason is not None:
            self._reject(reason, "odom", counted=True)
        self._note_reseed(seeds)

    def _note_reseed(self, before: int) -> None:
        if sum(self.pipe.reseeds.values()) != before:
            self.get_logger().warning("input re-seeded: " + ", ".join(f"{k} {n}" for k, n in self.pipe.reseeds.items()))

    def _on_obstacles(self, raw: bytes) -> None:
        try:
            msg = pose_array_xy(raw, MAX_CENTRES)
        except CdrError:
            self._reject("malformed", "obstacles")
            return
        xy = msg.xy
        if msg.frame_id == self.base_frame:
            robot = self.pipe.robot_at(msg.stamp) or self.pipe.robot
            if robot is None:
                return
            c, s = math.cos(robot.th), math.sin(robot.th)
            xy = np.column_stack([robot.x + c * xy[:, 0] - s * xy[:, 1], robot.y + s * xy[:, 0] + c * xy[:, 1]])
        elif msg.frame_id not in (self.odom_frame, self.world_frame):
            self._reject("frame", "obstacles")
            return
        centres = np.empty((len(xy), 3))
        centres[:, :2], centres[:, 2] = xy, self.cfg.obstacle_radius
        self.centres = centres
        self.pipe.set_obstacles(self.centres, msg.stamp)

    def _on_scan(self, msg: LaserScan) -> None:
        """Walls as point sets, small clusters as tracked discs, the person left out
        (:mod:`accompany_ros.runtime.perception`, run by the pipeline)."""
        reason = self.pipe.on_scan(stamp_to_sec(msg.header.stamp), np.asarray(msg.ranges, dtype=float),
                                   msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max, self.now())
        if reason is not None:
            self._reject(reason, "scan", counted=True)

    # --- control loop -------------------------------------------------------------
    def _tick(self) -> None:
        now = self.now()
        if self.watchdog.tick(time.monotonic()):
            self.get_logger().info("control steps resumed")
        self.ticks += 1
        self.tick_times.append(now)
        t0 = time.perf_counter()
        cmd = self.pipe.tick(now)
        if cmd.output is not None:
            self.step_ms.append((time.perf_counter() - t0) * 1e3)
        if cmd.state_changed:
            self.get_logger().info(f"state: {cmd.state.value}")
        if cmd.publish:
            self._publish_cmd(cmd.v, cmd.w, now)
        if cmd.output is not None and (cmd.output.formation != self._formation or
                                       self.ticks % max(int(round(self.cfg.rate_hz / MARKER_HZ)), 1) == 0):
            self._formation = cmd.output.formation
            msg = Header()
            sec_to_stamp(now, msg.stamp)
            msg.frame_id = self._formation
            self.formation_pub.publish(msg)
        self._acted |= cmd.acted
        self._diag_acted |= cmd.acted
        if cmd.output is not None and (cmd.output.mode != self._mode or
                                       self.ticks % max(int(round(self.cfg.rate_hz / MARKER_HZ)), 1) == 0):
            self._mode = cmd.output.mode
            msg = Header()
            sec_to_stamp(now, msg.stamp)
            msg.frame_id = f"{self._mode} {','.join(acted_names(self._acted))}".rstrip()
            self.behaviour_pub.publish(msg)
            self._acted = 0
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

    def _watch(self) -> None:
        """Wall-time check that control steps still run (see the module docstring)."""
        if not self.watchdog.check(time.monotonic()):
            return
        self.publish_zero()
        self.pipe.zero_published()
        self.get_logger().error(f"no control step for {self.watchdog.timeout:.2f} s of wall time "
                                "(clock stopped?): zero command sent")
        self._publish_diagnostics(self.now())

    # --- markers and diagnostics ---------------------------------------------------
    def _publish_markers(self, now: float) -> None:
        person = self.pipe.person(now)
        if person is None:
            return
        arr = MarkerArray()
        last = self.pipe.last_out
        for i, (radius, rgba) in enumerate([(COMFORT_BAND[0], (1.0, 0.5, 0.0, 0.8)), (COMFORT_BAND[1], (1.0, 0.5, 0.0, 0.8)),
                                            (self.cfg.rho_d, (0.2, 0.6, 1.0, 0.8))]):
            arr.markers.append(self._circle("comfort_band" if i < 2 else "force_zone", i, person.x, person.y, radius, rgba, now))
        robot = self.pipe.robot
        if robot is not None:
            arr.markers.extend(self._obstacle_markers(now, robot))
        if last is not None:
            arr.markers.append(self._arrow("desired", 0, last.desired, (0.0, 1.0, 0.0, 1.0), now))
            arr.markers.append(self._arrow("reference", 0, last.reference, (1.0, 0.0, 1.0, 1.0), now))
        self.marker_pub.publish(arr)

    def _obstacle_markers(self, now: float, robot: Pose) -> list[Marker]:
        """What the avoidance uses (runtime/shapes.py): discs with their influence ring,
        wall pieces as lines, movers with an arrow to where they will be in a second. A
        DELETEALL first: the number of each kind changes from one update to the next."""
        clear = Marker()
        clear.header.frame_id = self.odom_frame
        clear.action = Marker.DELETEALL
        out = [clear]
        sh = obstacle_shapes(self.pipe.current_obstacles(now, robot), self.pipe.movers(now), robot, MARKER_OBSTACLES)
        for i, (x, y, r) in enumerate(sh.discs.tolist()):
            out.append(self._circle("obstacle", i, x, y, r, (1.0, 0.0, 0.0, 1.0), now))
            reach = r + self.cfg.robot_radius + self.cfg.bd.d_s
            out.append(self._circle("obstacle_influence", i, x, y, reach, (1.0, 0.0, 0.0, 0.3), now))
        if len(sh.segments):
            m = self._marker("wall", 0, Marker.LINE_LIST, (1.0, 0.3, 0.0, 1.0), now)
            m.scale.x = 0.04
            for x1, y1, x2, y2 in sh.segments.tolist():
                m.points += [Point(x=x1, y=y1, z=0.0), Point(x=x2, y=y2, z=0.0)]
            out.append(m)
        for i, (x, y, xa, ya, r) in enumerate(sh.movers.tolist()):
            out.append(self._circle("mover", i, x, y, r, (1.0, 0.0, 1.0, 1.0), now))
            m = self._marker("mover_velocity", i, Marker.ARROW, (1.0, 0.0, 1.0, 1.0), now)
            m.scale.x, m.scale.y, m.scale.z = 0.05, 0.1, 0.1  # ARROW from points: shaft, head width, head length
            m.points = [Point(x=x, y=y, z=0.0), Point(x=xa, y=ya, z=0.0)]
            out.append(m)
        return out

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

    def loop_rate(self) -> float | None:
        """Control steps per second over the last TICK_WINDOW steps, by the node's clock
        (None until RATE_WINDOW of them are in)."""
        ts = self.tick_times
        if len(ts) < RATE_WINDOW or ts[-1] <= ts[0]:
            return None
        return (len(ts) - 1) / (ts[-1] - ts[0])

    def diagnostics(self, now: float) -> dict[str, str]:
        ages = {"person_age": self.pipe.t_person, "odom_age": self.pipe.t_odom}
        out = {k: ("inf" if t is None else f"{now - t:.3f}") for k, t in ages.items()}
        ts = self.tick_times
        out["loop_rate"] = f"{(len(ts) - 1) / (ts[-1] - ts[0]):.1f}" if len(ts) > 1 and ts[-1] > ts[0] else "0.0"
        out["person_stale_after"] = f"{STALE_PERSON:g}"
        if self.step_ms:
            out["step_ms_p50"] = f"{float(np.percentile(self.step_ms, 50)):.3f}"
            out["step_ms_p99"] = f"{float(np.percentile(self.step_ms, 99)):.3f}"
        rejects = self.pipe.rejects
        out["enabled"] = str(self.pipe.enabled).lower()
        for what in ("person", "odom", "robot_pose", "obstacles"):
            for reason in (*REASONS, "malformed"):
                out[f"rejected_{what}_{reason}"] = str(rejects[f"{what}_{reason}"])
        out["rejected_controller_non_finite"] = str(rejects["controller_non_finite"])
        for key in ("odom_gap", "odom_consistent", "odom_clock_back", "person_clock_back", "person_track",
                    "clock_back"):
            out[f"reseeded_{key}"] = str(self.pipe.reseeds[key])
        out["estimator_rejected"] = str(self.pipe.estimator.rejected)
        out["obstacles_kept"] = str(len(self.pipe.obstacles))
        out["clock_stalls"] = str(self.watchdog.stalls)
        out["rejected_scan"] = str(sum(n for k, n in rejects.items() if k.startswith("scan_")))
        out["mode"] = self._mode or "-"
        out["rules_acted"] = ",".join(acted_names(self._diag_acted)) or "-"  # since the last diagnostics
        self._diag_acted = 0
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
        age = None if self.pipe.t_person is None else now - self.pipe.t_person
        ok, st.message = health(state, self.cfg.rate_hz, self.loop_rate(), age)
        st.level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
        if self.watchdog.stalled:
            st.level = DiagnosticStatus.ERROR
            st.message = f"clock stopped: no control step for over {self.watchdog.timeout:.2f} s"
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
        for p in params:
            if p.name == "enabled":
                self.pipe.set_enabled(bool(p.value))
                self.get_logger().info("enabled" if p.value else "disabled: publishing nothing")
        params = [p for p in params if p.name != "enabled"]
        if not params:
            return
        # safety.*, the watchdogs, the estimator and rate_hz are read-only: the limiter, the
        # gates and the timer keep what they were given at start
        cfg, sup_p, est_p, _ = self._candidate([])
        self.cfg = cfg
        self.pipe.reconfigure(cfg, sup_p, est_p)
        self.get_logger().info("parameters applied: " + ", ".join(p.name for p in params))


def _on_exit(node: Node) -> None:
    if isinstance(node, ControllerNode) and not node.pipe.silent:  # silent: teleop may have the base
        node.publish_zero()


def main(args: list[str] | None = None) -> int:
    return run("controller", ControllerNode, on_exit=_on_exit, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
