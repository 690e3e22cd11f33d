"""Proxemic interaction force (eq 7-8).

f_s(rho) = gamma (exp(-rho^n / rho_d) - exp(-rho_d^(n-1))) / (1 - exp(-rho_d^(n-1)))
inside rho_d and 0 outside: gamma at contact, 0 at rho_d, continuous. Its direction is
from the person to the robot (eq 8 with the minus sign), so it pushes the robot away.
"""

from __future__ import annotations

import math


def force_magnitude(rho: float, rho_d: float, gamma: float, n: float) -> float:
    """|f_s| at distance ``rho``."""
    if rho > rho_d:
        return 0.0
    floor = math.exp(-(rho_d ** (n - 1.0)))
    return gamma * (math.exp(-(rho**n) / rho_d) - floor) / (1.0 - floor)


def interaction_force(
    robot_xy: tuple[float, float],
    person_xy: tuple[float, float],
    rho_d: float,
    gamma: float,
    n: float,
) -> tuple[float, float]:
    """World-frame force (f_x, f_y) on the robot; zero outside rho_d.

    At rho == 0 the direction is undefined; the force is then returned as zero rather
    than pointing anywhere (the robot's centre is never on the person's in practice).
    """
    dx, dy = robot_xy[0] - person_xy[0], robot_xy[1] - person_xy[1]
    rho = math.hypot(dx, dy)
    if rho > rho_d or rho == 0.0:
        return 0.0, 0.0
    f = force_magnitude(rho, rho_d, gamma, n)
    return f * dx / rho, f * dy / rho
