"""Admittance outer loop (eq 6-10): the reference X_u the inner loop tracks.

Reading of eq 10 (paper-notes section 3): (X_e, X_e') is the filter's own state,
initialised from the measured robot (the reference starts where the robot is and moves
as it moves) and from then on integrated, never re-measured:

    X_e''  = M^-1 (F - B X_e' - K X_e)
    X_e'  += X_e'' T            (semi-implicit Euler: velocity first, as eq 10 prints)
    X_e   += X_e' T
    X_u    = X_d + X_e

The force F (eq 7-8, on x and y only) is evaluated at the filter's own pose X_u, not at
the measured robot, so the inner loop's tracking error never feeds back into the
filter. :meth:`AdmittanceFilter.confine` holds the reference within reach of the comfort
band. :func:`accompany_ros.core.stability.stable_step` is the update's exact stability
bound. docs/modules.md (admittance) has the reasons.
"""

from __future__ import annotations

import math

from accompany_ros.core.force import interaction_force
from accompany_ros.core.geometry import wrap
from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import AdmittanceParams
from accompany_ros.core.types import Pose

Vec3 = tuple[float, float, float]


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class AdmittanceFilter:
    """Second-order reference filter driven by the interaction force.

    The state is kept in plain floats (x, y, th): numpy buys nothing on 3-vectors and
    costs a microsecond per operation; the arithmetic is the same, term by term."""

    def __init__(self, params: AdmittanceParams, rho_d: float) -> None:
        self.p = params
        self.rho_d = rho_d
        self.m: Vec3 = (params.m_xy, params.m_xy, params.m_th)
        self.b: Vec3 = (params.b_xy, params.b_xy, params.b_th)
        self.k: Vec3 = (params.k_xy, params.k_xy, params.k_th)
        self.xe: Vec3 = (0.0, 0.0, 0.0)
        self.ve: Vec3 = (0.0, 0.0, 0.0)
        self.initialised = False
        self.force = (0.0, 0.0)

    def reset(self, robot: Pose, robot_vel: Vec3, xd: Pose, xd_vel: Vec3) -> None:
        """Start the reference at the robot's pose and velocity (no jump in cmd_vel)."""
        self.xe = (robot.x - xd.x, robot.y - xd.y, wrap(robot.th - xd.th))
        self.ve = (robot_vel[0] - xd_vel[0], robot_vel[1] - xd_vel[1], robot_vel[2] - xd_vel[2])
        self.initialised = True

    def step(self, dt: float, person_xy: tuple[float, float], xd: Pose, xd_vel: Vec3) -> tuple[Pose, Vec3]:
        """Advance by ``dt``; return the reference X_u and its velocity."""
        if not self.initialised:
            raise RuntimeError("AdmittanceFilter.step before reset")
        (m0, m1, m2), (b0, b1, b2), (k0, k1, k2) = self.m, self.b, self.k
        (x0, x1, x2), (v0, v1, v2) = self.xe, self.ve
        fx, fy = interaction_force((xd.x + x0, xd.y + x1), person_xy, self.rho_d, self.p.gamma, self.p.n)
        self.force = (fx, fy)
        # X_e'' = M^-1 (F - B X_e' - K X_e), no force on th
        v0 = v0 + (fx - b0 * v0 - k0 * x0) / m0 * dt
        v1 = v1 + (fy - b1 * v1 - k1 * x1) / m1 * dt
        v2 = v2 + (0.0 - b2 * v2 - k2 * x2) / m2 * dt
        x0, x1, x2 = x0 + v0 * dt, x1 + v1 * dt, wrap(x2 + v2 * dt)
        self.xe, self.ve = (x0, x1, x2), (v0, v1, v2)
        xu = Pose(xd.x + x0, xd.y + x1, wrap(xd.th + x2))
        return xu, (xd_vel[0] + v0, xd_vel[1] + v1, xd_vel[2] + v2)

    def confine(self, xd: Pose, xd_vel: Vec3, person: tuple[float, float, float, float], r_max: float) -> bool:
        """Keep the reference within ``r_max`` of the person (see the module docstring):
        X_u beyond it is moved onto the circle and its outward velocity relative to the
        person removed (its tangential and inward velocity are kept). ``person`` is
        (x, y, vx, vy). True if it moved the reference."""
        px, py, pvx, pvy = person
        ux, uy = xd.x + self.xe[0], xd.y + self.xe[1]
        dx, dy = ux - px, uy - py
        r = math.hypot(dx, dy)
        if r <= r_max or r == 0.0:
            return False
        nx, ny = dx / r, dy / r
        ux, uy = px + nx * r_max, py + ny * r_max
        v0, v1, v2 = self.ve
        out = (xd_vel[0] + v0 - pvx) * nx + (xd_vel[1] + v1 - pvy) * ny
        if out > 0.0:
            v0, v1 = v0 - out * nx, v1 - out * ny
        self.xe = (ux - xd.x, uy - xd.y, self.xe[2])
        self.ve = (v0, v1, v2)
        return True
