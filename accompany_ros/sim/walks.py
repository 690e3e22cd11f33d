"""Person walks built from the everyday-places schema: a waypoint path, and a pause.

(Kept out of :mod:`accompany_ros.sim.person`, which holds the paper's walk models.)
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.accompany import PersonState
from accompany_ros.sim.person import PersonModel

#: corners of a waypoint path are rounded with this many Chaikin passes (a person turns
#: a corner on an arc of roughly a quarter of the shorter leg, not on the spot)
CHAIKIN_PASSES = 4
PATH_SPACING = 0.02  # m between points of the densified path


def waypoint_path(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """A dense, corner-rounded polyline through ``points`` (K >= 2, first and last kept)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    for _ in range(CHAIKIN_PASSES):
        q = 0.75 * p[:-1] + 0.25 * p[1:]
        r = 0.25 * p[:-1] + 0.75 * p[1:]
        mid = np.empty((2 * len(q), 2))
        mid[0::2], mid[1::2] = q, r
        p = np.vstack([p[:1], mid, p[-1:]])
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 1e-9])
    p, s = p[keep], s[keep]
    u = np.linspace(0.0, s[-1], max(int(s[-1] / PATH_SPACING), 2) + 1)
    return np.column_stack([np.interp(u, s, p[:, 0]), np.interp(u, s, p[:, 1])])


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
