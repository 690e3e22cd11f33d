"""The robot-laptop path as a user meets it, with real processes on a private domain: the
README's commands verbatim, the sim driven by a 10 Hz teleop Twist, the controller
disabled and re-enabled, a Twist subscriber on the TwistStamped topic, mixed clocks,
unknown and integer parameters. Wall clock throughout (no lockstep)."""

from __future__ import annotations

import contextlib
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import service_calls

from accompany_ros.bench.graph import pick_domain
from accompany_ros.core.geometry import to_body, wrap
from accompany_ros.core.metrics import COMFORT_BAND
from accompany_ros.core.params import ControllerConfig

pytestmark = pytest.mark.graph  # starts processes or a DDS graph

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
CFG = ControllerConfig()
#: wall time a process may take to come up on a loaded 2-core machine (s)
START_TIMEOUT = 60.0


def readme_commands() -> list[list[str]]:
    """The first ```sh block of the README's 'Running on the robot' section, one argv per
    line, ``ros2 run accompany_ros X`` mapped to this environment's console script X."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("\n## Running on the robot\n"):]
    block = re.search(r"```sh\n(.*?)```", section, re.S)
    assert block is not None, "no sh block in 'Running on the robot'"
    cmds = []
    for line in block.group(1).splitlines():
        argv = shlex.split(line, comments=True)
        if not argv:
            continue
        assert argv[:3] == ["ros2", "run", "accompany_ros"], line
        cmds.append([str(BIN / argv[3]), *argv[4:]])
    return cmds


class Graph:
    """Processes started with their output in files, and an rclpy probe on the same domain."""

    def __init__(self, tmp: Path, domain: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.tmp = tmp
        self.env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(domain),
                    "PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0"}
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("probe", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def start(self, name: str, argv: list[str], cwd: Path = ROOT) -> None:
        log = (self.tmp / f"{name}.log").open("wb")
        self.procs[name] = subprocess.Popen(argv, cwd=cwd, env=self.env, stdout=log, stderr=subprocess.STDOUT)

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text(errors="replace")

    def spin(self, seconds: float, until: Any = None) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)
            if until is not None and until():
                return True
        return until is None

    def close(self) -> dict[str, int]:
        self.node.destroy_node()
        import rclpy

        rclpy.try_shutdown(context=self.ctx)
        codes = {}
        for p in self.procs.values():
            if p.poll() is None:
                p.terminate()  # SIGTERM: the nodes' clean shutdown
        for name, p in self.procs.items():
            try:
                codes[name] = p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
        return codes


@contextlib.contextmanager
def graph(tmp: Path) -> Iterator[Graph]:
    g = Graph(tmp, pick_domain())
    try:
        yield g
    finally:
        codes = g.close()
    logs = {name: g.log(name) for name in g.procs}
    assert all(c == 0 for c in codes.values()), (codes, logs)
    assert "Traceback" not in "".join(logs.values()), logs


def _reliable() -> Any:
    from accompany_ros.nodes.common import RELIABLE_QOS

    return RELIABLE_QOS


def _poses(g: Graph, topic: str) -> dict[int, tuple[float, float, float]]:
    """Stamp (ns) -> (x, y, yaw) of a PoseStamped topic, filled while spinning."""
    from geometry_msgs.msg import PoseStamped

    from accompany_ros.core.geometry import yaw_from_quaternion

    out: dict[int, tuple[float, float, float]] = {}

    def cb(m: PoseStamped) -> None:
        q = m.pose.orientation
        out[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec] = (
            m.pose.position.x, m.pose.position.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))

    g.node.create_subscription(PoseStamped, topic, cb, _reliable())
    return out


def _commands(g: Graph) -> list[tuple[float, str, float, float]]:
    """(stamp, frame_id, v, w) of every TwistStamped on /cmd_vel; the stamp is the
    publisher's clock at its control tick (receive times bunch up on a loaded machine)."""
    from geometry_msgs.msg import TwistStamped

    out: list[tuple[float, str, float, float]] = []
    g.node.create_subscription(TwistStamped, "/cmd_vel", lambda m: out.append(
        (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.header.frame_id, m.twist.linear.x, m.twist.angular.z)),
        _reliable())
    return out


def _beside(robot: tuple[float, float, float], person: tuple[float, float, float], side: str = "left") -> bool:
    bx, by = to_body(robot[0] - person[0], robot[1] - person[1], person[2])
    rho, alpha = math.hypot(bx, by), math.atan2(by, bx)
    want = math.pi / 2 if side == "left" else -math.pi / 2
    return COMFORT_BAND[0] <= rho <= COMFORT_BAND[1] and abs(wrap(alpha - want)) < 0.4


def test_readme_commands_verbatim_put_the_robot_beside_the_walking_person(tmp_path: Path) -> None:
    cmds = readme_commands()
    assert [Path(c[0]).name for c in cmds] == ["sim", "controller", "record"]
    bags_before = set((ROOT / "bags").iterdir()) if (ROOT / "bags").is_dir() else set()
    try:
        with graph(tmp_path) as g:
            robot, person = _poses(g, "/robot/pose_truth"), _poses(g, "/human/pose_truth")
            cmd = _commands(g)
            for argv in cmds:
                g.start(Path(argv[0]).name, argv)
            assert g.spin(START_TIMEOUT, until=lambda: len(cmd) > 0), {n: g.log(n) for n in g.procs}
            g.spin(5.0)
            keys = sorted(set(robot) & set(person))
            assert keys, "no true poses"
            walked = math.hypot(person[keys[-1]][0] - person[keys[0]][0], person[keys[-1]][1] - person[keys[0]][1])
            assert walked > 1.5, walked  # the person walked off: the robot followed in real time
            assert _beside(robot[keys[-1]], person[keys[-1]]), (robot[keys[-1]], person[keys[-1]])
            assert all(p.poll() is None for p in g.procs.values())  # nothing exits by itself
    finally:
        if (ROOT / "bags").is_dir():
            for new in set((ROOT / "bags").iterdir()) - bags_before:
                shutil.rmtree(new, ignore_errors=True)
            if not bags_before:
                shutil.rmtree(ROOT / "bags", ignore_errors=True)


def _circle_radius(xy: np.ndarray) -> float:
    """Algebraic least-squares circle fit (Kasa)."""
    a = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
    b = (xy ** 2).sum(axis=1)
    cx, cy, c = np.linalg.lstsq(a, b, rcond=None)[0]
    return float(math.sqrt(c + cx * cx + cy * cy))


def test_a_10hz_twist_drives_the_sim_round_the_unicycle_circle_in_real_time(tmp_path: Path) -> None:
    from geometry_msgs.msg import Twist

    with graph(tmp_path) as g:
        robot = _poses(g, "/robot/pose_truth")
        g.start("sim", [str(BIN / "sim"), "--ros-args", "--params-file", "config/sim.yaml",
                        "-p", "cmd_vel_stamped:=false"])
        pub = g.node.create_publisher(Twist, "/cmd_vel", _reliable())
        assert g.spin(START_TIMEOUT, until=lambda: pub.get_subscription_count() > 0 and len(robot) > 0)
        tw = Twist()
        tw.linear.x, tw.angular.z = 0.4, 0.2
        g.node.create_timer(0.1, lambda: pub.publish(tw))  # teleop's 10 Hz
        g.spin(3.0)  # the base's lag settles
        robot.clear()
        t0 = time.monotonic()
        g.spin(8.0)
        wall = time.monotonic() - t0
    xy = np.array([robot[k][:2] for k in sorted(robot)])
    assert _circle_radius(xy) == pytest.approx(0.4 / 0.2, abs=0.05)
    path = float(np.hypot(*np.diff(xy, axis=0).T).sum())
    assert path / wall == pytest.approx(0.4, rel=0.15)  # real time: 0.4 m per wall second
    stamps = np.array(sorted(robot), dtype=float) * 1e-9
    assert (stamps[-1] - stamps[0]) / wall == pytest.approx(1.0, rel=0.15)  # wall-clock stamps


def test_disabled_controller_is_silent_teleop_drives_and_reenabled_it_ramps_up(tmp_path: Path) -> None:
    from geometry_msgs.msg import TwistStamped
    from std_srvs.srv import SetBool

    with graph(tmp_path) as g:
        robot = _poses(g, "/robot/pose_truth")
        cmd = _commands(g)
        g.start("sim", [str(BIN / "sim"), "--ros-args", "--params-file", "config/sim.yaml"])
        g.start("controller", [str(BIN / "controller"), "--ros-args", "--params-file", "config/controller.yaml",
                               "-p", "enabled:=false"])
        client = g.node.create_client(SetBool, "/controller/enable")
        pub = g.node.create_publisher(TwistStamped, "/cmd_vel", _reliable())
        assert g.spin(START_TIMEOUT, until=lambda: client.service_is_ready() and len(robot) > 0
                      and pub.get_subscription_count() > 0), {n: g.log(n) for n in g.procs}
        teleop = TwistStamped()
        teleop.header.frame_id = "teleop"
        teleop.twist.linear.x = 0.5
        timer = g.node.create_timer(0.1, lambda: pub.publish(teleop))
        g.spin(1.0)
        start = robot[max(robot)]
        n_before = len(cmd)
        g.spin(3.0)
        ours = [c for c in cmd[n_before:] if c[1] != "teleop"]
        assert ours == [], ours[:3]  # disabled: not one command of ours in 3 s
        end = robot[max(robot)]
        assert math.hypot(end[0] - start[0], end[1] - start[1]) > 1.0  # teleop moved the robot
        g.node.destroy_timer(timer)
        g.spin(1.5)  # teleop gone: the base brakes on its command timeout
        n_before = len(cmd)
        assert service_calls.call(client, SetBool.Request(data=True), g.ex).success
        assert g.spin(5.0, until=lambda: any(c[1] != "teleop" for c in cmd[n_before:]))
        g.spin(1.2)
    mine = [c for c in cmd[n_before:] if c[1] != "teleop"]
    t0 = mine[0][0]
    first = np.array([(t - t0, v, w) for t, _, v, w in mine if t - t0 < 1.0])
    assert len(first) > 30  # it drives again
    lim, ramp = CFG.limits, 2.0  # safety.resume_ramp
    assert np.abs(first[:, 1]).max() <= 0.5 * lim.v_max + 0.02  # no command at the limits in the first second
    assert np.abs(first[:, 2]).max() <= 0.5 * lim.w_max + 0.02
    # under the linear ramp (the cap of a tick counts that tick's period: one period of slack)
    assert np.all(np.abs(first[:, 1]) <= lim.v_max * (first[:, 0] + 2.0 / CFG.rate_hz) / ramp + 1e-6)
    assert mine[0][2] == pytest.approx(0.0, abs=0.05)  # from rest


def test_twist_subscriber_on_a_stamped_topic_and_mixed_clocks_are_one_line_each(tmp_path: Path) -> None:
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry

    with graph(tmp_path) as g:
        g.start("controller", [str(BIN / "controller"), "--ros-args", "--params-file", "config/controller.yaml"])
        g.node.create_subscription(Twist, "/cmd_vel", lambda m: None, _reliable())
        odom = g.node.create_publisher(Odometry, "/odom", _reliable())
        assert g.spin(START_TIMEOUT, until=lambda: odom.get_subscription_count() > 0)
        msg = Odometry()
        msg.header.frame_id = "odom"
        msg.pose.pose.orientation.w = 1.0
        for k in range(3):  # sim-time stamps reaching a wall-clock controller
            msg.header.stamp.sec = 100 + k
            odom.publish(msg)
            g.spin(0.2)
        assert g.spin(20.0, until=lambda: "never connect" in g.log("controller"))
        g.spin(5.0)  # two more graph checks: still one line
        log = g.log("controller")
    mismatch = [ln for ln in log.splitlines() if "never connect" in ln]
    assert len(mismatch) == 1 and "/probe subscribes /cmd_vel as geometry_msgs/msg/Twist" in mismatch[0], log
    clock = [ln for ln in log.splitlines() if "use_sim_time" in ln]
    assert len(clock) == 1 and "odometry stamps" in clock[0], log


def _controller(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(pick_domain())}
    return subprocess.run([str(BIN / "controller"), "--ros-args", "--params-file", "config/controller.yaml", *args],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


def test_unknown_parameter_is_one_line_and_exit_2() -> None:
    r = _controller("-p", "rho:=1.0")
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == ["controller: unknown parameter(s) for controller: rho "
                                             "(ros2 param list shows the known ones)"], r.stderr


def test_integer_for_a_float_parameter_is_taken(tmp_path: Path) -> None:
    with graph(tmp_path) as g:
        g.start("controller", [str(BIN / "controller"), "--ros-args", "--params-file", "config/controller.yaml",
                               "-p", "rate_hz:=50", "-p", "frames.receiver_x:=0"])
        assert g.spin(START_TIMEOUT, until=lambda: "controller ready" in g.log("controller")), g.log("controller")
        assert "50.0 Hz" in g.log("controller")


def _lockstep_run(tmp: Path, source: str, sim: dict[str, Any], controller: dict[str, Any]) -> Any:
    from accompany_ros.bench.graph import read_bag, run_graph
    from accompany_ros.core.params import read_ros_params

    if source == "amfitrack":  # the beacon's shipped tracker tuning, as on the robot
        controller = {**read_ros_params(ROOT / "config" / "amfitrack.yaml", "controller"), **controller}
    r = run_graph("straight_left", tmp, source=source, domain_id=pick_domain(), sim=sim, controller=controller)
    assert r.returncodes["sim"] == 0 and "Traceback" not in "".join(r.logs.values()), r.logs
    return read_bag(r.bag, CFG).log.metrics()


def test_beacon_receiver_at_0_3_m_through_the_nodes(tmp_path: Path) -> None:
    """The sim's receiver 0.3 m forward on the base, the controller told so by frames.*:
    accompanying as at the origin (test_robot_path shows the cost of leaving it out)."""
    m = _lockstep_run(tmp_path, "amfitrack", {"receiver_x": 0.3}, {"frames.receiver_x": 0.3})
    assert m.converged and m.t_uc == 0.0 and m.collisions == 0, m.to_dict()
    assert m.e_rms["rho"] < 0.05, m.to_dict()


def test_vicon_robot_pose_over_slipping_odometry_through_the_nodes(tmp_path: Path) -> None:
    """10 % slip: the sim's odometry drifts; the controller takes /robot/pose_truth as the
    lab's VICON robot pose and the true robot (read from the bag) stays in the band."""
    m = _lockstep_run(tmp_path, "vicon", {"slip": 0.1}, {"robot_pose_topic": "/robot/pose_truth"})
    assert m.converged and m.t_uc == 0.0 and m.collisions == 0, m.to_dict()
