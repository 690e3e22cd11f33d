"""Process-graph tests of the controller's watchdogs, glitch gate, safety limiter and
run-time parameter validation (real ``sim``, ``controller`` and ``record`` processes)."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import service_calls
import yaml

from accompany_ros.bench.graph import pick_domain, read_bag, run_graph
from accompany_ros.core.avoidance import clearance
from accompany_ros.core.params import ControllerConfig, config_dir
from accompany_ros.runtime.safety import SafetyParams

pytestmark = pytest.mark.graph  # starts processes or a DDS graph

CFG = ControllerConfig()
SCENARIOS = Path(__file__).parents[1] / "config" / "scenarios"
BIN = Path(sys.executable).parent


def _cmd_stream(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """(t, (v, w)) of every stamped /cmd_vel, also after /odom stopped."""
    from rosbags.highlevel import AnyReader

    by_stamp: dict[int, tuple[float, float]] = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic == "/cmd_vel"]):
            m = reader.deserialize(raw, conn.msgtype)
            # first per stamp: the zero sent on shutdown repeats the last one
            by_stamp.setdefault(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                                (m.twist.linear.x, m.twist.angular.z))
    keys = sorted(by_stamp)
    return np.array(keys) * 1e-9, np.array([by_stamp[k] for k in keys])



@contextlib.contextmanager
def _controller_with_probe(name: str) -> Iterator[tuple[Any, Any, list[str]]]:
    """A real controller process (shipped YAML, wall clock) and an rclpy probe node on
    its own domain; yields (node, executor, out) and fills ``out`` with the controller's
    output after a SIGTERM, which must end it cleanly."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    domain = pick_domain()
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(domain)}
    proc = subprocess.Popen([str(BIN / "controller"), "--ros-args", "--params-file", str(config_dir() / "controller.yaml")],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(name, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    out: list[str] = []
    try:
        yield node, ex, out
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        proc.terminate()
        out.append(proc.communicate(timeout=15)[0])
    assert proc.returncode == 0 and "Traceback" not in out[0], out[0]


def _straight_left(tmp: Path, duration: float) -> str:
    """The shipped straight walk ended after ``duration`` s (a scenario file in ``tmp``):
    a graph run no longer than its test looks."""
    sc = yaml.safe_load((SCENARIOS / "straight_left.yaml").read_text())
    sc["duration"] = duration
    f = tmp / "straight_left.yaml"
    f.write_text(yaml.safe_dump(sc))
    return str(f)


def test_odometry_stops_then_the_robot_stops(tmp_path: Path) -> None:
    dead = 6.0
    r = run_graph(_straight_left(tmp_path, 12.0), tmp_path / "run", source="vicon", domain_id=pick_domain(),
                  sim={"odom_dead_after": dead, "lockstep_timeout": 0.2})
    assert "Traceback" not in "".join(r.logs.values())
    t, cmd = _cmd_stream(r.bag)
    lim = CFG.limits
    acc = np.abs(np.diff(cmd, axis=0)) / np.diff(t)[:, None]
    assert acc[:, 0].max() <= lim.a_max + 1e-6 and acc[:, 1].max() <= lim.dw_max + 1e-6
    assert np.abs(cmd[t < dead, 0]).max() > 0.5  # it was walking along
    stopped = t > dead + 0.3 + lim.v_max / 1.0 + 0.2  # odom_timeout + ramp at stop_a + margin
    assert stopped.sum() > 50 and np.abs(cmd[stopped]).max() < 1e-9
    assert "odom_lost" in r.logs["controller"]


def test_a_2m_glitch_for_one_sample_changes_nothing(tmp_path: Path) -> None:
    """One person-pose sample 2 m off, 8 s into a converged straight walk: the gate refuses
    it and the command does not move beyond its own noise. Judged within one run (two graph
    runs are not bitwise repeatable on a loaded machine: callback order varies)."""
    glitch = 8.0
    r = run_graph(_straight_left(tmp_path, glitch + 3.0), tmp_path / "glitch", source="vicon", domain_id=pick_domain(),
                  sim={"seed": 3, "glitch_at": glitch, "glitch_size": 2.0})
    assert r.returncodes["sim"] == 0 and "Traceback" not in "".join(r.logs.values())
    assert "person refused: jump" in r.logs["controller"]
    d = read_bag(r.bag, CFG).log
    before = (d.t > glitch - 3.0) & (d.t < glitch - 0.05)
    after = (d.t >= glitch) & (d.t < glitch + 1.5)
    ref = np.median(d.cmd[before], axis=0)
    noise = np.abs(d.cmd[before] - ref).max(axis=0)
    reaction = np.abs(d.cmd[after] - ref).max(axis=0)
    assert reaction[0] <= noise[0] + 0.02 and reaction[1] <= noise[1] + 0.05, (reaction, noise)
    rho = np.hypot(*(d.robot[after, :2] - d.person[after, :2]).T)
    assert np.all((rho > 0.9) & (rho < 1.1))


@pytest.mark.parametrize("method,avoidance", [("admittance", "apf"), ("pid", "vsm")])
def test_safety_limiter_keeps_the_minima_in_the_graph(tmp_path: Path, method: str, avoidance: str) -> None:
    sc = yaml.safe_load((SCENARIOS / "straight_left.yaml").read_text())
    post = [9.0, 1.0, 0.3]  # on the robot's path, 1 m left of the person: closest at about 9 s
    sc.update(duration=14.0, obstacles=[post])
    f = tmp_path / "post.yaml"
    f.write_text(yaml.safe_dump(sc))
    r = run_graph(str(f), tmp_path / "run", source="vicon", domain_id=pick_domain(),
                  controller={"method": method, "avoidance": avoidance})
    assert r.returncodes["sim"] == 0 and "Traceback" not in "".join(r.logs.values())
    data = read_bag(r.bag, CFG).log
    rho = np.hypot(*(data.robot[:, :2] - data.person[:, :2]).T)
    clear = clearance(data.robot[:, :2], np.array([post]), CFG.robot_radius)
    p = SafetyParams()
    assert rho[data.t > 1.0].min() >= p.person_min and clear.min() >= p.obstacle_min, (rho.min(), clear.min())
    assert data.robot[-1, 0] > 11.0, data.robot[-1]  # past the post
    lim = CFG.limits
    acc = np.abs(np.diff(data.cmd, axis=0)) / np.diff(data.t)[:, None]
    assert acc[:, 0].max() <= lim.a_max + 1e-6 and acc[:, 1].max() <= lim.dw_max + 1e-6
    assert data.cmd[:, 0].max() <= lim.v_max + 1e-9 and np.abs(data.cmd[:, 1]).max() <= lim.w_max + 1e-9


def _parameter_services(node: Any, ex: Any) -> tuple[Any, Any, Any]:
    """The controller's set/get parameter clients, and a call that spins ``ex`` until the
    answer comes (a request left unanswered is sent again: test/service_calls.py)."""
    from rcl_interfaces.srv import GetParameters, SetParameters

    def call(client: Any, req: Any) -> Any:
        return service_calls.call(client, req, ex)

    setp = node.create_client(SetParameters, "/controller/set_parameters")
    getp = node.create_client(GetParameters, "/controller/get_parameters")
    assert setp.wait_for_service(timeout_sec=15.0) and getp.wait_for_service(timeout_sec=5.0)
    return call, setp, getp


def test_a_rejected_change_leaves_the_controller_untouched_and_says_why() -> None:
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter

    with _controller_with_probe("param_probe") as (node, ex, out):
        call, setp, getp = _parameter_services(node, ex)
        cases = [("intimate_radius", 1.2, "read-only"), ("rho_d", 0.4, "out of range"), ("method", "teleport", "method"),
                 ("safety.person_min", 9.0, ""), ("admittance.k_xy", -1.0, "")]
        for name, value, why in cases:
            req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
            res = call(setp, req).results[0]  # type: ignore[attr-defined]
            assert not res.successful and res.reason, (name, res)
            assert why in res.reason, res.reason
        got = call(getp, GetParameters.Request(names=["rho_d", "method", "safety.person_min", "intimate_radius"]))
        vals = [v.double_value if v.type == 3 else v.string_value for v in got.values]  # type: ignore[attr-defined]
        assert vals == [1.0, "admittance", 0.45, 0.45]
        ok = SetParameters.Request(parameters=[Parameter("rho_d", value=1.2).to_parameter_msg()])
        assert call(setp, ok).results[0].successful  # type: ignore[attr-defined]
    # only the accepted change was applied (once, or again if its first request went unanswered)
    applied = [ln for ln in out[0].splitlines() if "parameters applied" in ln]
    assert applied and all(ln.endswith("parameters applied: rho_d") for ln in applied), out[0]

def test_a_person_pose_before_the_first_odometry_does_not_turn_the_robot_round() -> None:
    """Motion capture can deliver the person before the base's first odometry. The track
    must start facing the way the robot does (the person has not walked yet): started
    earlier it faced 0 rad, put the desired pose on the person's other side, and the
    robot drove a loop round them (2 of 5 demo runs left the comfort band for 2.3 s).
    Here the person stands at the origin and the robot 1 m to their left, both facing
    pi: nothing should move."""
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry

    from accompany_ros.nodes.common import RELIABLE_QOS

    cmds: list[tuple[float, float]] = []
    with _controller_with_probe("start_probe") as (node, ex, out):
        person_pub = node.create_publisher(PoseStamped, "/human/pose", 10)
        odom_pub = node.create_publisher(Odometry, "/odom", RELIABLE_QOS)
        node.create_subscription(TwistStamped, "/cmd_vel", lambda m: cmds.append((m.twist.linear.x, m.twist.angular.z)),
                                 RELIABLE_QOS)  # the shipped default: TwistStamped
        end = time.monotonic() + 15.0
        while (person_pub.get_subscription_count() == 0 or odom_pub.get_subscription_count() == 0) and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert person_pub.get_subscription_count() and odom_pub.get_subscription_count()

        def publish(odom: bool) -> None:
            stamp = node.get_clock().now().to_msg()
            p = PoseStamped()
            p.header.stamp, p.header.frame_id = stamp, "odom"
            person_pub.publish(p)  # standing at the origin
            if odom:
                o = Odometry()
                o.header.stamp, o.header.frame_id = stamp, "odom"
                o.pose.pose.position.y = -1.0  # 1 m to the left of a person facing pi
                o.pose.pose.orientation.z, o.pose.pose.orientation.w = 1.0, 0.0  # facing pi
                odom_pub.publish(o)

        for k in range(250):  # 1 s of person poses alone, then 1.5 s with odometry, 100 Hz
            publish(odom=k >= 100)
            ex.spin_once(timeout_sec=0.0)
            time.sleep(0.01)
    assert len(cmds) > 50, (len(cmds), out[0])
    c = np.array(cmds)
    assert np.abs(c[:, 0]).max() < 0.2 and np.abs(c[:, 1]).max() < 0.3, (np.abs(c).max(axis=0), out[0])


def test_a_peer_cannot_change_the_geometry_but_may_turn_avoidance_off() -> None:
    """robot_radius, obstacle_radius and intimate_radius are read-only; avoidance and
    formation stay writable (the limiter's clearance does not depend on them, see the next
    test and test_peer_changes.py)."""
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter

    with _controller_with_probe("geometry_probe") as (node, ex, out):
        call, setp, getp = _parameter_services(node, ex)
        for name, value in [("robot_radius", 0.0), ("obstacle_radius", 0.0), ("intimate_radius", 0.1),
                            ("person_timeout", 60.0), ("rate_hz", 2.0), ("estimator.max_speed", 20.0)]:
            req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
            res = call(setp, req).results[0]  # type: ignore[attr-defined]
            assert not res.successful and "read-only" in res.reason, (name, res)
        got = call(getp, GetParameters.Request(names=["robot_radius", "obstacle_radius", "intimate_radius"]))
        assert [v.double_value for v in got.values] == [0.3, 0.3, 0.45]  # type: ignore[attr-defined]
        ok = SetParameters.Request(parameters=[Parameter("avoidance", value="none").to_parameter_msg(),
                                               Parameter("formation.enabled", value=False).to_parameter_msg()])
        assert all(r.successful for r in call(setp, ok).results)  # type: ignore[attr-defined]
        as_int = SetParameters.Request(parameters=[Parameter("rho_d", value=1).to_parameter_msg()])
        assert call(setp, as_int).results[0].successful  # type: ignore[attr-defined]
        got = call(getp, GetParameters.Request(names=["rho_d"]))
        assert got.values[0].type == 3 and got.values[0].double_value == 1.0  # type: ignore[attr-defined]
        too_big = SetParameters.Request(parameters=[Parameter("rho_d", value=99).to_parameter_msg()])
        assert not call(setp, too_big).results[0].successful  # type: ignore[attr-defined]
    assert "parameters applied" in out[0], out[0]


def test_a_peer_turning_avoidance_and_formation_off_leaves_the_post_clear(tmp_path: Path) -> None:
    """Through the node graph: a peer sets avoidance none and formation.enabled false on
    the running controller, then only the safety limiter is between the robot and a post
    on its path; the robot stops short of it, at least 0.05 m edge to edge. The sim waits
    for a third listener on /clock and odometry, which the peer adds only once its change
    is applied, so the change precedes the first step."""
    import threading

    import rclpy
    from nav_msgs.msg import Odometry
    from rcl_interfaces.srv import SetParameters
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from accompany_ros.bench.graph import graph_env

    sc = yaml.safe_load((SCENARIOS / "straight_left.yaml").read_text())
    post = [9.0, 1.0, 0.3]
    sc.update(duration=14.0, obstacles=[post])
    f = tmp_path / "post.yaml"
    f.write_text(yaml.safe_dump(sc))
    domain = pick_domain()
    env = graph_env(domain)
    for k in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        os.environ.setdefault(k, env[k])
    stop = threading.Event()
    applied: list[bool] = []

    def peer() -> None:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node("peer", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        try:
            setp = node.create_client(SetParameters, "/controller/set_parameters")
            if not setp.wait_for_service(timeout_sec=30.0):
                return
            req = SetParameters.Request(parameters=[Parameter("avoidance", value="none").to_parameter_msg(),
                                                    Parameter("formation.enabled", value=False).to_parameter_msg()])
            # a request lost while the controller's services come up (a first call that
            # never answers) is sent again: what is asserted is that the change is taken
            applied.append(all(r.successful for r in service_calls.call(setp, req, ex).results))
            node.create_subscription(Clock, "/clock", lambda m: None, 10)  # now the sim may start
            node.create_subscription(Odometry, "odom", lambda m: None, 10)
            while not stop.is_set():
                ex.spin_once(timeout_sec=0.1)
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)

    th = threading.Thread(target=peer)
    th.start()
    try:
        r = run_graph(str(f), tmp_path / "run", source="vicon", domain_id=domain, sim={"wait_subscribers": 3})
    finally:
        stop.set()
        th.join(timeout=30)
    assert applied == [True]
    assert r.returncodes["sim"] == 0 and "Traceback" not in "".join(r.logs.values())
    log = r.logs["controller"]  # the service sets them one by one
    assert "parameters applied: avoidance" in log and "parameters applied: formation.enabled" in log, log
    data = read_bag(r.bag, CFG).log
    clear = clearance(data.robot[:, :2], np.array([post]), CFG.robot_radius)
    assert clear.min() >= 0.05, clear.min()
    assert data.robot[:, 0].max() > 7.0  # it did walk up to the post
    print(f"avoidance none, formation off by a peer: closest {clear.min():.3f} m edge to edge from the post")
