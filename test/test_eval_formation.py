"""t_forced from a recorded bag: the controller's formation state (``~/formation``,
std_msgs/Header with the state name) is read by ``accompany eval``; a bag without it
reports t_forced as null, not 0 and not a crash."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from accompany_ros.core.params import ControllerConfig, config_dir
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.evaluate import EvalOptions, evaluate_bag
from accompany_ros.evaluate.output import to_json
from accompany_ros.evaluate.synth import our_topics, write_bag
from accompany_ros.harness.runner import run
from accompany_ros.sim.scenario import Scenario

pytestmark = pytest.mark.xdist_group("eval_formation")  # one worker runs the module: its fixture runs the crossing walkers


@pytest.fixture(scope="module")
def post_on_path() -> Trajectory:
    """A run whose formation is forced out of the comfort band: walkers crossing the pair
    (the robot gives way and comes back). The figure-8 with a post on the path forces a
    change to tandem too, but the robot now stays inside the band through it (t_forced 0)."""
    return run(Scenario.load(config_dir() / "scenarios" / "suite" / "crossing_walkers.yaml"), ControllerConfig())


def _bag(tmp: Path, tr: Trajectory, forced: bool) -> Path:
    topics = our_topics(tr.t, tr.robot, tr.person, tr.cmd, obstacles=tr.obstacles,
                        forced=tr.forced if forced else None)
    return write_bag(tmp / "bag", topics)


def test_t_forced_read_from_the_formation_topic(tmp_path: Path, post_on_path: Trajectory) -> None:
    ref = post_on_path.metrics()
    assert ref.t_forced > 0.3 and np.sum(post_on_path.forced) > 100  # the scenario forces a formation change
    res = evaluate_bag(_bag(tmp_path, post_on_path, True), EvalOptions(person_heading="pose", start_at_rest=True))
    assert res.ok, res.problems
    assert res.metrics is not None
    # sample-and-hold of the published state on the command grid: the same samples
    assert res.metrics["t_forced"] == pytest.approx(ref.t_forced, abs=0.02)
    assert res.metrics["t_uc"] == pytest.approx(ref.t_uc, abs=1e-6)
    assert res.series is not None and res.series.forced is not None
    assert int(np.sum(res.series.forced)) == int(np.sum(post_on_path.forced))


def test_time_per_mode_read_from_the_behaviour_topic(tmp_path: Path, post_on_path: Trajectory) -> None:
    from accompany_ros.core.behaviour import MODES

    assert post_on_path.mode is not None
    modes = [MODES[i] for i in post_on_path.mode]
    topics = our_topics(post_on_path.t, post_on_path.robot, post_on_path.person, post_on_path.cmd, modes=modes)
    res = evaluate_bag(write_bag(tmp_path / "bag", topics), EvalOptions(person_heading="pose"))
    assert res.ok and res.metrics is not None, res.problems
    want = {k: v for k, v in post_on_path.time_per_mode().items() if v > 0.0}
    got = res.metrics["time_per_mode"]
    assert set(got) == set(want) and {"giving_way_bystander", "tandem", "beside"} <= set(got)
    for k, v in want.items():
        assert got[k] == pytest.approx(v, abs=0.02)


def test_bag_without_formation_reports_null(tmp_path: Path, post_on_path: Trajectory) -> None:
    res = evaluate_bag(_bag(tmp_path, post_on_path, False), EvalOptions(person_heading="pose"))
    assert res.ok, res.problems
    assert res.metrics is not None and res.metrics["t_forced"] is None and "time_per_mode" not in res.metrics
    assert res.metrics["t_uc"] > 0.0
    assert json.loads(to_json([res], {}))["bags"][0]["t_forced"] is None
