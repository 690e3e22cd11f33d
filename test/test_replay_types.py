"""``replay`` and ``record`` resolve message types only among installed ROS interfaces;
replay skips what is not installed, plays the rest with the bag's offered QoS."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from accompany_ros.bench.graph import bin_dir, graph_env, pick_domain
from accompany_ros.nodes import interfaces
from accompany_ros.nodes.replay_node import offered_qos, split_ros_args

NAV2 = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bags" / "nav2_cm_moving_obstacle"


def test_interface_types_come_from_the_ament_index() -> None:
    assert interfaces.is_installed("geometry_msgs/msg/Twist")
    assert interfaces.is_installed("std_srvs/srv/SetBool")
    assert interfaces.is_installed("geometry_msgs/Twist")  # ROS 1 style short form
    assert not interfaces.is_installed("geometry_msgs/msg/NoSuchType")
    assert not interfaces.is_installed("this/msg/Foo")  # an importable module, not an interface package
    assert not interfaces.is_installed("os/msg/Path")
    for bad in ("../evil/msg/X", "geometry_msgs/msg/twist", "a/b/c/d", "", "geometry_msgs.msg/Twist"):
        with pytest.raises(interfaces.InterfaceError):
            interfaces.parse(bad)
    assert interfaces.message_class("geometry_msgs/msg/Twist").__name__ == "Twist"


def _qos(rel: QosReliability, dur: QosDurability, depth: int = 0) -> Qos:
    inf = QosTime(9223372036, 854775807)
    return Qos(QosHistory.UNKNOWN, depth, rel, dur, inf, inf, QosLiveliness.AUTOMATIC, inf, False)


def _conn(*profiles: Qos) -> Connection:
    return Connection(1, "/t", "geometry_msgs/msg/Twist", None, "", 0,  # type: ignore[arg-type]
                      ConnectionExtRosbag2("cdr", list(profiles)), None)


def test_replay_qos_is_the_offered_one() -> None:
    from rclpy.qos import QoSDurabilityPolicy, QoSReliabilityPolicy

    q = offered_qos(_conn(_qos(QosReliability.BEST_EFFORT, QosDurability.TRANSIENT_LOCAL, 5)))
    assert q.reliability == QoSReliabilityPolicy.BEST_EFFORT
    assert q.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL and q.depth == 5
    q = offered_qos(_conn(_qos(QosReliability.RELIABLE, QosDurability.VOLATILE)))
    assert q.reliability == QoSReliabilityPolicy.RELIABLE and q.depth > 0
    # publishers that disagreed, or no recorded profile: the reliable default
    mixed = offered_qos(_conn(_qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE),
                              _qos(QosReliability.RELIABLE, QosDurability.VOLATILE)))
    assert mixed.reliability == QoSReliabilityPolicy.RELIABLE
    assert offered_qos(_conn()).reliability == QoSReliabilityPolicy.RELIABLE


def test_replay_own_arguments_never_reach_rcl() -> None:
    own, ros = split_ros_args(["replay", "bag", "--remap", "/a:=/b", "--ros-args", "-p", "x:=1", "--", "--rate", "2"])
    assert own == ["bag", "--remap", "/a:=/b", "--rate", "2"]
    assert ros == ["replay", "--ros-args", "-p", "x:=1"]


def _sentinel_package(root: Path, marker: Path) -> None:
    """An importable package ``evilpkg`` with a ``msg`` module that writes ``marker`` when imported."""
    pkg = root / "evilpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(f"open({str(marker)!r}, 'w').write('imported')\n")
    (pkg / "msg.py").write_text(f"open({str(marker)!r}, 'w').write('imported')\nclass Foo: pass\n")


def _evil_bag(path: Path) -> None:
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg("float64 x", "evilpkg/msg/Foo"))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/evil", "evilpkg/msg/Foo", typestore=ts)
        for i in range(5):
            w.write(conn, int(1e9 + i * 1e7), bytes(ts.serialize_cdr(ts.types["evilpkg/msg/Foo"](float(i)),
                                                                        "evilpkg/msg/Foo")))


@pytest.mark.graph
def test_replay_refuses_a_non_interface_type_without_importing_it(tmp_path: Path) -> None:
    marker = tmp_path / "imported.txt"
    (tmp_path / "site").mkdir()
    _sentinel_package(tmp_path / "site", marker)
    bag = tmp_path / "bag"
    _evil_bag(bag)
    env = graph_env(pick_domain())
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path / "site"), env.get("PYTHONPATH", "")])
    # the sentinel is importable in this environment: the refusal is by policy, not by chance
    probe = subprocess.run([str(bin_dir() / "python"), "-c", "import evilpkg.msg"], env=env,
                           capture_output=True, timeout=60)
    assert probe.returncode == 0 and marker.exists()
    marker.unlink()
    p = subprocess.run([str(bin_dir() / "replay"), str(bag)], env=env, capture_output=True, timeout=60)
    err = p.stderr.decode(errors="replace").strip()
    assert p.returncode == 2, err
    assert len(err.splitlines()) == 1 and "evilpkg/msg/Foo" in err and "not installed" in err, err
    assert "Traceback" not in err
    assert not marker.exists(), "replay imported a module named by the bag"


@pytest.mark.graph
@pytest.mark.skipif(not NAV2.is_dir(), reason="shared Nav2 bag not present")
def test_replay_skips_uninstalled_topics_and_plays_the_rest() -> None:
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    env = graph_env(pick_domain())
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    got = {"cmd": 0, "clock": 0}
    try:
        node = rclpy.create_node("replay_nav2_probe", context=ctx)
        node.create_subscription(Twist, "/probe/cmd", lambda m: got.__setitem__("cmd", got["cmd"] + 1), 10)
        node.create_subscription(Clock, "/clock", lambda m: got.__setitem__("clock", got["clock"] + 1), 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        proc = subprocess.Popen([str(bin_dir() / "replay"), str(NAV2), "--rate", "4", "--wait", "20",
                                 "--remap", "/cmd_vel_smoothed:=/probe/cmd"],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        end = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.05)
        out, err_b = proc.communicate(timeout=10)
    finally:
        rclpy.try_shutdown(context=ctx)
    err = err_b.decode(errors="replace")
    assert proc.returncode == 0, err
    skipped = [ln for ln in err.splitlines() if "skipped" in ln]
    assert len(skipped) == 1 and "/local_costmap/costmap" in skipped[0] and "nav2_msgs/msg/Costmap" in skipped[0]
    assert "deprecated" not in err  # rcl never saw replay's own --remap
    # the bag holds 231 of each; reliable publishers after matching deliver them
    assert got["cmd"] >= 200 and got["clock"] >= 200, got
