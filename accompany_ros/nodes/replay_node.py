"""``replay``: publish a bag's topics on their original timing.

    replay BAG [--rate 1.0] [--start 0.0] [--topics T ...] [--remap FROM:=TO ...] [--clock] [--wait S]

Messages go out as the serialized bytes stored in the bag (rclpy publishes bytes raw),
typed by the bag's connection. Timing follows the log times, scaled by ``--rate``, from
``--start`` seconds into the bag. ``--clock`` also publishes ``/clock`` from the log time,
so nodes with ``use_sim_time`` follow the bag. ``--wait`` holds the start for up to that
many seconds until every topic has a subscriber (DDS discovery takes a moment; messages
published before a subscriber matched are not delivered).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.utilities import remove_ros_args
from rosbags.highlevel import AnyReader, AnyReaderError
from rosgraph_msgs.msg import Clock as ClockMsg

from accompany_ros.nodes.common import RELIABLE_QOS, StartError, message_class, run, sec_to_stamp
from accompany_ros.nodes.record_node import BEST_EFFORT_TOPICS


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
        except (AnyReaderError, OSError) as err:
            raise StartError(f"cannot read bag {opts.bag}: {err}") from err
        conns = [c for c in self.reader.connections if opts.topics is None or c.topic in opts.topics]
        if not conns:
            raise StartError(f"none of the requested topics is in {opts.bag}")
        self.conns = conns
        self.pubs = {}
        for c in conns:
            qos = qos_profile_sensor_data if c.topic in BEST_EFFORT_TOPICS else RELIABLE_QOS
            self.pubs[c.id] = self.create_publisher(message_class(c.msgtype), remap.get(c.topic, c.topic), qos)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10) if opts.clock else None
        self.count = 0


def _loop(node: Node, executor: SingleThreadedExecutor) -> None:
    assert isinstance(node, ReplayNode)
    o = node.opts
    t_first = node.reader.start_time + int(o.start * 1e9)
    deadline = time.monotonic() + o.wait
    while time.monotonic() < deadline and any(pub.get_subscription_count() == 0 for pub in node.pubs.values()):
        executor.spin_once(timeout_sec=0.05)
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


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    opts = _parse(remove_ros_args(argv)[1:])
    return run("replay", lambda: ReplayNode(opts), loop=_loop, on_exit=lambda n: n.reader.close()
               if isinstance(n, ReplayNode) else None, args=argv)


if __name__ == "__main__":
    raise SystemExit(main())
