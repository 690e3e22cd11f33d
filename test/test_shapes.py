"""The controller's obstacle markers show what the avoidance uses (runtime/shapes.py)."""

from __future__ import annotations

import numpy as np

from accompany_ros.core.types import Pose
from accompany_ros.runtime.perception import ScanPerception
from accompany_ros.runtime.shapes import ARROW_TIME, obstacle_shapes
from accompany_ros.sim.places import Places
from accompany_ros.sim.scenario import ScanSpec, Scenario

ROBOT = Pose(0.0, 0.0, 0.0)


def test_wall_points_are_drawn_as_pieces_of_wall_and_posts_as_discs() -> None:
    wall = np.column_stack([np.arange(-2.0, 2.01, 0.2), np.full(21, 1.2), np.full(21, 0.02)])
    post = np.array([[3.0, 0.0, 0.3]])
    sh = obstacle_shapes(np.vstack([wall, post]), np.zeros((0, 5)), ROBOT, 64)
    assert sh.discs.tolist() == [[3.0, 0.0, 0.3]]  # the wall is not a disc
    assert len(sh.segments) == 20  # consecutive points joined: one piece of wall
    assert np.allclose(sh.segments[:, [1, 3]], 1.2)
    assert sh.segments[:, [0, 2]].min() == -2.0 and sh.segments[:, [0, 2]].max() >= 2.0 - 1e-9


def test_a_gap_in_a_wall_stays_open_and_movers_get_their_velocity() -> None:
    left = np.column_stack([np.arange(-3.0, -0.99, 0.2), np.full(11, 1.0), np.full(11, 0.02)])
    right = np.column_stack([np.arange(1.0, 3.01, 0.2), np.full(11, 1.0), np.full(11, 0.02)])  # a 2 m doorway
    mover = np.array([[2.0, -1.0, -1.2, 0.5, 0.25]])
    sh = obstacle_shapes(np.vstack([left, right]), mover, ROBOT, 64)
    assert not np.any((sh.segments[:, 0] < 0.0) & (sh.segments[:, 2] > 0.0))  # nothing drawn across the door
    assert sh.movers.tolist() == [[2.0, -1.0, 2.0 - 1.2 * ARROW_TIME, -1.0 + 0.5 * ARROW_TIME, 0.25]]


def test_a_scanned_corridor_is_segments_not_discs() -> None:
    sc = Scenario.from_dict({"name": "c", "duration": 5.0, "person": {"model": "straight"},
                             "robot": {"start": [0.0, 0.0, 0.0]}, "walls": [[-5.0, 1.2, 5.0, 1.2], [-5.0, -1.2, 5.0, -1.2]]})
    ranges = Places(sc).scan(ROBOT, None, ScanSpec())
    perc = ScanPerception()
    assert perc.on_scan(0.0, ROBOT, ranges, -np.pi, ScanSpec().angle_increment, 0.05, ScanSpec().range_max, None) is None
    sh = obstacle_shapes(perc.obstacles(0.0, ROBOT, 0.0, 0.3), perc.movers(0.0), ROBOT, 1000)
    assert len(sh.discs) == 0 and len(sh.movers) == 0
    assert len(sh.segments) > 20
    assert np.allclose(np.abs(sh.segments[:, [1, 3]]), 1.2, atol=0.05)  # on the walls, both sides
