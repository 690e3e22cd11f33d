"""Differential-drive base model (eq 1-2, Table 1) with the lag of a real 40 kg base.

Each step: the commanded (v, w) is converted to wheel rates psi_R = (v + d w) / r,
psi_L = (v - d w) / r and scaled down together if either exceeds the wheel-speed limit
(keeping the curvature); the body velocity follows that target through a first-order
lag ``lag_tau`` bounded by the motors' acceleration limits (the paper's robot "responds
with lag"); the pose is integrated exactly along the arc, with the straight-line
fallback for |w| dt below 1e-9. Optional wheel slip (a fraction of wheel speed lost) and
a per-wheel speed bias model a worn or slipping base: they act on the true motion
(``pose``) but not on the wheel encoders, so the odometry (``odom``, integrated from the
commanded wheel motion) drifts away from the truth, as a real base's does.
"""

from __future__ import annotations

import math

from accompany_ros.core.geometry import wrap
from accompany_ros.core.limits import clamp
from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import BaseParams
from accompany_ros.core.types import Pose

#: below this |w dt| the arc is integrated as a straight segment
SMALL_TURN = 1e-9


def integrate_unicycle(pose: Pose, v: float, w: float, dt: float) -> Pose:
    """Exact integration of eq 1 for constant (v, w) over dt."""
    dth = w * dt
    if abs(dth) < SMALL_TURN:
        th_mid = pose.th + 0.5 * dth
        return Pose(pose.x + v * dt * math.cos(th_mid), pose.y + v * dt * math.sin(th_mid), wrap(pose.th + dth))
    r = v / w
    th1 = pose.th + dth
    return Pose(pose.x + r * (math.sin(th1) - math.sin(pose.th)), pose.y - r * (math.cos(th1) - math.cos(pose.th)), wrap(th1))


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class DiffDriveBase:
    """Simulated base; ``step`` advances it with the current command."""

    def __init__(self, params: BaseParams, pose: Pose, slip: float = 0.0,
                 wheel_bias: tuple[float, float] = (0.0, 0.0)) -> None:
        self.p = params
        self.pose = pose
        self.odom = pose  # dead reckoning from the wheel encoders (starts at the true pose)
        self.v = 0.0
        self.w = 0.0
        self.slip = slip
        self.wheel_bias = wheel_bias

    def wheel_rates(self, v: float, w: float) -> tuple[float, float]:
        """(psi_R, psi_L) in rad/s for a body velocity."""
        r, d = self.p.wheel_radius, self.p.half_track
        return (v + d * w) / r, (v - d * w) / r

    def body_velocity(self, psi_r: float, psi_l: float) -> tuple[float, float]:
        """Eq 2 with the corrected matrix: v = r (R + L) / 2, w = r (R - L) / (2 d)."""
        r, d = self.p.wheel_radius, self.p.half_track
        return r * (psi_r + psi_l) / 2.0, r * (psi_r - psi_l) / (2.0 * d)

    def saturate(self, v: float, w: float) -> tuple[float, float]:
        """Scale (v, w) so that neither wheel exceeds its speed limit."""
        pr, pl = self.wheel_rates(v, w)
        peak = max(abs(pr), abs(pl))
        if peak > self.p.wheel_speed_max:
            s = self.p.wheel_speed_max / peak
            return v * s, w * s
        return v, w

    def step(self, v_cmd: float, w_cmd: float, dt: float) -> Pose:
        p = self.p
        v_t, w_t = self.saturate(v_cmd, w_cmd)
        a = 1.0 if p.lag_tau <= 0.0 else dt / (p.lag_tau + dt)
        self.v += clamp(a * (v_t - self.v), -p.a_max * dt, p.a_max * dt)
        self.w += clamp(a * (w_t - self.w), -p.dw_max * dt, p.dw_max * dt)
        v, w = self.v, self.w
        exact = not self.slip and self.wheel_bias == (0.0, 0.0)
        if exact and self.odom == self.pose:  # the same integration from the same pose: once
            self.pose = self.odom = integrate_unicycle(self.pose, v, w, dt)
            return self.pose
        self.odom = integrate_unicycle(self.odom, v, w, dt)
        if not exact:
            pr, pl = self.wheel_rates(v, w)
            pr = pr * (1.0 - self.slip) * (1.0 + self.wheel_bias[0])
            pl = pl * (1.0 - self.slip) * (1.0 + self.wheel_bias[1])
            v, w = self.body_velocity(pr, pl)
        self.pose = integrate_unicycle(self.pose, v, w, dt)
        return self.pose
