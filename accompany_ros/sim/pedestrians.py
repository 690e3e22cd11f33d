"""Bystanders: people walking by who are obstacles to the pair (not the accompanied person).

Two kinds of group, both stepped by the sim at its own rate:

* :class:`ReplayCrowd`: real ETH/UCY pedestrians replayed from a ``frame id x y`` file,
  linearly interpolated between the 2.5 Hz samples; a pedestrian exists only within
  their own track's time span (they enter and leave the scene).
* :class:`SocialForceCrowd`: Helbing's social force model (Helbing and Molnar 1995, with
  the exponential repulsion of Helbing, Farkas and Vicsek 2000), per unit mass, plus a
  sidestep (SIDESTEP: someone ahead also pushes the walker to their right, or two walkers
  meeting head-on stall face to face)::

      a_i = (v0_i e_i - v_i) / TAU
            + sum_j A exp((r_i + r_j - d_ij) / B) n_ij (LAMBDA + (1 - LAMBDA)(1 + cos phi_ij) / 2)
            + sum_walls A_WALL exp((r_i - d_iw) / B_WALL) n_iw

  The others j are the other walkers, the accompanied person and the robot, so the walkers
  react to the pair. Each walker starts at a seeded random point of the region and walks
  through the point mirrored in the region's centre and on, out of the region: the
  walkers cross each other (and the pair) in the middle, once. Deterministic for a
  given seed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core import segments
from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.metrics import BYSTANDER_RADIUS
from accompany_ros.sim.person import ETH_UCY_SECONDS_PER_FRAME, PersonModelError, read_tracks

Array = NDArray[np.float64]

TAU = 0.5  # s, relaxation to the desired velocity
A = 5.0  # m/s^2, repulsion at contact (above the 2.4 m/s^2 drive v0/TAU: people do not walk into others)
B = 0.3  # m, its range
LAMBDA = 0.35  # anisotropy: weight of someone behind you
SIDESTEP = 0.4  # share of the repulsion from someone ahead that turns the walker to their right
A_WALL = 5.0  # m/s^2
B_WALL = 0.1  # m
SPEED_MEAN, SPEED_SD = 1.2, 0.15  # m/s, desired walking speed (Helbing: 1.34 +- 0.26)
GOAL_REACHED = 0.5  # m


class PedestrianError(AccompanyError):
    """A pedestrian group cannot be built from its description."""


class Crowd(Protocol):
    def step(self, t: float, dt: float, others: Array, walls: Array) -> None:
        """Advance to time ``t``; ``others`` rows (x, y, radius) are the person and the robot."""

    def state(self) -> Array:
        """The bystanders present now, rows (x, y, vx, vy)."""


class ReplayCrowd:
    """ETH/UCY pedestrians replayed; ``shift`` is added to the file's coordinates and
    time 0 is the file's time ``start`` (s; None: its first frame)."""

    def __init__(self, path: Path, ids: list[int] | None, shift: tuple[float, float], start: float | None,
                 exclude: int | None = None) -> None:
        try:
            tracks = read_tracks(path)
        except PersonModelError as err:
            raise PedestrianError(str(err)) from err
        wanted = sorted(tracks) if ids is None else [int(i) for i in ids]
        missing = [i for i in wanted if i not in tracks]
        if missing:
            raise PedestrianError(f"{path}: no track with id {missing[0]}")
        t0 = min(ts[0] for ts, _ in tracks.values()) if start is None else start
        self.tracks: list[tuple[Array, Array]] = []
        for i in wanted:
            if i == exclude:
                continue
            ts, xy = tracks[i]
            # whole frames after t0, exactly: a walker who enters at a control step enters
            # at it, not a step later by the rounding of two large frame times
            ts = np.round((ts - t0) / ETH_UCY_SECONDS_PER_FRAME) * ETH_UCY_SECONDS_PER_FRAME
            if len(ts) < 2 or ts[-1] < 0.0:  # gone before the run starts
                continue
            self.tracks.append((ts, xy + np.asarray(shift)))
        self._now = np.zeros((0, 4))

    def step(self, t: float, dt: float, others: Array, walls: Array) -> None:
        rows = []
        for ts, xy in self.tracks:
            if not ts[0] <= t <= ts[-1]:
                continue
            k = min(int(np.searchsorted(ts, t, side="right")) - 1, len(ts) - 2)
            u = (t - ts[k]) / (ts[k + 1] - ts[k])
            p = xy[k] + u * (xy[k + 1] - xy[k])
            v = (xy[k + 1] - xy[k]) / (ts[k + 1] - ts[k])
            rows.append((p[0], p[1], v[0], v[1]))
        self._now = np.array(rows).reshape(-1, 4)

    def state(self) -> Array:
        return self._now


class SocialForceCrowd:
    """``n`` reactive walkers crossing ``region`` (xmin, ymin, xmax, ymax); see the module docstring."""

    def __init__(self, n: int, seed: int, region: tuple[float, float, float, float]) -> None:
        rng = np.random.default_rng(seed)
        lo, hi = np.array(region[:2]), np.array(region[2:])
        if n < 1 or np.any(hi <= lo):
            raise PedestrianError("social_force needs n >= 1 and a region with xmin < xmax, ymin < ymax")
        centre = (lo + hi) / 2.0
        self.pos = rng.uniform(lo, hi, (n, 2))
        leg = 2.0 * (centre - self.pos)
        length = np.hypot(leg[:, 0], leg[:, 1])
        # a walker starting near the centre still crosses: at least half the region's span
        span = 0.5 * float(np.min(hi - lo))
        angle = np.where(length > 1e-6, np.arctan2(leg[:, 1], leg[:, 0]), rng.uniform(-np.pi, np.pi, n))
        length = np.maximum(length, span)
        self.heading = np.column_stack([np.cos(angle), np.sin(angle)]) * length[:, None]  # on past the goal
        self.goals = self.pos + self.heading
        self.v0 = np.clip(rng.normal(SPEED_MEAN, SPEED_SD, n), 0.6, 1.8)
        self.vel = np.zeros((n, 2))
        self.t = 0.0

    def step(self, t: float, dt: float, others: Array, walls: Array) -> None:
        if dt <= 0.0:
            return
        n = len(self.pos)
        to_goal = self.goals - self.pos
        dist = np.hypot(to_goal[:, 0], to_goal[:, 1])
        reached = dist < GOAL_REACHED
        self.goals[reached] += self.heading[reached]
        to_goal = self.goals - self.pos
        dist = np.hypot(to_goal[:, 0], to_goal[:, 1])
        e = to_goal / np.maximum(dist, 1e-9)[:, None]
        acc = (self.v0[:, None] * e - self.vel) / TAU
        # everyone else: the other walkers, then the person and the robot
        o = np.asarray(others, dtype=float).reshape(-1, 3)
        pts = np.vstack([self.pos, o[:, :2]])
        rad = np.concatenate([np.full(n, BYSTANDER_RADIUS), o[:, 2]])
        diff = self.pos[:, None, :] - pts[None, :, :]
        d = np.hypot(diff[:, :, 0], diff[:, :, 1])
        np.fill_diagonal(d[:, :n], np.inf)
        nij = diff / np.maximum(d, 1e-9)[:, :, None]
        heading = self.vel / np.maximum(np.hypot(self.vel[:, 0], self.vel[:, 1]), 1e-9)[:, None]
        cos_phi = -np.sum(nij * heading[:, None, :], axis=2)  # 1 when the other is straight ahead
        weight = LAMBDA + (1.0 - LAMBDA) * (1.0 + cos_phi) / 2.0
        mag = A * np.exp((BYSTANDER_RADIUS + rad[None, :] - d) / B) * weight
        # n_ij turned a little toward the walker's right: head-on, the pure model stalls
        # face to face; people step aside (and keep right)
        side = np.stack([nij[:, :, 1], -nij[:, :, 0]], axis=2) * (cos_phi > 0.0)[:, :, None]
        acc += np.sum(mag[:, :, None] * (nij - SIDESTEP * side), axis=1)
        if len(walls):
            dw, cw = segments.closest_points(self.pos, walls)
            away = self.pos[:, None, :] - cw
            nw = away / np.maximum(dw, 1e-9)[:, :, None]
            acc += np.sum((A_WALL * np.exp((BYSTANDER_RADIUS - dw) / B_WALL))[:, :, None] * nw, axis=1)
        self.vel += acc * dt
        speed = np.hypot(self.vel[:, 0], self.vel[:, 1])
        cap = 1.3 * self.v0
        self.vel *= np.minimum(1.0, cap / np.maximum(speed, 1e-9))[:, None]
        self.pos += self.vel * dt
        self.t = t

    def state(self) -> Array:
        return np.column_stack([self.pos, self.vel])
