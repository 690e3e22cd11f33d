"""Person walks built from the everyday-places schema: a waypoint path, and a pause.

(Kept out of :mod:`accompany_ros.sim.person`, which holds the paper's walk models.)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.types import PersonState
from accompany_ros.sim.person import PersonModel

#: a person turns a corner of a waypoint path on an arc of this radius (less where a leg
#: is too short for it), not on the spot
CORNER_RADIUS = 1.5  # m
PATH_SPACING = 0.02  # m between points of the densified path


def waypoint_path(points: NDArray[np.float64], radius: float = CORNER_RADIUS) -> NDArray[np.float64]:
    """A dense polyline through ``points`` (K >= 2) with every corner filleted by an arc."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    pieces = [p[:1]]
    start = p[0]
    for i in range(1, len(p) - 1):
        a, b = p[i] - p[i - 1], p[i + 1] - p[i]
        la, lb = float(np.hypot(*a)), float(np.hypot(*b))
        a, b = a / la, b / lb
        turn = math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b))
        if abs(turn) < 1e-6:
            continue
        tan_len = min(radius * math.tan(abs(turn) / 2.0), 0.5 * la, 0.5 * lb)
        r = tan_len / math.tan(abs(turn) / 2.0)
        t1 = p[i] - a * tan_len
        sign = 1.0 if turn > 0.0 else -1.0
        centre = t1 + sign * r * np.array([-a[1], a[0]])
        a0 = math.atan2(t1[1] - centre[1], t1[0] - centre[0])
        n = max(int(abs(turn) * r / PATH_SPACING), 2)
        ang = a0 + sign * np.linspace(0.0, abs(turn), n)
        pieces += [_line(start, t1), np.column_stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)])]
        start = p[i] + b * tan_len
    pieces.append(_line(start, p[-1]))
    out = np.vstack(pieces)
    keep = np.concatenate([[True], np.hypot(*np.diff(out, axis=0).T) > 1e-9])
    return out[keep]


def _line(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    n = max(int(np.hypot(*(b - a)) / PATH_SPACING), 1)
    u = np.linspace(0.0, 1.0, n + 1)[:, None]
    return a + u * (b - a)


@dataclasses.dataclass
class PausedWalk:
    """``inner`` with a stop: the person stands still from ``at`` for ``hold`` seconds,
    then walks on from where they stood (same walking direction while standing)."""

    inner: PersonModel
    at: float
    hold: float

    def __post_init__(self) -> None:
        self.duration = self.inner.duration + self.hold

    def state(self, t: float) -> PersonState:
        if t < self.at:
            return self.inner.state(t)
        if t < self.at + self.hold:
            p = self.inner.state(self.at)
            return PersonState(p.x, p.y, p.th, 0.0, 0.0, 0.0)
        return self.inner.state(t - self.hold)
