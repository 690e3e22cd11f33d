"""Virtual spring model following baseline (Yao et al., Robot 2021, ref [22]).

A massless virtual spring (stiffness k_s) and damper (c_s) join the robot to the desired
pose X_d; the damper acts on the robot's velocity relative to X_d, so force balance
c_s (V_c - v_d) = k_s (p_d - p_r) gives the commanded world velocity

    V_c = v_d + (k_s / c_s) (p_d - p_r)

and the robot is steered along it: v = V_c . heading, w = k_th wrap(angle(V_c) - th_r)
(toward th_d when |V_c| is below SLOW or points behind the robot: a small overshoot is
waited out, not answered by turning round). The spring answers the error at once (no filter
state), which is this family's character: fast, with a jump when the error is large.
"""

from __future__ import annotations

import math

from accompany_ros.core.geometry import wrap
from accompany_ros.core.params import VSMFollowParams
from accompany_ros.core.types import Pose

#: below this commanded speed the heading is steered to th_d instead of along V_c, m/s
SLOW = 0.1


def vsm_follow(p: VSMFollowParams, robot: Pose, xd: Pose, xd_vel: tuple[float, float, float]) -> tuple[float, float]:
    g = p.k_s / p.c_s
    vx = xd_vel[0] + g * (xd.x - robot.x)
    vy = xd_vel[1] + g * (xd.y - robot.y)
    v = vx * math.cos(robot.th) + vy * math.sin(robot.th)
    heading = math.atan2(vy, vx) if math.hypot(vx, vy) > SLOW and v > 0.0 else xd.th
    return v, p.k_th * wrap(heading - robot.th) + xd_vel[2]
