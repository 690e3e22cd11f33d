"""Batch isolation: each bag is evaluated on its own; a broken one is one line and a
non-zero exit, the others are still reported; payloads that do not fit their declared type
are detected; a zero-filled tail ends the read at once."""

from __future__ import annotations

import argparse
import json
import os
import struct
from pathlib import Path

import pytest

from accompany_ros.evaluate import EvalOptions, evaluate_bag
from accompany_ros.evaluate import source as source_mod
from accompany_ros.evaluate.commands import add_eval_arguments, run_eval
from accompany_ros.evaluate.speed import killed_copy
from accompany_ros.evaluate.synth import (
    T0_NS,
    Templates,
    Topic,
    long_run,
    our_topics,
    pose_messages,
    typestore,
    write_bag,
)


def _topics(duration: float = 8.0) -> list[Topic]:
    tc, robot, person, cmd, tp, tr = long_run(duration)
    return our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr)


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    p = argparse.ArgumentParser()
    add_eval_arguments(p)
    rc = run_eval(p.parse_args(list(argv)))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def test_a_batch_with_two_broken_bags_reports_the_eight_good_ones(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    for i in range(8):
        write_bag(fleet / f"good{i}", _topics())
    garbage = _topics()
    odom = garbage[1]
    odom.raws[len(odom.raws) // 2] = b"\x07\x08not cdr at all" * 4  # an encapsulation rosbags refuses
    write_bag(fleet / "garbage", garbage)
    dangling = write_bag(fleet / "dangling", _topics())
    mcap = next(dangling.glob("*.mcap"))
    mcap.unlink()
    os.symlink(tmp_path / "moved_away.mcap", mcap)  # metadata.yaml still names it
    rc, out, err = _cli(capsys, str(fleet), "--json")
    assert rc == 1
    doc = json.loads(out)
    bags = {Path(b["path"]).name: b for b in doc["bags"]}
    assert len(bags) == 10 and doc["aggregate"]["n_bags"] == 10
    good = [n for n, b in bags.items() if b["evaluated"] and not b["problems"]]
    assert sorted(good) == [f"good{i}" for i in range(8)]
    lines = err.strip().splitlines()
    assert len(lines) == 2, lines
    named = sorted(Path(ln.split(": ")[1]).name for ln in lines)
    assert named == ["dangling", "garbage"]
    assert any("dangling" in ln and "No such file" in ln for ln in lines)
    assert any("garbage" in ln and "1 of" in ln and "nav_msgs/msg/Odometry" in ln for ln in lines)
    # the one bad message was dropped, the rest of that bag still evaluated
    assert bags["garbage"]["evaluated"] and not bags["dangling"]["evaluated"]


def test_odometry_label_on_posestamped_bytes_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tc, robot, person, cmd, tp, tr = long_run(20.0)
    topics = our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr)
    stamps = T0_NS + (tr * 1e9).round().astype("int64")
    fake = pose_messages(Templates(typestore()).pose_stamped("odom"), stamps, robot)
    topics[1] = Topic("/odom", "nav_msgs/msg/Odometry", topics[1].log_ns, fake)
    bag = write_bag(tmp_path / "mislabelled", topics)
    res = evaluate_bag(bag, EvalOptions())
    assert res.metrics is None
    assert len(res.problems) == 1 and "do not decode as nav_msgs/msg/Odometry" in res.problems[0]
    rc, _, err = _cli(capsys, str(bag))
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "mislabelled" in err


def test_an_impossible_quaternion_is_a_bad_message(tmp_path: Path) -> None:
    topics = _topics()
    person = topics[0]
    raw = bytearray(person.raws[3])
    struct.pack_into("<d", raw, len(raw) - 8, 7.0)  # w = 7: not an orientation
    person.raws[3] = bytes(raw)
    res = evaluate_bag(write_bag(tmp_path / "b", topics), EvalOptions())
    assert res.metrics is not None
    assert any("person /human/pose: 1 of" in p for p in res.problems), res.problems


def test_a_zero_filled_tail_ends_the_read_at_the_first_bad_record(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    complete = write_bag(tmp_path / "complete", _topics(30.0))
    whole = evaluate_bag(complete, EvalOptions())
    # SIGKILLed: no metadata.yaml, no summary, then 200 MB of zeros (sparse, not written)
    bag, records = killed_copy(complete, tmp_path / "killed", 200.0)
    assert not (bag / "metadata.yaml").exists()

    calls = {"n": 0}
    original = source_mod._StrictStreamReader._read_record

    def counting(self: source_mod._StrictStreamReader, opcode: int, length: int) -> object:
        calls["n"] += 1
        return original(self, opcode, length)

    monkeypatch.setattr(source_mod._StrictStreamReader, "_read_record", counting)
    res = evaluate_bag(bag, EvalOptions())
    assert res.metrics is not None and res.messages == whole.messages  # everything before the tail
    assert len(res.problems) == 1 and "zero-filled tail" in res.problems[0]
    # bounded: the top-level records of the readable part, once for the counting pass and
    # once for the reading pass, plus one refused record each; never one per 9 bytes of
    # zeros (23 million)
    assert calls["n"] <= 2 * (records + 1)


def test_parallel_jobs_give_the_serial_result(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    for i in range(3):
        write_bag(fleet / f"run{i}", _topics(10.0 + 5.0 * i))
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"not a bag" * 10)
    rc1, serial, err1 = _cli(capsys, str(fleet), str(broken), "--json")
    rc2, pooled, err2 = _cli(capsys, str(fleet), str(broken), "--json", "--jobs", "2")
    assert rc1 == rc2 == 1 and err1 == err2 and "broken.mcap" in err1
    assert json.loads(serial) == json.loads(pooled)  # same bags, same order, same aggregate
    rc, _, err = _cli(capsys, str(fleet), "--jobs", "0")
    assert rc == 2 and "--jobs" in err
    rc, _, err = _cli(capsys, str(fleet), "--scheduler", "udp://nowhere")
    assert rc == 2 and "not a Dask scheduler address" in err
