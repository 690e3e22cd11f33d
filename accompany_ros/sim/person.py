"""Person motion models: straight walk, figure-8 walk, replay of a real pedestrian track.

Every model gives :meth:`state(t) <PersonModel.state>`: position, walking direction
(from the direction of motion, held while standing), world velocity and turn rate.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.accompany import PersonState
from accompany_ros.core.errors import AccompanyError

#: below this speed the walking direction is held, m/s
STANDING = 0.2
#: ETH/UCY frame numbers step by 10 per 0.4 s
ETH_UCY_SECONDS_PER_FRAME = 0.04


class PersonModelError(AccompanyError):
    """A person model cannot be built from the given data."""


class PersonModel(Protocol):
    duration: float

    def state(self, t: float) -> PersonState: ...


class StraightWalk:
    """Constant-speed straight walk from ``start`` (x, y, heading)."""

    def __init__(self, start: tuple[float, float, float], speed: float, duration: float) -> None:
        self.start = start
        self.speed = speed
        self.duration = duration

    def state(self, t: float) -> PersonState:
        x0, y0, th = self.start
        c, s = math.cos(th), math.sin(th)
        d = self.speed * min(max(t, 0.0), self.duration)
        moving = 0.0 <= t <= self.duration
        v = self.speed if moving else 0.0
        return PersonState(x0 + d * c, y0 + d * s, th, v * c, v * s, 0.0)


class SampledColumns:
    """``np.interp`` at one scalar abscissa for several columns sampled on the same
    increasing ``xp``, with plain floats: one bisection, then np.interp's own arithmetic
    (the sample itself at a knot or beyond either end, else slope * (x - x_j) + y_j with
    slope = (y_j+1 - y_j) / (x_j+1 - x_j)), so the values are bitwise those of np.interp
    at a fraction of its per-call cost."""

    def __init__(self, xp: NDArray[np.float64], columns: Sequence[NDArray[np.float64]]) -> None:
        self.xp: list[float] = xp.tolist()
        self.fp: list[list[float]] = [c.tolist() for c in columns]
        dx = np.diff(xp)
        self.slopes: list[list[float]] = [(np.diff(c) / dx).tolist() for c in columns]
        self._last = len(self.xp) - 1

    def __call__(self, x: float) -> list[float]:
        if x != x:  # NaN in, NaN out, as np.interp
            return [math.nan] * len(self.fp)
        j = bisect_right(self.xp, x) - 1
        if j < 0:
            return [f[0] for f in self.fp]
        if j == self._last or self.xp[j] == x:
            return [f[j] for f in self.fp]
        d = x - self.xp[j]
        return [slope[j] * d + f[j] for slope, f in zip(self.slopes, self.fp, strict=True)]


class PathWalk:
    """Walk along a dense polyline (arc-length parametrised) at ``speed``, slowing down
    at ``decel`` to stand still at the end of the path (a person does not stop dead)."""

    def __init__(self, points: NDArray[np.float64], speed: float, decel: float = 1.0) -> None:
        seg = np.hypot(np.diff(points[:, 0]), np.diff(points[:, 1]))
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.points = points
        tangent = np.gradient(points, self.s, axis=0)
        self.heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
        self.curvature = np.gradient(self.heading, self.s)
        self.speed = speed
        self.decel = decel
        self.length = float(self.s[-1])
        self._t_brake = (self.length - speed * speed / (2.0 * decel)) / speed
        self.duration = self._t_brake + speed / decel
        self._at: SampledColumns | None = None  # built on first use: a scenario's validation never steps

    def _progress(self, t: float) -> tuple[float, float]:
        """Arc length and speed at time t."""
        t = max(t, 0.0)
        if t <= self._t_brake:
            return self.speed * t, self.speed
        tb = min(t - self._t_brake, self.speed / self.decel)
        v = self.speed - self.decel * tb
        return self.speed * self._t_brake + self.speed * tb - 0.5 * self.decel * tb * tb, v

    def state(self, t: float) -> PersonState:
        s, v = self._progress(t)
        s = min(s, self.length)
        if self._at is None:
            self._at = SampledColumns(self.s, [self.points[:, 0], self.points[:, 1], self.heading, self.curvature])
        x, y, th, k = self._at(s)
        return PersonState(x, y, math.atan2(math.sin(th), math.cos(th)), v * math.cos(th), v * math.sin(th), k * v)


def figure8_points(center: tuple[float, float] = (4.5, -4.75), a: float = 3.5, b: float = 2.625,
                   laps: int = 1, n: int = 4000) -> NDArray[np.float64]:
    """A figure-8 of two ellipses (semi-axes a along x, b along y) touching at ``center``:
    the lower lobe counter-clockwise, then the upper lobe clockwise, starting at the
    centre heading -x. With the defaults it spans x in [1, 8] m, y in [-10, 0.5] m (the
    region of the paper's Table 4 placements), and its tightest radius is b^2/a = 1.97 m,
    so a robot 1 m on the inside of a turn still walks a 0.97 m radius."""
    cx, cy = center
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    lower = np.column_stack([cx + a * np.cos(np.pi / 2 + t), cy - b + b * np.sin(np.pi / 2 + t)])
    upper = np.column_stack([cx + a * np.cos(-np.pi / 2 - t), cy + b + b * np.sin(-np.pi / 2 - t)])
    lap = np.vstack([lower, upper])
    return np.vstack([lap] * laps + [lap[:1]])


class TrackWalk:
    """Replay of a real pedestrian track (``frame id x y`` file, ETH/UCY format),
    interpolated with a Catmull-Rom spline (C1, passes through every sample), shifted so
    it starts at ``origin`` (or unshifted when ``origin`` is None)."""

    def __init__(self, times: NDArray[np.float64], xy: NDArray[np.float64],
                 origin: tuple[float, float] | None = None) -> None:
        if len(times) < 4:
            raise PersonModelError("a track needs at least 4 samples")
        self.t = times - times[0]
        self.xy = xy - xy[0] + np.asarray(origin) if origin is not None else xy.copy()
        self.duration = float(self.t[-1])
        self.dt = float(np.median(np.diff(self.t)))
        pad = np.vstack([2 * self.xy[0] - self.xy[1], self.xy, 2 * self.xy[-1] - self.xy[-2]])
        self._pad = pad
        speed = np.hypot(*np.gradient(self.xy, self.t, axis=0).T)
        moving = np.flatnonzero(speed > STANDING)
        v0 = np.gradient(self.xy, self.t, axis=0)[moving[0] if len(moving) else 0]
        self._th0 = math.atan2(v0[1], v0[0])

    @classmethod
    def from_file(cls, path: Path, track_id: int, origin: tuple[float, float] | None = None) -> TrackWalk:
        try:
            data = np.loadtxt(path, ndmin=2)
        except (OSError, ValueError) as err:
            raise PersonModelError(f"cannot read track file {path}: {err}") from err
        if data.shape[1] < 4:
            raise PersonModelError(f"{path}: expected 'frame id x y' columns")
        rows = data[data[:, 1] == track_id]
        if len(rows) == 0:
            raise PersonModelError(f"{path}: no track with id {track_id}")
        rows = rows[np.argsort(rows[:, 0])]
        return cls(rows[:, 0] * ETH_UCY_SECONDS_PER_FRAME, rows[:, 2:4], origin)

    def _spline(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        t = min(max(t, 0.0), self.duration)
        i = min(int(np.searchsorted(self.t, t, side="right")) - 1, len(self.t) - 2)
        h = self.t[i + 1] - self.t[i]
        u = (t - self.t[i]) / h
        p0, p1, p2, p3 = self._pad[i], self._pad[i + 1], self._pad[i + 2], self._pad[i + 3]
        pos = 0.5 * ((2 * p1) + (-p0 + p2) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u**2 + (-p0 + 3 * p1 - 3 * p2 + p3) * u**3)
        vel = 0.5 * ((-p0 + p2) + 2 * (2 * p0 - 5 * p1 + 4 * p2 - p3) * u + 3 * (-p0 + 3 * p1 - 3 * p2 + p3) * u**2) / h
        return pos, vel

    def state(self, t: float) -> PersonState:
        pos, vel = self._spline(t)
        if t > self.duration:
            vel = np.zeros(2)
        speed = math.hypot(vel[0], vel[1])
        # heading from the direction of motion, held while standing
        th = math.atan2(vel[1], vel[0]) if speed > STANDING else self._heading_before(t)
        h = 0.05
        p_a, v_a = self._spline(t - h)
        p_b, v_b = self._spline(t + h)
        w = 0.0
        if speed > STANDING and math.hypot(*v_a) > STANDING and math.hypot(*v_b) > STANDING:
            dth = math.atan2(v_b[1], v_b[0]) - math.atan2(v_a[1], v_a[0])
            w = math.atan2(math.sin(dth), math.cos(dth)) / (2 * h)
        return PersonState(float(pos[0]), float(pos[1]), th, float(vel[0]), float(vel[1]), w)

    def _heading_before(self, t: float) -> float:
        """Last walking direction before ``t`` (or the first one)."""
        k = min(int(np.searchsorted(self.t, t)), len(self.t) - 1)
        while k > 0:
            d = self.xy[k] - self.xy[k - 1]
            if math.hypot(d[0], d[1]) / self.dt > STANDING:
                return math.atan2(d[1], d[0])
            k -= 1
        return self._th0
