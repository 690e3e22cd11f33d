"""Giving way to a bystander on a collision course: step aside, stop, or back off.

A walker who walks into a robot standing still is still a collision. Avoidance terms
steer a moving robot round what is ahead of it; they do nothing for a walker coming at
a robot that has stopped, or from the side, and a replayed pedestrian never swerves.
This rule is about people only (movers faster than ``min_speed``, rows (x, y, vx, vy,
r)) and acts on their predicted paths:

* on a collision course (:func:`arc_approach` within ``r_walker + r_robot + margin``
  inside ``horizon``) the robot heads for the nearest way out of the walker's lane that
  keeps clear of posts, of the companion and of other walkers' lanes, on the side it
  reaches first, forward or (``reverse_speed`` > 0) backward; with no side free it backs
  off along the walker's direction, and failing that stops;
* the side is chosen once per walker and kept while its way out stays free;
* it lets go once the walker has passed or nobody is in their way, ``hold`` later.

While it acts its command replaces the follower's (the formation counts the time as
forced), and the command limiter lets it reverse up to ``reverse_speed``.
docs/modules.md (giving way to a bystander) has each condition in full.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.geometry import wrap
from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import GiveWayBystanderParams
from accompany_ros.core.segments import point_segment_distance
from accompany_ros.core.types import PersonState, Pose

Array = NDArray[np.float64]

#: the way out lies this far beyond the lane, and the lane is left only this far out (m):
#: hysteresis between stepping out and being out
RELEASE = 0.1
#: the way out keeps this much more than the safety limiter's minimum from the person (m)
PERSON_MARGIN = 0.15
#: free space kept from posts and wall points on the way out (m)
OBSTACLE_MARGIN = 0.05
#: proportional gains of the drive to the way out: speed per metre left (1/s), turn rate
#: per radian of heading error (1/s)
K_V, K_W = 2.0, 4.0
#: within this of the way out the robot stands (m)
ARRIVED = 0.05
#: a walker within this of where the committed one was predicted is the same walker (m)
SAME_WALKER = 0.6
#: another walker's lane blocks a way out when they reach it within this many horizons
OTHERS_HORIZON = 2.0


def closest_approach(movers: Array, robot: Pose, v: float, horizon: float) -> tuple[Array, Array]:
    """For movers, rows (x, y, vx, vy, ...): the time (s, within [0, horizon]) of each
    one's closest approach to the robot going on at speed ``v`` along its heading, and
    the centre distance then (m)."""
    m = np.asarray(movers, dtype=float)
    ux, uy = v * math.cos(robot.th), v * math.sin(robot.th)
    rx, ry = m[:, 0] - robot.x, m[:, 1] - robot.y
    wx, wy = m[:, 2] - ux, m[:, 3] - uy
    ww = np.maximum(wx * wx + wy * wy, 1e-9)
    tc = np.clip(-(rx * wx + ry * wy) / ww, 0.0, horizon)
    return tc, np.hypot(rx + wx * tc, ry + wy * tc)


#: time step of the robot's predicted arc (s)
ARC_STEP = 0.1


def arc_approach(movers: Array, robot: Pose, v: float, w: float, horizon: float) -> tuple[Array, Array]:
    """As :func:`closest_approach`, with the robot going on at speed ``v`` and turn rate
    ``w`` (an arc, sampled every ARC_STEP): a robot turning toward a walker is on a
    collision course that its heading alone does not show."""
    if abs(w) < 1e-3:
        return closest_approach(movers, robot, v, horizon)
    m = np.asarray(movers, dtype=float)
    ts = np.arange(0.0, horizon + 1e-9, ARC_STEP)
    th = robot.th + w * ts
    rx = robot.x + v / w * (np.sin(th) - math.sin(robot.th))
    ry = robot.y - v / w * (np.cos(th) - math.cos(robot.th))
    d = np.hypot(m[:, None, 0] + m[:, None, 2] * ts[None, :] - rx[None, :],
                 m[:, None, 1] + m[:, None, 3] * ts[None, :] - ry[None, :])
    k = np.argmin(d, axis=1)
    return ts[k], d[np.arange(len(m)), k]


def moving_approach(movers: Array, pose: Pose, vel: tuple[float, float], horizon: float) -> tuple[Array, Array]:
    """As :func:`closest_approach`, for a point at ``pose`` moving with velocity ``vel``
    (m/s, world frame): the desired pose beside the person walks on with the person."""
    m = np.asarray(movers, dtype=float)
    rx, ry = m[:, 0] - pose.x, m[:, 1] - pose.y
    wx, wy = m[:, 2] - vel[0], m[:, 3] - vel[1]
    ww = np.maximum(wx * wx + wy * wy, 1e-9)
    tc = np.clip(-(rx * wx + ry * wy) / ww, 0.0, horizon)
    return tc, np.hypot(rx + wx * tc, ry + wy * tc)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class GiveWayBystander:
    """The give-way rule's state: the walker and side committed to (see the module docstring)."""

    def __init__(self, p: GiveWayBystanderParams, robot_radius: float, person_min: float, w_max: float) -> None:
        self.p = p
        self.robot_radius = robot_radius
        self.person_min = person_min
        self.w_max = max(w_max, 1e-3)
        self.reset()

    def reset(self) -> None:
        self.active = False
        self._until = -math.inf  # hold: act until then after the threat ended
        # committed: walker's (x, y, vx, vy, t) when chosen, the side (+1 left of their
        # direction, -1 right, 0 back off along it, None stop), reverse driving
        self._walker: tuple[float, float, float, float, float] | None = None
        self._side: int | None = None
        self._reverse = self._squeeze = False
        self._trial_side = 0  # the side being judged by _commit
        self._pv = (0.0, 0.0)  # the person's velocity: the pair gives way together

    def _walkers(self, movers: Array | None) -> Array:
        if movers is None or len(movers) == 0:
            return np.zeros((0, 5))
        m = np.asarray(movers, dtype=float).reshape(-1, 5)
        moving: NDArray[np.float64] = m[np.hypot(m[:, 2], m[:, 3]) >= self.p.min_speed]
        return moving

    def step(self, t: float, robot: Pose, vel: tuple[float, float], person: PersonState, desired: Pose,
             movers: Array | None, obstacles: Array) -> tuple[float, float] | None:
        """The give-way command (v, w) at ``t`` (``vel`` the robot's measured v, w), or
        None when the follower drives."""
        p = self.p
        m = self._walkers(movers)
        self._pv = (person.vx, person.vy)
        if not p.enabled or (len(m) == 0 and not self.active):
            self.reset()
            return None
        keep = m[:, 4] + self.robot_radius + p.margin
        tc, miss = arc_approach(m, robot, vel[0], vel[1], p.horizon)
        threat = (tc > 0.0) & (tc < p.horizon) & (miss < keep)
        if self.active:
            # still in the way: the robot standing here, or its desired pose, within the lane
            tc0, miss0 = closest_approach(m, robot, 0.0, p.horizon)
            tcd, missd = moving_approach(m, desired, self._pv, p.horizon)
            threat |= ((tc0 > 0.0) & (miss0 < keep + RELEASE)) | ((tcd > 0.0) & (missd < keep))
        if threat.any():
            self._until = t + p.hold
        elif t > self._until:
            self.reset()
            return None
        self.active = True
        if threat.any():
            # the walker committed to while still a threat (two walkers side by side
            # alternate as the most urgent one), else the most urgent
            mine = [i for i in np.flatnonzero(threat).tolist() if self._same(t, m[i])]
            k = mine[0] if mine else int(np.flatnonzero(threat)[np.argmin(tc[threat])])
            self._commit(t, robot, person, m, k, keep, obstacles)
        return self._drive(robot, m, keep)

    def _same(self, t: float, walker: Array) -> bool:
        if self._walker is None:
            return False
        x, y, vx, vy, t0 = self._walker
        return math.hypot(x + vx * (t - t0) - walker[0], y + vy * (t - t0) - walker[1]) < SAME_WALKER

    def _commit(self, t: float, robot: Pose, person: PersonState, m: Array, k: int, keep: Array,
                obstacles: Array) -> None:
        """Choose the side for walker ``k`` unless it is the walker already committed to."""
        same = self._same(t, m[k])
        self._walker = (float(m[k, 0]), float(m[k, 1]), float(m[k, 2]), float(m[k, 3]), t)
        if same and self._side is not None:
            # kept while its way out stays free: a walker who swerves the same way (people
            # react too) refuses it, and the side is chosen again
            self._trial_side = self._side
            ep = self._way_out(robot, m, keep, self._side, self._squeeze, self._reverse)
            if ep is not None and self._free(robot, ep, person, m, k, keep, obstacles, self._squeeze):
                return
        best: tuple[float, int, bool, bool] | None = None
        for side, squeeze in ((1, False), (-1, False), (1, True), (-1, True), (0, False)):
            if best is not None and (squeeze or side == 0):
                break  # squeezing past, then backing off, only when no side is free
            self._trial_side = side
            for reverse in (False, True) if self.p.reverse_speed > 0.0 else (False,):
                ep = self._way_out(robot, m, keep, side, squeeze, reverse)
                if ep is None or not self._free(robot, ep, person, m, k, keep, obstacles, squeeze):
                    continue
                cost = self._reach_time(robot, ep, reverse)
                if best is None or cost < best[0]:
                    best = (cost, side, reverse, squeeze)
        self._side, self._reverse, self._squeeze = (None, False, False) if best is None else best[1:]

    def _way_out(self, robot: Pose, m: Array, keep: Array, side: int, squeeze: bool = False,
                 reverse: bool | None = False) -> tuple[float, float] | None:
        """The way out from the committed walker's lane on ``side`` (0: backing off along
        their direction, a lane width), from where the robot is now; ``squeeze``: the lane
        at bare contact. The move also drifts along the walker's direction at up to their
        speed while it crosses the lane (it gains time, and a diagonal move is under way
        sooner than a turn on the spot); ``reverse`` None: straight across, no drift."""
        if self._walker is None:
            return None
        # the committed walker now: the nearest mover to where it was predicted
        x, y, vx, vy = self._walker[:4]
        j = int(np.argmin(np.hypot(m[:, 0] - x, m[:, 1] - y))) if len(m) else -1
        if j >= 0 and math.hypot(m[j, 0] - x, m[j, 1] - y) < SAME_WALKER:
            x, y, vx, vy = (float(c) for c in m[j, :4])
            width = float(keep[j])
        else:
            width = self.robot_radius + self.p.margin + 0.25
        if squeeze:
            width -= self.p.margin
        s = math.hypot(vx, vy)
        ux, uy = vx / max(s, 1e-9), vy / max(s, 1e-9)
        nx, ny = -uy, ux
        if side == 0:
            return robot.x + ux * width, robot.y + uy * width
        off = nx * (robot.x - x) + ny * (robot.y - y)  # the robot's offset left of the walker's line
        # walking on with the person toward the walker (a pair meeting them), the closing
        # speed is the sum of both: the way out keeps the margin twice
        toward = not squeeze and reverse is not None and self._pv[0] * ux + self._pv[1] * uy < 0.0
        d = side * (width + (0.0 if squeeze else RELEASE) + (self.p.margin if toward else 0.0)) - off
        out = d * side < 0.0
        if out:
            d = 0.0  # already out on this side: wait here
        drive = self.p.reverse_speed if reverse else self.p.speed
        if out and reverse is not None:
            # out of the lane: keep pace with the person along it (a pair gives way
            # together), never across it; 1/K_V ahead, so the drive matches their speed
            a = (self._pv[0] * ux + self._pv[1] * uy) / K_V
            px, py = robot.x + a * ux, robot.y + a * uy
            # only onto ground no walker's lane takes within the horizon (in a crowd,
            # another walker's lane may lie ahead): else wait here
            tc, miss = closest_approach(m, Pose(px, py, robot.th), 0.0, self.p.horizon)
            if abs(a) > 1e-9 and np.any((tc > 0.0) & (miss < keep + RELEASE)):
                return robot.x, robot.y
            return px, py
        along = 0.0 if reverse is None else abs(d) * min(1.0, s / max(drive, 1e-3))
        return robot.x + d * nx + along * ux, robot.y + d * ny + along * uy

    def _free(self, robot: Pose, ep: tuple[float, float], person: PersonState, m: Array, k: int,
              keep: Array, obstacles: Array, squeeze: bool = False) -> bool:
        """Whether the straight move to ``ep`` keeps clear of posts, the person (by
        PERSON_MARGIN beyond the intimate zone, none when squeezing) and the other walkers' lanes."""
        ex, ey = ep
        if len(obstacles):
            o = self._static(np.asarray(obstacles, dtype=float), m)
            d = point_segment_distance(o[:, 0], o[:, 1], robot.x, robot.y, ex, ey) - o[:, 2]
            if np.any(d < self.robot_radius + OBSTACLE_MARGIN):
                return False
        # the move there, and the point straight across the lane (a diff-drive base
        # turning on the way does not keep to the straight line), the person where they
        # will be when the robot gets there
        keep_person = self.person_min + (0.0 if squeeze else PERSON_MARGIN)
        near = float(point_segment_distance(np.array([person.x]), np.array([person.y]), robot.x, robot.y, ex, ey)[0])
        across = self._way_out(robot, m, keep, self._trial_side, squeeze, None) if self._trial_side else None
        if across is not None:
            t = math.hypot(across[0] - robot.x, across[1] - robot.y) / max(self.p.speed, 1e-3)
            near = min(near, math.hypot(across[0] - person.x - person.vx * t, across[1] - person.y - person.vy * t))
        if near < keep_person:
            return False
        others = np.arange(len(m)) != k
        if others.any():
            o = m[others]
            end = Pose(ex, ey, robot.th)
            # the robot waits there until the walker it gives way to has passed: the
            # others' lanes count over twice the horizon
            tc, miss = closest_approach(o, end, 0.0, OTHERS_HORIZON * self.p.horizon)
            if np.any((tc > 0.0) & (miss < keep[others] - (self.p.margin if squeeze else 0.0))):
                return False
        return True

    def _static(self, obstacles: Array, m: Array) -> Array:
        """The obstacle discs that are not walkers: the discs on a walker's path over the
        horizon (where they are, where they are predicted) are the walker, judged by its lane."""
        if len(m) == 0 or len(obstacles) == 0:
            return obstacles
        walker = np.zeros(len(obstacles), dtype=bool)
        for x, y, vx, vy, _ in m.tolist():
            d = point_segment_distance(obstacles[:, 0], obstacles[:, 1], x, y, x + vx * self.p.horizon, y + vy * self.p.horizon)
            walker |= d < SAME_WALKER
        return obstacles[~walker]

    def _reach_time(self, robot: Pose, ep: tuple[float, float], reverse: bool) -> float:
        """Time to reach ``ep`` driving forward or backward, turning at w_max first."""
        dx, dy = ep[0] - robot.x, ep[1] - robot.y
        dist = math.hypot(dx, dy)
        if dist < ARRIVED:
            return 0.0
        a = math.atan2(dy, dx) - (math.pi if reverse else 0.0)
        return abs(wrap(a - robot.th)) / self.w_max + dist / max(self.p.reverse_speed if reverse else self.p.speed, 1e-3)

    def _drive(self, robot: Pose, m: Array, keep: Array) -> tuple[float, float]:
        if self._side is None:
            return 0.0, 0.0
        ep = self._way_out(robot, m, keep, self._side, self._squeeze, self._reverse)
        if ep is None:
            return 0.0, 0.0
        dx, dy = ep[0] - robot.x, ep[1] - robot.y
        dist = math.hypot(dx, dy)
        if dist < ARRIVED:
            return 0.0, 0.0
        a = math.atan2(dy, dx)
        # backward only to a way out behind the robot (out of the lane and keeping pace
        # with the person, the way out is ahead of it)
        if self._reverse and math.cos(a - robot.th) < 0.0:
            err = wrap(a - robot.th - math.pi)
            return -min(self.p.reverse_speed, K_V * dist) * max(math.cos(err), 0.0), K_W * err
        err = wrap(a - robot.th)
        return min(self.p.speed, K_V * dist) * max(math.cos(err), 0.0), K_W * err
