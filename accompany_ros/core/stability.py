"""The stability bound of the admittance filter's update (core/admittance.py).

Kept apart from the filter so that the parameter checks (core/params.py, the control
rate's floor) can use it without importing the filter, which imports them.
"""

from __future__ import annotations

import math


def stable_step(m: float, b: float, k: float) -> float:
    """Largest sample time for which semi-implicit Euler of m x'' + b x' + k x = 0 is
    stable: its update matrix has trace 2 - (bT + kT^2)/m and determinant 1 - bT/m, and
    Jury's conditions reduce to k T^2 + 2 b T - 4 m < 0."""
    if k <= 0.0:
        return math.inf
    return (-2.0 * b + math.sqrt(4.0 * b * b + 16.0 * k * m)) / (2.0 * k)
