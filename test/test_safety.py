"""Safety limiter (no ROS): every method and avoidance term behind it keeps the hard minima
and the limits on the figure-8 with the paper's Table 4 placements."""

from __future__ import annotations

import dataclasses
import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from accompany_ros.bench import tables
from accompany_ros.core.avoidance import clearance
from accompany_ros.core.config import default_config
from accompany_ros.core.limits import stopping_speed
from accompany_ros.core.params import METHODS, LimitParams
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.harness.runner import run
from accompany_ros.runtime.safety import SafetyLimiter, SafetyParams

CFG = default_config()
SAFETY = SafetyParams()
EPS = 1e-9


def _limiter(params: SafetyParams = SAFETY, limits: LimitParams = CFG.limits) -> SafetyLimiter:
    return SafetyLimiter(params, limits, CFG.robot_radius)


def test_stopping_speed_brakes_within_the_gap() -> None:
    for gap in (0.01, 0.1, 0.5, 2.0):
        v = stopping_speed(gap, 1.5, 0.15)
        assert abs(v * 0.15 + v * v / 3.0 - gap) < 1e-9
    assert stopping_speed(-0.1, 1.5, 0.15) == 0.0


def test_only_the_direction_of_motion_limits_and_no_motion_is_created() -> None:
    robot = Pose(0.0, 0.0, 0.0)
    ahead = np.array([[0.7, 0.0, 0.3]])  # 0.1 m edge clearance: inside obstacle_min + buffer
    s = _limiter()
    s.reset(1.0, 0.0)
    v, _ = s(1.0, 0.0, 0.01, robot, None, ahead)
    assert v < 1.0 and s.status.limiting == "obstacle"
    s = _limiter(limits=LimitParams(v_min=-0.5))
    s.reset(-0.3, 0.0)
    assert s(-0.3, 0.0, 0.01, robot, None, ahead)[0] == -0.3  # backing away is free
    s = _limiter()
    assert s(0.0, 0.5, 0.01, robot, None, ahead) == (0.0, 0.08)  # turning in place; dw_max 8 rad/s^2
    person = PersonState(0.5, 0.0, 0.0)  # 0.5 m ahead, person_min 0.45 + buffer 0.05
    s = _limiter()
    s.reset(0.5, 0.0)
    assert s(0.5, 0.0, 0.01, robot, person)[0] == pytest.approx(0.48)  # braking at a_max from 0.5
    assert s.status.v_cap == 0.0 and s.status.limiting == "person"


def test_the_limiter_owns_the_reverse_bound() -> None:
    """Whatever the control law asks, no command backs faster than safety.reverse_max,
    and the clearance rule caps a reverse toward what is behind (here the person)."""
    robot = Pose(0.0, 0.0, 0.0)
    s = _limiter()
    s.reset(-SAFETY.reverse_max, 0.0)
    assert s(-3.0, 0.0, 0.01, robot, None)[0] == pytest.approx(-SAFETY.reverse_max)
    s = _limiter(dataclasses.replace(SAFETY, reverse_max=0.0))
    s.reset(0.0, 0.0)
    assert s(-1.0, 0.0, 0.01, robot, None)[0] == 0.0  # 0: never reverse
    behind = PersonState(-0.5, 0.0, 0.0)  # at the hard minimum plus buffer, behind the robot
    s = _limiter()
    s.reset(-0.5, 0.0)
    assert s(-0.5, 0.0, 0.01, robot, behind)[0] > -0.5 and s.status.limiting == "person"


def test_a_person_walking_toward_the_robot_uses_up_the_budget() -> None:
    robot = Pose(0.0, 0.0, 0.0)
    still, coming = PersonState(1.5, 0.0, math.pi), PersonState(1.5, 0.0, math.pi, vx=-1.0)
    a, b = _limiter(), _limiter()
    a.reset(2.0, 0.0)
    b.reset(2.0, 0.0)
    a(2.0, 0.0, 0.01, robot, still)
    b(2.0, 0.0, 0.01, robot, coming)
    assert b.status.v_cap == pytest.approx(a.status.v_cap - 1.0)


def test_non_finite_command_and_limits() -> None:
    s = _limiter()
    s.reset(1.0, 1.0)
    assert s(math.nan, 1.0, 0.01, Pose(0.0, 0.0, 0.0), None) == (pytest.approx(0.98), pytest.approx(0.92))
    s = _limiter(limits=LimitParams(v_max=1.0, w_max=0.5))
    for _ in range(500):
        v, w = s(5.0, -5.0, 0.01, Pose(0.0, 0.0, 0.0), None)
    assert (v, w) == (1.0, -0.5)


def _check_run(method: str, avoidance: str, placement: tuple[float, float]) -> tuple[float, float]:
    cfg = dataclasses.replace(CFG, method=method, avoidance=avoidance)
    obs = np.array([[placement[0], placement[1], tables.OBSTACLE_RADIUS]])
    sc = tables.figure8_scenario((0.0, cfg.rho_d, 0.0)).with_obstacles(obs)
    log = run(sc, cfg, safety=SafetyLimiter(SAFETY, cfg.limits, cfg.robot_radius))
    lim = cfg.limits
    v, w = log.cmd[:, 0], log.cmd[:, 1]
    assert v.max() <= lim.v_max + EPS and v.min() >= lim.v_min - EPS and np.abs(w).max() <= lim.w_max + EPS
    acc = np.abs(np.diff(log.cmd, axis=0)) / np.diff(log.t)[:, None]
    # from rest at t = 0 (the base starts still) to the end, including the first step
    acc0 = np.abs(log.cmd[0]) / (log.t[1] - log.t[0])
    assert max(acc[:, 0].max(), acc0[0]) <= lim.a_max + 1e-6 and max(acc[:, 1].max(), acc0[1]) <= lim.dw_max + 1e-6
    rho = np.hypot(*(log.robot[:, :2] - log.person[:, :2]).T)
    clear = clearance(log.robot[:, :2], obs, cfg.robot_radius)
    return float(rho.min()), float(clear.min())


@pytest.mark.slow  # the paper's ten placements for every method: about a minute
def test_every_method_keeps_the_minima_on_the_paper_placements() -> None:
    jobs = [(m, a, p) for m in METHODS for a in tables.TABLE4_METHODS for p in tables.snap_paper_placements(CFG)]
    with ProcessPoolExecutor(max_workers=min(os.cpu_count() or 1, 4)) as ex:  # 120 runs of 60 s
        results = list(ex.map(_check_run, *zip(*jobs, strict=True)))
    worst: dict[tuple[str, str], tuple[float, float]] = {}
    for (m, a, _), (rho, clear) in zip(jobs, results, strict=True):
        r0, c0 = worst.get((m, a), (math.inf, math.inf))
        worst[m, a] = (min(r0, rho), min(c0, clear))
    # never inside the intimate zone, never touching an obstacle (the hard minimum kept)
    bad = {k: v for k, v in worst.items() if v[0] < SAFETY.person_min or v[1] < SAFETY.obstacle_min}
    assert not bad, bad


def test_shipped_yaml_carries_the_safety_defaults() -> None:
    from accompany_ros.core.params import build, config_dir, read_ros_params

    flat = read_ros_params(config_dir() / "controller.yaml", "controller")
    got = build(SafetyParams, {k[len("safety."):]: v for k, v in flat.items() if k.startswith("safety.")})
    assert got == SafetyParams() and sum(k.startswith("safety.") for k in flat) == len(dataclasses.fields(SafetyParams))
