"""``accompany bench latency``: person pose in -> cmd_vel out through the controller over DDS.

Starts the real ``controller`` (wall time) as a process on a private localhost domain and
feeds it odometry and a VICON-frame person pose at ``--rate`` from this process. For each
pose, the latency is the time until the next ``cmd_vel`` arrives here: the timer phase
(uniform over one control period, as the loop is not input-triggered) plus compute plus
two DDS hops. The controller's own compute time per step comes from its diagnostics.

Each pose goes out at a uniformly random point of its send period (mean rate ``--rate``):
sent on a strict schedule at the control rate, the poses kept one fixed phase against the
controller's timer for the whole run, so the p50 was that start-up phase (anywhere from
about 0 to one control period from run to run, the same code) and not the latency.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from accompany_ros.bench.graph import bin_dir, graph_env
from accompany_ros.core.params import config_dir
from accompany_ros.nodes.common import RELIABLE_QOS, sec_to_stamp

WARMUP = 2.0  # s of inputs before measuring
PHASE_SEED = 0  # the send phases' random stream (see the module docstring)


def measure(rate: float, duration: float) -> dict[str, Any]:
    env = graph_env()
    proc = subprocess.Popen([str(bin_dir() / "controller"), "--ros-args", "--params-file",
                             str(config_dir() / "controller.yaml"), "-p", "cmd_vel_stamped:=false"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    import os

    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                           "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")})
    rclpy.init()
    node = Node("bench_latency")
    sent: list[float] = []
    got: list[float] = []
    step_p99: list[float] = []
    pose_pub = node.create_publisher(PoseStamped, "human/pose", qos_profile_sensor_data)
    odom_pub = node.create_publisher(Odometry, "odom", RELIABLE_QOS)
    node.create_subscription(Twist, "cmd_vel", lambda m: got.append(time.perf_counter()), RELIABLE_QOS)

    def on_diag(m: DiagnosticArray) -> None:
        for st in m.status:
            for kv in st.values:
                if kv.key == "step_ms_p99":
                    step_p99.append(float(kv.value))

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        end = time.monotonic() + 15.0
        while node.count_subscribers("human/pose") == 0 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        rng = np.random.default_rng(PHASE_SEED)
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < WARMUP + duration:
            now = node.get_clock().now().nanoseconds * 1e-9
            t = k / rate
            o = Odometry()
            sec_to_stamp(now, o.header.stamp)
            o.header.frame_id, o.child_frame_id = "odom", "base_link"
            o.pose.pose.position.y = 1.0
            o.pose.pose.orientation.w = 1.0
            odom_pub.publish(o)
            p = PoseStamped()
            sec_to_stamp(now, p.header.stamp)
            p.header.frame_id = "world"
            p.pose.position.x = 1.0 * t
            p.pose.orientation.w = 1.0
            pose_pub.publish(p)
            if time.monotonic() - t0 > WARMUP:
                sent.append(time.perf_counter())
            k += 1
            target = t0 + (k + float(rng.uniform())) / rate
            while (left := target - time.monotonic()) > 0:
                ex.spin_once(timeout_sec=left)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        proc.terminate()
        proc.wait(10)
    g = np.array(got)
    lat = []
    for s in sent:
        i = int(np.searchsorted(g, s))
        if i < len(g):
            lat.append((g[i] - s) * 1e3)
    a = np.array(lat) if lat else np.array([np.nan])
    return {"rate_hz": rate, "samples": len(lat), "latency_ms_p50": float(np.percentile(a, 50)),
            "latency_ms_p99": float(np.percentile(a, 99)),
            "step_ms_p99": step_p99[-1] if step_p99 else float("nan"), "cmd_received": len(got)}


def run_latency(args: argparse.Namespace) -> int:
    r = measure(args.rate, args.duration)
    if args.json:
        print(json.dumps(r, indent=2))
    else:
        for k, v in r.items():
            print(f"{k:18s} {v:.3f}" if isinstance(v, float) else f"{k:18s} {v}")
    return 0
