"""Person motion models: straight walk, figure-8 walk, replay of a real pedestrian track.

Every model gives :meth:`state(t) <PersonModel.state>`: position, walking direction
(from the direction of motion, held while standing), world velocity and turn rate.
"""

from __future__ import annotations

import functools
import math
from bisect import bisect_right
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.files import InputFileError, read_text
from accompany_ros.core.motion import STANDING, WALKING
from accompany_ros.core.types import PersonState

#: on stopping, the direction of this last stretch walked is held, m
STOP_STRETCH = 0.3
#: fastest a person turns their walking direction, rad/s (a turn-about takes about 1 s)
MAX_TURN_RATE = math.pi
#: the walking direction of a track is that of its path over this far either side, m
HALF_CHORD = 0.4
#: deceleration past a track's last sample, m/s^2 (as PathWalk's final stop)
TRACK_END_DECEL = 1.0
#: step of the precomputed walking direction of a track, s
HEADING_STEP = 0.01
#: ETH/UCY frame numbers step by 10 per 0.4 s
ETH_UCY_SECONDS_PER_FRAME = 0.04
#: a track file is at most this big (the largest ETH/UCY file is under 1 MB)
MAX_TRACK_BYTES = 16 * 1024 * 1024
#: frame numbers, ids and coordinates (m) of a track file at most this big in magnitude
MAX_TRACK_VALUE = 1.0e7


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


@functools.lru_cache(maxsize=8)
def read_tracks(path: Path) -> dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Every track of an ETH/UCY ``frame id x y`` file: id -> (times in s, (N, 2) positions),
    time-ordered; read once per process (a bench runs hundreds of tracks of one file).
    The file is bounded (:func:`~accompany_ros.core.files.read_text`, MAX_TRACK_BYTES) and
    every number checked finite and within MAX_TRACK_VALUE; an error names the line, never
    its text."""
    try:
        text = read_text(path, "track file", MAX_TRACK_BYTES)
    except InputFileError as err:
        raise PersonModelError(str(err)) from None
    values: list[list[float]] = []
    for n, line in enumerate(text.splitlines(), 1):
        cols = line.split()
        if not cols or cols[0].startswith("#"):
            continue
        try:
            row = [float(c) for c in cols[:4]]
        except ValueError:
            row = []
        if len(row) < 4 or not all(math.isfinite(c) and abs(c) <= MAX_TRACK_VALUE for c in row):
            raise PersonModelError(f"track file {path}: line {n}: expected 'frame id x y', finite numbers "
                                   f"within [-{MAX_TRACK_VALUE:g}, {MAX_TRACK_VALUE:g}]")
        values.append(row)
    if not values:
        raise PersonModelError(f"track file {path}: no 'frame id x y' lines")
    data = np.array(values)
    out = {}
    for tid in np.unique(data[:, 1]):
        rows = data[data[:, 1] == tid]
        rows = rows[np.argsort(rows[:, 0])]
        if np.any(np.diff(rows[:, 0]) <= 0.0):  # the spline divides by the time between samples
            raise PersonModelError(f"track file {path}: track {int(tid)} has two samples at one frame")
        out[int(tid)] = (rows[:, 0] * ETH_UCY_SECONDS_PER_FRAME, rows[:, 2:4])
    return out


class TrackWalk:
    """Replay of a real pedestrian track (``frame id x y`` file, ETH/UCY format),
    interpolated with a Catmull-Rom spline (C1, passes through every sample), shifted so
    it starts at ``origin`` (or unshifted when ``origin`` is None), and ended by braking
    to a stand (``duration`` includes it; see :meth:`_motion`)."""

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
        self._t_last = self.duration
        _, v_end = self._spline(self._t_last)
        self._v_end = v_end
        self.duration += float(np.hypot(*v_end)) / TRACK_END_DECEL
        self._ts = np.arange(0.0, self.duration + HEADING_STEP, HEADING_STEP)
        self._th = self._walking_direction(self._ts)

    @classmethod
    def from_file(cls, path: Path, track_id: int, origin: tuple[float, float] | None = None) -> TrackWalk:
        tracks = read_tracks(Path(path))
        if track_id not in tracks:
            raise PersonModelError(f"{path}: no track with id {track_id}")
        t, xy = tracks[track_id]
        return cls(t, xy, origin)

    def _spline(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        t = min(max(t, 0.0), self.duration)
        i = min(int(np.searchsorted(self.t, t, side="right")) - 1, len(self.t) - 2)
        h = self.t[i + 1] - self.t[i]
        u = (t - self.t[i]) / h
        p0, p1, p2, p3 = self._pad[i], self._pad[i + 1], self._pad[i + 2], self._pad[i + 3]
        pos = 0.5 * ((2 * p1) + (-p0 + p2) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u**2 + (-p0 + 3 * p1 - 3 * p2 + p3) * u**3)
        vel = 0.5 * ((-p0 + p2) + 2 * (2 * p0 - 5 * p1 + 4 * p2 - p3) * u + 3 * (-p0 + 3 * p1 - 3 * p2 + p3) * u**2) / h
        return pos, vel

    def _motion(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Position and velocity: the spline, then braking at TRACK_END_DECEL along the
        last direction (a track ends where the person leaves the camera's view, at
        walking pace; they do not stop dead), then standing."""
        if t <= self._t_last:
            return self._spline(t)
        pos, _ = self._spline(self._t_last)
        v = float(np.hypot(*self._v_end))
        if v <= 0.0:
            return pos, np.zeros(2)
        u = self._v_end / v
        tb = min(t - self._t_last, v / TRACK_END_DECEL)
        return pos + u * (v * tb - 0.5 * TRACK_END_DECEL * tb * tb), u * max(v - TRACK_END_DECEL * tb, 0.0)

    def _walking_direction(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """The walking direction at ``ts`` (unwrapped), computed once in time order.

        The path's direction (see HALF_CHORD) while walking; standing below STANDING and
        walking again only above WALKING (a shuffle about one threshold flipped the
        direction back and forth); while standing, the direction of the last
        STOP_STRETCH walked (the spline's direction as it slows down is that of the
        last few centimetres, noise of the 2.5 Hz track); and it turns at most at
        MAX_TURN_RATE, as a body does: the raw direction stepped by nearly pi in one
        control step where a person reversed or restarted. Before the first walk: the
        first walking direction."""
        motion = [self._motion(float(t)) for t in ts]
        pos = np.array([m[0] for m in motion])
        vel = np.array([m[1] for m in motion])
        speed = np.hypot(vel[:, 0], vel[:, 1])
        # the direction of the path over +-HALF_CHORD about the person: the 2.5 Hz
        # annotations wobble the spline's tangent within half a second at walking
        # pace, which a body does not (it swung the desired pose to a stand)
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pos, axis=0).T))])
        lo = np.clip(np.searchsorted(arc, arc - HALF_CHORD), 0, len(arc) - 1)
        hi = np.clip(np.searchsorted(arc, arc + HALF_CHORD), 0, len(arc) - 1)
        chord = pos[hi] - pos[lo]
        raw = np.where(np.hypot(chord[:, 0], chord[:, 1]) > 0.0, np.arctan2(chord[:, 1], chord[:, 0]),
                       np.arctan2(vel[:, 1], vel[:, 0]))
        walking = np.flatnonzero(speed > WALKING)
        th = float(raw[walking[0]]) if len(walking) else 0.0
        moving, target = False, th
        out = np.empty(len(ts))
        max_step = MAX_TURN_RATE * HEADING_STEP
        for i in range(len(ts)):
            if moving and speed[i] < STANDING:
                moving = False
                # hold the direction of the last STOP_STRETCH walked
                j = i
                while j > 0 and math.hypot(*(pos[i] - pos[j])) < STOP_STRETCH:
                    j -= 1
                d = pos[i] - pos[j]
                if math.hypot(d[0], d[1]) > 0.0:
                    target = math.atan2(d[1], d[0])
            elif not moving and speed[i] > WALKING:
                moving = True
            if moving:
                target = float(raw[i])
            step = math.atan2(math.sin(target - th), math.cos(target - th))
            th += min(max(step, -max_step), max_step)
            out[i] = th
        return out

    def state(self, t: float) -> PersonState:
        pos, vel = self._motion(t)
        th = float(np.interp(t, self._ts, self._th))
        k = min(max(int(t / HEADING_STEP), 0), len(self._ts) - 2)
        w = float(self._th[k + 1] - self._th[k]) / HEADING_STEP if 0.0 <= t <= self.duration else 0.0
        return PersonState(float(pos[0]), float(pos[1]), math.atan2(math.sin(th), math.cos(th)),
                           float(vel[0]), float(vel[1]), w)


#: scripted steps: ("walk", seconds, m/s), ("stand", seconds), ("turn", rad), ("back", m, m/s)
SCRIPT_STEPS = ("walk", "stand", "turn", "back")
#: a scripted person's speed changes at this rate, m/s^2 (a person does not stop dead)
SCRIPT_ACCEL = 1.0


class ScriptedWalk:
    """A person following a script of steps, for tests of real-walk behaviour: walk
    straight on for a time at a speed, stand, turn on the spot (at MAX_TURN_RATE; a
    positive angle turns left), step back a distance facing the same way. Speed
    changes ramp at SCRIPT_ACCEL; ``th`` is where the body faces (a step back keeps it).
    Precomputed at HEADING_STEP and interpolated."""

    def __init__(self, start: tuple[float, float, float], steps: list[tuple[Any, ...]]) -> None:
        x, y, th = start
        rows: list[tuple[float, float, float, float]] = [(x, y, th, 0.0)]  # x, y, th, signed speed
        dt = HEADING_STEP
        v = 0.0

        def advance(target_v: float) -> None:
            nonlocal x, y, v
            v += min(max(target_v - v, -SCRIPT_ACCEL * dt), SCRIPT_ACCEL * dt)
            x, y = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt
            rows.append((x, y, th, v))

        for step in steps:
            kind = step[0]
            if kind not in SCRIPT_STEPS:
                raise PersonModelError(f"unknown script step {kind!r} ({', '.join(SCRIPT_STEPS)})")
            if kind == "walk":
                for _ in range(int(round(float(step[1]) / dt))):
                    advance(float(step[2]))
            elif kind == "stand":
                for _ in range(int(round(float(step[1]) / dt))):
                    advance(0.0)
            elif kind == "turn":
                while abs(v) > 1e-9:
                    advance(0.0)
                left = float(step[1])
                while abs(left) > 1e-12:
                    d = min(max(left, -MAX_TURN_RATE * dt), MAX_TURN_RATE * dt)
                    th, left = th + d, left - d
                    rows.append((x, y, th, 0.0))
            else:  # back: a distance at a speed, facing forward
                dist, speed = float(step[1]), float(step[2])
                x0, y0 = x, y
                while math.hypot(x - x0, y - y0) < dist - 0.5 * v * v / SCRIPT_ACCEL - 1e-9:
                    advance(-speed)
                while abs(v) > 1e-9:
                    advance(0.0)
        for _ in range(int(round(1.0 / dt))):
            advance(0.0)
        self._rows = np.array(rows)
        self._ths = np.unwrap(self._rows[:, 2])
        self.duration = (len(rows) - 1) * dt

    def state(self, t: float) -> PersonState:
        k = min(max(int(t / HEADING_STEP), 0), len(self._rows) - 2)
        x, y, _, v = self._rows[k]
        th = float(self._ths[k])
        w = float(self._ths[k + 1] - self._ths[k]) / HEADING_STEP if 0.0 <= t <= self.duration else 0.0
        return PersonState(float(x), float(y), math.atan2(math.sin(th), math.cos(th)),
                           float(v) * math.cos(th), float(v) * math.sin(th), w)
