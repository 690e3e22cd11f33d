"""The obstacle geometry every avoidance term shares (rows, clearance, bearing, target
shaping); :mod:`accompany_ros.core.avoidance` re-exports it. A module of its own, not the
package's ``__init__``, so that it compiles (:mod:`accompany_ros.core._compiled`)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.geometry import to_body, wrap
from accompany_ros.core.types import Pose

#: distance floor for potentials that diverge at contact, m
MIN_DISTANCE = 0.02


def rows(obstacles: NDArray[np.float64]) -> list[list[float]]:
    """The obstacle rows (x, y, r) as plain floats: iterating a numpy array row by row
    costs far more than the few operations done per row."""
    arr = obstacles if isinstance(obstacles, np.ndarray) and obstacles.dtype == np.float64 else \
        np.asarray(obstacles, dtype=float)
    out: list[list[float]] = arr.tolist()
    return out


#: free space beyond contact that still counts as "on the robot's way", m (BD's course
#: filter; also how far past the edge a committed side pushes)
COURSE_MARGIN = 0.3


def relative(robot: Pose, obstacles: NDArray[np.float64], robot_radius: float,
             sides: dict[int, tuple[float, float]] | None = None) -> Iterator[tuple[float, float, float, float]]:
    """(clearance d, bearing phi in the robot frame, unit away-vector in the robot frame).

    ``sides[i]``, a world unit vector toward the side the robot committed to pass obstacle
    i on, moves the point the away-vector starts from to the obstacle's edge on the other
    side (inflated by the robot radius and COURSE_MARGIN), as BD's repeller is: the push
    then has a component toward the committed side even with the obstacle dead ahead,
    where a push from the centre only brakes. The clearance d stays the true one."""
    for i, (ox, oy, r) in enumerate(rows(obstacles)):
        dx, dy = ox - robot.x, oy - robot.y
        dist = math.hypot(dx, dy)
        d = dist - r - robot_radius
        phi = wrap(math.atan2(dy, dx) - robot.th)
        side = None if sides is None else sides.get(i)
        if side is not None:
            k = r + robot_radius + COURSE_MARGIN
            dx, dy = dx - k * side[0], dy - k * side[1]
        bx, by = to_body(-dx, -dy, robot.th)
        n = max(math.hypot(dx, dy), 1e-9)
        yield d, phi, bx / n, by / n


#: discs smaller than this are points of a wall (sampled or seen by a laser), m
POINT_RADIUS = 0.05
#: up to this many rows a plain-float test beats a numpy one
FEW_ROWS = 16


def condense_points(robot: Pose, obstacles: NDArray[np.float64], robot_radius: float) -> NDArray[np.float64]:
    """Obstacles for the avoidance terms: every disc, but of the wall points only the
    nearest one and the nearest one ahead on the robot's heading (within the robot's
    width plus 0.3 m). Each term sums over obstacles, so a wall sampled every 0.2 m would
    otherwise push as hard as dozens of posts, and harder the finer it is sampled."""
    if len(obstacles) <= FEW_ROWS and all(r >= POINT_RADIUS for _, _, r in obstacles.tolist()):
        return obstacles  # a few posts, no wall point: as below, without numpy's call overhead
    pts = obstacles[:, 2] < POINT_RADIUS
    if not pts.any():
        return obstacles
    p = obstacles[pts]
    dx, dy = p[:, 0] - robot.x, p[:, 1] - robot.y
    d = np.hypot(dx, dy)
    c, s = math.cos(robot.th), math.sin(robot.th)
    along, across = c * dx + s * dy, -s * dx + c * dy
    ahead = (along > 0.0) & (np.abs(across) < robot_radius + p[:, 2] + 0.3)
    keep = {int(np.argmin(d))}
    if ahead.any():
        keep.add(int(np.flatnonzero(ahead)[np.argmin(d[ahead])]))
    return np.vstack([obstacles[~pts], p[sorted(keep)]])


def clearance(robot_xy: NDArray[np.float64], obstacles: NDArray[np.float64], robot_radius: float) -> NDArray[np.float64]:
    """Edge-to-edge clearance of every robot position (N, 2) to the nearest obstacle."""
    if len(obstacles) == 0:
        return np.full(len(robot_xy), np.inf)
    d = np.hypot(robot_xy[:, None, 0] - obstacles[None, :, 0], robot_xy[:, None, 1] - obstacles[None, :, 1])
    out: NDArray[np.float64] = np.min(d - obstacles[None, :, 2], axis=1) - robot_radius
    return out


def clear_target(target: Pose, robot: Pose, obstacles: NDArray[np.float64], robot_radius: float,
                 margin: float, sides: dict[int, tuple[float, float]] | None = None) -> Pose:
    """Move a pose-loop target that lies inside an obstacle inflated by the robot radius and
    ``margin`` out to that boundary, so the pose loop never pulls the robot into the obstacle
    the avoidance term is steering it around (the two would otherwise fight: a local minimum).

    Without a side the target moves radially out (toward the robot if it sits on the centre).
    ``sides[i]`` is a world-frame unit vector n from obstacle i toward the side the robot has
    committed to pass on (BD: normal to the robot's line to the obstacle when it committed).
    The target then keeps its coordinate along that line and is moved along n onto the
    boundary's arc on the committed half, so as the desired pose walks through the
    obstacle the target slides round the arc on the robot's side, level with it. (Moved
    radially, a target entering the obstacle sat on the near side, behind a robot already
    beside the obstacle, which stalled there; then it jumped to the far side: see
    docs/design.md.)"""
    x, y = target.x, target.y
    for i, (ox, oy, r) in enumerate(rows(obstacles)):
        keep = r + robot_radius + margin
        dx, dy = x - ox, y - oy
        if math.hypot(dx, dy) >= keep:
            continue
        side = (sides or {}).get(i)
        if side is not None:
            nx, ny = side
            across = max(-keep, min(keep, dx * ny - dy * nx))  # along the line, orthogonal to n
            out = math.sqrt(keep * keep - across * across)
            x, y = ox + across * ny + out * nx, oy - across * nx + out * ny
            continue
        if math.hypot(dx, dy) < 1e-3:
            dx, dy = robot.x - ox, robot.y - oy
        dist = max(math.hypot(dx, dy), 1e-9)
        x, y = ox + dx / dist * keep, oy + dy / dist * keep
    return Pose(x, y, target.th)
