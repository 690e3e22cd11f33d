"""The formation's reach pre-filter (:meth:`Formation._in_reach`) is exact: the slot
check on the obstacles it keeps says what the check on all of them says, and an empty
result means neither side's slot is blocked. Random scenes of posts and wall points
near and far, walking and standing persons, straight and turning walks; the obstacles
it drops are checked to be out of reach of every tested segment."""

from __future__ import annotations

import math

import numpy as np

from accompany_ros.core import formation as fm
from accompany_ros.core.accompany import PersonState, Pose
from accompany_ros.core.params import FormationParams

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
