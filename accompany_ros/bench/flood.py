"""``accompany bench flood``: the control loop's rate while its inputs are flooded.

Starts the real ``controller`` (shipped YAML, wall clock) as a process on a private
localhost domain. A probe in this process stands in for the base and the VICON person
source at the control rate: the person walks straight on at 1 m/s, the base integrates
the commands it gets (unicycle), so the controller accompanies for the whole run. After
a warm-up, the same walk runs through four phases of ``--phase`` seconds each:

* ``quiet``: odometry and person poses only, at the control rate;
* ``obstacles_2k``: /obstacles at 2 kHz, 2,000 centres per array (a lidar driver that
  publishes every return as its own message);
* ``obstacles_100k``: /obstacles at 10 Hz, 100,000 centres per array (a dense cloud);
* ``person_2k``: person poses at 2 kHz (a tracker that publishes every sample it has).

The obstacles lie 20 m beside the walk, so the motion is the same in every phase. For
each phase: the controller's commands per second and the longest gap between two, both
from the command stamps (the controller's own clock, not DDS arrival), and the ratio to
the quiet phase. The targets (``--min-ratio``, ``--max-gap``) say what the robot needs:
nearly every tick (a lost tick is a 10 ms older command) and no gap a base's command
watchdog would notice. The probe shares the machine's cores with the controller, so
report figures with the machine they came from.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import time
from collections.abc import Callable
from typing import Any

from accompany_ros.bench.graph import GraphError, bin_dir, graph_env
from accompany_ros.core.params import ControllerConfig, config_dir

#: seconds of plain walking before the quiet phase (discovery, the approach settles)
WARMUP = 3.0
#: the probe's step: base, odometry and person pose, s (the shipped control rate)
STEP = 0.01
#: the obstacle arrays lie this far beside the walk, m
ASIDE = 20.0


def pose_array_bytes(n: int, x0: float, y0: float = ASIDE) -> bytes:
    """A serialized PoseArray of ``n`` centres from (x0, y0) on along x, 1 cm apart, in
    a strip 1 m wide."""
    from geometry_msgs.msg import Pose, PoseArray
    from rclpy.serialization import serialize_message

    m = PoseArray()
    m.header.frame_id = "odom"
    m.poses = [Pose() for _ in range(n)]
    for i, p in enumerate(m.poses):
        p.position.x, p.position.y = x0 + 0.01 * i, y0 + 0.01 * (i % 100)
    return serialize_message(m)


def cadence(stamps: list[float]) -> tuple[float, float]:
    """(commands per second, longest gap in s) of sorted distinct command stamps."""
    if len(stamps) < 2:
        return 0.0, math.inf
    gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    return (len(stamps) - 1) / (stamps[-1] - stamps[0]), max(gaps)


def measure(phase: float = 4.0) -> dict[str, Any]:
    """Run the four phases against a fresh controller process; per phase the rate sent,
    commands per second, longest gap and ratio to quiet, and the closest and farthest
    the robot was from the person over the run."""
    import rclpy
    from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data

    from accompany_ros.nodes.common import RELIABLE_QOS, sec_to_stamp, stamp_to_sec

    env = graph_env()
    proc = subprocess.Popen([str(bin_dir() / "controller"), "--ros-args", "--params-file",
                             str(config_dir() / "controller.yaml"), "-p", "cmd_vel_stamped:=true"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for k in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        os.environ.setdefault(k, env[k])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("bench_flood", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    rho_d = ControllerConfig().rho_d
    base = {"x": 0.0, "y": rho_d, "th": 0.0, "v": 0.0, "w": 0.0}
    stamps: list[tuple[float, float]] = []  # (wall arrival, command stamp)

    def on_cmd(m: Any) -> None:
        stamps.append((time.monotonic(), stamp_to_sec(m.header.stamp)))
        base["v"], base["w"] = m.twist.linear.x, m.twist.angular.z

    person_pub = node.create_publisher(PoseStamped, "human/pose", qos_profile_sensor_data)
    odom_pub = node.create_publisher(Odometry, "odom", RELIABLE_QOS)
    obst_pub = node.create_publisher(PoseArray, "obstacles", qos_profile_sensor_data)
    node.create_subscription(TwistStamped, "cmd_vel", on_cmd, RELIABLE_QOS)
    t_start = [math.inf]  # the warm-up's start, once the controller is on the graph
    rho = [math.inf, 0.0]

    def person_x() -> float:
        t = time.monotonic() - t_start[0] - 1.0  # stands 1 s, then walks off to 1 m/s within 1 s
        return 0.0 if t <= 0.0 else 0.5 * t * t if t < 1.0 else t - 0.5

    def publish_person(now: float) -> None:
        p = PoseStamped()
        sec_to_stamp(now, p.header.stamp)
        p.header.frame_id = "world"
        p.pose.position.x = person_x()
        p.pose.orientation.w = 1.0
        person_pub.publish(p)

    def run(seconds: float, extra: Callable[[], int] | None = None) -> int:
        """Step the probe for ``seconds`` at STEP; ``extra`` runs once per step; returns
        how many messages ``extra`` sent."""
        sent = 0
        end = time.monotonic() + seconds
        nxt = last = time.monotonic()
        while (now_m := time.monotonic()) < end:
            dt, last = now_m - last, now_m  # the base moves in wall time, as the person does
            base["th"] += base["w"] * dt
            base["x"] += base["v"] * math.cos(base["th"]) * dt
            base["y"] += base["v"] * math.sin(base["th"]) * dt
            now = time.time()
            o = Odometry()
            sec_to_stamp(now, o.header.stamp)
            o.header.frame_id, o.child_frame_id = "odom", "base_link"
            o.pose.pose.position.x, o.pose.pose.position.y = base["x"], base["y"]
            o.pose.pose.orientation.z, o.pose.pose.orientation.w = math.sin(base["th"] / 2), math.cos(base["th"] / 2)
            o.twist.twist.linear.x, o.twist.twist.angular.z = base["v"], base["w"]
            odom_pub.publish(o)
            publish_person(now)
            if extra is not None:
                sent += extra()
            d = math.hypot(base["x"] - person_x(), base["y"])
            rho[0], rho[1] = min(rho[0], d), max(rho[1], d)
            nxt += STEP
            while (left := nxt - time.monotonic()) > 0.0:
                ex.spin_once(timeout_sec=left)
            ex.spin_once(timeout_sec=0.0)
        return sent

    small, big = pose_array_bytes(2000, 30.0), pose_array_bytes(100_000, 30.0)
    tick = [0]

    def big_at_10hz() -> int:
        tick[0] += 1
        if tick[0] % 10:
            return 0
        obst_pub.publish(big)
        return 1

    floods: dict[str, Callable[[], int] | None] = {
        "quiet": None,
        "obstacles_2k": lambda: _repeat(20, lambda: obst_pub.publish(small)),
        "obstacles_100k": big_at_10hz,
        "person_2k": lambda: _repeat(20, lambda: publish_person(time.time())),
    }
    spans: dict[str, tuple[float, float, float]] = {}
    try:
        end = time.monotonic() + 20.0
        while (odom_pub.get_subscription_count() == 0 or not node.count_publishers("cmd_vel")) \
                and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        t_start[0] = time.monotonic()
        run(WARMUP)
        for name, flood in floods.items():
            t0 = time.monotonic()
            n = run(phase, flood)
            t1 = time.monotonic()
            spans[name] = (t0, t1, n / (t1 - t0))
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        proc.terminate()
        log = proc.communicate(timeout=15)[0]
    if proc.returncode != 0 or "Traceback" in log:
        raise GraphError(f"controller failed (exit {proc.returncode}):\n{log}")
    out: dict[str, Any] = {"phase_s": phase, "rho_min": rho[0], "rho_max": rho[1], "phases": {}}
    quiet_rate = 0.0
    for name, (t0, t1, sent_rate) in spans.items():
        # the first half second of a phase belongs to the one before (queues drain)
        cmds = sorted({s for arrival, s in stamps if t0 + 0.5 <= arrival <= t1})
        rate, gap = cadence(cmds)
        quiet_rate = quiet_rate or rate
        out["phases"][name] = {"sent_hz": sent_rate, "cmd_per_s": rate, "longest_gap_s": gap,
                               "ratio_to_quiet": rate / quiet_rate if quiet_rate else 0.0}
    return out


def _repeat(n: int, publish: Callable[[], None]) -> int:
    for _ in range(n):
        publish()
    return n


def add_flood_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--phase", type=float, default=4.0, help="seconds per phase")
    p.add_argument("--min-ratio", type=float, default=0.9,
                   help="target: commands per second under a flood against the quiet phase")
    p.add_argument("--max-gap", type=float, default=0.1, help="target: longest gap between two commands (s)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_flood)


def run_flood(args: argparse.Namespace) -> int:
    r = measure(args.phase)
    r["targets"] = {"min_ratio": args.min_ratio, "max_gap_s": args.max_gap}
    r["met"] = {name: ph["ratio_to_quiet"] >= args.min_ratio and ph["longest_gap_s"] <= args.max_gap
                for name, ph in r["phases"].items()}
    if args.json:
        print(json.dumps(r, indent=2))
    else:
        print(f"{'phase':16s} {'sent Hz':>8s} {'cmd/s':>7s} {'ratio':>6s} {'gap ms':>7s}  met")
        for name, ph in r["phases"].items():
            print(f"{name:16s} {ph['sent_hz']:8.0f} {ph['cmd_per_s']:7.1f} {ph['ratio_to_quiet']:6.3f} "
                  f"{ph['longest_gap_s'] * 1e3:7.0f}  {r['met'][name]}")
        print(f"robot-person distance {r['rho_min']:.2f}-{r['rho_max']:.2f} m; targets: ratio >= {args.min_ratio}, "
              f"gap <= {args.max_gap * 1e3:.0f} ms")
    return 0 if all(r["met"].values()) else 1
