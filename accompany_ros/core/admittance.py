"""Admittance outer loop (eq 6-10).

Reading of eq 10 implemented here (the recommended one of paper-notes section 3):
(X_e, X_e') is the filter's own state. It is initialised from the measured robot state
(X_e = X_r - X_d, X_e' = X_r' - X_d', so the reference starts where the robot is and
moves as it moves) and from then on integrated, never re-measured:

    X_e''  = M^-1 (F - B X_e' - K X_e)
    X_e'  += X_e'' T            (semi-implicit Euler: velocity first, as eq 10 prints)
    X_e   += X_e' T
    X_u    = X_d + X_e

The force F is eq 7-8 on x and y only, evaluated at the filter's own pose X_u = X_d + X_e
(the pose the admittance model describes), not at the measured robot. With X_e
re-measured every step the two are the same point; with X_e as the filter's state, the
measured robot would feed the inner loop's tracking error back into the filter: the
force is one-sided and steep just inside rho_d (5 N/m against k = 1 N/m), so a robot
that wobbles about rho_d under sensing noise, or swerves toward the person round an
obstacle, charges X_e outward and the reference then needs seconds to come back
(docs/tuning.md has the measurement). The robot is
kept out of the intimate zone by tracking a reference that the force keeps out of it,
and by the safety limiter.

:func:`stable_step` gives the exact stability bound of this update (T omega_n < 2
without damping); the tests check it against the control rate, including the
stiffening the force adds inside rho_d.
"""

from __future__ import annotations

import math

import numpy as np

from accompany_ros.core.accompany import Pose
from accompany_ros.core.force import interaction_force
from accompany_ros.core.geometry import wrap
from accompany_ros.core.params import AdmittanceParams


def stable_step(m: float, b: float, k: float) -> float:
    """Largest sample time for which semi-implicit Euler of m x'' + b x' + k x = 0 is
    stable: its update matrix has trace 2 - (bT + kT^2)/m and determinant 1 - bT/m, and
    Jury's conditions reduce to k T^2 + 2 b T - 4 m < 0."""
    if k <= 0.0:
        return math.inf
    return (-2.0 * b + math.sqrt(4.0 * b * b + 16.0 * k * m)) / (2.0 * k)


class AdmittanceFilter:
    """Second-order reference filter driven by the interaction force."""

    def __init__(self, params: AdmittanceParams, rho_d: float) -> None:
        self.p = params
        self.rho_d = rho_d
        self.m = np.array([params.m_xy, params.m_xy, params.m_th])
        self.b = np.array([params.b_xy, params.b_xy, params.b_th])
        self.k = np.array([params.k_xy, params.k_xy, params.k_th])
        self.xe = np.zeros(3)
        self.ve = np.zeros(3)
        self.initialised = False
        self.force = (0.0, 0.0)

    def reset(self, robot: Pose, robot_vel: tuple[float, float, float], xd: Pose,
              xd_vel: tuple[float, float, float]) -> None:
        """Start the reference at the robot's pose and velocity (no jump in cmd_vel)."""
        self.xe = np.array([robot.x - xd.x, robot.y - xd.y, wrap(robot.th - xd.th)])
        self.ve = np.array(robot_vel) - np.array(xd_vel)
        self.initialised = True

    def step(self, dt: float, person_xy: tuple[float, float], xd: Pose,
             xd_vel: tuple[float, float, float]) -> tuple[Pose, tuple[float, float, float]]:
        """Advance by ``dt``; return the reference X_u and its velocity."""
        if not self.initialised:
            raise RuntimeError("AdmittanceFilter.step before reset")
        at = (xd.x + float(self.xe[0]), xd.y + float(self.xe[1]))
        fx, fy = interaction_force(at, person_xy, self.rho_d, self.p.gamma, self.p.n)
        self.force = (fx, fy)
        f = np.array([fx, fy, 0.0])
        acc = (f - self.b * self.ve - self.k * self.xe) / self.m
        self.ve = self.ve + acc * dt
        self.xe = self.xe + self.ve * dt
        self.xe[2] = wrap(float(self.xe[2]))
        xu = Pose(xd.x + float(self.xe[0]), xd.y + float(self.xe[1]), wrap(xd.th + float(self.xe[2])))
        vu = (xd_vel[0] + float(self.ve[0]), xd_vel[1] + float(self.ve[1]), xd_vel[2] + float(self.ve[2]))
        return xu, vu
