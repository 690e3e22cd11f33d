"""``replay`` publishes a recorded bag on its original timing, with topic remapping."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from accompany_ros.bench.graph import bin_dir, graph_env, pick_domain

pytestmark = pytest.mark.graph  # starts processes or a DDS graph

N, RATE = 100, 50.0  # messages, Hz: a 2 s bag


def _bag(path: Path) -> None:
    ts = get_typestore(Stores.ROS2_JAZZY)
    PoseStamped = ts.types["geometry_msgs/msg/PoseStamped"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    Pose, Point, Quat = (ts.types[f"geometry_msgs/msg/{n}"] for n in ("Pose", "Point", "Quaternion"))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/human/pose", PoseStamped.__msgtype__, typestore=ts)
        for i in range(N):
            t_ns = int(1e9 + i * 1e9 / RATE)
            msg = PoseStamped(Header(Time(t_ns // 1_000_000_000, t_ns % 1_000_000_000), "odom"),
                              Pose(Point(float(i), 0.0, 0.0), Quat(0.0, 0.0, 0.0, 1.0)))
            w.write(conn, t_ns, ts.serialize_cdr(msg, PoseStamped.__msgtype__))


def test_replay_publishes_every_message_in_order_on_time(tmp_path: Path) -> None:
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data

    bag = tmp_path / "bag"
    _bag(bag)
    env = graph_env(pick_domain())
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    got: list[tuple[float, float]] = []
    try:
        node = rclpy.create_node("replay_probe", context=ctx)
        node.create_subscription(PoseStamped, "/probe/pose", lambda m: got.append((time.monotonic(), m.pose.position.x)),
                                 qos_profile_sensor_data)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        proc = subprocess.Popen([str(bin_dir() / "replay"), str(bag), "--remap", "/human/pose:=/probe/pose",
                                 "--wait", "20"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        end = time.monotonic() + 40.0
        while proc.poll() is None and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        for _ in range(20):  # drain what is still in flight
            ex.spin_once(timeout_sec=0.05)
        out = proc.communicate(timeout=10)[0].decode(errors="replace")
    finally:
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, out
    xs = [x for _, x in got]
    assert xs == [float(i) for i in range(N)], f"received {len(xs)} of {N}"
    span = got[-1][0] - got[0][0]
    assert abs(span - (N - 1) / RATE) < 0.3, span  # the bag's own timing
