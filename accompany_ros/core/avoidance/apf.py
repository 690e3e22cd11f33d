"""Artificial potential field avoidance baseline (Khatib, IJRR 1986).

Inside the influence distance d0 the repulsive force is

    F = eta (1/d - 1/d0) / d^2

along the unit vector from the obstacle to the robot, d the edge-to-edge clearance
(floored at MIN_DISTANCE). Its component along the robot heading changes v, its normal
component changes w (paper-notes section 6): dv = k_v F_x, dw = k_w F_y, robot frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.avoidance.obstacles import MIN_DISTANCE, relative
from accompany_ros.core.params import APFParams
from accompany_ros.core.types import Pose


def apf_term(robot: Pose, obstacles: NDArray[np.float64], robot_radius: float, p: APFParams,
             sides: dict[int, tuple[float, float]] | None = None) -> tuple[float, float]:
    """(dv, dw) summed over obstacles; ``sides`` (committed_side) as :func:`avoidance.relative`."""
    fx = fy = 0.0
    for d, _, ux, uy in relative(robot, obstacles, robot_radius, sides):
        if d < p.d0:
            dd = max(d, MIN_DISTANCE)
            f = p.eta * (1.0 / dd - 1.0 / p.d0) / (dd * dd)
            fx += f * ux
            fy += f * uy
    return p.k_v * fx, p.k_w * fy
