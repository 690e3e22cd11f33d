"""Behavioural-dynamics avoidance (eq 14-16; Fajen and Warren's steering dynamics as
used by Liao et al.). For each obstacle with clearance d <= d_s:

    Lambda_i = -k0 phi_i exp(-c1 |phi_i|) exp(-c2 d_i),   u_ob = [0, Lambda_i]

phi is the obstacle's bearing in the robot frame and d the robot's edge-to-edge
clearance (the paper's text says "person and obstacle"; it is the robot's). Reading:
only obstacles in the forward half plane (|phi| < pi/2) repel. A repeller behind the
robot is not on its way, and eq 14 read literally would command its largest turn rate
for an obstacle just passed (phi near pi gives |Lambda| = 49 rad/s with Table 2 values).
BD2 is the same term with the inner loop's heading compensation sigma switched off.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..accompany import Pose
from ..params import BDParams
from . import relative


def bd_term(robot: Pose, obstacles: NDArray[np.float64], robot_radius: float, p: BDParams) -> tuple[float, float]:
    w = 0.0
    for d, phi, _, _ in relative(robot, obstacles, robot_radius):
        if d <= p.d_s and abs(phi) < math.pi / 2.0:
            w += -p.k0 * phi * math.exp(-p.c1 * abs(phi)) * math.exp(-p.c2 * max(d, 0.0))
    return 0.0, w
