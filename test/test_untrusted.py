"""Hostile and careless input files: each ends within 10 s and under 1 GB with one line
and exit 2, for ``accompany run``, ``accompany sweep`` and the sim node.

The cases run in-process through :func:`accompany_ros.cli.main` (fast); a few run as
processes too, where time and peak memory (the child's max RSS) are measured as a user
would see them. Files a case needs are made in tmp_path (a FIFO, a 50 MB file, a file
with a secret in it standing in for /etc/shadow).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from accompany_ros import cli
from accompany_ros.bench.graph import graph_env, pick_domain
from accompany_ros.core.files import InputFileError, load_yaml

BIN = Path(sys.executable).parent
SECRET = "root:$6$TOPSECRETHASH:19700:0:99999:7:::"
GOOD = {"duration": 5.0, "person": {"model": "straight", "speed": 1.0, "start": [0.0, 0.0, 0.0]},
        "robot": {"start_relative": [0.0, 1.0, 0.0]}}
#: a case's limits, as the issue states them
MAX_SECONDS = 10.0
MAX_BYTES = 1 << 30


def _with(**changes: object) -> dict[str, object]:
    d: dict[str, object] = yaml.safe_load(yaml.safe_dump(GOOD))
    d.update(changes)
    return d


def _person(**changes: object) -> dict[str, object]:
    return _with(person={**GOOD["person"], **changes})  # type: ignore[dict-item]


ALIAS_BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi", strict=True)) + \
    "name: *i\nduration: 5\nperson: {model: straight}\nrobot: {start: [0, 1, 0]}\n"


def _big(path: Path) -> None:
    """A 50 MB scenario: a valid head, then a long list of posts."""
    with path.open("w") as f:
        f.write(yaml.safe_dump(GOOD) + "obstacles:\n")
        row = "- [1.0, 2.0, 0.3]\n"
        f.write(row * (50 * 1024 * 1024 // len(row)))


def _secret(tmp: Path) -> Path:
    s = tmp / "shadow"
    s.write_text(SECRET + "\nbin:*:19700:0:99999:7:::\n")
    s.chmod(0o400)
    return s


def _fifo(tmp: Path) -> Path:
    f = tmp / "fifo.yaml"
    os.mkfifo(f)
    return f


def _track(tmp: Path, rows: str) -> Path:
    (tmp / "t.txt").write_text(rows)
    return _doc(_with(person={"model": "track", "file": "t.txt", "track_id": 1}))(tmp)


# case name -> (a function of tmp_path giving the scenario path, words the one line holds)
Case = tuple[Callable[[Path], Path], str]


def _doc(doc: object) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        p = tmp / "case.yaml"
        p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
        return p
    return make


def _bytes(data: bytes) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        p = tmp / "case.yaml"
        p.write_bytes(data)
        return p
    return make


def _big_case(tmp: Path) -> Path:
    p = tmp / "big.yaml"
    _big(p)
    return p


CASES: dict[str, Case] = {
    "alias_bomb": (_doc(ALIAS_BOMB), "aliases"),
    "50MB": (_big_case, "bytes, more than the 2097152 allowed"),
    "duration_1e12": (_doc(_with(duration=1e12)), "duration: 1e+12 is outside (0, 3600] s"),
    "script_stand_1e12": (_doc(_with(person={"model": "script", "steps": [["stand", 1e12]]})), "[0, 3600] s"),
    "duration_nan": (_doc(yaml.safe_dump(_with(duration=1.0)).replace("duration: 1.0", "duration: .nan")),
                     "duration: nan is outside"),
    "duration_inf": (_doc(yaml.safe_dump(_with(duration=1.0)).replace("duration: 1.0", "duration: .inf")),
                     "duration: inf is outside"),
    "nan_path_point": (_doc("duration: 5\nperson: {model: path, points: [[0, 0], [.nan, 0]]}\n"
                            "robot: {start: [0, 1, 0]}\n"), "person.points[1][0]: nan is outside"),
    "speed_fast": (_doc(_person(speed="fast")), "person.speed: expected a number in [0.05, 3] m/s, got a string"),
    "seed_negative": (_doc(_with(pedestrians=[{"model": "social_force", "n": 3, "seed": -1,
                                               "region": [0, -3, 10, 3]}])), "seed: -1 is outside"),
    "obstacle_radius_negative": (_doc(_with(obstacles=[[4.0, 1.0, -0.3]])), "radius): -0.3 is outside (0, 10] m"),
    "robot_start_nan": (_doc(yaml.safe_dump(_with(robot={"start": [0.0, 1.0, 0.0]})).replace("- 1.0", "- .nan", 1)),
                        "robot.start[1]: nan is outside"),
    "person_start_inf": (_doc(yaml.safe_dump(_person(start=[7.0, 0.0, 0.0])).replace("- 7.0", "- .inf")),
                         "person.start[0]: inf is outside"),
    "speed_nan": (_doc(yaml.safe_dump(_person(speed=2.5)).replace("2.5", ".nan")), "person.speed: nan is outside"),
    "wrong_type_duration": (_doc(_with(duration=[1, 2])), "duration: expected a number"),
    "duration_1e12_no_dot": (_doc("duration: 1e12\nperson: {model: straight}\nrobot: {start: [0, 1, 0]}\n"),
                             "duration: 1e+12 is outside (0, 3600] s"),
    "heading_1e300": (_doc("duration: 5\nperson: {model: straight, start: [0, 0, 1e300]}\nrobot: {start: [0, 1, 0]}\n"),
                      "person.start[2] (heading): 1e+300 is outside [-6.28319, 6.28319] rad"),
    "track_same_frame_twice": (lambda tmp: _track(tmp, "0 1 0 0\n10 1 1 0\n10 1 2 0\n20 1 3 0\n30 1 4 0\n"),
                               "track 1 has two samples at one frame"),
    "python_tag": (_doc("duration: !!python/object/apply:os.system ['echo HACKED']\nperson: {model: straight}\n"),
                   "not YAML"),
    "deep_nesting": (_doc("duration: 5\nname: " + "[" * 100_000 + "]" * 100_000 + "\n"), "not YAML"),
    "binary_file": (_bytes(bytes(range(256)) * 64), "not UTF-8 text"),
    "dev_zero": (lambda tmp: Path("/dev/zero"), "not a regular file"),
    "fifo": (_fifo, "not a regular file"),
    "directory": (lambda tmp: tmp, "not a regular file"),
    "walkers_1e6": (_doc(_with(pedestrians={"model": "social_force", "n": 1000000, "region": [0, -3, 10, 3]})),
                    "n: 1000000 is outside [1, 200]"),
    "secret_as_scenario": (_secret, "unknown key (not shown)"),
    "secret_as_track": (lambda tmp: _doc(_with(person={"model": "track", "file": str(_secret(tmp)), "track_id": 1}))(tmp),
                        "line 1: expected 'frame id x y'"),
    "dev_zero_as_track": (_doc(_with(person={"model": "track", "file": "/dev/zero", "track_id": 1})),
                          "not a regular file"),
    "rate_steps": (_doc(_with(duration=3600.0, person={"model": "script", "steps": [["stand", 3500.0]]})), ""),
}


def _one_line(err: str, words: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert words in lines[0], lines[0]
    assert "Traceback" not in err and "TOPSECRET" not in err


@pytest.mark.parametrize("name", [n for n in CASES if n != "rate_steps"])
def test_run_refuses_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str) -> None:
    make, words = CASES[name]
    path = make(tmp_path)
    t0 = time.perf_counter()
    rc = cli.main(["run", str(path), "--sensing", "truth"])
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert rc == 2 and out == "", (out, err)
    _one_line(err, words)
    assert elapsed < MAX_SECONDS


def test_the_step_cap_follows_duration_and_rate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An hour is allowed at 100 Hz; the same hour at the controller's 1000 Hz is refused
    before a step runs (3.6 million rows)."""
    import dataclasses

    from accompany_ros.core.config import default_config
    from accompany_ros.harness.runner import InProcessRun
    from accompany_ros.sim.scenario import Scenario, ScenarioError

    sc = Scenario.load(CASES["rate_steps"][0](tmp_path))
    assert InProcessRun(sc, default_config()).n == 350_601  # the script's 3500 s, its 1 s at rest, 5 s on, + 1
    with pytest.raises(ScenarioError, match="more than the 360001 steps allowed"):
        InProcessRun(sc, dataclasses.replace(default_config(), rate_hz=1000.0))


def test_loader_refuses_aliases_even_small_ones(tmp_path: Path) -> None:
    p = tmp_path / "a.yaml"
    p.write_text("a: &x 1\nb: *x\n")
    with pytest.raises(InputFileError, match="aliases"):
        load_yaml(p, "scenario")
    p.write_text("a: 1\nb: 1\n")
    assert load_yaml(p, "scenario") == {"a": 1, "b": 1}


def _measured(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float, int, str]:
    """(wall s, peak RSS MB, exit code, stderr) of one process, reaped with os.wait4 for its
    own resource usage (a kill after 60 s bounds a hang)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    err: list[str] = []
    assert proc.stderr is not None
    reader = threading.Thread(target=lambda: err.append(proc.stderr.read()))  # type: ignore[union-attr]
    reader.start()
    killer = threading.Timer(60.0, proc.kill)
    killer.start()
    try:
        _, status, usage = os.wait4(proc.pid, 0)
    finally:
        killer.cancel()
    reader.join()
    proc.returncode = os.waitstatus_to_exitcode(status)
    return time.perf_counter() - t0, usage.ru_maxrss / 1024.0, proc.returncode, "".join(err)


def _env() -> dict[str, str]:
    return graph_env(pick_domain())


@pytest.mark.graph
@pytest.mark.parametrize("name", ["alias_bomb", "50MB", "dev_zero", "duration_nan", "walkers_1e6", "secret_as_track"])
def test_run_as_a_process(tmp_path: Path, name: str) -> None:
    make, words = CASES[name]
    wall, peak, rc, err = _measured([str(BIN / "accompany"), "run", str(make(tmp_path))], _env())
    assert rc == 2, err
    _one_line(err, words)
    assert wall < MAX_SECONDS and peak * 1024 * 1024 < MAX_BYTES


@pytest.mark.graph
@pytest.mark.parametrize("name", ["alias_bomb", "dev_zero", "duration_1e12", "speed_fast", "binary_file",
                                  "secret_as_scenario", "obstacle_radius_negative"])
def test_sim_node_refuses_in_one_line(tmp_path: Path, name: str) -> None:
    make, words = CASES[name]
    wall, peak, rc, err = _measured([str(BIN / "sim"), "--ros-args", "-p", f"scenario:={make(tmp_path)}"], _env())
    assert rc == 2, err
    _one_line(err, words)
    assert err.startswith("sim: ")
    assert wall < MAX_SECONDS and peak * 1024 * 1024 < MAX_BYTES


# -- sweep -------------------------------------------------------------------------------------


def _spec(tmp: Path, scenario: Path | str, **extra: object) -> Path:
    p = tmp / "spec.yaml"
    p.write_text(yaml.safe_dump({"scenarios": [str(scenario)], "params": {}, "seeds": [0], **extra}))
    return p


@pytest.mark.parametrize("name", ["duration_nan", "alias_bomb", "nan_path_point", "walkers_1e6", "secret_as_track",
                                  "dev_zero_as_track", "obstacle_radius_negative"])
def test_sweep_refuses_a_bad_scenario_before_any_point(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       name: str) -> None:
    make, words = CASES[name]
    out_dir = tmp_path / "out"
    rc = cli.main(["sweep", str(_spec(tmp_path, make(tmp_path))), "--out", str(out_dir), "--workers", "1"])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    _one_line(err, words)
    assert not out_dir.exists()  # nothing ran


@pytest.mark.parametrize("name", ["alias_bomb", "50MB", "dev_zero", "fifo", "binary_file", "secret_as_scenario"])
def test_sweep_refuses_a_bad_spec_file(tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str) -> None:
    make, words = CASES[name]
    words = {"secret_as_scenario": "unknown key"}.get(name, words)
    rc = cli.main(["sweep", str(make(tmp_path))])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    _one_line(err, words)


def test_sweep_checks_its_output_before_the_first_point(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = _spec(tmp_path, "straight_left", duration=1.0, sensor="truth")
    taken = tmp_path / "taken"
    taken.write_text("not a folder")
    for out in (taken, taken / "sub"):
        t0 = time.perf_counter()
        rc = cli.main(["sweep", str(spec), "--out", str(out), "--workers", "1"])
        _, err = capsys.readouterr()
        assert rc == 2 and time.perf_counter() - t0 < 2.0  # refused, not run first
        _one_line(err, "--out")
    assert taken.read_text() == "not a folder"


@pytest.mark.graph
@pytest.mark.parametrize("name", ["alias_bomb", "dev_zero", "duration_1e12"])
def test_sweep_as_a_process(tmp_path: Path, name: str) -> None:
    make, words = CASES[name]
    wall, peak, rc, err = _measured([str(BIN / "accompany"), "sweep", str(_spec(tmp_path, make(tmp_path))),
                                     "--workers", "1"], _env())
    assert rc == 2, err
    _one_line(err, words)
    assert wall < MAX_SECONDS and peak * 1024 * 1024 < MAX_BYTES


def test_a_part_with_a_null_metric_is_reported_and_rerun(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from accompany_ros.bench import sweep as sw

    spec = sw.load_spec(_spec(tmp_path, "straight_left", duration=1.0, sensor="truth"))
    pts = sw.points(spec)
    out = tmp_path / "out"
    first = sw.sweep(pts, out)
    assert first.ran == 1
    broken = dict(first.rows[0], t_uc=None)
    for f in out.glob("part-*.parquet"):
        f.unlink()
    sw.write_part(out, [broken])
    (out / "part-0-garbage.parquet").write_bytes(b"PAR1 not parquet")
    again = sw.sweep(pts, out)
    err = capsys.readouterr().err
    assert again.ran == 1 and again.reused == 0 and again.rows[0]["t_uc"] == first.rows[0]["t_uc"]
    assert "missing metric" in err and "garbage.parquet: unreadable" in err
    assert not list(out.glob(".*.tmp"))  # parts are written under a temporary name, then renamed


def test_progress_is_shown_on_request_off_a_terminal(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = _spec(tmp_path, "straight_left", duration=1.0, sensor="truth")
    assert cli.main(["sweep", str(spec), "--workers", "1", "--progress"]) == 0
    assert "sweep:   0%" in capsys.readouterr().err  # the bar (it clears itself at the end)


def test_a_sweep_ships_only_a_point_spec_and_gets_back_only_a_row(tmp_path: Path) -> None:
    """What a Dask worker receives: run_point by reference (the worker imports it) and one
    point of plain JSON values; what it returns: one row of plain values."""
    import json
    import pickle

    import cloudpickle

    from accompany_ros.bench import sweep as sw

    spec = sw.load_spec(_spec(tmp_path, "straight_left", duration=1.0, sensor="truth"))
    (point,) = sw.points(spec)
    assert set(point) == {"params", "scenario", "seed", "sensor", "duration", "id"}
    assert json.loads(json.dumps(point)) == point
    fn = cloudpickle.dumps(sw.run_point)
    assert len(fn) < 200 and b"accompany_ros.bench.sweep" in fn and pickle.loads(fn) is sw.run_point
    row = sw.run_point(point)
    assert json.loads(json.dumps(row)) == row


@pytest.mark.parametrize(("doc", "words"), [
    ({"scenarios": ["straight_left"], "params": {"rho_d": {"uniform": [0.8, 1.2]}}, "samples": 10**9},
     "samples: expected an integer in [1, 10000]"),
    ({"scenarios": ["straight_left"], "params": {f"inner.kp{c}": [4.0 + j * 0.1 for j in range(60)]
                                                 for c in ("v", "w", "th")}},
     "216000 parameter sets x 1 scenarios x 1 seeds: more than the 10000 points allowed"),
    ({"scenarios": ["straight_left"], "seeds": [10**30]}, "integers in [0, 4294967295]"),
    ({"scenarios": ["straight_left"], "params": {"rho_d": [float("nan")]}}, "rho_d: must be finite"),
    ({"scenarios": ["straight_left"], "duration": 1e12}, "duration: 1e+12 is outside (0, 3600] s"),
    ({"scenarios": ["table4:999999999"]}, "placement index in [0, 9999]"),
])
def test_sweep_bounds_the_points_before_building_them(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                      doc: dict[str, object], words: str) -> None:
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(doc))
    t0 = time.perf_counter()
    assert cli.main(["sweep", str(p)]) == 2
    _one_line(capsys.readouterr().err, words)
    assert time.perf_counter() - t0 < 2.0
