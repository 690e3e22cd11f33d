"""Virtual-spring avoidance baseline (Yao et al., Robot 2021, ref [22] of the paper).

Springs stand normal to the obstacle edge with rest length d_s; when the robot's
edge-to-edge clearance d drops below d_s the spring is compressed and pushes with
F = k_spring (d_s - d) along the obstacle's outward normal through the robot. As for
APF, the heading component changes v and the normal component changes w.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.avoidance.obstacles import relative
from accompany_ros.core.params import VSMAvoidParams
from accompany_ros.core.types import Pose


def vsm_term(robot: Pose, obstacles: NDArray[np.float64], robot_radius: float, p: VSMAvoidParams,
             sides: dict[int, tuple[float, float]] | None = None) -> tuple[float, float]:
    """(dv, dw) summed over obstacles; ``sides`` (committed_side) as :func:`avoidance.relative`."""
    fx = fy = 0.0
    for d, _, ux, uy in relative(robot, obstacles, robot_radius, sides):
        if d < p.d_s:
            f = p.k_spring * (p.d_s - d)
            fx += f * ux
            fy += f * uy
    return p.k_v * fx, p.k_w * fy
