"""Plots, HTML report, CSV/JSON outputs, bag repair and the bench, on small bags in tmp_path."""

from __future__ import annotations

import argparse
import base64
import csv
import io
import json
import math
import re
from pathlib import Path

import matplotlib.image as mpimg
import pytest

from accompany_ros.evaluate import EvalOptions, evaluate_bag
from accompany_ros.evaluate.commands import add_bag_arguments, add_eval_arguments, run_eval
from accompany_ros.evaluate.speed import run as bench_run
from accompany_ros.evaluate.synth import long_run, our_topics, write_bag


def _bag(path: Path, duration: float = 30.0, obstacles: bool = False) -> Path:
    import numpy as np

    tc, robot, person, cmd, tp, tr = long_run(duration)
    obs = np.array([[9.0, 3.0, 0.3]]) if obstacles else None
    return write_bag(path, our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr, obstacles=obs))


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    p = argparse.ArgumentParser()
    add_eval_arguments(p)
    rc = run_eval(p.parse_args(list(argv)))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.slow
def test_plots_and_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bags = tmp_path / "trials"
    bags.mkdir()
    _bag(bags / "a", obstacles=True)
    _bag(bags / "b", 25.0)
    report = tmp_path / "report.html"
    rc, out, err = _run(capsys, str(bags), "--plots", str(tmp_path / "png"), "--report", str(report),
                        "--csv", str(tmp_path / "m.csv"))
    assert rc == 0, err
    assert "mean" in out and "std" in out and "P_fail" in out
    pngs = sorted((tmp_path / "png").glob("*.png"))
    assert {p.name for p in pngs} == {f"{i}_{n}_{k}.png" for i, n in (("01", "a"), ("02", "b"))
                                      for k in ("top", "zeta", "cmd")}
    for p in pngs:
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300
    page = report.read_text()
    assert page.startswith("<!DOCTYPE html>") and "http" not in page  # nothing fetched from the network
    uris = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    assert len(uris) == 6
    for u in uris:
        assert mpimg.imread(io.BytesIO(base64.b64decode(u)), format="png").ndim == 3
    assert "01_a_top" in page and "E_rho" in page and "P_fail" in page
    rows = list(csv.DictReader((tmp_path / "m.csv").open()))
    assert [Path(r["path"]).name for r in rows] == ["a", "b"]
    assert rows[0]["trial_failed"] in ("0", "1") and float(rows[0]["e_rms.rho"]) >= 0.0


def test_json_shape(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _bag(tmp_path / "a", obstacles=True)
    rc, out, _ = _run(capsys, str(bag), "--json")
    assert rc == 0
    doc = json.loads(out)
    b = doc["bags"][0]
    for key in ("path", "duration_s", "rate_hz", "time_source", "e_rms", "v_rms", "t_uc", "collisions",
                "proxemics", "time_still", "jerk_rms", "verdict"):
        assert key in b, key
    assert b["time_source"] == "header" and b["time_sources"]["cmd"] == "log"
    assert set(b["e_rms"]) == {"rho", "alpha", "beta"}
    assert doc["aggregate"]["p_fail"] in (0.0, 1.0) and len(doc["aggregate"]["trials"]) == 1


def test_commands_only_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _bag(tmp_path / "a")
    rc, out, err = _run(capsys, str(bag), "--commands-only", "--plots", str(tmp_path / "png"))
    assert rc == 0, err
    assert "V_v" in out and [p.name for p in (tmp_path / "png").glob("*.png")] == ["a_cmd.png"]


def test_repair_killed_recording(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "rec", 60.0)
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.7)])  # no summary, no footer
    (bag / "metadata.yaml").unlink()  # killed before it was written
    p = argparse.ArgumentParser()
    add_bag_arguments(p.add_subparsers())
    args = p.parse_args(["repair", str(bag)])
    assert args.func(args) == 0
    assert (tmp_path / "rec.broken").is_dir() and (bag / "metadata.yaml").is_file()
    res = evaluate_bag(bag, EvalOptions())
    assert res.ok, res.problems
    assert res.storage == "mcap" and 20.0 < (res.metrics or {})["duration_s"] < 60.0


@pytest.mark.slow
def test_bench_small() -> None:
    r = bench_run(20.0)
    assert r.messages == 4000
    assert set(r.measures) == {"raw", "deserialize", "eval"}
    assert all(m.messages == 4000 and m.peak_rss_mb > 0 for m in r.measures.values())
    assert r.ratio > 0


def test_the_table_has_a_legend_a_ros1_folder_is_named_and_the_person_source_said(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import dataclasses as dc

    from accompany_ros import cli
    from accompany_ros.evaluate import synth
    from accompany_ros.evaluate.output import COLUMNS, LEGEND

    tc, robot, person, cmd, tp, tr = synth.long_run(6.0)
    topics = synth.our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr)
    truth = dc.replace(topics[0], name="/human/pose_truth")
    runs = tmp_path / "runs"
    runs.mkdir()
    synth.write_bag(runs / "demo_bag", [*topics, truth])
    (runs / "ros1").mkdir()
    (runs / "ros1" / "old.bag").write_bytes(b"#ROSBAG V2.0\n")
    assert cli.main(["eval", str(runs)]) == 0
    out, err = capsys.readouterr()
    assert "skipped" in err and "ros1: a folder of ROS 1 .bag files" in err and len(err.strip().splitlines()) == 1
    assert "legend: " in out and "jerk: RMS jerk of the linear command (m/s^3)" in out
    assert all(h in LEGEND for h, _, _ in COLUMNS)
    assert "person pose from /human/pose; the bag also has /human/pose_truth" in out
    assert "min clr" in out and " none" in out  # no obstacles: no minimum, not 'inf'


def test_the_demo_table_gives_units_and_none_for_a_minimum_over_nothing() -> None:
    from accompany_ros.bench.demo import UNITS, format_table

    text = format_table({"t_uc": 0.0, "jerk_rms": 171.5, "min_bystander_distance": math.inf, "bag": "b"})
    lines = dict(line.split(None, 1) for line in text.splitlines())
    assert lines["t_uc"] == f"0  ({UNITS['t_uc']})" and "m/s^3" in lines["jerk_rms"]
    assert lines["min_bystander_distance"].startswith("none ") and "inf" not in text
    assert lines["bag"] == "b"
