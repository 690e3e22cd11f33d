"""The formation's reach pre-filter (:meth:`Formation._in_reach`) is exact: the slot
check on the obstacles it keeps says what the check on all of them says, and an empty
result means neither side's slot is blocked. Random scenes of posts and wall points
near and far, walking and standing persons, straight and turning walks; the obstacles
it drops are checked to be out of reach of every tested segment."""

from __future__ import annotations

import math

import numpy as np

from accompany_ros.core import formation as fm
from accompany_ros.core.params import FormationParams
from accompany_ros.core.types import PersonState, Pose

SCENES = 400


def _scene(rng: np.random.Generator) -> tuple[PersonState, Pose, np.ndarray]:
    speed = float(rng.choice([0.0, 0.1, 0.6, 1.0, 1.6]))
    th = float(rng.uniform(-math.pi, math.pi))
    w = float(rng.choice([0.0, 1e-7, 0.3, -0.8, 1.5]))
    person = PersonState(float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)), th,
                         speed * math.cos(th), speed * math.sin(th), w)
    robot = Pose(person.x + float(rng.uniform(-2.5, 2.5)), person.y + float(rng.uniform(-2.5, 2.5)), 0.0)
    n = int(rng.choice([1, 3, 12, 40]))  # a few posts, or wall points (numpy branch above FEW_ROWS)
    r = rng.choice([0.02, 0.3], size=n)
    obstacles = np.column_stack([person.x + rng.uniform(-9, 9, n), person.y + rng.uniform(-9, 9, n), r])
    return person, robot, obstacles


def test_reach_filter_never_changes_the_slot_check() -> None:
    rng = np.random.default_rng(7)
    f = fm.Formation(FormationParams(), "left", 1.0, 0.3)
    kept_some = dropped_some = 0
    for _ in range(SCENES):
        person, robot, obstacles = _scene(rng)
        near = f._in_reach(person, robot, obstacles)
        full = f._slots_blocked(person, robot, obstacles)
        if len(near):
            assert f._slots_blocked(person, robot, near) == full
            kept_some += 1
        else:
            assert full == (False, False, False)
        dropped_some += len(near) < len(obstacles)
        # each dropped obstacle alone blocks nothing
        keep = {tuple(row) for row in near.tolist()}
        for row in obstacles.tolist():
            if tuple(row) not in keep:
                assert f._slots_blocked(person, robot, np.array([row])) == (False, False, False)
    assert kept_some > SCENES // 10 and dropped_some > SCENES // 10  # both branches exercised


def test_plain_float_slot_check_answers_as_the_segment_arrays() -> None:
    """With few obstacles the slot check runs on plain floats and stops at the first
    blocked segment; it gives :func:`formation.blocked` on :meth:`Formation.slot_segments`'
    answer (own anywhere, own now, other anywhere) on scenes where the slot is often blocked."""
    rng = np.random.default_rng(11)
    f = fm.Formation(FormationParams(), "left", 1.0, 0.3)
    blocked_some = 0
    for _ in range(SCENES):
        person, robot, obstacles = _scene(rng)
        obstacles = obstacles[: fm.FEW_ROWS]
        obstacles[:, :2] = obstacles[:, :2] * 0.3 + np.array([person.x, person.y]) * 0.7  # pulled in near the pair
        starts, ends, n = f.slot_segments(person, robot)
        b = fm.blocked(starts, ends, obstacles, f.robot_radius + f.p.margin)
        expected = (bool(b[:n].any()), bool(b[0]), bool(b[n:].any()))
        assert f._slots_blocked(person, robot, obstacles) == expected
        blocked_some += expected[0]
    assert SCENES // 10 < blocked_some < SCENES - SCENES // 10  # blocked and free both exercised


def test_plain_float_tandem_filter_keeps_what_the_array_one_keeps() -> None:
    """:meth:`Formation.relevant` in tandem: the plain-float path (few obstacles) keeps
    the rows the numpy path keeps (forced by far-away padding rows, which it drops)."""
    rng = np.random.default_rng(5)
    f = fm.Formation(FormationParams(), "left", 1.0, 0.3)
    f.tandem = True
    kept = dropped = 0
    for _ in range(SCENES // 4):
        person, robot, obstacles = _scene(rng)
        th = person.th + math.pi
        f.trail.clear()
        for k in range(60, 0, -1):  # the person walked in from behind, the robot on their trail
            f.trail.append((person.x + k * fm.TRAIL_STEP * math.cos(th), person.y + k * fm.TRAIL_STEP * math.sin(th)))
        robot = Pose(person.x + 1.5 * math.cos(th), person.y + 1.5 * math.sin(th), person.th)
        few = obstacles[:4].copy()
        few[:, :2] = few[:, :2] * 0.15 + np.array([robot.x, robot.y]) * 0.85
        far = np.column_stack([np.full(fm.FEW_ROWS, 1e3), np.arange(fm.FEW_ROWS, dtype=float), np.full(fm.FEW_ROWS, 0.3)])
        plain = f.relevant(few, robot, person)
        arrays = f.relevant(np.vstack([few, far]), robot, person)
        assert plain.tolist() == arrays.tolist()
        kept += len(plain)
        dropped += len(few) - len(plain)
    assert kept and dropped
