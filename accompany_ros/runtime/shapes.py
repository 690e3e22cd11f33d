"""What the avoidance uses, as shapes to draw (the controller's ``~/markers``; no ROS here).

The controller steers round obstacle rows (x, y, r) and gives way to tracked movers
(x, y, vx, vy, r). Drawn as the centres alone they hide what matters: a wall seen by the
laser is a string of small points, not a disc; a mover's velocity decides whether the
robot gives way. :func:`obstacle_shapes` splits them into

* **discs**: posts and fitted clusters (radius at least POINT_RADIUS), nearest first;
* **segments**: consecutive wall points (the perception keeps them in scan order, the
  detector along each wall) closer than SEGMENT_GAP joined into line pieces;
* **movers**: position, radius and the point they reach in ARROW_TIME at their velocity.

Each kind is capped (``limit``, nearest the robot first) so a crowd costs bounded markers.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.types import Pose
from accompany_ros.runtime.perception import POINT_RADIUS

Array = NDArray[np.float64]

#: consecutive wall points closer than this are one piece of wall (m): above the
#: perception's and the detector's point spacing (0.2 m), below the robot's diameter
SEGMENT_GAP = 0.45
#: a mover's arrow shows where it is this long from now (s)
ARROW_TIME = 1.0


@dataclasses.dataclass(frozen=True)
class Shapes:
    discs: Array  # (n, 3) x, y, r
    segments: Array  # (m, 4) x1, y1, x2, y2
    movers: Array  # (k, 5) x, y, x_ahead, y_ahead, r


def _nearest(rows: Array, robot: Pose, limit: int) -> Array:
    if len(rows) <= limit:
        return rows
    d = np.hypot(rows[:, 0] - robot.x, rows[:, 1] - robot.y)
    return rows[np.sort(np.argsort(d)[:limit])]


def obstacle_shapes(obstacles: Array, movers: Array, robot: Pose, limit: int) -> Shapes:
    """The shapes of what the avoidance gets (see the module docstring)."""
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    mv = np.asarray(movers, dtype=float).reshape(-1, 5)
    small = obs[:, 2] < POINT_RADIUS
    discs = _nearest(obs[~small], robot, limit)
    pts = obs[small, :2]
    segs = np.zeros((0, 4))
    if len(pts) > 1:
        a, b = pts[:-1], pts[1:]
        join = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]) < SEGMENT_GAP
        segs = _nearest(np.column_stack([a[join], b[join]]), robot, limit)
    ahead = np.column_stack([mv[:, 0], mv[:, 1], mv[:, 0] + ARROW_TIME * mv[:, 2], mv[:, 1] + ARROW_TIME * mv[:, 3],
                             mv[:, 4]])
    return Shapes(discs, segs, _nearest(ahead, robot, limit))
