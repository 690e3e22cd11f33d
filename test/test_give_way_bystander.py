"""Giving way to a bystander on a collision course (core/give_way_bystander.py): the rule alone, and
closed loop with a replayed (non-reactive) walker who walks straight at the robot."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from accompany_ros.core.give_way_bystander import PERSON_MARGIN, GiveWayBystander, closest_approach
from accompany_ros.core.params import ControllerConfig, GiveWayBystanderParams
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.harness.runner import run
from accompany_ros.runtime.safety import SafetyLimiter, SafetyParams
from accompany_ros.sim.scenario import Scenario

NONE = np.zeros((0, 3))
STANDING = PersonState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _rule() -> GiveWayBystander:
    return GiveWayBystander(GiveWayBystanderParams(), robot_radius=0.3, person_min=0.45, w_max=2.0)


def test_closest_approach_of_a_head_on_walker() -> None:
    tc, miss = closest_approach(np.array([[5.0, 0.1, -1.0, 0.0, 0.25]]), Pose(0.0, 0.0, 0.0), 1.0, 10.0)
    assert tc[0] == pytest.approx(2.5) and miss[0] == pytest.approx(0.1)


def test_no_walker_or_one_walking_away_leaves_the_follower_alone() -> None:
    gw = _rule()
    robot = Pose(0.0, 1.0, 0.0)
    assert gw.step(0.0, robot, (0.0, 0.0), STANDING, robot, None, NONE) is None
    away = np.array([[2.0, 1.0, 1.2, 0.0, 0.25]])  # ahead, walking off
    assert gw.step(0.0, robot, (0.0, 0.0), STANDING, robot, away, NONE) is None
    passing = np.array([[4.0, 3.0, -1.2, 0.0, 0.25]])  # 2 m to the side of the robot
    assert gw.step(0.0, robot, (0.0, 0.0), STANDING, robot, passing, NONE) is None
    slow = np.array([[1.5, 1.0, -0.1, 0.0, 0.25]])  # slower than min_speed: not a walker
    assert gw.step(0.0, robot, (0.0, 0.0), STANDING, robot, slow, NONE) is None


def test_steps_out_of_the_lane_clear_of_the_person() -> None:
    """Walker coming at the robot along y = 1, the person standing at the origin: the way
    out leaves the walker's lane (0.25 + 0.3 + margin each side of y = 1) and the move
    there keeps out of the person's intimate zone plus PERSON_MARGIN; the robot faces the
    walker, so it backs away along their direction while it crosses."""
    gw = _rule()
    robot = Pose(0.0, 1.0, 0.0)
    walker = np.array([[2.5, 1.0, -1.2, 0.0, 0.25]])  # contact in 1.6 s
    cmd = gw.step(0.0, robot, (0.0, 0.0), STANDING, robot, walker, NONE)
    assert cmd is not None and gw.active
    keep = 0.25 + 0.3 + GiveWayBystanderParams().margin
    assert gw._side is not None and gw._side != 0
    ep = gw._way_out(robot, walker, np.array([keep]), gw._side, gw._squeeze, gw._reverse)
    assert ep is not None and abs(ep[1] - 1.0) >= keep
    for u in np.linspace(0.0, 1.0, 21):
        assert np.hypot(u * ep[0], 1.0 + u * (ep[1] - 1.0)) >= 0.45 + PERSON_MARGIN - 1e-9
    assert ep[0] < 0.0 and cmd[0] < 0.0  # backing off along the walker's direction


def test_a_post_on_the_way_out_sends_it_the_other_way() -> None:
    robot = Pose(0.0, 1.0, 0.0)
    walker = np.array([[2.5, 1.0, -1.2, 0.0, 0.25]])
    far_person = PersonState(0.0, -3.0, 0.0, 0.0, 0.0, 0.0)
    gw = _rule()
    assert gw.step(0.0, robot, (0.0, 0.0), far_person, robot, walker, NONE) is not None
    first = gw._side
    keep = np.array([0.25 + 0.3 + GiveWayBystanderParams().margin])
    ep = gw._way_out(robot, walker, keep, first or 0, gw._squeeze, gw._reverse)
    assert ep is not None
    gw = _rule()
    post = np.array([[ep[0], ep[1], 0.3]])
    assert gw.step(0.0, robot, (0.0, 0.0), far_person, robot, walker, post) is not None
    assert gw._side not in (first, None)


def _walker_file(tmp: Path, y: float, speed: float) -> Path:
    """One ETH/UCY-format pedestrian walking -x along y from x = 4 (0.4 s per 10 frames):
    they turn up 4 m away, as replayed pedestrians do when they enter the scene."""
    t = np.arange(0.0, 16.0, 0.4)
    rows = [(10 * k, 1, 4.0 - speed * tk, y) for k, tk in enumerate(t)]
    path = tmp / "walker.txt"
    path.write_text("".join(f"{f:.0f}\t{i:.0f}\t{x:.3f}\t{yy:.3f}\n" for f, i, x, yy in rows))
    return path


def _standing_person_run(tmp: Path, walker_y: float, sensing: str, give_way: bool) -> Trajectory:
    f = _walker_file(tmp, walker_y, 1.2)
    sc = Scenario.from_dict({
        "name": "walker at a standing pair", "duration": 14.0, "side": "left",
        "person": {"model": "script", "steps": [["stand", 14.0]]},
        "robot": {"start_relative": [0.0, 1.0, 0.0]},
        "pedestrians": [{"file": f.name, "ids": "all"}],
        "sensing": {"obstacles": sensing}}, tmp)
    cfg = ControllerConfig()
    cfg = dataclasses.replace(cfg, give_way_bystander=dataclasses.replace(cfg.give_way_bystander, enabled=give_way))
    return run(sc, cfg, safety=SafetyLimiter(SafetyParams(), cfg.limits, cfg.robot_radius))


@pytest.mark.parametrize("sensing", ["centres", "scan"])
def test_a_walker_heading_for_the_robot_is_given_way(tmp_path: Path, sensing: str) -> None:
    """The robot stands beside a standing person; a walker who does not swerve walks
    along the robot's line. Without the rule, seen by a laser, the robot stays and is
    walked into (with exact centres BD alone swerves in time since its zero-distance
    guard, so the counterfactual is checked with the scan only)."""
    tr = _standing_person_run(tmp_path, 1.0, sensing, True)
    m = tr.metrics()
    assert m.collisions == 0
    assert m.min_bystander_distance > 0.1
    assert m.min_person_distance > 0.45
    assert m.t_forced > 0.0  # the time it was away counts as forced
    end = np.hypot(tr.robot[-1, 0] - tr.person[-1, 0], tr.robot[-1, 1] - tr.person[-1, 1])
    assert abs(end - 1.0) < 0.5  # back near the person (a standing target is held within 0.5 m)
    if sensing == "scan":
        assert _standing_person_run(tmp_path, 1.0, sensing, False).metrics().collisions > 0


def test_a_walker_passing_clear_is_not_given_way(tmp_path: Path) -> None:
    tr = _standing_person_run(tmp_path, 2.5, "centres", True)  # passes 1.5 m beyond the robot
    assert tr.forced is not None and not tr.forced.any()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12, 13])
def test_held_out_oncoming_walkers_are_never_walked_into(seed: int) -> None:
    """A scenario held out of the suite (the rule is not tuned on ucy_crowd): social-force
    walkers up and down the pair's path; the robot never touches one, never comes within
    the suite's 0.2 m of one, nor into the person's intimate zone."""
    sc = Scenario.load_named("oncoming_walkers")
    sc = dataclasses.replace(sc, seed=seed, pedestrians=({**sc.pedestrians[0], "seed": seed},))
    cfg = ControllerConfig()
    m = run(sc, cfg, safety=SafetyLimiter(SafetyParams(), cfg.limits, cfg.robot_radius)).metrics()
    assert m.collisions == 0
    assert m.min_bystander_distance >= 0.2
    assert m.min_person_distance >= 0.45


def _out_of_the_lane(walker_v: tuple[float, float]) -> tuple[float, float] | None:
    """Commit to a walker with the robot in their lane, then (within ``hold``) ask again
    with the robot out of it on the side chosen (1.0 m off the line, beyond keep +
    RELEASE + margin); the person is 2.2 m to the -y side, walking +x at 1 m/s."""
    gw = _rule()
    person = PersonState(0.0, -2.2, 0.0, 1.0, 0.0)
    u = np.array(walker_v) / np.hypot(*walker_v)
    start = np.array([1.0, 0.0])
    walker = np.array([[*(start - 2.5 * u), *walker_v, 0.25]])
    assert gw.step(0.0, Pose(float(start[0]), float(start[1]), 0.0), (0.0, 0.0), person, Pose(0.0, -1.2, 0.0), walker, NONE) is not None
    assert gw._side in (1, -1)
    out = start + gw._side * 1.0 * np.array([-u[1], u[0]])
    walker = walker + np.array([[*(0.1 * np.array(walker_v)), 0.0, 0.0, 0.0]])
    return gw.step(0.1, Pose(float(out[0]), float(out[1]), 0.0), (0.0, 0.0), person, Pose(0.0, -1.2, 0.0), walker, NONE)

def test_out_of_an_oncoming_walkers_lane_it_keeps_the_persons_pace() -> None:
    """A pair gives way together: out of the lane of a walker coming along the pair's
    line the robot walks on with the person along the lane (1/K_V ahead: at their speed)
    instead of standing while the person walks away from it."""
    cmd = _out_of_the_lane((-1.2, 0.0))
    assert cmd is not None and cmd[0] == pytest.approx(1.0, abs=0.05) and abs(cmd[1]) < 0.1


def test_out_of_a_crossing_walkers_lane_it_does_not_walk_back_into_it() -> None:
    """The person's pace counts only along the walker's lane: for a walker crossing the
    pair's line the person's velocity is across the lane, so the robot waits outside it."""
    cmd = _out_of_the_lane((0.0, -1.2))
    assert cmd is not None and abs(cmd[0]) < 0.05
