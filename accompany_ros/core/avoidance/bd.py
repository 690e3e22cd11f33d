"""Behavioural-dynamics avoidance (eq 14-16; Fajen and Warren's steering dynamics as
used by Liao et al.). For each obstacle within the influence distance (d <= d_s):

    Lambda_i = -k0 phi_i exp(-c1 |phi_i|) exp(-c2 d_i),   u_ob = [0, Lambda_i]

phi is the bearing of the repeller in the robot frame and d the robot's edge-to-edge
clearance. Read literally, eq 14 turns the robot hard away from anything within d_s,
including an obstacle it is passing beside. The readings here: only obstacles on the
robot's way repel; d_s is 1.5 m edge to edge; the side to pass on is chosen once per
obstacle (from the person's and the desired pose's predicted paths) and kept, the
target is shaped on that side and the repeller is the obstacle's far edge. BD2 is the
same term with the inner loop's heading compensation off. Only the MAX_ACTIVE nearest
obstacles count each step (bounded cost; the same term while fewer are in range).
docs/modules.md (BD avoidance) gives each reading with its reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.avoidance.obstacles import COURSE_MARGIN, relative, rows
from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import BDParams
from accompany_ros.core.types import Pose

#: footprint radius of the accompanied person, m
PERSON_RADIUS = 0.3
#: an obstacle seen within this distance of a remembered one is the same obstacle, m
SAME_OBSTACLE = 0.5
#: how far ahead the pair's paths are predicted to choose a side, s
PREDICT_HORIZON = 3.0
PREDICT_STEP = 0.1  # s
#: obstacles within d_s considered per step, nearest edge first
MAX_ACTIVE = 16

LEFT, RIGHT = 1, -1

#: predicted (person path, desired-pose path), each (N, 2)
PairFn = Callable[[], tuple[NDArray[np.float64], NDArray[np.float64]]]


def on_course(d: float, phi: float, r_obstacle: float, robot_radius: float) -> bool:
    """Whether an obstacle at clearance d and bearing phi lies on the robot's heading ray."""
    centre = d + r_obstacle + robot_radius
    return abs(phi) < math.pi / 2.0 and abs(centre * math.sin(phi)) < r_obstacle + robot_radius + COURSE_MARGIN


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class BDAvoider:
    """Eq 14-16 with the passing side committed per obstacle (see module docstring)."""

    def __init__(self, params: BDParams) -> None:
        self.p = params
        # (x, y, side the robot passes on, world unit vector from the obstacle toward that side)
        self._sides: list[tuple[float, float, int, float, float]] = []

    def reset(self) -> None:
        self._sides = []

    def _side(self, ox: float, oy: float, phi: float, robot: Pose, r: float, robot_radius: float,
              pair_of: PairFn | None) -> tuple[float, float, int, float, float]:
        for entry in self._sides:
            if math.hypot(entry[0] - ox, entry[1] - oy) < SAME_OBSTACLE:
                return entry
        ax, ay = ox - robot.x, oy - robot.y
        n = max(math.hypot(ax, ay), 1e-9)
        side = RIGHT if phi > 0.0 else LEFT  # eq 14: turn away from the side the centre is on
        if pair_of is not None:
            person_path, target_path = pair_of()
            # the side the pose loop's target will pass the obstacle on, when it passes
            # clear of it: a post beside the path is passed on the path's side. A path
            # that runs through the inflated post says nothing (a few cm of prediction
            # error would flip the side), so eq 14 picks
            k = int(np.argmin(np.hypot(target_path[:, 0] - ox, target_path[:, 1] - oy)))
            tx, ty = target_path[k]
            across = (ax * (ty - robot.y) - ay * (tx - robot.x)) / n
            if abs(across) > r + robot_radius:
                side = LEFT if across > 0.0 else RIGHT
            # unless the person will pass too close to the obstacle to leave the robot room:
            # then the way round is away from them, as a walking companion would pass. Both
            # the predicted walk and the straight line along the robot's heading must say
            # so: the first is wrong when the turn rate changes, the second on curves
            px, py = person_path[0]
            ex, ey = ox - px, oy - py
            along = math.cos(robot.th) * ex + math.sin(robot.th) * ey
            straight = abs(-math.sin(robot.th) * ex + math.cos(robot.th) * ey) if along > 0.0 else math.hypot(ex, ey)
            curved = float(np.min(np.hypot(person_path[:, 0] - ox, person_path[:, 1] - oy)))
            gap = max(straight, curved) - r - PERSON_RADIUS
            if gap < 2.0 * robot_radius + COURSE_MARGIN:
                person_on_left = -math.sin(robot.th) * (px - robot.x) + math.cos(robot.th) * (py - robot.y) > 0.0
                side = RIGHT if person_on_left else LEFT
        # LEFT: the robot ends up left of its line to the obstacle (left normal), RIGHT: right
        entry = (ox, oy, side, -side * ay / n, side * ax / n)
        self._sides.append(entry)
        return entry

    def __call__(self, robot: Pose, obstacles: NDArray[np.float64], robot_radius: float,
                 pair_of: PairFn | None = None) -> tuple[float, float]:
        """(0, Lambda) summed over obstacles. ``pair_of()`` gives the predicted paths of the
        person and of the desired pose (:func:`accompany_ros.core.accompany.predict`); it is only
        called when an obstacle's side is chosen."""
        p = self.p
        w = 0.0
        active: list[tuple[float, float, int, float, float]] = []
        obstacles = self._nearest(robot, obstacles, robot_radius)
        for (ox, oy, r), (d, phi, _, _) in zip(rows(obstacles), relative(robot, obstacles, robot_radius), strict=True):
            if d > p.d_s:
                continue
            entry = self._side(ox, oy, phi, robot, r, robot_radius, pair_of)
            active.append(entry)
            side = entry[2]
            if not on_course(d, phi, r, robot_radius):
                continue
            centre = max(d + r + robot_radius, 1e-9)  # centres on top of each other: straight across
            half = math.asin(min(1.0, (r + robot_radius + COURSE_MARGIN) / centre))
            rep = phi - side * half  # the edge the robot must stay clear of
            w += -p.k0 * rep * math.exp(-p.c1 * abs(rep)) * math.exp(-p.c2 * max(d, 0.0))
        self._sides = active
        return 0.0, w

    def commit(self, robot: Pose, obstacles: NDArray[np.float64], robot_radius: float, pair_of: PairFn | None,
               reach: float) -> dict[int, tuple[float, float]]:
        """Commit a passing side, by BD's rule, for every obstacle within ``reach`` (edge
        to edge; at most MAX_ACTIVE, nearest first) and return the world unit vector
        toward each one's side by row: the committed side APF and VSM get (their
        ``committed_side``), with no BD steering."""
        out: dict[int, tuple[float, float]] = {}
        active: list[tuple[float, float, int, float, float]] = []
        idx = self._nearest_rows(robot, obstacles, robot_radius, reach)
        near = obstacles[idx]
        for i, (ox, oy, r), (d, phi, _, _) in zip(idx.tolist(), rows(near), relative(robot, near, robot_radius),
                                                   strict=True):
            if d > reach:
                continue
            entry = self._side(ox, oy, phi, robot, r, robot_radius, pair_of)
            active.append(entry)
            out[i] = (entry[3], entry[4])
        self._sides = active
        return out

    def _nearest_rows(self, robot: Pose, obstacles: NDArray[np.float64], robot_radius: float,
                      reach: float) -> NDArray[np.intp]:
        """Indices of the rows that may be within ``reach``, at most MAX_ACTIVE (nearest edge first), in order."""
        if len(obstacles) <= MAX_ACTIVE:
            return np.arange(len(obstacles))
        arr = np.asarray(obstacles, dtype=float)
        d = np.hypot(arr[:, 0] - robot.x, arr[:, 1] - robot.y) - arr[:, 2] - robot_radius
        near = np.flatnonzero(d <= reach + 1e-9)
        if len(near) > MAX_ACTIVE:
            near = np.sort(near[np.argpartition(d[near], MAX_ACTIVE - 1)[:MAX_ACTIVE]])
        return near

    def _nearest(self, robot: Pose, obstacles: NDArray[np.float64], robot_radius: float) -> NDArray[np.float64]:
        """The rows that may be within d_s, at most MAX_ACTIVE of them (nearest edge
        first), in their original order; the exact test stays in the loop."""
        if len(obstacles) <= MAX_ACTIVE:
            return obstacles
        arr = np.asarray(obstacles, dtype=float)
        d = np.hypot(arr[:, 0] - robot.x, arr[:, 1] - robot.y) - arr[:, 2] - robot_radius
        near = np.flatnonzero(d <= self.p.d_s + 1e-9)
        if len(near) > MAX_ACTIVE:
            near = np.sort(near[np.argpartition(d[near], MAX_ACTIVE - 1)[:MAX_ACTIVE]])
        return arr[near]

    def sides(self, obstacles: NDArray[np.float64]) -> dict[int, tuple[float, float]]:
        """World unit vector toward the committed passing side per obstacle row."""
        out: dict[int, tuple[float, float]] = {}
        for i, (ox, oy, _) in enumerate(rows(obstacles)):
            for x, y, _side, nx, ny in self._sides:
                if math.hypot(x - ox, y - oy) < SAME_OBSTACLE:
                    out[i] = (nx, ny)
        return out
