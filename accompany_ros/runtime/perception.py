"""Obstacles from a LaserScan the way a robot sees them (no ROS).

One scan (:meth:`ScanPerception.on_scan`) goes through, in bounded time:

1. **Refusal**: a scan with non-finite or non-positive geometry is refused whole (the
   last good scan's obstacles stay until they expire).
2. **Decimation** to at most ``max_beams`` blocks, each keeping its nearest return: the
   work after this step is O(max_beams).
3. **Placement** in odom with the robot pose at the scan's stamp; returns within
   ``person_gate`` of the person are the companion and are dropped.
4. **Clusters** of neighbouring returns: a small round one becomes a disc fitted to its
   arc, a long or flat one (a wall, a row of people) points every ``point_spacing``.
5. **Tracks**: small clusters feed constant-velocity tracks; a mover (fast for long
   enough) also gets a disc at its predicted closest approach with the robot.

:meth:`ScanPerception.obstacles` gives rows (x, y, r) in odom; everything from a scan
older than ``max_age`` has expired. docs/modules.md (scan perception) has the details.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.give_way_bystander import closest_approach
from accompany_ros.core.motion import WALKING
from accompany_ros.core.params import param
from accompany_ros.core.types import Pose

Array = NDArray[np.float64]
#: alpha-beta gains of a cluster track (position, velocity)
TRACK_ALPHA, TRACK_BETA = 0.5, 0.3
#: a predicted mover counts when it will come this close (beyond contact), m
PREDICT_MARGIN = 0.5
#: a small cluster this close to a long one is a piece of the same wall, m
WALL_END = 0.3
#: a cluster longer than this (m) whose sagitta is under FLAT_SAGITTA of its chord (+2 cm) is flat
FLAT_MIN_CHORD = 0.15
FLAT_SAGITTA = 0.08
#: clusters of fewer returns are static points, never tracked
MIN_TRACK_POINTS = 3
#: a track is a mover after this many consecutive updates faster than moving_speed
MOVING_HITS = 3
#: discs smaller than this are wall points, never tracked (m; as avoidance.POINT_RADIUS)
POINT_RADIUS = 0.05
#: detector discs tracked per update, nearest first
MAX_TRACKED = 32


@dataclasses.dataclass(frozen=True)
class PerceptionParams:
    """Scan -> obstacles (runtime/perception.py)."""

    max_beams: int = param(1440, "scans with more beams are decimated to this many (nearest return per block)", "", 16, 100000)
    cluster_gap: float = param(0.15, "neighbouring returns farther apart start a new cluster", "m", 0.01, 2.0)
    disc_extent: float = param(0.8, "clusters shorter than this are discs, longer ones point sets", "m", 0.05, 5.0)
    point_spacing: float = param(0.2, "spacing of the points kept along a long cluster", "m", 0.02, 2.0)
    point_radius: float = param(0.02, "radius of each kept point", "m", 0.0, 1.0)
    person_gate: float = param(0.45, "returns within this distance of the person estimate are the person", "m", 0.0, 2.0)
    max_age: float = param(0.5, "scan obstacles expire after this long", "s", 0.01, 10.0)
    track_gate: float = param(0.6, "a cluster within this distance continues a track", "m", 0.05, 5.0)
    moving_speed: float = param(WALKING, "a track faster than this is a mover", "m/s", 0.0, 5.0)
    min_track_age: float = param(0.3, "history a track needs before its velocity is used", "s", 0.0, 5.0)
    predict_horizon: float = param(3.0, "movers are predicted up to this far ahead", "s", 0.0, 10.0)


@dataclasses.dataclass
class Track:
    x: float
    y: float
    vx: float
    vy: float
    r: float
    t_first: float
    t_last: float
    moving_hits: int = 0


class ScanPerception:
    def __init__(self, params: PerceptionParams | None = None) -> None:
        self.p = params or PerceptionParams()
        self.stamp: float | None = None
        self.static: Array = np.zeros((0, 3))  # point sets and non-moving discs of the last scan
        self.tracks: list[Track] = []
        self.refused = 0

    def reset(self) -> None:
        self.stamp, self.static, self.tracks = None, np.zeros((0, 3)), []

    def on_scan(self, stamp: float, robot: Pose, ranges: Array, angle_min: float, angle_increment: float,
                range_min: float, range_max: float, person_xy: tuple[float, float] | None) -> str | None:
        """Take one scan (ranges in the robot frame at ``stamp``); the refusal reason, or None."""
        p = self.p
        if not all(math.isfinite(v) for v in (stamp, angle_min, angle_increment, range_min, range_max)) \
                or angle_increment <= 0.0 or range_max <= 0.0:
            self.refused += 1
            return "bad_scan"
        if self.stamp is not None and stamp < self.stamp:
            self.refused += 1
            return "out_of_order"
        r = np.asarray(ranges, dtype=float).ravel()
        r = np.where(np.isfinite(r) & (r >= range_min) & (r <= range_max), r, np.inf)
        inc = angle_increment
        if len(r) > p.max_beams:
            block = int(math.ceil(len(r) / p.max_beams))
            pad = (-len(r)) % block
            blocks = np.concatenate([r, np.full(pad, np.inf)]).reshape(-1, block)
            a_idx = np.argmin(blocks, axis=1)
            a = angle_min + inc * (np.arange(len(blocks)) * block + a_idx)
            r = blocks[np.arange(len(blocks)), a_idx]
            inc *= block
        else:
            a = angle_min + inc * np.arange(len(r))
        ok = np.isfinite(r)
        r, a = r[ok], a[ok] + robot.th
        xs, ys = robot.x + r * np.cos(a), robot.y + r * np.sin(a)
        if person_xy is not None and len(xs):
            keep = np.hypot(xs - person_xy[0], ys - person_xy[1]) > p.person_gate
            xs, ys, r = xs[keep], ys[keep], r[keep]
        discs: list[tuple[float, float, float]] = []
        points: list[Array] = []
        if len(xs):
            gap = np.maximum(p.cluster_gap, 2.5 * inc * np.minimum(r[1:], r[:-1]))
            breaks = np.flatnonzero(np.hypot(np.diff(xs), np.diff(ys)) > gap) + 1
            for cx, cy in zip(np.split(xs, breaks), np.split(ys, breaks), strict=True):
                mx, my = float(cx.mean()), float(cy.mean())
                spread = float(np.hypot(cx - mx, cy - my).max())
                if len(cx) < MIN_TRACK_POINTS:
                    # one or two returns: the far end of a wall seen at a grazing angle is a
                    # string of these, sliding along it as the robot moves; static points
                    points.append(np.column_stack([cx, cy, np.full(len(cx), p.point_radius)]))
                elif 2.0 * spread < p.disc_extent and (disc := _round(cx, cy, robot)) is not None:
                    discs.append(disc)
                else:
                    seg = np.hypot(np.diff(cx), np.diff(cy))
                    s = np.concatenate([[0.0], np.cumsum(seg)])
                    idx = np.unique(np.searchsorted(s, np.arange(0.0, s[-1] + 1e-9, p.point_spacing)).clip(0, len(cx) - 1))
                    idx = np.union1d(idx, [len(cx) - 1])
                    points.append(np.column_stack([cx[idx], cy[idx], np.full(len(idx), p.point_radius)]))
        if points and discs:
            # a short piece next to a long cluster is the end of a wall cut by an occlusion
            # (the person, a post): its apparent position slides as the robot moves, which
            # a track would read as a velocity. It stays a static point set.
            allp = np.vstack(points)
            d = np.array([float(np.min(np.hypot(allp[:, 0] - x, allp[:, 1] - y)) - r) for x, y, r in discs])
            wall_ends = d < WALL_END
            points += [np.array([[x, y, r]]) for (x, y, r), e in zip(discs, wall_ends, strict=True) if e]
            discs = [c for c, e in zip(discs, wall_ends, strict=True) if not e]
        self._track(stamp, discs)
        moving = {id(t) for t in self._movers(stamp)}
        still = [(t.x, t.y, t.r) for t in self.tracks if t.t_last == stamp and id(t) not in moving]
        self.static = np.vstack([np.zeros((0, 3)), *points, np.array(still).reshape(-1, 3)])
        self.stamp = stamp
        return None

    def track(self, stamp: float, discs: Array, robot: Pose | None = None) -> None:
        """Track obstacle discs (x, y, r) from a detector instead of a scan (centres, e.g. a
        PoseArray): the same constant-velocity tracks, so movers get a velocity; wall
        points (radius under POINT_RADIUS) are not tracked, and of the rest only the
        MAX_TRACKED nearest the robot (bounded work per update)."""
        d = np.asarray(discs, dtype=float).reshape(-1, 3)
        d = d[d[:, 2] >= POINT_RADIUS]
        if robot is not None and len(d) > MAX_TRACKED:
            near = np.argsort(np.hypot(d[:, 0] - robot.x, d[:, 1] - robot.y) - d[:, 2])[:MAX_TRACKED]
            d = d[np.sort(near)]
        if self.stamp is not None and stamp < self.stamp:
            return
        self._track(stamp, [(x, y, r) for x, y, r in d.tolist()])
        self.stamp = stamp

    def _track(self, stamp: float, discs: list[tuple[float, float, float]]) -> None:
        p = self.p
        live = [t for t in self.tracks if stamp - t.t_last <= p.max_age]
        free = list(range(len(live)))
        for x, y, r in discs:
            best, bi = p.track_gate, -1
            for j in free:
                t = live[j]
                dt = stamp - t.t_last
                d = math.hypot(t.x + t.vx * dt - x, t.y + t.vy * dt - y)
                if d < best:
                    best, bi = d, j
            if bi < 0:
                live.append(Track(x, y, 0.0, 0.0, r, stamp, stamp))
                continue
            free.remove(bi)
            t = live[bi]
            dt = max(stamp - t.t_last, 1e-3)
            px, py = t.x + t.vx * dt, t.y + t.vy * dt
            ex, ey = x - px, y - py
            t.x, t.y = px + TRACK_ALPHA * ex, py + TRACK_ALPHA * ey
            t.vx, t.vy = t.vx + TRACK_BETA * ex / dt, t.vy + TRACK_BETA * ey / dt
            t.r, t.t_last = r, stamp
            t.moving_hits = t.moving_hits + 1 if math.hypot(t.vx, t.vy) > p.moving_speed else 0
        self.tracks = live

    def _movers(self, now: float) -> list[Track]:
        p = self.p
        return [t for t in self.tracks if now - t.t_last <= p.max_age and t.t_last - t.t_first >= p.min_track_age
                and t.moving_hits >= MOVING_HITS]

    def obstacles(self, now: float, robot: Pose, v: float, robot_radius: float, predicted: bool = True) -> Array:
        """Obstacle discs (x, y, r) in odom at ``now``: nothing once the last scan is older
        than max_age. ``predicted``: with the movers' discs at closest approach (for
        avoidance; the safety limiter judges what is there now)."""
        if self.stamp is None or now - self.stamp > self.p.max_age:
            return np.zeros((0, 3))
        m = self.movers(now)
        if not len(m):
            return self.static
        parts = [self.static, m[:, [0, 1, 4]]]
        if predicted:
            parts.append(predicted_discs(m, robot, v, robot_radius, self.p.predict_horizon))
        return np.vstack(parts)

    def movers(self, now: float) -> Array:
        """The tracked movers at ``now``, rows (x, y, vx, vy, r), positions predicted to
        ``now``; none once the last scan is older than max_age."""
        if self.stamp is None or now - self.stamp > self.p.max_age:
            return np.zeros((0, 5))
        rows = [(t.x + t.vx * (now - t.t_last), t.y + t.vy * (now - t.t_last), t.vx, t.vy, t.r)
                for t in self._movers(now)]
        return np.array(rows, dtype=float).reshape(-1, 5)


def _round(cx: Array, cy: Array, robot: Pose) -> tuple[float, float, float] | None:
    """The disc (x, y, r) a short cluster is the near side of, or None when it is flat
    (a piece of wall: a flat 0.7 m piece made a disc reaching 0.4 m into a corridor).
    The arc's chord c and sagitta h give the radius (c^2/4 + h^2) / 2h; the centre lies
    that far beyond the arc's apex, away from the robot."""
    ex, ey = cx[-1] - cx[0], cy[-1] - cy[0]
    c = math.hypot(ex, ey)
    mx, my = float(cx.mean()), float(cy.mean())
    spread = float(np.hypot(cx - mx, cy - my).max())
    if c < 1e-6:
        return mx, my, spread + 0.05
    nx, ny = -ey / c, ex / c
    if nx * (mx - robot.x) + ny * (my - robot.y) < 0.0:
        nx, ny = -nx, -ny  # the normal points away from the robot
    dev = (cx - cx[0]) * nx + (cy - cy[0]) * ny  # < 0: toward the robot
    h = float(-dev.min())
    if c > FLAT_MIN_CHORD and h < FLAT_SAGITTA * c + 0.02:
        return None
    k = int(np.argmin(dev))
    r = (c * c / 4.0 + h * h) / (2.0 * h) if h > 0.01 else spread + 0.05
    r = min(r, spread + 0.05)
    return float(cx[k] + r * nx), float(cy[k] + r * ny), r


def predicted_discs(movers: Array, robot: Pose, v: float, robot_radius: float, horizon: float) -> Array:
    """For movers, rows (x, y, vx, vy, r): each one's disc at its time of closest approach
    to the robot (going on at speed ``v`` along its heading), when that is within
    ``horizon`` and closer than contact + PREDICT_MARGIN."""
    m = np.asarray(movers, dtype=float).reshape(-1, 5)
    if len(m) == 0 or horizon <= 0.0:
        return np.zeros((0, 3))
    tc, miss = closest_approach(m, robot, v, horizon)
    hit = (tc > 0.0) & (miss < m[:, 4] + robot_radius + PREDICT_MARGIN)
    return np.column_stack([m[hit, 0] + m[hit, 2] * tc[hit], m[hit, 1] + m[hit, 3] * tc[hit], m[hit, 4]])
