"""The process graph for benches and tests: start ``record``, ``controller`` and ``sim``
(the console scripts next to the running interpreter) on a private ROS domain restricted
to localhost, stop them, and read the bag back with rosbags. No rclpy here: the processes
are the ROS part."""

from __future__ import annotations

import dataclasses
import itertools
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.geometry import yaw_from_quaternion
from accompany_ros.core.params import ControllerConfig, config_dir
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.sim.scenario import Scenario, resolve

#: wall-time bound for one graph run beyond the scenario's own length (s)
RUN_MARGIN = 60.0
STOP_TIMEOUT = 10.0  # s to wait for a process after SIGINT
#: the highest ROS domain id whose ports Fast DDS can form (7400 + 250 * id + offsets < 65536)
MAX_DOMAIN = 232


#: the overlays that turn the shipped real-time setup into a lockstep run on the sim's /clock
LOCKSTEP = {name: ["--params-file", str(config_dir() / f"{file}.yaml")]
            for name, file in (("sim", "sim_lockstep"), ("controller", "controller_sim_time"),
                               ("record", "record_sim_time"))}


class GraphError(AccompanyError):
    """A process of the graph failed or the bag is unusable."""


def bin_dir() -> Path:
    """Where the console scripts of this environment live."""
    return Path(sys.executable).parent


#: how many private graphs this process has asked pick_domain for
_graphs = itertools.count()


def pick_domain() -> int:
    """A ROS domain id for a new private graph of this process: from ``ACCOMPANY_DOMAINS``
    ("150-169") when set, so that people sharing a machine stay apart (the test suite gives
    each of its processes a range of its own), otherwise 1-200, spread by the pid. A
    process-wide count moves on at every call, so no two of its graphs share a domain
    until the range is used up."""
    lo, hi = 1, 200
    spec = os.environ.get("ACCOMPANY_DOMAINS", "")
    if spec:
        try:
            a, _, b = spec.partition("-")
            lo, hi = int(a), int(b or a)
        except ValueError as err:
            raise GraphError(f"ACCOMPANY_DOMAINS: expected lo-hi, got {spec!r}") from err
        if not 0 <= lo <= hi <= MAX_DOMAIN:
            raise GraphError(f"ACCOMPANY_DOMAINS: expected lo-hi within 0-{MAX_DOMAIN}, got {spec!r}")
    return lo + (os.getpid() * 7 + next(_graphs)) % (hi - lo + 1)


def localhost_profile() -> Path:
    """The Fast DDS profile that binds every participant to loopback (and shared memory)."""
    return config_dir() / "fastdds_localhost.xml"


def graph_env(domain_id: int | None = None) -> dict[str, str]:
    """Environment for a private graph: own domain id, discovery on localhost only, and
    DDS sockets bound to loopback only (``config/fastdds_localhost.xml``; Fast DDS 2.x
    reads FASTRTPS_DEFAULT_PROFILES_FILE, 3.x FASTDDS_DEFAULT_PROFILES_FILE)."""
    env = dict(os.environ)
    if domain_id is None:
        domain_id = int(env["ROS_DOMAIN_ID"]) if env.get("ROS_DOMAIN_ID") else random.randint(1, 200)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    profile = str(localhost_profile())
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", profile)
    env.setdefault("FASTDDS_DEFAULT_PROFILES_FILE", profile)
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def ros_params(params: dict[str, Any]) -> list[str]:
    out: list[str] = []
    for k, v in params.items():
        val = ("true" if v else "false") if isinstance(v, bool) else str(v)
        out += ["-p", f"{k}:={val}"]
    return out


@dataclasses.dataclass
class GraphRun:
    bag: Path
    wall_s: float
    logs: dict[str, str]
    returncodes: dict[str, int]


def start(name: str, args: Sequence[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    fh = log.open("wb")
    return subprocess.Popen([str(bin_dir() / name), *args], env=env, stdout=fh, stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen[bytes]) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return int(proc.returncode)


def run_graph(scenario: str, out: Path, *, source: str = "amfitrack", rate_factor: float = 0.0,
              controller: dict[str, Any] | None = None, sim: dict[str, Any] | None = None,
              params_file: Path | None = None, domain_id: int | None = None, stamped: bool = True) -> GraphRun:
    """Run record + controller + sim until the sim finishes; return the bag."""
    sc = Scenario.load_named(scenario)
    out.mkdir(parents=True, exist_ok=True)
    env = graph_env(domain_id)
    bag = out / "bag"
    pfile = params_file or config_dir() / "controller.yaml"
    ctrl_p = {"cmd_vel_stamped": stamped, "side": sc.side, **(controller or {})}
    sim_p = {"scenario": str(resolve(scenario)), "source": source, "rate_factor": float(rate_factor),
             "cmd_vel_stamped": stamped, "wait_subscribers": 2, **(sim or {})}
    rec_args = ["--output", str(bag)] + ([] if stamped else ["--cmd-vel-twist"])
    procs: dict[str, subprocess.Popen[bytes]] = {}
    t0 = time.monotonic()
    try:
        procs["record"] = start("record", [*rec_args, "--ros-args", *LOCKSTEP["record"]], env, out / "record.log")
        procs["controller"] = start("controller", ["--ros-args", "--params-file", str(pfile), *LOCKSTEP["controller"],
                                                   *ros_params(ctrl_p)], env, out / "controller.log")
        procs["sim"] = start("sim", ["--ros-args", *LOCKSTEP["sim"], *ros_params(sim_p)], env, out / "sim.log")
        try:
            procs["sim"].wait(sc.duration / max(rate_factor, 1.0) + RUN_MARGIN if rate_factor else RUN_MARGIN * 3)
        except subprocess.TimeoutExpired as err:
            raise GraphError(f"sim did not finish; see {out / 'sim.log'}") from err
    finally:
        codes = {name: stop(p) for name, p in reversed(list(procs.items()))}
    logs = {name: (out / f"{name}.log").read_text(errors="replace") for name in procs}
    return GraphRun(bag, time.monotonic() - t0, logs, codes)


@dataclasses.dataclass
class GraphBag:
    """A graph run's bag: the trajectory (one row per control step), message counts per
    topic and the controller's state changes (log time, state)."""

    log: Trajectory
    counts: dict[str, int]
    states: list[tuple[float, str]]


def read_bag(path: Path, cfg: ControllerConfig, side: str = "left", ns: str = "") -> GraphBag:
    """Robot from /robot/pose_truth (from /odom in bags without it; odometry drifts under
    slip), person from /human/pose_truth, command from /cmd_vel (each under the namespace
    ``ns``, e.g. ``/robot1``), joined on the sim-time stamp of each step (log time for an
    unstamped Twist)."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    odom: dict[int, tuple[float, float, float]] = {}
    truth: dict[int, tuple[float, float, float]] = {}
    robot_truth: dict[int, tuple[float, float, float]] = {}
    cmd: dict[int, tuple[float, float]] = {}
    obstacles = np.zeros((0, 3))
    counts: dict[str, int] = {}
    states: list[tuple[float, str]] = []
    try:
        with AnyReader([Path(path)]) as reader:
            for conn, logtime, raw in reader.messages():
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
                msg: Any = reader.deserialize(raw, conn.msgtype)
                topic = conn.topic[len(ns):] if ns and conn.topic.startswith(ns + "/") else conn.topic
                if topic == "/odom":
                    p, q = msg.pose.pose.position, msg.pose.pose.orientation
                    odom[_ns(msg.header.stamp)] = (p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
                elif topic in ("/human/pose_truth", "/robot/pose_truth"):
                    p, q = msg.pose.position, msg.pose.orientation
                    into = truth if topic == "/human/pose_truth" else robot_truth
                    into[_ns(msg.header.stamp)] = (p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
                elif topic == "/cmd_vel":
                    tw = msg.twist if hasattr(msg, "header") else msg
                    # first per step: the zero sent on shutdown repeats the last stamp
                    cmd.setdefault(_ns(msg.header.stamp) if hasattr(msg, "header") else logtime, (tw.linear.x, tw.angular.z))
                elif topic == "/obstacles" and len(obstacles) == 0:
                    obstacles = np.array([(p.position.x, p.position.y, cfg.obstacle_radius) for p in msg.poses]).reshape(-1, 3)
                elif conn.topic == "/diagnostics":
                    for st in msg.status:
                        if st.name == "accompany_ros/controller":
                            states.append((logtime * 1e-9, st.message))
    except (AnyReaderError, OSError) as err:
        raise GraphError(f"cannot read bag {path}: {err}") from err
    robot = robot_truth or odom
    keys = sorted(k for k in robot if k in truth and k in cmd)
    if len(keys) < 2:
        raise GraphError(f"bag {path} has no aligned odom/truth/cmd samples ({counts})")
    log = Trajectory(t=np.array(keys, dtype=float) * 1e-9, robot=np.array([robot[k] for k in keys]),
                     person=np.array([truth[k] for k in keys]), cmd=np.array([cmd[k] for k in keys]),
                     obstacles=obstacles, side=side, rho_d=cfg.rho_d, robot_radius=cfg.robot_radius)
    return GraphBag(log, counts, states)


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)



