"""Giving way to the companion, the accompanied person (core/give_way_companion.py): the check alone, closed loop
on a unicycle at the acceleration limits, through the controller on Table 3's start in
the person's path, and the safety limiter's part."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.bench import tables
from accompany_ros.core.config import default_config
from accompany_ros.core.give_way_companion import GiveWayCompanion
from accompany_ros.core.limits import Limiter
from accompany_ros.core.metrics import INTIMATE
from accompany_ros.core.params import ControllerConfig, GiveWayCompanionParams, LimitParams
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.harness.runner import run
from accompany_ros.runtime.safety import NO_OBSTACLES, SafetyLimiter, SafetyParams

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
    """Rule way_out, the limiter's own: a person 1 m ahead walks at the robot at 1.2 m/s.
    Driving at them is capped; driving off their line at 45 degrees keeps more distance
    than the capped command (which stands in their way), and no less should they stop at
    STOP_DECEL, so the person does not cap it; a post still does, and with the switch off
    the person caps it too. A way out that is worse should the person stop is capped."""
    cfg = ControllerConfig()
    person = PersonState(1.0, 0.0, math.pi, -1.2, 0.0, 0.0)

    def limited(th: float, params: SafetyParams | None = None,
                obstacles: NDArray[np.float64] = NO_OBSTACLES) -> SafetyLimiter:
        limiter = SafetyLimiter(params or SafetyParams(), cfg.limits, cfg.robot_radius)
        limiter.reset(0.5, 0.0)
        limiter(1.0, 0.0, DT, Pose(0.0, 0.0, th), person, obstacles)
        return limiter

    at = limited(0.0)
    assert at.status.limiting == "person" and at.status.v_cap < 0.5 and not at.status.way_out
    off_line = limited(math.pi / 4)
    assert off_line.status.way_out and off_line.status.v_cap == math.inf
    assert off_line.limiter.prev is not None and off_line.limiter.prev[0] > 0.5  # accelerating away
    switched_off = limited(math.pi / 4, SafetyParams(way_out_horizon=0.0))
    assert switched_off.status.limiting == "person" and not switched_off.status.way_out
    post = limited(math.pi / 4, obstacles=np.array([[0.4, 0.4, 0.1]]))
    assert post.status.limiting == "obstacle" and post.status.v_cap < 0.5
    # a slower walker 0.8 m ahead: driving off at -40 degrees keeps more distance should
    # they walk on (0.33 against 0.14 m) but less should they stop (0.37 against 0.39 m)
    slower = PersonState(0.8, 0.0, math.pi, -0.6, 0.0, 0.0)
    refused = SafetyLimiter(SafetyParams(), cfg.limits, cfg.robot_radius)
    refused.reset(0.5, 0.0)
    refused(1.0, 0.0, DT, Pose(0.0, 0.0, math.radians(-40.0)), slower)
    assert refused.status.limiting == "person" and not refused.status.way_out
    # a stale person on the stop path: the cap is never lifted there
    stopping = SafetyLimiter(SafetyParams(), cfg.limits, cfg.robot_radius)
    stopping.reset(0.5, 0.0)
    stopping(0.5, 0.0, DT, Pose(0.0, 0.0, math.pi / 4), person, braking=True)
    assert not stopping.status.way_out
