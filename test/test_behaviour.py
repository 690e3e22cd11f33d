"""The behaviour layer (core/behaviour.py): every rule declared once, with a switch that
works, one set of motion thresholds, and the mode each step reports."""

from __future__ import annotations

import ast
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from accompany_ros import cli
from accompany_ros.core import behaviour, motion
from accompany_ros.core.behaviour import BIT, FACTS, MODES, RULES, mode_of, paper_literal, without
from accompany_ros.core.config import default_config
from accompany_ros.core.inner_loop import HOLD_SPEED
from accompany_ros.core.params import ControllerConfig, GiveWayBystanderParams, RulesParams, config_dir, flatten
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.core.types import Pose
from accompany_ros.harness.runner import run_sensed, run_sensing
from accompany_ros.runtime.estimator import EstimatorParams
from accompany_ros.runtime.perception import PerceptionParams
from accompany_ros.runtime.pipeline import Pipeline
from accompany_ros.sim import person as sim_person
from accompany_ros.sim.scenario import Scenario
from accompany_ros.sim.world import SensorParams

PKG = Path(__file__).resolve().parents[1] / "accompany_ros"
PEDESTRIANS = Path(__file__).resolve().parents[2] / "shared" / "data" / "pedestrians"
SCRIPTS: dict[str, list[list[Any]]] = {
    "stand": [["walk", 6.0, 1.0], ["stand", 20.0]],
    "turn_about": [["walk", 8.0, 1.0], ["stand", 1.0], ["turn", math.pi], ["walk", 8.0, 1.0]],
    "step_back": [["walk", 8.0, 1.0], ["stand", 1.0], ["back", 1.0, 0.5], ["stand", 1.0], ["walk", 6.0, 1.0]],
}


def _script(name: str) -> Scenario:
    return Scenario.from_dict({"name": name, "duration": 3600.0, "side": "left",
                               "person": {"model": "script", "start": [0.0, 0.0, 0.0], "steps": SCRIPTS[name]},
                               "robot": {"start_relative": [0.0, 1.0, 0.0]}})


def _straight(obstacles: list[list[float]] | None = None, side: str = "left") -> Scenario:
    return Scenario.from_dict({"name": "straight", "duration": 15.0, "side": side,
                               "person": {"model": "straight", "speed": 1.0},
                               "robot": {"start_relative": [0.0, 1.0 if side == "left" else -1.0, 0.0]},
                               "obstacles": obstacles or []})


def _named(path: str) -> Scenario:
    return Scenario.load(config_dir() / "scenarios" / path)


def _track(track: int, side: str) -> Scenario:
    from accompany_ros.bench.real_walks import track_scenario

    f = PEDESTRIANS / "crowds_zara01.txt"
    if not f.is_file():
        pytest.skip(f"{f} not found")
    return track_scenario(f, track, side)


#: for each rule of the controller and the pipeline: a walk where it acts, and the sensing
WHERE: dict[str, tuple[Any, str]] = {
    "restart_until_velocity": (lambda: _straight(), "vicon"),
    "side_turn_about": (lambda: _script("turn_about"), "truth"),
    "side_crossing": (lambda: _track(18, "right"), "truth"),  # a person turns into the robot's side
    "formation": (lambda: _named("suite/post_on_path.yaml"), "truth"),
    "relevant_obstacles": (lambda: _named("suite/post_on_path.yaml"), "truth"),
    "condense_points": (lambda: _named("suite/l_turn_corridor.yaml"), "truth"),
    # a post 0.76 m beside the slot: too far to block it, near enough to shape X_d
    "target_shaping": (lambda: _straight([[8.0, 1.76, 0.3]]), "truth"),
    "confine": (lambda: _named("figure8.yaml"), "vicon"),
    "hold_standing": (lambda: _script("stand"), "truth"),
    "wait_for_reference": (lambda: _track(18, "right"), "truth"),
    "closing_cap": (lambda: _script("turn_about"), "truth"),
    "arc_cap": (lambda: _named("suite/l_turn_corridor.yaml"), "truth"),
    # a standing person walks off; the follower turns on the spot and falls behind
    "anticipate": (lambda: _track(16, "left"), "truth"),
    "give_way_bystander": (lambda: _named("oncoming_walkers.yaml"), "truth"),
    "give_way_companion": (lambda: _named("straight_right.yaml"), "truth"),
    "step_back": (lambda: _script("step_back"), "truth"),
}
#: rules that are off in the shipped configuration (measured, kept behind their switch)
OFF_BY_DEFAULT = {"anticipate"}
#: the estimator's rules act on a real walk seen through VICON with 3 cm of noise
ESTIMATOR_RULES = [r.name for r in RULES if r.stage == "estimator"]


def _run(sc: Scenario, cfg: ControllerConfig, sensing: str, estimator: EstimatorParams | None = None,
         noise: float = 0.0) -> Trajectory:
    if estimator is not None:
        return run_sensed(sc, cfg, SensorParams(source=sensing, noise=noise), seed=1, estimator=estimator)
    return run_sensing(sc, cfg, sensing, seed=1)


def test_every_rule_is_listed_with_its_switch_in_the_shipped_config() -> None:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli.main(["rules", "--json"]) == 0
    rows = json.loads(buf.getvalue())
    assert [r["name"] for r in rows] == [r.name for r in RULES]
    assert [r["order"] for r in rows] == list(range(len(RULES)))
    stages = [behaviour.STAGES.index(r["stage"]) for r in rows]
    assert stages == sorted(stages)  # the table's order is the order of execution
    shipped = flatten(yaml.safe_load((config_dir() / "controller.yaml").read_text())["controller"]["ros__parameters"])
    for r in rows:
        assert r["switch"] in shipped, f"{r['name']}: {r['switch']} not in config/controller.yaml"
        # every rule runs by default, but a measured one kept behind its switch (OFF_BY_DEFAULT)
        assert shipped[r["switch"]] == r["default"] and (r["default"] != r["off"]) != (r["name"] in OFF_BY_DEFAULT)
    # every rules.* switch is a rule's, and the order's rules cover controller.step's bits
    assert {f.name for f in dataclasses.fields(RulesParams)} == {r.name for r in RULES if not r.switch}


def test_docs_carry_the_rules_table_as_the_command_prints_it() -> None:
    doc = (PKG.parent / "docs" / "behaviour.md").read_text()
    assert behaviour.markdown_rules(cli.rule_rows()) in doc, "regenerate: accompany rules --markdown"


def test_one_set_of_standing_and_walking_thresholds() -> None:
    assert HOLD_SPEED == motion.STANDING and sim_person.STANDING == motion.STANDING
    assert sim_person.WALKING == motion.WALKING
    assert EstimatorParams().heading_speed == motion.STANDING
    assert GiveWayBystanderParams().min_speed == motion.WALKING == PerceptionParams().moving_speed
    # no module but core/motion.py writes a speed threshold of its own
    for path in PKG.rglob("*.py"):
        if path.name == "motion.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant) and \
                    isinstance(node.value.value, float):
                names = [t.id for t in node.targets if isinstance(t, ast.Name)]
                assert not any(n in ("STANDING", "WALKING", "HOLD_SPEED", "PATH_WALKING") for n in names), \
                    f"{path.name}: {names} = {node.value.value}"


#: the rules with a test of their own: track_restart here, side_change_behind in test_side_change.py,
#: way_out (the safety limiter's) in test_give_way_companion.py
OWN_TESTS = {"track_restart", "side_change_behind", "way_out"}


def test_every_rule_has_a_test_that_it_acts_and_its_switch_matters() -> None:
    assert set(WHERE) | set(ESTIMATOR_RULES) | OWN_TESTS == {r.name for r in RULES}


@pytest.mark.slow
@pytest.mark.parametrize("rule", sorted(WHERE))
def test_rule_acts_where_it_should_and_its_switch_turns_it_off(rule: str) -> None:
    make, sensing = WHERE[rule]
    sc = make()
    cfg = default_config()
    if rule in OFF_BY_DEFAULT:
        cfg = dataclasses.replace(cfg, rules=dataclasses.replace(cfg.rules, **{rule: True}))
    on = _run(sc, cfg, sensing)
    assert on.rule_steps()[rule] > 0, f"{rule} never acted on {sc.name}"
    off = _run(sc, without(cfg, rule), sensing)
    assert off.rule_steps()[rule] == 0
    n = min(len(on.t), len(off.t))
    assert np.max(np.abs(on.robot[:n, :2] - off.robot[:n, :2])) > 1e-6, f"switching {rule} off changed nothing"


@pytest.mark.slow
@pytest.mark.parametrize("rule", ESTIMATOR_RULES)
def test_estimator_rule_switch_changes_the_robot_s_walk(rule: str) -> None:
    """A real walk through VICON with 3 cm of noise (the measured-noise rule acts only on
    a source quieter than meas_sigma: plain VICON, 2 mm; the stop direction on a stop)."""
    sc = _script("turn_about") if rule == "stop_direction" else _named("zara01_track.yaml")
    cfg = default_config()
    est = EstimatorParams()
    noise = 0.0 if rule == "adaptive_noise" else 0.03
    on = _run(sc, cfg, "vicon", est, noise)
    off_est = dataclasses.replace(est, **behaviour.estimator_overrides(rule))
    off = _run(sc, without(cfg, rule), "vicon", off_est, noise)
    assert np.max(np.abs(on.robot[:, :2] - off.robot[:, :2])) > 1e-6, f"switching {rule} off changed nothing"


def test_track_restart_restarts_the_controller_only_when_switched_on() -> None:
    """A person measured 2 m from where the track was (the beacon moved to another
    person, a frame jump): the estimator restarts the track after reinit_after samples,
    and the rule starts the controller over: no longer engaged beside the person, it must
    reach its place again before it may change sides. (restart_until_velocity, which
    would restart it too, is off here.)"""

    def restarted(rule_on: bool) -> tuple[bool, bool]:
        cfg = without(default_config(), "restart_until_velocity")
        pipe = Pipeline(cfg if rule_on else without(cfg, "track_restart"))
        for i in range(300):
            t = i * 0.01
            robot = Pose(0.5 * t, 1.0, 0.0)
            assert i < 150 or pipe.ctrl.engaged  # beside the person before the jump
            pipe.on_odom(t, robot, 0.5, 0.0, t)
            pipe.on_person(t, 0.5 * t + (2.0 if i >= 150 else 0.0), 0.0, False, t)
            cmd = pipe.tick(t)
            if pipe.reseeds["person_track"]:
                return bool(cmd.acted & BIT["track_restart"]), not pipe.ctrl.engaged
        raise AssertionError("the track never restarted")

    assert restarted(True) == (True, True)
    assert restarted(False) == (False, False)


def test_paper_literal_runs_no_rule() -> None:
    cfg = paper_literal(default_config())
    for sc, sensing in ((_named("oncoming_walkers.yaml"), "truth"), (_script("step_back"), "truth"),
                        (_straight(), "vicon")):
        tr = _run(sc, cfg, sensing)
        assert not any(tr.rule_steps().values()), tr.rule_steps()
        assert tr.mode is not None and set(MODES[i] for i in np.unique(tr.mode[tr.mode >= 0])) <= \
            {"holding", "approaching", "beside"}


def test_modes_follow_the_declared_precedence() -> None:
    every, facts = sum(BIT.values()), sum(FACTS.values())
    assert mode_of(every, facts) == "giving_way_bystander"
    assert mode_of(BIT["give_way_companion"] | BIT["step_back"], facts) == "giving_way_companion"
    assert mode_of(BIT["step_back"], facts) == "stepping_back"
    assert mode_of(BIT["closing_cap"], facts) == "tandem"
    assert mode_of(0, facts & ~FACTS["forced"]) == "side_change"
    assert mode_of(0, FACTS["standing"]) == "holding"
    assert mode_of(0, 0) == "approaching"
    assert mode_of(0, FACTS["engaged"]) == "beside"
    assert {c for _, c in behaviour.MODE_TABLE} <= set(BIT) | set(FACTS) | {""}


def test_a_run_reports_time_per_mode() -> None:
    tr = _run(_script("step_back"), default_config(), "truth")
    per = tr.time_per_mode()
    assert per["stepping_back"] > 1.0 and per["holding"] > 1.0
    assert sum(per.values()) == pytest.approx(float(tr.t[-1] - tr.t[0]) + float(tr.t[1] - tr.t[0]))
