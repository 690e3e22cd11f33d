"""Everyday places (issue 14): the scenario schema, walls and bystanders in the sim, the
laser, obstacles from a scan, the formation change and the metrics that count them."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from accompany_ros.bench import suite
from accompany_ros.core import formation as fm
from accompany_ros.core.accompany import zeta_arrays
from accompany_ros.core.metrics import compute
from accompany_ros.core.params import ControllerConfig, FormationParams, config_dir
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.harness.runner import run
from accompany_ros.runtime.perception import PerceptionParams, ScanPerception
from accompany_ros.sim.pedestrians import SocialForceCrowd
from accompany_ros.sim.places import Places
from accompany_ros.sim.scenario import ScanSpec, Scenario, ScenarioError

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "pedestrians"
STRAIGHT: dict[str, Any] = {"duration": 20.0, "side": "left", "person": {"model": "straight", "start": [0.0, 0.0, 0.0]},
                            "robot": {"start": [0.0, 1.0, 0.0]}}
NO_NOISE = ScanSpec(noise=0.0)


def _sc(**extra: Any) -> Scenario:
    return Scenario.from_dict({**STRAIGHT, **extra})


# --- schema ----------------------------------------------------------------------------
@pytest.mark.parametrize("bad, where", [
    ({"wals": []}, "unknown key 'wals'"),
    ({"person": {"model": "straight", "sped": 1.0}}, "unknown key 'sped'"),
    ({"robot": {"start": [0, 1, 0], "heading": 0}}, "unknown key 'heading'"),
    ({"sensing": {"obstacles": "scan", "scan": {"range": 5}}}, "unknown key 'range'"),
    ({"pedestrians": [{"model": "social_force", "n": 2, "region": [0, 0, 1, 1], "speed": 1}]}, "unknown key 'speed'"),
    ({"sensing": {"obstacles": "lidar"}}, "sensing.obstacles"),
    ({"walls": [[0, 0, 1]]}, "walls"),
    ({"sensing": {"scan": {"angle_increment": 0.0}}}, "angle_increment"),
])
def test_schema_refuses_unknown_keys_and_bad_values(bad: dict[str, Any], where: str) -> None:
    with pytest.raises(ScenarioError, match=where) as err:
        Scenario.from_dict({**STRAIGHT, **bad})
    assert "\n" not in str(err.value)


def test_every_shipped_scenario_loads() -> None:
    folder = config_dir() / "scenarios"
    for path in [*folder.glob("*.yaml"), *(folder / "suite").glob("*.yaml")]:
        if path.stem in ("zara01_track", "ucy_crowd") and not DATA.is_dir():
            continue
        if path.stem == "ucy_crowd":
            Scenario.from_dict(__import__("yaml").safe_load(path.read_text()), DATA)
        else:
            Scenario.load(path)


def test_nothing_shipped_points_at_the_shared_data_except_the_documented_track() -> None:
    for path in (config_dir() / "scenarios" / "suite").glob("*.yaml"):
        assert "shared" not in path.read_text(), path


def test_waypoint_path_and_stop() -> None:
    sc = _sc(person={"model": "path", "points": [[0, 0], [10, 0], [10, 5]], "stop": {"at": 3.0, "hold": 2.0}})
    walk = sc.person_model()
    assert walk.state(4.0).x == pytest.approx(walk.state(3.0).x)  # standing
    assert walk.state(4.0).vx == 0.0
    assert walk.state(5.5).x == pytest.approx(3.5, abs=1e-6)  # walks on from where they stood
    end = walk.state(walk.duration + 1.0)
    assert (end.x, end.y) == pytest.approx((10.0, 5.0), abs=0.05)
    assert end.th == pytest.approx(math.pi / 2, abs=0.05)


# --- sim world: laser and bystanders -------------------------------------------------------------
def _beam(ranges: np.ndarray, angle: float, spec: ScanSpec = NO_NOISE) -> float:
    return float(ranges[int(round((angle + math.pi) / spec.angle_increment)) % len(ranges)])


def test_laser_sees_walls_posts_and_the_person() -> None:
    sc = _sc(walls=[[-5, 1.5, 5, 1.5]], obstacles=[[3.0, 0.0, 0.3]])
    pl = Places(sc)
    r = pl.scan(Pose(0.0, 0.0, 0.0), PersonState(0.0, -1.0, 0.0), NO_NOISE)
    assert _beam(r, 0.0) == pytest.approx(2.7)  # the post's near edge
    assert _beam(r, math.pi / 2) == pytest.approx(1.5)  # the wall
    assert _beam(r, -math.pi / 2) == pytest.approx(0.8)  # the person's body (0.2 m)
    assert math.isinf(_beam(r, math.pi))  # nothing behind within range
    turned = pl.scan(Pose(0.0, 0.0, math.pi / 2), None, NO_NOISE)  # ranges are in the robot frame
    assert _beam(turned, 0.0) == pytest.approx(1.5)


def test_social_force_walkers_are_seeded_cross_and_keep_off_a_standing_robot() -> None:
    a, b = SocialForceCrowd(5, 7, (0.0, -4.0, 8.0, 4.0)), SocialForceCrowd(5, 7, (0.0, -4.0, 8.0, 4.0))
    start = a.state()[:, :2].copy()
    robot = np.array([[4.0, 0.0, 0.3]])
    closest = math.inf
    for k in range(1, 1001):
        a.step(k * 0.01, 0.01, robot, np.zeros((0, 4)))
        b.step(k * 0.01, 0.01, robot, np.zeros((0, 4)))
        closest = min(closest, float(np.min(np.hypot(*(a.state()[:, :2] - robot[0, :2]).T))))
    assert np.array_equal(a.state(), b.state())
    moved = a.state()[:, :2] - start
    assert np.all(np.hypot(*moved.T) > 3.0)  # they walked across
    assert closest > 0.25 + 0.3  # never into the robot


# --- perception -------------------------------------------------------------------------------------
def _scan(pl: Places, robot: Pose, person: PersonState | None, spec: ScanSpec = NO_NOISE) -> np.ndarray:
    return pl.scan(robot, person, spec)


def _take(per: ScanPerception, t: float, robot: Pose, ranges: np.ndarray, person: PersonState | None,
          inc: float = NO_NOISE.angle_increment) -> str | None:
    return per.on_scan(t, robot, ranges, -math.pi, inc, 0.05, 8.0, None if person is None else (person.x, person.y))


def test_a_wall_becomes_points_a_post_a_disc_and_the_person_is_left_out() -> None:
    sc = _sc(walls=[[-4, 1.2, 6, 1.2]], obstacles=[[3.0, -0.5, 0.3]])
    robot, person = Pose(0.0, 0.0, 0.0), PersonState(0.0, -1.0, 0.0)
    per = ScanPerception()
    assert _take(per, 0.0, robot, _scan(Places(sc), robot, person), person) is None
    obs = per.obstacles(0.0, robot, 0.0, 0.3)
    near_wall = obs[np.abs(obs[:, 1] - 1.2) < 0.1]
    assert len(near_wall) > 20 and np.all(near_wall[:, 2] <= PerceptionParams().point_radius + 1e-9)
    # nothing reaches into the free space between the wall and the robot
    assert np.all(obs[:, 1] - obs[:, 2] > 1.0) | np.all(obs[:, 1] < 0.5) or \
        np.all((obs[:, 1] - obs[:, 2] > 1.0) | (obs[:, 1] + obs[:, 2] < 0.5))
    post = obs[np.hypot(obs[:, 0] - 3.0, obs[:, 1] + 0.5) < 0.4]
    assert len(post) == 1 and post[0, 2] == pytest.approx(0.3, abs=0.08)
    assert np.all(np.hypot(obs[:, 0] - person.x, obs[:, 1] - person.y) > 0.4)


def test_a_bad_scan_is_refused_the_last_good_one_expires_and_a_huge_scan_is_decimated() -> None:
    sc = _sc(obstacles=[[2.0, 0.0, 0.3]])
    robot = Pose(0.0, 0.0, 0.0)
    per = ScanPerception(PerceptionParams(max_age=0.5, max_beams=1440))
    good = _scan(Places(sc), robot, None)
    assert _take(per, 0.0, robot, good, None) is None
    assert _take(per, 0.1, robot, good, None, inc=float("nan")) == "bad_scan"
    assert _take(per, 0.1, robot, good, None, inc=0.0) == "bad_scan"
    assert len(per.obstacles(0.3, robot, 0.0, 0.3)) == 1  # still the good scan's post
    assert len(per.obstacles(0.6, robot, 0.0, 0.3)) == 0  # expired
    fine = ScanSpec(angle_increment=2.0 * math.pi / 100_000, noise=0.0)
    huge = Places(sc).scan(robot, None, fine)
    assert len(huge) >= 99_999
    assert _take(per, 0.7, robot, huge, None, inc=fine.angle_increment) is None
    post = per.obstacles(0.7, robot, 0.0, 0.3)
    assert len(post) == 1 and post[0, 0] - post[0, 2] == pytest.approx(1.7, abs=0.03)  # nearest return kept


def test_a_walker_is_tracked_with_its_velocity_and_predicted_on_the_robots_way() -> None:
    robot = Pose(0.0, 0.0, 0.0)
    per = ScanPerception()
    for k in range(12):  # a walker crossing 3 m ahead at 1 m/s, scanned at 10 Hz
        t = 0.1 * k
        sc = _sc(obstacles=[[3.0, -2.0 + 1.0 * t, 0.25]])
        _take(per, t, robot, _scan(Places(sc), robot, None), None)
    movers = per._movers(1.1)
    assert len(movers) == 1
    assert (movers[0].vx, movers[0].vy) == pytest.approx((0.0, 1.0), abs=0.25)
    obs = per.obstacles(1.1, robot, 1.5, 0.3)  # robot driving at it at 1.5 m/s
    assert len(obs) == 2  # the walker now and where the two would meet
    ahead = obs[np.argmax(obs[:, 1])]
    assert ahead[1] > -0.9 + 0.2


# --- formation ------------------------------------------------------------------------------------------
def test_blocked_sees_the_slot_and_the_way_to_it() -> None:
    person = np.array([[0.0, 0.0], [0.0, 0.0]])
    slot = np.array([[0.0, 1.0], [0.0, 1.0]])
    assert not fm.blocked(person, slot, np.array([[0.0, 1.6, 0.1]]), 0.4).any()
    assert fm.blocked(person[:1], slot[:1], np.array([[0.0, 1.3, 0.1]]), 0.4).all()  # the slot
    assert fm.blocked(person[:1], slot[:1], np.array([[0.3, 0.5, 0.02]]), 0.4).all()  # between person and slot


def _band_frac(traj: Any) -> float:
    rho = np.hypot(*(traj.robot[:, :2] - traj.person[:, :2]).T)
    return float(np.mean((rho >= 0.6) & (rho <= 1.2)))


def test_open_space_is_the_papers_controller() -> None:
    sc = _sc(obstacles=[[8.0, 2.2, 0.3]])  # a post well beside the path
    on = run(sc, ControllerConfig())
    off = run(sc, dataclasses.replace(ControllerConfig(), formation=FormationParams(enabled=False)))
    assert not on.forced.any()
    assert np.array_equal(on.robot, off.robot) and np.array_equal(on.cmd, off.cmd)


def test_a_narrow_corridor_is_passed_in_tandem_and_the_robot_comes_back_beside() -> None:
    sc = _sc(walls=[[6.0, 0.7, 14.0, 0.7], [6.0, -0.7, 14.0, -0.7]], duration=24.0)
    tr = run(sc, ControllerConfig())
    m = tr.metrics()
    assert m.collisions == 0 and m.min_obstacle_clearance > 0.1
    inside = (tr.person[:, 0] > 8.0) & (tr.person[:, 0] < 13.0)
    z = zeta_arrays(tr.robot, tr.person)
    assert np.all(np.abs(np.abs(z[inside, 1]) - math.pi) < 0.4)  # behind the person in the corridor
    assert tr.forced[inside].all()
    assert m.t_uc - m.t_forced == pytest.approx(0.0, abs=1e-9)
    assert abs(z[-1, 0] - 1.0) < 0.1 and abs(z[-1, 1] - math.pi / 2) < 0.2  # beside again, same side


def test_a_wall_on_the_robots_side_makes_it_change_side_round_the_persons_back() -> None:
    # the person walks 0.6 m from a long wall on their left: no room on the left for long
    sc = _sc(walls=[[4.0, 0.6, 30.0, 0.6]], duration=25.0)
    tr = run(sc, ControllerConfig())
    z = zeta_arrays(tr.robot, tr.person)
    assert tr.metrics().collisions == 0
    assert abs(z[-1, 1] + math.pi / 2) < 0.2  # on the right at the end
    # while changing side it never passed in front of the person
    ahead = (tr.robot[:, 0] - tr.person[:, 0]) * np.cos(tr.person[:, 2]) + \
        (tr.robot[:, 1] - tr.person[:, 1]) * np.sin(tr.person[:, 2])
    crossing = np.flatnonzero(np.diff(np.sign(z[:, 1])) != 0)
    assert len(crossing) >= 1 and np.all(ahead[crossing] < 0.0)


def test_a_post_exactly_on_the_figure8_path_costs_only_forced_time() -> None:
    tr = run(Scenario.load_named("figure8_post_on_path"), ControllerConfig())
    m = tr.metrics()
    assert m.collisions == 0
    assert np.sum(tr.forced) > 100  # the post forces a change to tandem and back
    assert m.t_uc - m.t_forced == pytest.approx(0.0, abs=1e-9)


# --- metrics -------------------------------------------------------------------------------------------
def test_walls_and_bystanders_count_in_the_metrics_and_forced_time_is_apart() -> None:
    t = np.arange(0.0, 4.0, 0.01)
    n = len(t)
    person = np.column_stack([t, np.zeros(n), np.zeros(n)])
    robot = np.column_stack([t, np.ones(n), np.zeros(n)])
    robot[200:250, 1] = 1.6  # 0.5 s out of the band, into the wall at y = 1.8 (0.3 m robot)
    cmd = np.zeros((n, 2))
    walls = np.array([[0.0, 1.8, 10.0, 1.8]])
    bys = np.full((n, 1, 2), np.nan)
    bys[300:, 0] = (3.0, 1.7)  # appears near the robot's path
    forced = np.zeros(n, dtype=bool)
    forced[190:240] = True
    m = compute(t, robot, person, cmd, "left", 1.0, None, 0.3, walls=walls, bystanders=bys, forced=forced)
    assert m.min_obstacle_clearance == pytest.approx(-0.1)
    assert m.collisions == 1
    assert m.t_uc == pytest.approx(0.5, abs=0.011)
    assert m.t_forced == pytest.approx(0.4, abs=0.011)
    assert m.min_bystander_distance == pytest.approx(0.7 - 0.25 - 0.3, abs=0.02)


# --- suite ----------------------------------------------------------------------------------------------------
def test_suite_runs_report_the_issues_fields() -> None:
    res = suite.suite(ControllerConfig(), 0, None, 1, ("doorway_0_9", "ucy_crowd"), (("admittance", "bd"),), ("centres",))
    (r,) = res["runs"]
    for key in ("scenario", "method", "avoidance", "sensing", "success", "t_uc", "t_forced", "collisions",
                "min_person_distance", "min_bystander_distance", "v_rms"):
        assert key in r
    assert set(r["v_rms"]) == {"v", "w"}
    assert r["success"] and r["collisions"] == 0 and r["t_uc"] == pytest.approx(r["t_forced"])
    assert res["success_rate"] == {"admittance+bd": 1.0}
    assert res["skipped"] == ["ucy_crowd: skipped, it replays crowds_zara01.txt (give --data DIR)"]
