"""Accompanying model (paper section 1.3, eq 4-5).

zeta = (rho, alpha, beta): rho the robot-person distance, alpha the bearing of the robot
seen from the person in the person's frame, beta the robot heading relative to the
person's walking direction. LEFT: alpha_d = +pi/2, RIGHT: alpha_d = -pi/2 (= 3pi/2);
beta_d = 0.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.geometry import wrap, wrap_array
from accompany_ros.core.types import PersonState, Pose


def alpha_desired(side: str) -> float:
    """alpha_d for the accompanying side."""
    if side == "left":
        return math.pi / 2.0
    if side == "right":
        return -math.pi / 2.0
    raise ValueError(f"side must be 'left' or 'right', got {side!r}")


def zeta(robot: Pose, person: PersonState) -> tuple[float, float, float]:
    """(rho, alpha, beta) of the robot relative to the person."""
    dx, dy = robot.x - person.x, robot.y - person.y
    rho = math.hypot(dx, dy)
    alpha = wrap(math.atan2(dy, dx) - person.th)
    beta = wrap(robot.th - person.th)
    return rho, alpha, beta


def zeta_arrays(
    robot_xyth: NDArray[np.float64], person_xyth: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Vectorised :func:`zeta` over (N, 3) arrays; returns (N, 3)."""
    d = robot_xyth[:, :2] - person_xyth[:, :2]
    rho = np.hypot(d[:, 0], d[:, 1])
    alpha = wrap_array(np.arctan2(d[:, 1], d[:, 0]) - person_xyth[:, 2])
    beta = wrap_array(robot_xyth[:, 2] - person_xyth[:, 2])
    return np.column_stack([rho, alpha, beta])


def desired_pose(person: PersonState, side: str, rho_d: float) -> Pose:
    """X_d (eq 4) with beta_d = 0."""
    a = alpha_desired(side) + person.th
    return Pose(person.x + rho_d * math.cos(a), person.y + rho_d * math.sin(a), wrap(person.th))


def desired_velocity(person: PersonState, side: str, rho_d: float) -> tuple[float, float, float]:
    """Time derivative of X_d for a person moving with (vx, vy) and turning at w."""
    a = alpha_desired(side) + person.th
    return (
        person.vx - rho_d * math.sin(a) * person.w,
        person.vy + rho_d * math.cos(a) * person.w,
        person.w,
    )


def pose_error(robot: Pose, target: Pose) -> tuple[float, float, float]:
    """X_e = X_r - X_d (eq 5), heading wrapped."""
    return robot.x - target.x, robot.y - target.y, wrap(robot.th - target.th)


@functools.lru_cache(maxsize=32)
def _sample_times(horizon: float, step: float) -> tuple[float, ...]:
    return tuple(np.arange(0.0, horizon + 1e-9, step).tolist())


def walk_samples(person: PersonState, horizon: float, step: float) -> list[tuple[float, float, float]]:
    """The person's positions and walking directions (x, y, th) every ``step`` over the
    next ``horizon`` seconds, walking on at the current speed and turn rate (a
    constant-turn prediction); plain floats: the per-step checks run on a few samples."""
    speed = math.hypot(person.vx, person.vy)
    x0, y0, th0, w = person.x, person.y, person.th, person.w
    ts = _sample_times(horizon, step)
    if abs(w) > 1e-6:
        r, s0, c0 = speed / w, math.sin(th0), math.cos(th0)
        out = []
        for t in ts:
            th = th0 + w * t
            out.append((x0 + r * (math.sin(th) - s0), y0 - r * (math.cos(th) - c0), th))
        return out
    c, s = math.cos(th0), math.sin(th0)
    return [(x0 + speed * t * c, y0 + speed * t * s, th0 + w * t) for t in ts]


def predict_walk(person: PersonState, horizon: float, step: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`walk_samples` as arrays x, y, th."""
    a = np.array(walk_samples(person, horizon, step))
    return a[:, 0], a[:, 1], a[:, 2]


def slots(x: NDArray[np.float64], y: NDArray[np.float64], th: NDArray[np.float64], side: str, rho_d: float
          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """X_d's positions (x, y) beside the walk of :func:`predict_walk` on ``side``."""
    a = th + alpha_desired(side)
    return x + rho_d * np.cos(a), y + rho_d * np.sin(a)


def predict(person: PersonState, side: str, rho_d: float, horizon: float, step: float
            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The person's and the desired pose's positions, (K, 2) each, over the next
    ``horizon`` seconds (:func:`predict_walk`, :func:`slots`)."""
    x, y, th = predict_walk(person, horizon, step)
    return np.column_stack([x, y]), np.column_stack(slots(x, y, th, side, rho_d))
