"""Bad input: one clear line each, a non-zero exit, never a traceback; what can be evaluated is."""

from __future__ import annotations

import argparse
import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg

from accompany_ros.evaluate import EvalOptions, evaluate_bag
from accompany_ros.evaluate.commands import add_eval_arguments, run_eval
from accompany_ros.evaluate.synth import Topic, long_run, our_topics, typestore, write_bag

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bags"
NAV2 = SHARED / "nav2_cm_moving_obstacle"
ROS1 = SHARED / "ros1_leg_tracker"


def _arrays(duration: float = 20.0) -> tuple[Any, ...]:
    tc, robot, person, cmd, tp, tr = long_run(duration)
    return tc, robot, person, cmd, tp, tr


def _topics(**kw: Any) -> list[Topic]:
    tc, robot, person, cmd, tp, tr = _arrays()
    return our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr, **kw)


def _eval(*argv: str) -> tuple[int, str, str, Any]:
    p = argparse.ArgumentParser()
    add_eval_arguments(p)
    return 0, "", "", p.parse_args(list(argv))


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    _, _, _, args = _eval(*argv)
    rc = run_eval(args)
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def test_good_bag_exits_zero(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / "ok", _topics())
    rc, out, err = cli(capsys, str(bag))
    assert rc == 0, err
    assert "E_rho" in out and "header" in out


def test_missing_topic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / "b", _topics())
    rc, _, err = cli(capsys, str(bag), "--person-topic", "/people")
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "no person pose" in lines[0] and "/people not in the bag" in lines[0]


def test_missing_command_topic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / "b", _topics())
    rc, _, err = cli(capsys, str(bag), "--cmd-topic", "/cmd_vel_nav")
    assert rc == 1 and "no command stream" in err and "--cmd-topic" in err


def test_unknown_message_type(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ts = typestore()
    ts.register(get_types_from_msg("float64 x\nfloat64 y\nstring name", "my_msgs/msg/Person"))
    topics = [tp for tp in _topics() if tp.name != "/human/pose"]
    person = ts.types["my_msgs/msg/Person"](1.0, 2.0, "anna")
    raw = bytes(ts.serialize_cdr(person, "my_msgs/msg/Person"))
    topics.append(Topic("/human/pose", "my_msgs/msg/Person", topics[0].log_ns[:10], [raw] * 10))
    bag = write_bag(tmp_path / "b", topics, ts=ts)
    rc, _, err = cli(capsys, str(bag))
    assert rc == 1
    assert "my_msgs/msg/Person" in err and "person input cannot use" in err


def test_empty_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ts = typestore()
    with Writer(tmp_path / "empty", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection("/human/pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
    rc, _, err = cli(capsys, str(tmp_path / "empty"))
    assert rc == 1 and "empty" in err


def test_no_person_data(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    topics = _topics()
    topics[0] = Topic(topics[0].name, topics[0].msgtype, topics[0].log_ns[:0], [])
    rc, _, err = cli(capsys, str(write_bag(tmp_path / "b", topics)))
    assert rc == 1 and "no person data" in err and "/human/pose has no messages" in err


def test_time_going_backwards_still_evaluates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tc, robot, person, cmd, tp, tr = _arrays()
    good = our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr)
    tp = tp.copy()
    tp[1200:1250] -= 5.0  # a 0.5 s stretch stamped 5 s too early (a clock jump), logged in order
    bad = our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr)
    good[0].raws = bad[0].raws
    bag = write_bag(tmp_path / "b", good)
    res = evaluate_bag(bag, EvalOptions())
    assert res.metrics is not None
    assert len(res.problems) == 1 and "time goes backwards" in res.problems[0] and "dropped 50" in res.problems[0]
    rc, out, err = cli(capsys, str(bag))
    assert rc == 1 and "E_rho" in out and "time goes backwards" in err


def test_nan_poses_still_evaluate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tc, robot, person, cmd, tp, tr = _arrays()
    person = person.copy()
    person[100:130, 0] = np.nan
    robot = robot.copy()
    robot[7, 2] = np.inf
    bag = write_bag(tmp_path / "b", our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr))
    res = evaluate_bag(bag, EvalOptions())
    assert res.metrics is not None and np.isfinite(res.metrics["e_rms"]["rho"])
    assert any("person /human/pose: 30 of" in p and "NaN" in p for p in res.problems)
    assert any("robot /odom: 1 of" in p for p in res.problems)
    rc, _, err = cli(capsys, str(bag))
    assert rc == 1 and len(err.strip().splitlines()) == 2


@pytest.mark.parametrize("bare", [False, True])
def test_truncated_mcap_evaluates_the_readable_part(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                    bare: bool) -> None:
    tc, robot, person, cmd, tp, tr = long_run(120.0)
    bag = write_bag(tmp_path / "b", our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr))
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    target = tmp_path / "cut.mcap" if bare else mcap
    target.write_bytes(data[: int(len(data) * 0.6)])
    res = evaluate_bag(target if bare else bag, EvalOptions())
    assert res.metrics is not None
    assert 30.0 < res.metrics["duration_s"] < 90.0  # the first part of the 120 s run
    assert len(res.problems) == 1 and "truncated" in res.problems[0] and "MB" in res.problems[0]
    assert "%" in res.problems[0] and "evaluated the" in res.problems[0]
    rc, out, err = cli(capsys, str(target if bare else bag))
    assert rc == 1 and "truncated" in err and "E_rho" in out


def test_corrupt_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file" * 100)
    zero = tmp_path / "zero.mcap"
    zero.write_bytes(b"")
    db = tmp_path / "junk.db3"
    db.write_bytes(b"not sqlite" * 100)
    for path, words in ((junk, "cannot open"), (zero, "empty"), (db, "cannot open")):
        rc, _, err = cli(capsys, str(path))
        assert rc == 1 and words in err, err
        assert len(err.strip().splitlines()) == 1


def test_corrupt_chunk_in_the_middle(tmp_path: Path) -> None:
    tc, robot, person, cmd, tp, tr = long_run(120.0)
    bag = write_bag(tmp_path / "b", our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr))
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    # break the framing of one message record halfway through: its length field becomes
    # 2^64 - 1 (rosbags writes chunks without CRC, so noise over payloads would go unnoticed)
    odom_len = 22 + len(our_topics(tc[:2], robot[:2], person[:2], cmd[:2])[1].raws[0])
    at = data.find(b"\x05" + struct.pack("<Q", odom_len), len(data) // 2)
    assert at > 0
    data[at + 1: at + 9] = b"\xff" * 8
    mcap.write_bytes(bytes(data))
    res = evaluate_bag(bag, EvalOptions())
    assert res.problems and "reading stopped after" in res.problems[0], res.problems
    assert res.metrics is not None  # the messages before the damage


def test_robot_frame_person_with_unknown_frame(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / "b", _topics(person_frame="amfitrack_base"))
    rc, _, err = cli(capsys, str(bag))
    assert rc == 1 and "--person-frame" in err
    rc, _, err = cli(capsys, str(bag), "--person-frame", "robot")
    assert rc == 0, err


def test_bad_arguments_exit_two(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = cli(capsys, str(tmp_path / "nothing"))
    assert rc == 2 and "no such file" in err
    (tmp_path / "notes.txt").write_text("x")
    rc, _, err = cli(capsys, str(tmp_path / "notes.txt"))
    assert rc == 2 and "not a bag" in err
    rc, _, err = cli(capsys, str(tmp_path), "--rho-d", "-1")
    assert rc == 2


@pytest.mark.skipif(not NAV2.is_dir(), reason="shared Nav2 bag not available")
def test_nav2_bag(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = cli(capsys, str(NAV2))
    assert rc == 1 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert "no person pose or robot pose" in err and "--commands-only" in err
    rc, out, err = cli(capsys, str(NAV2), "--cmd-topic", "/cmd_vel_smoothed", "--commands-only", "--json")
    assert rc == 0, err
    bag = json.loads(out)["bags"][0]
    assert bag["v_rms"] == {"v": 0.0, "w": 0.0}  # the recording commands a constant 0.2 m/s
    assert bag["rate_hz"] == pytest.approx(20.0, abs=0.1) and bag["storage"] == "mcap (zstd file)"


@pytest.mark.skipif(not ROS1.is_dir(), reason="shared ROS 1 bag not available")
def test_ros1_bag(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = cli(capsys, str(ROS1))
    assert rc == 1 and "ROS 1 bag" in err and "/scan [sensor_msgs/msg/LaserScan]" in err
