"""Virtual spring model following baseline (Yao et al., Robot 2021, ref [22]).

A virtual spring-damper (per unit virtual mass) joins the robot to the desired pose X_d;
its force accelerates a commanded world velocity V_c:

    V_c' = k_s (p_d - p_r) + c_s (v_d - V_c)

and the robot is steered along V_c: v = V_c . heading, w = k_th wrap(angle(V_c) - th_r)
(toward the desired heading th_d when |V_c| is below a walking pace of 0.1 m/s). The
defaults k_s = 4, c_s = 4 are critically damped (omega_n 2 rad/s), which is this
baseline's best setting, not a detuned one.
"""

from __future__ import annotations

import math

from ..accompany import Pose
from ..geometry import wrap
from ..params import VSMFollowParams

#: below this commanded speed the heading is steered to th_d instead of along V_c, m/s
SLOW = 0.1


class VSMFollower:
    def __init__(self, params: VSMFollowParams) -> None:
        self.p = params
        self.vc: tuple[float, float] | None = None

    def reset(self, robot: Pose, v: float) -> None:
        self.vc = (v * math.cos(robot.th), v * math.sin(robot.th))

    def step(self, dt: float, robot: Pose, xd: Pose, xd_vel: tuple[float, float, float]) -> tuple[float, float]:
        if self.vc is None:
            self.reset(robot, 0.0)
        assert self.vc is not None
        p = self.p
        ax = p.k_s * (xd.x - robot.x) + p.c_s * (xd_vel[0] - self.vc[0])
        ay = p.k_s * (xd.y - robot.y) + p.c_s * (xd_vel[1] - self.vc[1])
        self.vc = (self.vc[0] + ax * dt, self.vc[1] + ay * dt)
        speed = math.hypot(*self.vc)
        v = self.vc[0] * math.cos(robot.th) + self.vc[1] * math.sin(robot.th)
        heading = math.atan2(self.vc[1], self.vc[0]) if speed > SLOW else xd.th
        w = p.k_th * wrap(heading - robot.th)
        return v, w
