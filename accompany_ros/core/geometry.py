"""Planar geometry helpers (REP-103: x forward, y left, angles in rad wrapped to (-pi, pi])."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def wrap(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def wrap_array(angles: ArrayLike) -> NDArray[np.float64]:
    """Vectorised :func:`wrap`."""
    a = np.asarray(angles, dtype=float)
    out = np.mod(a + np.pi, 2.0 * np.pi)
    out = np.where(out <= 0.0, out + 2.0 * np.pi, out)
    return out - np.pi


def to_body(dx: float, dy: float, theta: float) -> tuple[float, float]:
    """Rotate a world-frame vector into a frame with heading ``theta``."""
    c, s = math.cos(theta), math.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy


def to_world(bx: float, by: float, theta: float) -> tuple[float, float]:
    """Rotate a vector from a frame with heading ``theta`` into the world frame."""
    c, s = math.cos(theta), math.sin(theta)
    return c * bx - s * by, s * bx + c * by


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about z) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation ``yaw`` about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)
