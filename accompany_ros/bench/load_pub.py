"""Publish the demo's topics at a multiple of their normal rate, each message numbered.

For the recorder's loss tests and load benchmark: every message carries its sequence
number (``header.stamp`` = number in ns where there is a header, ``linear.y`` on a plain
Twist), and on exit one JSON line gives the count per topic and the wall time at which
about ten messages a second of each topic were published, so a reader can tell which messages
were old enough to be flushed.

    python -m accompany_ros.bench.load_pub --factor 10 --duration 5 --log out.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.utilities import remove_ros_args

from accompany_ros.nodes.common import RELIABLE_QOS, run

#: normal rates of the demo's topics (Hz): sim step 100 Hz, obstacles 10 Hz, diagnostics 1 Hz
DEMO_RATES = {"/odom": 100.0, "/human/pose": 100.0, "/human/pose_truth": 100.0, "/cmd_vel": 100.0,
              "/obstacles": 10.0, "/diagnostics": 1.0}
#: publish times are logged for about this many messages per second and topic
MARKS_PER_S = 10.0


class LoadPub(Node):
    def __init__(self, opts: argparse.Namespace) -> None:
        super().__init__("load_pub")
        self.opts = opts
        kinds: dict[str, Any] = {"/odom": Odometry, "/human/pose": PoseStamped, "/human/pose_truth": PoseStamped,
                                 "/cmd_vel": Twist, "/obstacles": PoseArray, "/diagnostics": DiagnosticArray}
        self.rates = {t: r * opts.factor for t, r in DEMO_RATES.items() if t in opts.topics}
        # reliable with deep queues: losses are then the recorder's, not the publisher's
        qos = QoSProfile(history=RELIABLE_QOS.history, depth=1000, reliability=RELIABLE_QOS.reliability,
                         durability=RELIABLE_QOS.durability)
        self.pubs = {t: self.create_publisher(kinds[t], t, qos) for t in self.rates}
        self.kinds = kinds
        self.counts = dict.fromkeys(self.rates, 0)
        self.marks: dict[str, list[tuple[int, float]]] = {t: [] for t in self.rates}

    def message(self, topic: str, k: int) -> Any:
        msg = self.kinds[topic]()
        if topic == "/cmd_vel":
            msg.linear.y = float(k)
            return msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = k // 1_000_000_000, k % 1_000_000_000
        msg.header.frame_id = "odom"
        if topic == "/obstacles":
            msg.poses = [Pose() for _ in range(3)]
        if topic == "/diagnostics":
            msg.status = [DiagnosticStatus(name="load_pub", message=str(k))]
        return msg

    def publish_due(self, elapsed: float) -> None:
        for topic, rate in self.rates.items():
            while self.counts[topic] < int(elapsed * rate) + 1:
                k = self.counts[topic]
                self.pubs[topic].publish(self.message(topic, k))
                if k % max(int(rate / MARKS_PER_S), 1) == 0:
                    self.marks[topic].append((k, time.time()))
                self.counts[topic] += 1

    def write_log(self) -> None:
        out = {"counts": self.counts, "marks": self.marks, "end": time.time()}
        if self.opts.log:
            Path(self.opts.log).write_text(json.dumps(out))
        print(json.dumps({"counts": self.counts}), flush=True)


def _loop(node: Node, executor: Executor) -> None:
    assert isinstance(node, LoadPub)
    end = time.monotonic() + node.opts.wait
    # matched at the writer, not merely seen in the graph: a subscriber discovered but
    # not yet matched misses the first messages of a volatile topic
    while time.monotonic() < end and any(node.pubs[t].get_subscription_count() == 0 for t in node.rates):
        executor.spin_once(timeout_sec=0.05)
    if node.opts.log:  # tells a test the moment publishing starts
        Path(node.opts.log + ".started").write_text(str(time.time()))
    t0 = time.monotonic()
    while (elapsed := time.monotonic() - t0) < node.opts.duration:
        node.publish_due(elapsed)
        executor.spin_once(timeout_sec=0.0005)
    settle = time.monotonic() + 1.0  # let reliable retransmissions finish
    while time.monotonic() < settle:
        executor.spin_once(timeout_sec=0.05)


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    p = argparse.ArgumentParser(prog="load_pub", description=__doc__)
    p.add_argument("--factor", type=float, default=10.0, help="multiple of the demo's rates")
    p.add_argument("--duration", type=float, default=5.0, help="seconds of publishing")
    p.add_argument("--wait", type=float, default=10.0, help="wait this long for subscribers (s)")
    p.add_argument("--topics", nargs="*", default=list(DEMO_RATES))
    p.add_argument("--log", default="", help="write counts and publish times here (JSON)")
    opts = p.parse_args(remove_ros_args(argv)[1:])
    holder: list[LoadPub] = []

    def make() -> Node:
        holder.append(LoadPub(opts))
        return holder[0]

    code = run("load_pub", make, loop=_loop, on_exit=lambda n: n.write_log() if isinstance(n, LoadPub) else None,
               args=argv)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
