"""``record``: record topics into a rosbag2 MCAP bag (``ros2 bag`` and Foxglove read it).

Raw subscriptions: messages are written as received, never deserialised. Each topic's
connection is added on its first message, with the offered QoS of its publishers from
the graph, so metadata.yaml carries real QoS. The log time is the receive time on the
node's clock (sim time with ``use_sim_time``).

Crash safety: the MCAP writer keeps the open chunk in memory; a steady-clock timer closes
and flushes it every ``flush_period`` so a SIGKILL loses at most that much. (A killed bag
has no summary or metadata.yaml; ``accompany bag repair`` restores them.)

Throughput: rclpy's C++ EventsExecutor dispatches a message in well under half the time
of the Python SingleThreadedExecutor, with which a loaded box fell behind at ten times the
demo's rates and lost messages in the subscription queue (``accompany bench record``
measures it). That executor logs an exception raised in a callback as FATAL, so the callbacks here
never raise: the end of ``--duration`` and a failed write set ``stop``, a stop signal sets
``stop_requested``, and the loop ends on either.

    record [--duration S] [--output DIR] [--topics T ...] --ros-args ...
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_typestore

from accompany_ros.nodes.common import (
    SPIN_PERIOD,
    StartError,
    declare,
    message_class,
    refuse_unknown_parameters,
    run,
    stop_requested,
)

#: what the demo, the evaluators and a Foxglove replay need, with their types (so
#: recording can start before the publishers exist); other topics are typed from the
#: graph. Relative, as the nodes' own names, so ``__ns:=/robot1`` records that robot; the
#: bag keeps the resolved names (``/odom`` without a namespace)
DEFAULT_TOPICS = {
    "human/pose": "geometry_msgs/msg/PoseStamped",
    "human/pose_truth": "geometry_msgs/msg/PoseStamped",
    "robot/pose_truth": "geometry_msgs/msg/PoseStamped",
    "odom": "nav_msgs/msg/Odometry",
    "cmd_vel": "geometry_msgs/msg/TwistStamped",
    "obstacles": "geometry_msgs/msg/PoseArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "controller/markers": "visualization_msgs/msg/MarkerArray",
    "controller/formation": "std_msgs/msg/Header",
    "controller/behaviour": "std_msgs/msg/Header",
}
#: sensor-like topics are published best effort; subscribe alike (it matches both kinds)
BEST_EFFORT_TOPICS = ("human/pose", "obstacles")
DISCOVERY_POLL = 0.1  # s
#: subscription queue: rides out a ~10 s stall of the recorder at 100 Hz (a 2 s stall lost 85 steps in
#: the 2400 s soak with depth 100; the publishers' own depth 10 still bounds what a reliable stream keeps)
RECORD_DEPTH = 1000


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="record", description="record topics into an MCAP bag")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds (wall)")
    p.add_argument("--output", "-o", default=None, help="bag folder to create (default bags/rec_<time>)")
    p.add_argument("--topics", nargs="*", default=None, help="topics to record (default: the demo's)")
    p.add_argument("--types", nargs="*", default=None, help="topic:type pairs for topics not yet on the graph")
    p.add_argument("--cmd-vel-stamped", action="store_true", help="/cmd_vel is TwistStamped (the default)")
    p.add_argument("--cmd-vel-twist", action="store_true", help="/cmd_vel is a plain Twist")
    p.add_argument("--discovery-timeout", type=float, default=5.0, help="wait for unknown topic types (s)")
    return p.parse_args(argv)


def _qos_from_rclpy(q: QoSProfile) -> Qos:
    def t(d: Any) -> QosTime:
        return QosTime(int(d.nanoseconds // 1_000_000_000), int(d.nanoseconds % 1_000_000_000))

    return Qos(QosHistory(int(q.history)), int(q.depth), QosReliability(int(q.reliability)),
               QosDurability(int(q.durability)), t(q.deadline), t(q.lifespan), QosLiveliness(int(q.liveliness)),
               t(q.liveliness_lease_duration), bool(q.avoid_ros_namespace_conventions))


class RecordNode(Node):
    def __init__(self, opts: argparse.Namespace) -> None:
        super().__init__("record")
        dur = float(declare(self, "duration", 0.0, "stop after this long (0 = until SIGINT) [s]"))
        out = str(declare(self, "output", "", "bag folder to create"))
        self.flush_period = float(declare(self, "flush_period", 0.5, "close the MCAP chunk this often [s]"))
        refuse_unknown_parameters(self)  # before the bag is created: a typo is the only line
        self.duration = opts.duration if opts.duration is not None else dur
        name = self.resolve_topic_name
        types = {name(t): msgtype for t, msgtype in DEFAULT_TOPICS.items()}
        if opts.cmd_vel_twist:
            types[name("cmd_vel")] = "geometry_msgs/msg/Twist"
        for pair in opts.types or []:
            topic, sep, msgtype = pair.partition(":")
            if not sep:
                raise StartError(f"--types expects topic:type, got {pair!r}")
            types[name(topic)] = msgtype
        self.best_effort = {name(t) for t in BEST_EFFORT_TOPICS}
        topics = [name(t) for t in (opts.topics or list(DEFAULT_TOPICS))]
        self.types = {t: types[t] for t in topics if t in types}
        self._discover([t for t in topics if t not in self.types], opts.discovery_timeout)

        stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
        self.path = Path(opts.output or out or f"bags/rec_{stamp}")
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self.writer.open()
        except (OSError, WriterError) as err:
            raise StartError(f"cannot create bag {self.path}: {err}") from err
        self.connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.dirty = False
        #: set by a callback to end the recording: True at the end of --duration, the error of a failed write
        self.stop: bool | StartError = False
        for topic, msgtype in self.types.items():
            if msgtype not in self.typestore.fielddefs:
                raise StartError(f"unknown message type {msgtype!r} for {topic}")
            self._subscribe(topic, msgtype)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.flush_period, self.flush, clock=steady)
        self.t_end = None if self.duration <= 0.0 else time.monotonic() + self.duration
        self.get_logger().info(f"recording {len(self.types)} topics into {self.path}")

    def _discover(self, topics: list[str], timeout: float) -> None:
        end = time.monotonic() + timeout
        missing = list(topics)
        while missing and time.monotonic() < end:
            graph = dict(self.get_topic_names_and_types())
            for t in list(missing):
                if graph.get(t):
                    self.types[t] = graph[t][0]
                    missing.remove(t)
            time.sleep(DISCOVERY_POLL)
        if missing:
            raise StartError(f"no publisher (so no type) for {', '.join(missing)}; give --types topic:type")

    def _subscribe(self, topic: str, msgtype: str) -> None:
        best_effort = topic in self.best_effort
        qos = QoSProfile(
            history=QoSHistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
            reliability=QoSReliabilityPolicy.BEST_EFFORT if best_effort else QoSReliabilityPolicy.RELIABLE,
            durability=QoSDurabilityPolicy.VOLATILE,
        )
        self.counts[topic] = 0
        def callback(data: Any, t: str = topic) -> None:
            self._on_msg(t, data)

        self.create_subscription(message_class(msgtype), topic, callback, qos, raw=True)

    def _connection(self, topic: str) -> Any:
        conn = self.connections.get(topic)
        if conn is None:
            offered = [_qos_from_rclpy(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)]
            conn = self.writer.add_connection(topic, self.types[topic], typestore=self.typestore,
                                              offered_qos_profiles=offered[:1])
            self.connections[topic] = conn
        return conn

    def _on_msg(self, topic: str, data: bytes) -> None:
        if self.stop:
            return
        try:
            self.writer.write(self._connection(topic), self.get_clock().now().nanoseconds, data)
        except OSError as err:  # a full disk is one clear error, not a silent gap
            self.stop = StartError(f"writing {self.path} failed: {err}")
            return
        self.counts[topic] += 1
        self.dirty = True

    def flush(self) -> None:
        if self.t_end is not None and time.monotonic() >= self.t_end:
            self.stop = self.stop or True  # --duration reached: stop like on SIGINT
        storage = self.writer.storage
        if self.dirty and storage is not None and not isinstance(self.stop, StartError):
            try:
                # rosbags closes a chunk only at 1 MiB; close it now so it reaches the disk
                close_chunk = getattr(storage, "close_chunk", None)
                chunk = getattr(storage, "chunk", None)
                if close_chunk is not None and chunk is not None and chunk.bio.tell():
                    close_chunk()
                bio = getattr(storage, "bio", None)
                if bio is not None:
                    bio.flush()
            except OSError as err:  # a full disk shows here: one clear error, not a silent gap
                self.stop = StartError(f"writing {self.path} failed: {err}")
            self.dirty = False

    def close(self) -> None:
        self.writer.close()
        total = sum(self.counts.values())
        print(f"record: {total} messages in {self.path} "
              + ", ".join(f"{t} {n}" for t, n in self.counts.items()), file=sys.stderr)


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    opts = _parse(remove_ros_args(argv)[1:])

    def on_exit(node: Node) -> None:
        if isinstance(node, RecordNode):
            node.close()

    return run("record", lambda: RecordNode(opts), loop=_loop, on_exit=on_exit, args=argv, events=True)


def _loop(node: Node, executor: Executor) -> None:
    assert isinstance(node, RecordNode)
    while rclpy.ok() and not node.stop and not stop_requested():
        executor.spin_once(timeout_sec=SPIN_PERIOD)
    if isinstance(node.stop, StartError):
        raise node.stop


if __name__ == "__main__":
    raise SystemExit(main())
