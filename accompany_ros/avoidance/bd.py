"""Behavioural-dynamics avoidance (eq 14-16; Fajen and Warren's steering dynamics as
used by Liao et al.). For each obstacle within the influence distance (d <= d_s):

    Lambda_i = -k0 phi_i exp(-c1 |phi_i|) exp(-c2 d_i),   u_ob = [0, Lambda_i]

phi is the obstacle's bearing in the robot frame and d the robot's edge-to-edge
clearance (the paper's text says "person and obstacle"; it is the robot's).

Readings (Table 2's c1 = 0.42 /rad hardly decays with bearing, so read literally eq 14
turns the robot hard away from anything within d_s, including an obstacle it is
passing beside; phi near pi would even command 49 rad/s):

* only obstacles on the robot's way repel: ahead (abs(phi) < pi/2) and with the centre
  within ``r_o + r_robot + COURSE_MARGIN`` of the heading ray, so the term lets go once
  the robot's heading clears the obstacle and the pose loop can bring it back;
* d_s = 1.5 m edge to edge (the paper's 0.6 m is shorter than the distance a 40 kg base
  at 1-2 m/s needs to turn 0.6 m sideways with |w| <= 2 rad/s).

* the side to pass on: eq 14 turns away from the side the obstacle appears on, which on
  the inside of a turn (the path curves toward the obstacle) steers the robot into its
  companion. When the gap between the person and the obstacle cannot take the robot
  (narrower than its diameter plus COURSE_MARGIN), the repeller is placed not at the
  obstacle's centre but at its edge on the person's side (phi -> phi -+ the half angle
  the obstacle subtends, inflated by the robot radius and COURSE_MARGIN), so the
  heading is pushed past the far edge and the robot passes on the side away from the
  person, as a walking companion would.

BD2 is the same term with the inner loop's heading compensation sigma switched off.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..accompany import Pose
from ..params import BDParams
from . import relative

#: free space beyond contact that still counts as "on the robot's way", m
COURSE_MARGIN = 0.4
#: footprint radius of the accompanied person, m
PERSON_RADIUS = 0.3


def on_course(d: float, phi: float, r_obstacle: float, robot_radius: float) -> bool:
    """Whether an obstacle at clearance d and bearing phi lies on the robot's heading ray."""
    centre = d + r_obstacle + robot_radius
    return abs(phi) < math.pi / 2.0 and abs(centre * math.sin(phi)) < r_obstacle + robot_radius + COURSE_MARGIN


def bd_term(robot: Pose, obstacles: NDArray[np.float64], robot_radius: float, p: BDParams,
            person_xy: tuple[float, float] | None = None) -> tuple[float, float]:
    w = 0.0
    for (ox, oy, r), (d, phi, _, _) in zip(obstacles, relative(robot, obstacles, robot_radius), strict=True):
        if d > p.d_s or not on_course(d, phi, float(r), robot_radius):
            continue
        if person_xy is not None:
            gap = math.hypot(person_xy[0] - ox, person_xy[1] - oy) - float(r) - PERSON_RADIUS
            if gap < 2.0 * robot_radius + COURSE_MARGIN:
                dx, dy = person_xy[0] - robot.x, person_xy[1] - robot.y
                person_on_left = -math.sin(robot.th) * dx + math.cos(robot.th) * dy > 0.0
                centre = d + float(r) + robot_radius
                half = math.asin(min(1.0, (float(r) + robot_radius + COURSE_MARGIN) / centre))
                phi = phi + half if person_on_left else phi - half
        w += -p.k0 * phi * math.exp(-p.c1 * abs(phi)) * math.exp(-p.c2 * max(d, 0.0))
    return 0.0, w
