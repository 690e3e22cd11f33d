"""Base and person models, metrics, parameters and the command line (no ROS)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from accompany_ros.core.metrics import compute, t_uncomfortable, trial_verdict
from accompany_ros.core.params import BaseParams, ControllerConfig, ParameterError, build, config_dir, load_params_file
from accompany_ros.core.types import Pose
from accompany_ros.sim.base import DiffDriveBase, integrate_unicycle
from accompany_ros.sim.person import PathWalk, TrackWalk, figure8_points
from accompany_ros.sim.scenario import Scenario, ScenarioError

ZARA = Path(__file__).resolve().parents[2] / "shared" / "data" / "pedestrians" / "crowds_zara01.txt"


def test_unicycle_integration_exact_and_small_omega() -> None:
    p = Pose(0.0, 0.0, 0.0)
    half_turn = integrate_unicycle(p, 1.0, math.pi, 1.0)  # radius 1/pi
    assert (half_turn.x, half_turn.y) == pytest.approx((0.0, 2.0 / math.pi), abs=1e-12)
    straight = integrate_unicycle(p, 1.0, 1e-12, 1.0)
    assert (straight.x, straight.y) == pytest.approx((1.0, 0.0))
    q = p
    for _ in range(10000):  # fine Euler agrees with the exact arc
        q = Pose(q.x + 1e-4 * math.cos(q.th), q.y + 1e-4 * math.sin(q.th), q.th + 1e-4 * 0.7)
    exact = integrate_unicycle(p, 1.0, 0.7, 1.0)
    assert (exact.x, exact.y) == pytest.approx((q.x, q.y), abs=1e-4)


def test_base_saturates_wheels_and_lags() -> None:
    base = DiffDriveBase(BaseParams(), Pose(0, 0, 0))
    v, w = base.saturate(5.0, 0.0)
    pr, pl = base.wheel_rates(v, w)
    assert max(abs(pr), abs(pl)) == pytest.approx(BaseParams().wheel_speed_max)
    base.step(1.0, 0.0, 0.01)
    assert 0.0 < base.v <= BaseParams().a_max * 0.01 + 1e-12, "acceleration is bounded"
    assert base.body_velocity(*base.wheel_rates(0.4, 0.3)) == pytest.approx((0.4, 0.3))


def test_figure8_spans_table4_region_at_walking_speed() -> None:
    walk = PathWalk(figure8_points(), 1.0)
    pts = walk.points
    assert pts[:, 0].min() == pytest.approx(1.0, abs=0.01) and pts[:, 0].max() == pytest.approx(8.0, abs=0.01)
    assert pts[:, 1].min() == pytest.approx(-10.0, abs=0.01) and pts[:, 1].max() == pytest.approx(0.5, abs=0.01)
    mid = walk.state(10.0)
    assert math.hypot(mid.vx, mid.vy) == pytest.approx(1.0)
    assert abs(math.atan2(mid.vy, mid.vx) - mid.th) < 1e-6, "heading is the direction of motion"
    assert math.hypot(walk.state(walk.duration + 1).vx, walk.state(walk.duration + 1).vy) == 0.0


@pytest.mark.skipif(not ZARA.exists(), reason="shared pedestrian data not present")
def test_track_replay_passes_through_samples() -> None:
    track = TrackWalk.from_file(ZARA, 90)
    data = np.loadtxt(ZARA)
    rows = data[data[:, 1] == 90]
    t0 = rows[0, 0] * 0.04
    for frame, _, x, y in rows[::7]:
        s = track.state(frame * 0.04 - t0)
        assert (s.x, s.y) == pytest.approx((x, y), abs=1e-9)
    speeds = [math.hypot(track.state(t).vx, track.state(t).vy) for t in np.arange(0, track.duration, 0.01)]
    assert 0.3 < float(np.median(speeds)) < 2.0


def test_metrics_definitions() -> None:
    t = np.arange(0, 10, 0.01)
    rho = np.where(t < 2, 2.0 - t / 2, 1.0)  # approach from 2 m, in the band from t = 1.6 s
    rho[500:550] = 0.5  # 0.5 s too close
    assert t_uncomfortable(t, rho) == pytest.approx(0.5, abs=0.011)
    person = np.column_stack([t, np.zeros_like(t), np.zeros_like(t)])
    robot = np.column_stack([t, np.full_like(t, 1.0), np.full_like(t, 2 * math.pi + 0.05)])  # beta wraps to 0.05
    cmd = np.column_stack([np.ones_like(t), np.zeros_like(t)])
    m = compute(t, robot, person, cmd, "left", 1.0)
    assert m.converged and m.e_rms["beta"] == pytest.approx(0.05)
    assert m.e_rms["rho"] == pytest.approx(0.0, abs=1e-12) and m.t_uc == 0.0
    obs = np.array([[5.0, 1.0, 0.3]])
    v = trial_verdict(t, robot, person, "left", 1.0, obs, 0.3)
    assert v.collision and v.failed


def test_shipped_yaml_matches_defaults_and_bad_values_refused(tmp_path: Path) -> None:
    assert load_params_file(ControllerConfig, config_dir() / "controller.yaml", "controller") == ControllerConfig()
    with pytest.raises(ParameterError, match="rho_d"):
        build(ControllerConfig, {"rho_d": 99.0})
    with pytest.raises(ParameterError, match="intimate"):
        build(ControllerConfig, {"rho_d": 0.5, "intimate_radius": 0.6})
    with pytest.raises(ParameterError, match="unknown"):
        build(ControllerConfig, {"admittance.k_yy": 1.0})
    with pytest.raises(ParameterError, match="method"):
        build(ControllerConfig, {"method": "magic"})


def test_scenario_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: 5\nperson: {model: teleport}\nrobot: {start: [0, 0, 0]}\n")
    with pytest.raises(ScenarioError, match="teleport"):
        Scenario.load(bad)
    with pytest.raises(ScenarioError):
        Scenario.load(tmp_path / "missing.yaml")
    for f in sorted((config_dir() / "scenarios").glob("*.yaml")):
        if "zara" in f.name and not ZARA.exists():
            continue
        Scenario.load(f)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "accompany_ros.cli", *args], capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_cli_run_json_and_bad_arguments(tmp_path: Path) -> None:
    out = _cli("run", str(config_dir() / "scenarios" / "straight_left.yaml"), "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["t_uc"] == 0.0 and d["collisions"] == 0
    for args in (["bench", "table4", "--trials", "0"], ["run", str(tmp_path / "nope.yaml")], ["bench", "nope"],
                 ["run", str(config_dir() / "scenarios" / "figure8.yaml"), "--method", "magic"]):
        res = _cli(*args)
        assert res.returncode == 2, args
        assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr, res.stderr
