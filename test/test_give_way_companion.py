"""Giving way to the companion, the accompanied person (core/give_way_companion.py): the check alone, closed loop
on a unicycle at the acceleration limits, through the controller on Table 3's start in
the person's path, and the safety limiter's part."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from accompany_ros.bench import tables
from accompany_ros.core.config import default_config
from accompany_ros.core.give_way_companion import GiveWayCompanion
from accompany_ros.core.limits import Limiter
from accompany_ros.core.metrics import INTIMATE
from accompany_ros.core.params import ControllerConfig, GiveWayCompanionParams, LimitParams
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.harness.runner import run
from accompany_ros.runtime.safety import SafetyLimiter, SafetyParams

NONE = np.zeros((0, 3))
DT = 0.01


def _rule() -> GiveWayCompanion:
    return GiveWayCompanion(GiveWayCompanionParams(), LimitParams(), intimate_radius=INTIMATE, robot_radius=0.3)


def _closed_loop(person_y0: float, obstacles: np.ndarray, give_way: bool) -> tuple[float, float]:
    """A robot at the origin facing +x holds (the follower asks for (0, 0)) while a
    person walks +y at 1.2 m/s from (0, person_y0) straight through where it stands.
    Returns the closest approach to the person and to the obstacles (edge to edge)."""
    mw, lim = _rule(), Limiter(LimitParams())
    lim.reset(0.0, 0.0)
    x = y = th = 0.0
    v = w = 0.0
    closest, clear = math.inf, math.inf
    for k in range(300):
        py = person_y0 + 1.2 * DT * k
        person = PersonState(0.0, py, math.pi / 2, 0.0, 1.2, 0.0)
        robot = Pose(x, y, th)
        cmd = mw(DT, robot, (v, w), person, 0.0, 0.0, lim.prev or (v, w), Pose(-1.0, py, math.pi / 2),
                 (0.0, 1.2, 0.0), obstacles) if give_way else None
        v, w = lim(*(cmd or (0.0, 0.0)), DT)
        th += w * DT
        x, y = x + v * math.cos(th) * DT, y + v * math.sin(th) * DT
        closest = min(closest, math.hypot(x, y - py))
        for ox, oy, r in obstacles:
            clear = min(clear, math.hypot(x - ox, y - oy) - r - 0.3)
    return closest, clear


def test_a_person_walking_into_a_holding_robot_is_made_way_for() -> None:
    held, _ = _closed_loop(-1.8, NONE, give_way=False)
    assert held < 0.05  # the person walks through a robot that holds
    made, _ = _closed_loop(-1.8, NONE, give_way=True)
    assert made >= INTIMATE


def test_the_way_out_keeps_clear_of_a_post() -> None:
    post = np.array([[1.0, 0.0, 0.3]])  # straight ahead, where driving off would go
    made, clear = _closed_loop(-1.8, post, give_way=True)
    assert clear > 0.0
    assert made > 0.05  # it still moved, round the post's side


def test_side_by_side_walking_and_the_robots_own_approach_are_left_alone() -> None:
    mw = _rule()
    person = PersonState(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    beside = Pose(0.0, 1.0, 0.0)
    target = Pose(0.0, 1.0, 0.0)
    for _ in range(3):
        assert mw(DT, beside, (1.0, 0.0), person, 1.0, 0.0, (1.0, 0.0), target, (1.0, 0.0, 0.0), NONE) is None
    assert not mw.active
    # driving at the back of a person who walks away: braking keeps the distance, so
    # the closing is the robot's own and the safety limiter's to slow
    behind = Pose(-1.0, 0.0, 0.0)
    assert mw(DT, behind, (1.5, 0.0), person, 2.0, 0.0, (1.5, 0.0), target, (1.0, 0.0, 0.0), NONE) is None
    off = dataclasses.replace(GiveWayCompanionParams(), enabled=False)
    rule = GiveWayCompanion(off, LimitParams(), INTIMATE, 0.3)
    toward = PersonState(0.0, -1.0, math.pi / 2, 0.0, 1.2, 0.0)
    assert rule(DT, Pose(0.0, 0.0, 0.0), (0.0, 0.0), toward, 0.0, 0.0, (0.0, 0.0), target, (0.0, 1.2, 0.0),
                NONE) is None


def test_table3_start_in_the_persons_path_stays_out_of_the_intimate_zone() -> None:
    """Table 3's RIGHT start puts the robot 1 m ahead of the person on their path. The
    PID follower brakes for its place behind it and the person walks into it (0.41 m
    without making way); every method keeps out of the intimate zone with it."""
    scenario = tables.straight_scenario("right", (2.0, 0.0, 0.0))
    for method in ("admittance", "pid", "vsm"):
        cfg = dataclasses.replace(default_config(), method=method, avoidance="none")
        assert run(scenario, cfg, accel_limit=False).metrics().min_person_distance >= INTIMATE, method
    pid = dataclasses.replace(default_config(), method="pid", avoidance="none")
    off = dataclasses.replace(pid, give_way_companion=dataclasses.replace(pid.give_way_companion, enabled=False))
    assert run(scenario, off, accel_limit=False).metrics().min_person_distance < INTIMATE


def test_the_limiter_lets_a_way_out_pass_but_still_stops_for_obstacles() -> None:
    cfg = ControllerConfig()
    person = PersonState(1.0, 0.0, math.pi, -1.2, 0.0, 0.0)  # 1 m ahead, walking at the robot
    robot = Pose(0.0, 0.0, 0.0)
    limiter = SafetyLimiter(SafetyParams(), cfg.limits, cfg.robot_radius)
    limiter.reset(1.0, 0.0)
    limiter(1.0, 0.0, DT, robot, person)
    assert limiter.status.limiting == "person" and limiter.status.v_cap < 0.5
    v, _ = limiter(1.0, 0.0, DT, robot, person, giving_way_companion=True)
    assert limiter.limiter.prev is not None and v == limiter.limiter.prev[0]
    assert limiter.status.v_cap == math.inf
    post = np.array([[0.5, 0.0, 0.1]])
    limiter(1.0, 0.0, DT, robot, person, post, giving_way_companion=True)
    assert limiter.status.limiting == "obstacle" and limiter.status.v_cap < 0.5
