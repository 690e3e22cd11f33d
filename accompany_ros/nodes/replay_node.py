"""``replay``: publish a bag's topics on their original timing.

    replay BAG [--rate 1.0] [--start 0.0] [--topics T ...] [--remap FROM:=TO ...] [--clock] [--wait S]

Messages go out as the serialized bytes stored in the bag (rclpy publishes bytes raw),
typed by the bag's connection. Timing follows the log times, scaled by ``--rate``, from
``--start`` seconds into the bag. ``--clock`` also publishes ``/clock`` from the log time,
so nodes with ``use_sim_time`` follow the bag. ``--wait`` holds the start for up to that
many seconds until every topic has a subscriber (DDS discovery takes a moment; messages
published before a subscriber matched are not delivered), then MATCH_SETTLE more: the
publisher sees the subscriber before the subscriber has matched the publisher, and a
first message sent in between was lost on a slow machine.

Types: a topic is played only if its type is an installed ROS interface
(:mod:`accompany_ros.nodes.interfaces`); the bag never chooses which module is imported.
Topics of other types are skipped with one line each; a bag with nothing playable is one
line and exit 2. QoS: each topic is published with the reliability and durability its
recorded publishers offered (metadata ``offered_qos_profiles``; ``ros2 bag play`` does
the same); a topic without a recorded profile, or whose publishers disagreed, gets the
reliable, volatile, depth-10 default.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection, QosDurability, QosReliability
from rosbags.rosbag2 import ReaderError
from rosbags.typesys import TypesysError
from rosgraph_msgs.msg import Clock as ClockMsg

from accompany_ros.nodes.common import RELIABLE_QOS, StartError, run, sec_to_stamp
from accompany_ros.nodes.interfaces import InterfaceError, message_class

#: publisher queue depth when the bag's profile says KEEP_ALL / unknown depth
REPLAY_DEPTH = 10


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="replay", description="publish a bag's topics on their original timing")
    p.add_argument("bag", type=Path)
    p.add_argument("--rate", type=float, default=1.0, help="rate factor (2 = twice as fast)")
    p.add_argument("--start", type=float, default=0.0, help="start this many seconds into the bag")
    p.add_argument("--topics", nargs="*", default=None, help="topics to publish (default: all)")
    p.add_argument("--remap", nargs="*", default=[], help="FROM:=TO topic renames")
    p.add_argument("--clock", action="store_true", help="publish /clock from the log time")
    p.add_argument("--wait", type=float, default=0.0, help="wait up to this long for subscribers (s)")
    a = p.parse_args(argv)
    if a.rate <= 0.0 or a.wait < 0.0:
        p.error("--rate must be positive and --wait not negative")
    return a


class ReplayNode(Node):
    def __init__(self, opts: argparse.Namespace) -> None:
        super().__init__("replay")
        self.opts = opts
        remap = {}
        for r in opts.remap:
            src, sep, dst = r.partition(":=")
            if not sep:
                raise StartError(f"--remap expects FROM:=TO, got {r!r}")
            remap[src] = dst
        try:
            self.reader = AnyReader([opts.bag])
            self.reader.open()
        except (AnyReaderError, ReaderError, TypesysError, OSError) as err:
            raise StartError(f"cannot read bag {opts.bag}: {err}") from err
        wanted = [c for c in self.reader.connections if opts.topics is None or c.topic in opts.topics]
        if not wanted:
            raise StartError(f"none of the requested topics is in {opts.bag}")
        self.pubs = {}
        skipped: list[str] = []
        for c in wanted:
            try:
                cls = message_class(c.msgtype)
            except InterfaceError as err:
                skipped.append(f"skipped {c.topic}: {err}")
                continue
            self.pubs[c.id] = self.create_publisher(cls, remap.get(c.topic, c.topic), offered_qos(c))
        if not self.pubs:  # one line: nothing of the bag can be played
            raise StartError(f"nothing to play in {opts.bag}: " + "; ".join(skipped))
        for line in skipped:
            print(f"replay: {line}", file=sys.stderr)
        self.conns = [c for c in wanted if c.id in self.pubs]
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10) if opts.clock else None
        self.count = 0


def offered_qos(conn: Connection) -> QoSProfile:
    """The publisher QoS recorded for ``conn``: reliability and durability as offered."""
    profiles = list(getattr(conn.ext, "offered_qos_profiles", None) or [])
    if not profiles or any((p.reliability, p.durability) != (profiles[0].reliability, profiles[0].durability)
                           for p in profiles):
        return RELIABLE_QOS
    p = profiles[0]
    best_effort = p.reliability == QosReliability.BEST_EFFORT
    latched = p.durability == QosDurability.TRANSIENT_LOCAL
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST, depth=p.depth if p.depth > 0 else REPLAY_DEPTH,
        reliability=QoSReliabilityPolicy.BEST_EFFORT if best_effort else QoSReliabilityPolicy.RELIABLE,
        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL if latched else QoSDurabilityPolicy.VOLATILE,
    )


#: after every topic has a subscriber, the start waits this much longer (s; see the module docstring)
MATCH_SETTLE = 0.5


def _loop(node: Node, executor: Executor) -> None:
    assert isinstance(node, ReplayNode)
    o = node.opts
    t_first = node.reader.start_time + int(o.start * 1e9)
    deadline = time.monotonic() + o.wait
    while time.monotonic() < deadline and any(pub.get_subscription_count() == 0 for pub in node.pubs.values()):
        executor.spin_once(timeout_sec=0.05)
    if o.wait > 0.0:
        settle = time.monotonic() + MATCH_SETTLE
        while (left := settle - time.monotonic()) > 0.0:
            executor.spin_once(timeout_sec=min(left, 0.05))
    wall0 = time.monotonic()
    for conn, logtime, raw in node.reader.messages(connections=node.conns, start=t_first):
        target = wall0 + (logtime - t_first) * 1e-9 / o.rate
        while (left := target - time.monotonic()) > 0.0:
            executor.spin_once(timeout_sec=min(left, 0.1))
        if node.clock_pub is not None:
            c = ClockMsg()
            sec_to_stamp(logtime * 1e-9, c.clock)
            node.clock_pub.publish(c)
        node.pubs[conn.id].publish(bytes(raw))
        node.count += 1
    node.get_logger().info(f"replay done: {node.count} messages")


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(replay's own arguments, the program name and its ``--ros-args ... [--]`` blocks).

    Split here rather than by rcl: rcl reads a bare ``FROM:=TO`` as the deprecated remap
    syntax (one warning per parse, and a remap of the node itself), but ``--remap FROM:=TO``
    is replay's own option, so only the ``--ros-args`` blocks ever reach rcl.
    """
    own: list[str] = []
    ros, inside = argv[:1], False
    for a in argv[1:]:
        if a == "--ros-args":
            inside = True
        elif a == "--" and inside:
            inside = False
            continue
        (ros if inside else own).append(a)
    return own, ros


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    own, ros = split_ros_args(argv)
    opts = _parse(own)
    return run("replay", lambda: ReplayNode(opts), loop=_loop, on_exit=lambda n: n.reader.close()
               if isinstance(n, ReplayNode) else None, args=ros)


if __name__ == "__main__":
    raise SystemExit(main())
