"""``accompany bench step``: its JSON, its step count across restarts, its user errors.
The figures themselves are a benchmark, not asserted here (the machine is shared)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from accompany_ros.bench.step import step_cost
from accompany_ros.bench.tables import straight_scenario
from accompany_ros.cli import main
from accompany_ros.core.config import default_config
from accompany_ros.harness.runner import InProcessRun, run


def test_json_has_the_documented_fields(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "step", "--json", "--steps", "300"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["scenario"] == "figure8_obstacles" and d["steps"] == 300
    assert 0.0 < d["us_per_step"]["p50"] <= d["us_per_step"]["p99"]
    assert d["real_time_factor"] > 0.0


def test_steps_beyond_one_run_restart_it() -> None:
    sc = straight_scenario("left", (0.0, 2.0, 0.0))
    n = InProcessRun(sc, default_config()).n
    assert step_cost(sc, default_config(), n + 50).steps == n + 50
    assert step_cost(sc, default_config()).steps == n


def test_stepping_is_the_runner() -> None:
    sc = straight_scenario("left", (0.0, 2.0, 0.0))
    sim = InProcessRun(sc, default_config())
    rows = np.array([sim.step(i) for i in range(sim.n)])
    tr = run(sc, default_config())
    np.testing.assert_array_equal(rows[:, 1:4], tr.robot)
    np.testing.assert_array_equal(rows[:, 7:9], tr.cmd)


@pytest.mark.parametrize("argv", [["--steps", "0"], ["--scenario", "no_such_scenario"]])
def test_user_mistakes_are_one_line_and_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "step", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("accompany: ") and err.count("\n") == 1
