"""What stands and walks around the pair in a scenario: posts, walls, bystanders; and what
the robot's sensors make of them.

:class:`Places` is stepped by the runners and by :class:`~accompany_ros.sim.world.SimWorld`
together with the person and the base. It gives the controller's obstacle input in the
scenario's sensing mode:

* ``centres`` (:meth:`Places.centres`): posts as they are, walls as discs of
  WALL_POINT_RADIUS every WALL_POINT_SPACING along them, bystanders as discs of their
  body radius; all within SENSOR_RANGE of the robot (a detector's view);
* ``scan`` (:meth:`Places.scan`): a LaserScan from the robot's centre, a full turn from
  -pi, ray-cast (vectorised) against posts, walls, bystanders and the accompanied person,
  with Gaussian range noise; no return = +inf.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.segments import sample
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.sim.pedestrians import BYSTANDER_RADIUS, Crowd
from accompany_ros.sim.scenario import ScanSpec, Scenario

Array = NDArray[np.float64]

#: a wall is given to the controller as discs of this radius ... (m)
WALL_POINT_RADIUS = 0.02
#: ... this far apart along it (m): far less than the robot's diameter, so no gap between
#: points looks passable, and the clearance to the points is within 1 cm of the clearance
#: to the wall wherever the robot is 0.5 m or more from it
WALL_POINT_SPACING = 0.2
#: the obstacle detector's range for ``centres`` (m)
SENSOR_RANGE = 4.0
#: the accompanied person's body as a laser at knee height sees it (m)
PERSON_BODY_RADIUS = 0.2


class Places:
    """Posts, walls and bystander groups of one scenario run."""

    def __init__(self, scenario: Scenario, robot_radius: float = 0.3) -> None:
        self.posts = scenario.obstacles
        self.walls = scenario.walls
        self.crowds: list[Crowd] = scenario.crowds()
        self.robot_radius = robot_radius
        self.wall_points = sample(self.walls, WALL_POINT_SPACING)
        self._bystanders = np.zeros((0, 4))
        self.step(0.0, 0.0, None, None)

    @property
    def bystanders(self) -> Array:
        """Bystanders now, rows (x, y, vx, vy)."""
        return self._bystanders

    @property
    def static(self) -> bool:
        return not self.crowds

    def step(self, t: float, dt: float, person: PersonState | None, robot: Pose | None) -> None:
        """Advance the bystanders to ``t``; social-force walkers react to the person and robot."""
        if not self.crowds:
            return
        others = []
        if person is not None:
            others.append((person.x, person.y, PERSON_BODY_RADIUS + 0.05))
        if robot is not None:
            others.append((robot.x, robot.y, self.robot_radius))
        o = np.array(others).reshape(-1, 3)
        for c in self.crowds:
            c.step(t, dt, o, self.walls)
        self._bystanders = np.vstack([np.zeros((0, 4)), *[c.state() for c in self.crowds]])

    def centres(self, robot: Pose, reach: float = SENSOR_RANGE) -> Array:
        """Obstacle discs (x, y, r) within ``reach`` of the robot: posts, wall points, bystanders."""
        wp = self.wall_points
        rows = [self.posts,
                np.column_stack([wp, np.full(len(wp), WALL_POINT_RADIUS)]),
                np.column_stack([self._bystanders[:, :2], np.full(len(self._bystanders), BYSTANDER_RADIUS)])]
        allr = np.vstack(rows)
        d = np.hypot(allr[:, 0] - robot.x, allr[:, 1] - robot.y) - allr[:, 2]
        return allr[d <= reach]

    def all_discs(self) -> Array:
        """Posts and bystanders as discs (x, y, r), for the metrics."""
        b = self._bystanders
        return np.vstack([self.posts, np.column_stack([b[:, :2], np.full(len(b), BYSTANDER_RADIUS)])])

    def scan(self, robot: Pose, person: PersonState | None, spec: ScanSpec,
             rng: np.random.Generator | None = None) -> Array:
        """Ranges of one full-turn scan, beam k at angle -pi + k * angle_increment in the robot frame."""
        k = spec.beams
        ang = robot.th - math.pi + spec.angle_increment * np.arange(k)
        dx, dy = np.cos(ang), np.sin(ang)
        best = np.full(k, np.inf)
        circles = [self.posts, np.column_stack([self._bystanders[:, :2], np.full(len(self._bystanders), BYSTANDER_RADIUS)])]
        if person is not None:
            circles.append(np.array([[person.x, person.y, PERSON_BODY_RADIUS]]))
        c = np.vstack(circles)
        if len(c):
            ox, oy = c[:, 0] - robot.x, c[:, 1] - robot.y  # (C,)
            b = dx[:, None] * ox[None, :] + dy[:, None] * oy[None, :]  # (K, C)
            disc = b * b - (ox * ox + oy * oy - c[:, 2] ** 2)[None, :]
            with np.errstate(invalid="ignore"):
                t = b - np.sqrt(disc)
            t = np.where((disc >= 0.0) & (t > 0.0), t, np.inf)
            best = np.minimum(best, t.min(axis=1))
        if len(self.walls):
            w = self.walls
            ax, ay = w[:, 0] - robot.x, w[:, 1] - robot.y
            ex, ey = w[:, 2] - w[:, 0], w[:, 3] - w[:, 1]
            den = dx[:, None] * ey[None, :] - dy[:, None] * ex[None, :]  # cross(d, e)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (ax * ey - ay * ex)[None, :] / den
                u = (ax[None, :] * dy[:, None] - ay[None, :] * dx[:, None]) / den
            t = np.where((np.abs(den) > 1e-12) & (t > 0.0) & (u >= 0.0) & (u <= 1.0), t, np.inf)
            best = np.minimum(best, t.min(axis=1))
        if spec.noise > 0.0 and rng is not None:
            best = best + rng.normal(0.0, spec.noise, k)
        return np.where(best <= spec.range_max, np.maximum(best, 0.0), np.inf)
