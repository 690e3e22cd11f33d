"""The sampling MPC (core/planner.py): the clairvoyant bound (harness/bound.py) keeps the band
where the physics allows, every command is within the robot's limits, the causal ``mpc``
method follows a walk, and both are deterministic for a seed. All in-process."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from accompany_ros.core.config import default_config
from accompany_ros.core.controller import AccompanyController
from accompany_ros.core.metrics import COMFORT_BAND, INTIMATE, errors
from accompany_ros.core.params import BaseParams, ParameterError, build
from accompany_ros.core.planner import Planner, RobotState, constant_turn_future
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.harness.bound import run_bound
from accompany_ros.harness.runner import run_sensing
from accompany_ros.sim.scenario import Scenario

CFG = default_config()
#: walk, stop, turn about on the spot, walk back: the side's slot swings round the person
STOP_TURN: list[list[Any]] = [["walk", 5.0, 1.2], ["stand", 2.0], ["turn", math.pi], ["walk", 5.0, 1.2]]


def _scripted(steps: list[list[Any]], side: str = "left", start: tuple[float, float, float] = (0.0, 2.0, 0.0)
              ) -> Scenario:
    return Scenario.from_dict({"name": "script", "duration": 3600.0, "side": side,
                               "person": {"model": "script", "start": [0.0, 0.0, 0.0], "steps": steps},
                               "robot": {"start_relative": list(start)}})


def _rho(tr: Any) -> Any:
    return np.hypot(*(tr.robot[:, :2] - tr.person[:, :2]).T)


@pytest.mark.slow
@pytest.mark.parametrize("side", ["left", "right"])
def test_the_bound_keeps_the_band_through_a_stop_and_a_turn_about(side: str) -> None:
    start = (0.0, 2.0 if side == "left" else -2.0, 0.0)
    tr = run_bound(_scripted(STOP_TURN, side, start), CFG)
    m = tr.metrics()
    rho = _rho(tr)
    assert np.any((rho >= COMFORT_BAND[0]) & (rho <= COMFORT_BAND[1]))  # it did get there
    assert m.t_uc == 0.0
    assert m.min_person_distance > INTIMATE
    # and on the configured side once there: after the turn about too
    err = errors(tr.robot, tr.person, side, CFG.rho_d)
    settled = tr.t > 4.0
    assert np.median(np.abs(err[settled, 1])) < 0.3
    assert abs(float(np.median(err[settled, 0]))) < 0.1


@pytest.mark.slow
def test_every_command_is_within_the_limits() -> None:
    """The bound's commands as executed, and a plan as returned (before the limiter):
    speed in [v_min, v_max], |w| <= w_max, slews within a_max and dw_max."""
    lim = CFG.limits
    tr = run_bound(_scripted(STOP_TURN), CFG)
    v, w = tr.cmd[:, 0], tr.cmd[:, 1]
    dt = np.diff(tr.t)
    eps = 1e-9
    assert np.all((v >= lim.v_min - eps) & (v <= lim.v_max + eps)) and np.all(np.abs(w) <= lim.w_max + eps)
    assert np.all(np.abs(np.diff(v)) <= lim.a_max * dt + eps) and np.all(np.abs(np.diff(w)) <= lim.dw_max * dt + eps)
    assert np.max(v) > 1.0 and np.max(np.abs(w)) > 0.5  # it did drive and turn
    # one replan from rest beside a person who walks off fast: the plan is already feasible
    pl = Planner(CFG.mpc, lim, BaseParams(), CFG.rho_d, CFG.intimate_radius, "left")
    state = RobotState(Pose(0.0, 1.0, 0.0), 0.0, 0.0, (0.0, 0.0))
    person = PersonState(0.0, 0.0, 0.0, 1.8, 0.0, 0.4)
    times = CFG.mpc.step * np.arange(pl.k + 1)
    plan = pl.plan(state, constant_turn_future(person, CFG.mpc)(times)[1:])
    u = np.vstack([[0.0, 0.0], plan])
    step = CFG.mpc.step
    assert np.all((plan[:, 0] >= lim.v_min - eps) & (plan[:, 0] <= lim.v_max + eps))
    assert np.all(np.abs(plan[:, 1]) <= lim.w_max + eps)
    assert np.all(np.abs(np.diff(u[:, 0])) <= lim.a_max * step + eps)
    assert np.all(np.abs(np.diff(u[:, 1])) <= lim.dw_max * step + eps)
    assert plan[-1, 0] > 1.0  # and it does set off after them


def test_the_mpc_method_follows_a_straight_walk_in_the_band() -> None:
    sc = Scenario.from_dict({"name": "straight", "duration": 15.0, "side": "left",
                             "person": {"model": "straight", "speed": 1.2, "start": [0.0, 0.0, 0.0]},
                             "robot": {"start_relative": [0.0, 1.0, 0.0]}})
    tr = run_sensing(sc, dataclasses.replace(CFG, method="mpc"), "truth")
    m = tr.metrics()
    assert m.t_uc == 0.0 and m.min_person_distance > COMFORT_BAND[0]
    rho = _rho(tr)
    walking = (tr.t > 3.0) & (tr.t < 14.0)
    assert np.max(np.abs(rho[walking] - CFG.rho_d)) < 0.1
    err = errors(tr.robot, tr.person, "left", CFG.rho_d)
    assert np.max(np.abs(err[walking, 1])) < 0.2  # beside, on the left
    assert np.all(tr.cmd[:, 0] >= 0.0)


def test_the_mpc_method_replans_at_its_period_and_holds_the_plan_between() -> None:
    """At 100 Hz with a 0.1 s replan period and 0.1 s knots the command (before the
    limiter's slew) changes at most every tenth step."""
    ctrl = AccompanyController(dataclasses.replace(CFG, method="mpc"))
    assert ctrl.mpc is not None
    robot = Pose(0.0, 1.0, 0.0)
    cmds = []
    for i in range(30):
        t = 0.01 * i
        ctrl.step(t, robot, (1.0, 0.0), PersonState(t, 0.0, 0.0, 1.0, 0.0))
        cmds.append(ctrl.mpc.planner.plan_u[0].copy())
    changed = [i for i in range(1, 30) if not np.array_equal(cmds[i], cmds[i - 1])]
    assert changed and all(i % 10 == 0 for i in changed)


@pytest.mark.slow
def test_same_seed_same_run_other_seed_other_commands() -> None:
    sc = dataclasses.replace(_scripted([["walk", 2.0, 1.0], ["stand", 0.5], ["walk", 1.0, 1.0]], "left", (0.0, 1.0, 0.0)),
                             duration=4.0)
    a, b = run_bound(sc, CFG), run_bound(sc, CFG)
    np.testing.assert_array_equal(a.cmd, b.cmd)
    np.testing.assert_array_equal(a.robot, b.robot)
    other = run_bound(sc, CFG, dataclasses.replace(CFG.mpc, seed=1))
    assert not np.array_equal(a.cmd, other.cmd)
    mpc = dataclasses.replace(CFG, method="mpc")
    c, d = run_sensing(sc, mpc, "truth"), run_sensing(sc, mpc, "truth")
    np.testing.assert_array_equal(c.cmd, d.cmd)


def test_mpc_parameters_are_checked() -> None:
    with pytest.raises(ParameterError):
        build(type(CFG), {"mpc.samples": 8, "mpc.elites": 8})
    with pytest.raises(ParameterError):
        build(type(CFG), {"mpc.horizon": 0.0})
    assert build(type(CFG), {"method": "mpc"}).method == "mpc"
