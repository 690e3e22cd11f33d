"""Obstacle avoidance behaviour (no ROS)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from accompany_ros.bench.tables import OBSTACLE_RADIUS, figure8_scenario, snap_paper_placements
from accompany_ros.core.accompany import predict
from accompany_ros.core.avoidance import clear_target
from accompany_ros.core.avoidance.apf import apf_term
from accompany_ros.core.avoidance.bd import BDAvoider
from accompany_ros.core.avoidance.vsm import vsm_term
from accompany_ros.core.config import default_config
from accompany_ros.core.metrics import trial_verdict
from accompany_ros.core.params import APFParams, BDParams, VSMAvoidParams
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.harness.runner import run

ROBOT = Pose(0.0, 0.0, 0.0)


def test_bd_turns_away_and_ignores_what_is_behind_or_beside() -> None:
    bd = BDAvoider(BDParams())
    _, w_left = bd(ROBOT, np.array([[1.5, 0.3, 0.3]]), 0.3)  # ahead, slightly left: turn right
    bd.reset()
    _, w_right = bd(ROBOT, np.array([[1.5, -0.3, 0.3]]), 0.3)
    assert w_left < 0.0 < w_right
    bd.reset()
    assert bd(ROBOT, np.array([[-1.0, 0.0, 0.3]]), 0.3) == (0.0, 0.0), "behind"
    bd.reset()
    assert bd(ROBOT, np.array([[0.5, 1.6, 0.3]]), 0.3) == (0.0, 0.0), "beside, off the robot's course"
    bd.reset()
    assert bd(ROBOT, np.array([[4.0, 0.0, 0.3]]), 0.3) == (0.0, 0.0), "beyond d_s"


def test_bd_passes_on_the_side_away_from_the_person_and_keeps_it() -> None:
    bd = BDAvoider(BDParams())
    # the person walks alongside on the robot's right, too close to the post to pass between
    walk = predict(PersonState(0.0, -1.0, 0.0, 1.0, 0.0), "left", 1.0, 3.0, 0.1)

    def pair() -> tuple[np.ndarray, np.ndarray]:
        return walk

    _, w = bd(ROBOT, np.array([[1.5, -0.05, 0.3]]), 0.3, pair)
    assert w > 0.0, "turn left, away from the person, although the post is slightly right"
    # the side stays committed as the bearing changes sign while passing
    _, w2 = bd(Pose(0.5, 0.2, 0.4), np.array([[1.5, -0.05, 0.3]]), 0.3, pair)
    assert w2 >= 0.0
    # a post 1.1 m out beside the path is passed on the path's (the person's) side
    bd.reset()
    _, w3 = bd(ROBOT, np.array([[1.5, 0.55, 0.3]]), 0.3, pair)
    assert w3 < 0.0


def test_bd_side_does_not_flip_with_a_path_through_the_post() -> None:
    """A predicted target path 0.2 or 0.3 m off a post's centre runs through the inflated
    post either way: eq 14 picks the side, so centimetres of prediction error cannot flip
    it. Only a path clear of the post (0.75 m off) sets the side."""
    post = np.array([[1.5, -0.05, 0.3]])  # slightly right of the heading: eq 14 turns left
    person = np.column_stack([np.linspace(0.0, 3.0, 31), np.full(31, -3.0)])  # far enough to pass between

    def w_for(target_y: float) -> float:
        target = np.column_stack([np.linspace(0.0, 3.0, 31), np.full(31, target_y)])
        bd = BDAvoider(BDParams())
        return bd(ROBOT, post, 0.3, lambda: (person, target))[1]

    assert w_for(-0.25) > 0.0 and w_for(-0.35) > 0.0, "through the post: eq 14's side, both times"
    assert w_for(-0.8) < 0.0, "clear of the post on the right: the path's side"


def test_apf_and_vsm_push_away() -> None:
    obs = np.array([[0.9, 0.2, 0.3]])
    for dv, dw in (apf_term(ROBOT, obs, 0.3, APFParams()), vsm_term(ROBOT, obs, 0.3, VSMAvoidParams())):
        assert dv < 0.0 and dw < 0.0, "slow down and turn right, away from a post ahead-left"


def test_apf_and_vsm_with_a_committed_side_turn_that_way_even_dead_ahead() -> None:
    """From the centre a post dead ahead only brakes (no turn: a local minimum); pushed
    from its far edge the robot turns toward the committed side, whichever it is."""
    obs = np.array([[0.9, 0.0, 0.3]])
    for term, p in ((apf_term, APFParams()), (vsm_term, VSMAvoidParams())):
        assert abs(term(ROBOT, obs, 0.3, p)[1]) < 1e-9
        _, w_left = term(ROBOT, obs, 0.3, p, {0: (0.0, 1.0)})  # pass with the post on the right
        _, w_right = term(ROBOT, obs, 0.3, p, {0: (0.0, -1.0)})
        assert w_left > 0.0 > w_right


def test_committed_side_for_apf_is_bds_and_kept() -> None:
    """APF with committed_side uses BD's side rule: away from the person when the gap on
    their side cannot take the robot (the person walks just right of the post)."""
    bd = BDAvoider(BDParams())
    person = PersonState(-1.0, -0.6, 0.0, 1.0, 0.0, 0.0)
    obs = np.array([[1.0, -0.1, 0.3]])
    pair = lambda: predict(person, "left", 1.0, 3.0, 0.1)  # noqa: E731
    first = bd.commit(Pose(0.0, 0.1, 0.0), obs, 0.3, pair, 1.5)
    again = bd.commit(Pose(0.3, 0.05, 0.0), obs, 0.3, pair, 1.5)
    assert first[0][1] > 0.0 and first == {0: first[0]} and again[0] == first[0]  # left of the post, kept


def test_clear_target_leaves_the_inflated_obstacle_on_the_committed_side() -> None:
    obs = np.array([[2.0, 0.0, 0.3]])
    keep = 0.3 + 0.3 + 0.3
    inside = Pose(2.1, 0.0, 0.0)
    radial = clear_target(inside, ROBOT, obs, 0.3, 0.3)
    assert abs(math.hypot(radial.x - 2.0, radial.y) - keep) < 1e-9
    right_of_line = Pose(2.1, -0.2, 0.0)
    left = clear_target(right_of_line, ROBOT, obs, 0.3, 0.3, {0: (0.0, 1.0)})
    assert left.y > 0.0 and abs(math.hypot(left.x - 2.0, left.y) - keep) < 1e-9, "onto the left arc"
    # a desired pose walking through the post: the target slides round the committed arc
    # level with it (no stop on the near side, no jump to the far side)
    walk = [clear_target(Pose(x, -0.1, 0.0), ROBOT, obs, 0.3, 0.3, {0: (0.0, 1.0)}) for x in np.linspace(1.2, 2.8, 33)]
    assert all(abs(p.x - x) < 1e-9 for p, x in zip(walk, np.linspace(1.2, 2.8, 33), strict=True))
    assert all(p.y > 0.0 and abs(math.hypot(p.x - 2.0, p.y) - keep) < 1e-9 for p in walk)
    assert clear_target(right_of_line, ROBOT, obs, 0.3, 0.3).y < 0.0, "radial without a side"
    outside = Pose(2.0, 1.5, 0.3)
    assert clear_target(outside, ROBOT, obs, 0.3, 0.3) == outside


@pytest.mark.slow  # the paper's ten placements with BD: several seconds
def test_bd_never_collides_on_the_paper_placements() -> None:
    cfg = dataclasses.replace(default_config(), avoidance="bd")
    for x, y in snap_paper_placements(cfg):
        obs = np.array([[x, y, OBSTACLE_RADIUS]])
        log = run(figure8_scenario((0.0, cfg.rho_d, 0.0)).with_obstacles(obs), cfg, accel_limit=True)
        v = trial_verdict(log.t, log.robot, log.person, log.side, log.rho_d, obs, log.robot_radius)
        assert not v.collision, (x, y, v.min_clearance)
        assert log.metrics().min_person_distance > 0.45, (x, y)
