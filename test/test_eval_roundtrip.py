"""Bags written from an in-process run evaluate to the runner's own metrics.

Tolerances: with ``person_heading='pose'`` the bag carries the runner's true walking
direction, so every metric matches to float rounding of the stored stamps (1e-6 relative,
1 microsecond). With the default estimated heading (finite differences over +-0.25 s of
the positions) alpha and beta differ by up to ~2 mrad on the figure-8's curves: E_RMS of
alpha and beta is compared within 0.005 rad, everything else exactly as before.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from accompany_ros.core.metrics import trial_verdict
from accompany_ros.core.params import ControllerConfig, config_dir
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.evaluate import EvalOptions, aggregate, evaluate_bag
from accompany_ros.evaluate.evaluator import flat_metrics
from accompany_ros.evaluate.synth import our_topics, write_bag
from accompany_ros.harness.runner import run
from accompany_ros.sim.scenario import Scenario

EXACT = dict(rel=1e-6, abs=1e-6)
HEADING_TOL = 0.005  # rad, estimated vs true walking direction (E_RMS alpha, beta)


pytestmark = pytest.mark.xdist_group("eval_roundtrip")  # one worker runs the module: its fixtures run the figure-8s


@pytest.fixture(scope="module")
def figure8() -> Trajectory:
    return run(Scenario.load(config_dir() / "scenarios" / "figure8.yaml"), ControllerConfig())


@pytest.fixture(scope="module")
def figure8_obstacles() -> Trajectory:
    return run(Scenario.load(config_dir() / "scenarios" / "figure8_obstacles.yaml"), ControllerConfig())


def _bag(tmp: Path, log: Trajectory, name: str = "bag", **kw: Any) -> Path:
    storage = kw.pop("storage", "mcap")
    compression = kw.pop("compression", None)
    kw.setdefault("forced", log.forced)
    topics = our_topics(log.t, log.robot, log.person, log.cmd, **kw)
    return write_bag(tmp / name, topics, storage=storage, compression=compression)


def _compare(got: dict[str, Any], ref: dict[str, Any], heading_tol: float | None = None) -> None:
    g, r = flat_metrics(got), flat_metrics(ref)
    assert set(g) == set(r)
    for k, v in r.items():
        if heading_tol is not None and k in ("e_rms.alpha", "e_rms.beta"):
            assert g[k] == pytest.approx(v, abs=heading_tol), k
        elif math.isinf(v):
            assert math.isinf(g[k]), k
        elif k in ("jerk_rms", "peak_accel.v", "peak_accel.w"):
            # differences of differences divided by dt: the stamps' ns rounding shows at 1e-5
            assert g[k] == pytest.approx(v, rel=1e-4), k
        else:
            assert g[k] == pytest.approx(v, **EXACT), k


def test_round_trip_true_heading(tmp_path: Path, figure8: Trajectory) -> None:
    res = evaluate_bag(_bag(tmp_path, figure8), EvalOptions(person_heading="pose", start_at_rest=True))
    assert res.ok, res.problems
    assert res.time_source == "header"
    assert res.side == "left"
    assert res.samples == len(figure8.t)
    _compare(res.metrics or {}, figure8.metrics().to_dict())


def test_round_trip_estimated_heading(tmp_path: Path, figure8: Trajectory) -> None:
    res = evaluate_bag(_bag(tmp_path, figure8), EvalOptions(start_at_rest=True))
    assert res.ok, res.problems
    _compare(res.metrics or {}, figure8.metrics().to_dict(), heading_tol=HEADING_TOL)


@pytest.mark.parametrize("variant", [
    {"storage": "sqlite3"},
    {"compression": "file"},
    {"compression": "message"},
    {"storage": "sqlite3", "compression": "message"},
    {"cmd_stamped": True},
    {"person_frame": "base_link"},
])
@pytest.mark.slow
def test_storage_and_topic_variants(tmp_path: Path, figure8: Trajectory, variant: dict[str, Any]) -> None:
    res = evaluate_bag(_bag(tmp_path, figure8, **variant), EvalOptions(person_heading="pose", start_at_rest=True))
    assert res.ok, res.problems
    if "storage" in variant:
        assert res.storage.startswith(variant["storage"])
    if "compression" in variant:
        assert f"zstd {variant['compression']}" in res.storage
    if variant.get("cmd_stamped"):
        assert res.time_sources["cmd"] == "header"
    if variant.get("person_frame"):
        assert any("robot frame" in n for n in res.notes)
    _compare(res.metrics or {}, figure8.metrics().to_dict())


def test_bare_mcap(tmp_path: Path, figure8: Trajectory) -> None:
    bag = _bag(tmp_path, figure8)
    bare = tmp_path / "bare.mcap"
    shutil.copy(next(bag.glob("*.mcap")), bare)
    res = evaluate_bag(bare, EvalOptions(person_heading="pose", start_at_rest=True))
    assert res.ok, res.problems
    _compare(res.metrics or {}, figure8.metrics().to_dict())


def test_without_start_at_rest_v_rms_skips_the_first_jump(tmp_path: Path, figure8: Trajectory) -> None:
    res = evaluate_bag(_bag(tmp_path, figure8), EvalOptions(person_heading="pose"))
    assert res.metrics is not None
    ref = figure8.metrics().v_rms
    # one jump from rest fewer: the difference is tiny at 100 Hz with the acceleration limit
    assert res.metrics["v_rms"]["v"] == pytest.approx(ref["v"], rel=0.05)


def test_obstacle_trials_and_aggregate(tmp_path: Path, figure8: Trajectory, figure8_obstacles: Trajectory) -> None:
    log = figure8_obstacles
    with_obs = _bag(tmp_path, log, "trial", obstacles=log.obstacles)
    plain = _bag(tmp_path, figure8, "plain")
    opts = EvalOptions(person_heading="pose", start_at_rest=True, obstacle_radius=float(log.obstacles[0, 2]))
    results = [evaluate_bag(with_obs, opts), evaluate_bag(plain, opts)]
    assert all(r.ok for r in results), [r.problems for r in results]
    trial = results[0]
    _compare(trial.metrics or {}, log.metrics().to_dict())
    ref = trial_verdict(log.t, log.robot, log.person, log.side, log.rho_d, log.obstacles, log.robot_radius)
    v = trial.verdict
    assert v is not None
    assert (v.failed, v.collision, v.returned) == (ref.failed, ref.collision, ref.returned)
    assert v.min_clearance == pytest.approx(ref.min_clearance, **EXACT)
    assert v.t_closest == pytest.approx(ref.t_closest, **EXACT)
    assert results[1].verdict is None  # no obstacles: not a trial
    agg = aggregate(results)
    assert agg["p_fail"] == float(ref.failed)
    assert len(agg["trials"]) == 1
    e = [r.metrics["e_rms"]["rho"] for r in results if r.metrics]
    assert agg["mean"]["e_rms.rho"] == pytest.approx(np.mean(e))
    assert agg["std"]["e_rms.rho"] == pytest.approx(np.std(e, ddof=1))


def test_side_right_is_inferred(tmp_path: Path) -> None:
    log = run(Scenario.load(config_dir() / "scenarios" / "straight_right.yaml"), ControllerConfig())
    res = evaluate_bag(_bag(tmp_path, log), EvalOptions(person_heading="pose", start_at_rest=True))
    assert res.side == "right"
    _compare(res.metrics or {}, log.metrics().to_dict())
