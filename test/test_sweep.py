"""``accompany sweep``: spec validation, the grid and the random sample, resumable results,
Table 4 placements, the Pareto front."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from accompany_ros import cli
from accompany_ros.bench import sweep as sw
from accompany_ros.bench.tables import _trial, random_placements
from accompany_ros.core.config import default_config
from accompany_ros.core.errors import AccompanyError

SMALL = {"scenarios": ["straight_left"], "params": {"admittance.k_xy": [0.5, 1.0]}, "seeds": [0, 1],
         "sensor": "vicon", "duration": 2.0}


def _spec_file(tmp_path: Path, doc: Any) -> Path:
    p = tmp_path / "spec.yaml"
    p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
    return p


@pytest.mark.parametrize(("doc", "words"), [
    ({**SMALL, "param": {}}, "unknown key(s) param"),
    ({**SMALL, "params": {"admittance.kxy": [1.0]}}, "unknown parameter(s): admittance.kxy"),
    ({**SMALL, "params": {"rho_d": [0.1]}}, "rho_d: 0.1 m is outside"),
    ({**SMALL, "params": {"method": ["teleport"]}}, "'teleport' is not one of"),
    ({**SMALL, "scenarios": ["no_such_walk"]}, "no_such_walk"),
    ({**SMALL, "scenarios": ["table4:x"]}, "table4:K"),
    ({**SMALL, "seeds": [-1]}, "seeds"),
    ({**SMALL, "params": {"admittance.k_xy": {"uniform": [0.5, 2.0]}}}, "needs 'samples: N'"),
    ({**SMALL, "sensor": "radar"}, "sensor"),
    ({**SMALL, "duration": 0}, "duration"),
    ("scenarios: [figure8\n", "not YAML"),
    ("- just a list\n", "expected a mapping"),
])
def test_a_bad_spec_is_one_line_and_exit_two(tmp_path: Path, capsys: pytest.CaptureFixture[str], doc: Any,
                                            words: str) -> None:
    rc = cli.main(["sweep", str(_spec_file(tmp_path, doc))])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and words in err, err
    assert "Traceback" not in err


def test_missing_spec_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert cli.main(["sweep", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_grid_is_the_product_and_points_are_stable() -> None:
    spec = sw.parse_spec({"scenarios": ["straight_left", "straight_right"],
                          "params": {"admittance.k_xy": [0.5, 1.0], "inner.kpv": [4.0, 5.0, 6.0], "rho_d": 1.2},
                          "seeds": [0, 1, 2]})
    assert len(spec.param_sets) == 6 and all(ps["rho_d"] == 1.2 for ps in spec.param_sets)
    pts = sw.points(spec)
    assert len(pts) == 6 * 2 * 3
    assert len({p["id"] for p in pts}) == len(pts)
    assert [p["id"] for p in sw.points(spec)] == [p["id"] for p in pts]  # the same spec, the same ids
    assert spec.sensor == {"source": "vicon"}  # the default pose source, as the sim and demo


def test_random_sample_is_seeded_and_inside_the_ranges() -> None:
    doc = {"scenarios": ["straight_left"], "samples": 7, "sample_seed": 3,
           "params": {"admittance.k_xy": {"uniform": [0.5, 2.0]}, "admittance.gamma": {"loguniform": [1.0, 10.0]},
                      "method": ["admittance", "pid"]}}
    a, b = sw.parse_spec(doc), sw.parse_spec(doc)
    assert a.param_sets == b.param_sets and len(a.param_sets) == 7
    assert all(0.5 <= ps["admittance.k_xy"] <= 2.0 and 1.0 <= ps["admittance.gamma"] <= 10.0 for ps in a.param_sets)
    other = sw.parse_spec({**doc, "sample_seed": 4})
    assert other.param_sets != a.param_sets


def test_table4_points_use_table4s_placements() -> None:
    sc = sw.scenario("table4:3")
    x, y = random_placements(default_config(), 4, sw.TABLE4_SEED)[3]
    assert sc.obstacles.shape == (1, 3) and np.allclose(sc.obstacles[0, :2], (x, y))
    row = sw.run_point({"id": "t", "params": {}, "scenario": "table4:3", "seed": 0, "sensor": None, "duration": None})
    verdict = _trial((default_config(), (x, y), True))  # Table 4's own trial of that placement
    assert row["failed"] == verdict.failed and row["returned"] == verdict.returned
    assert row["min_obstacle_clearance"] == pytest.approx(verdict.min_clearance, abs=1e-12)


def test_interrupted_sweep_resumes_with_only_the_missing_points(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pts = sw.points(sw.parse_spec(SMALL))
    full = sw.sweep(pts)  # no --out: the reference
    out = tmp_path / "out"
    real = sw.run_point
    calls = {"n": 0}

    def interrupted(p: dict[str, Any]) -> dict[str, Any]:
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # Ctrl-C while the third point runs
        return real(p)

    monkeypatch.setattr(sw, "run_point", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sw.sweep(pts, out)
    assert len(sw.read_rows(out)) == 2  # the finished points reached the disk

    ran: list[str] = []

    def counting(p: dict[str, Any]) -> dict[str, Any]:
        ran.append(p["id"])
        return real(p)

    monkeypatch.setattr(sw, "run_point", counting)
    res = sw.sweep(pts, out)
    assert res.reused == 2 and res.ran == len(pts) - 2
    assert sorted(ran) == sorted(p["id"] for p in pts[2:])  # only the missing ones ran
    assert res.rows == full.rows  # and the result is the uninterrupted one
    again = sw.sweep(pts, out)
    assert again.ran == 0 and again.rows == full.rows


def test_sweep_command_writes_parquet_and_the_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    out = tmp_path / "out"
    rc = cli.main(["sweep", str(_spec_file(tmp_path, SMALL)), "--json", "--out", str(out), "--workers", "1"])
    stdout, err = capsys.readouterr()
    assert rc == 0, err
    doc = json.loads(stdout)
    assert set(doc) == {"points", "rows"} and doc["points"] == 4 == len(doc["rows"])
    row = doc["rows"][0]
    for key in ("params", "scenario", "seed", "t_uc", "collisions"):
        assert key in row
    assert set(row["e_rms"]) == {"rho", "alpha", "beta"} and set(row["v_rms"]) == {"v", "w"}
    assert (out / sw.PLOT_NAME).stat().st_size > 1000
    assert len(sw.read_rows(out)) == 4


def test_pareto_front() -> None:
    xy = [(0.0, 3.0), (1.0, 1.0), (2.0, 2.0), (3.0, 0.5), (1.0, 1.5)]
    assert sw.pareto(xy) == [0, 1, 3]


@pytest.mark.graph  # starts the command and its process pool
def test_ctrl_c_keeps_the_finished_points_and_the_rerun_does_the_rest(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    # a part goes to disk every FLUSH_PERIOD s: the sweep must outlast a few of them on a
    # fast machine (a 60 s walk is about 0.25 s of CPU: 12 s on two workers, six periods)
    # for the interrupt to find points left
    n = 2 * 2 * 24
    spec = _spec_file(tmp_path, {**SMALL, "scenarios": ["straight_left", "straight_right"], "seeds": list(range(24)),
                                 "duration": 60.0})
    out = tmp_path / "out"
    cmd = [str(Path(sys.executable).parent / "accompany"), "sweep", str(spec), "--out", str(out), "--workers", "2"]
    # own process group: SIGINT to the group is what Ctrl-C on a terminal does
    # and SIGINT at its default: a test run started in the background (``make test &``)
    # inherits SIGINT ignored, and Python then never raises KeyboardInterrupt
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    end = time.monotonic() + 120.0
    while p.poll() is None and not list(out.glob("part-*.parquet")) and time.monotonic() < end:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=120)
    text = err.decode()
    assert p.returncode == 130 and "Traceback" not in text, text
    kept = len(sw.read_rows(out))
    assert 0 < kept < n and f"{kept} finished points are in" in text
    again = subprocess.run(cmd, capture_output=True, timeout=300)
    assert again.returncode == 0
    assert f"{n} points, {kept} already in {out}, ran {n - kept}" in again.stderr.decode()
    assert len(sw.read_rows(out)) == n


def test_scenario_files_are_taken_from_the_spec_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from accompany_ros.core.params import config_dir

    (tmp_path / "walks").mkdir()
    mine = tmp_path / "walks" / "mine.yaml"
    mine.write_text((config_dir() / "scenarios" / "straight_left.yaml").read_text())
    spec = _spec_file(tmp_path, {**SMALL, "scenarios": ["walks/mine.yaml"], "seeds": [0]})
    monkeypatch.chdir(tmp_path.parent)  # not the spec's folder
    pts = sw.points(sw.load_spec(spec))
    assert {p["scenario"] for p in pts} == {str(mine.resolve())}  # absolute: a worker opens it itself
    assert sw.run_point(pts[0])["scenario"] == str(mine.resolve())
    missing = _spec_file(tmp_path, {**SMALL, "scenarios": ["walks/none.yaml"]})
    with pytest.raises(AccompanyError, match="none.yaml"):
        sw.load_spec(missing)
