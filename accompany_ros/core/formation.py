"""Formation change: beside the person where there is room, behind them (tandem) where
there is not, and which side to walk on. The one home of these rules.

In open space the robot walks beside the person at X_d (eq 4, the paper) and nothing
here acts. Each step :meth:`Formation.update` checks the *slot* X_d over the next
``lookahead`` seconds of the person's predicted walk: it is blocked when an obstacle disc
comes within ``robot_radius + margin`` of the slot, of the line person -> slot or of the
line robot -> slot. Blocked anywhere ahead, the target moves within ``shift_time`` round
the person's back to their own trail ``tandem_distance`` behind them; free over the
whole lookahead for ``hold`` seconds, it comes back beside. With the robot's side
blocked where the slot is now for ``side_after`` and the other side free for ``hold``,
it comes back beside on the other side, round the person's back (:func:`choose_side`).

``forced`` is true from the change to tandem until the robot is back beside, so the
metrics can tell time out of the band that the place forced from time the controller
failed. docs/modules.md (formation) has the reasons for each rule.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.accompany import alpha_desired, predict_walk, slots, walk_samples
from accompany_ros.core.motion import STANDING
from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import FormationParams
from accompany_ros.core.segments import point_segment, point_segment_distance
from accompany_ros.core.types import PersonState, Pose

#: the person's trail is kept at this spacing (m) ...
TRAIL_STEP = 0.05
#: ... and this long (m); longer than any tandem distance
TRAIL_LENGTH = 5.0
#: steps of the slot check over the lookahead (s)
CHECK_STEP = 0.25
OTHER = {"left": "right", "right": "left"}
#: slack (m) of the exact reach test (:meth:`Formation._in_reach`) against rounding in :func:`blocked`
REACH_SLACK = 1e-6
#: up to this many obstacles the reach test runs on plain floats (numpy's call overhead wins above)
FEW_ROWS = 16


def blocked(person_xy: NDArray[np.float64], slot_xy: NDArray[np.float64], obstacles: NDArray[np.float64],
            clearance: float) -> NDArray[np.bool_]:
    """For each (person, slot) pair (N, 2), whether an obstacle disc (x, y, r) comes within
    ``clearance`` of the slot or of the segment person -> slot."""
    if len(obstacles) == 0:
        return np.zeros(len(slot_xy), dtype=bool)
    if len(obstacles) == 1:  # 1-D arrays, without broadcasting's overhead
        ox, oy, r = obstacles[0].tolist()
        near: NDArray[np.bool_] = point_segment_distance(ox, oy, person_xy[:, 0], person_xy[:, 1], slot_xy[:, 0],
                                                         slot_xy[:, 1]) - r < clearance
        return near
    d = point_segment_distance(obstacles[None, :, 0], obstacles[None, :, 1], person_xy[:, None, 0],
                               person_xy[:, None, 1], slot_xy[:, None, 0], slot_xy[:, None, 1]) - obstacles[None, :, 2]
    return np.asarray((d < clearance).any(axis=1))


def _segment_blocked(ax: float, ay: float, bx: float, by: float, obstacles: list[list[float]],
                     clearance: float) -> bool:
    """:func:`blocked` for one segment a -> b on plain floats."""
    for ox, oy, r in obstacles:
        if point_segment(ox, oy, ax, ay, bx, by) - r < clearance:
            return True
    return False


def _walk_point(person: PersonState, speed: float, t: float) -> tuple[float, float]:
    """Where :func:`accompany.walk_samples`' constant-turn walk is after ``t`` seconds
    (between its samples: the reach discs need the arc's midpoint)."""
    if abs(person.w) > 1e-6:
        th = person.th + person.w * t
        return (person.x + speed / person.w * (math.sin(th) - math.sin(person.th)),
                person.y - speed / person.w * (math.cos(th) - math.cos(person.th)))
    return person.x + speed * t * math.cos(person.th), person.y + speed * t * math.sin(person.th)


def _since(t: float, since: float | None) -> float:
    """Seconds since ``since`` (0 when it is None)."""
    return 0.0 if since is None else t - since


def choose_side(side: str, in_tandem: bool, own_blocked_for: float, other_free_for: float,
                p: FormationParams) -> str:
    """The side to walk on: the other one only from tandem (round the person's back), when
    the own side has been blocked for ``side_after`` and the other free for ``hold``."""
    if in_tandem and own_blocked_for >= p.side_after and other_free_for >= p.hold:
        return OTHER[side]
    return side


@dataclasses.dataclass(frozen=True)
class FormationTarget:
    """What the follower should track this step."""

    pose: Pose
    velocity: tuple[float, float, float]
    tandem: bool
    forced: bool
    side: str


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class Formation:
    """Beside/tandem state, the side, and the person's trail (see the module docstring)."""

    def __init__(self, p: FormationParams, side: str, rho_d: float, robot_radius: float) -> None:
        self.p = p
        self.rho_d = rho_d
        self.robot_radius = robot_radius
        self.reset(side)

    def reset(self, side: str) -> None:
        self.side = side
        self.tandem = False
        self.forced = False
        self.trail: collections.deque[tuple[float, float]] = collections.deque(
            maxlen=int(TRAIL_LENGTH / TRAIL_STEP) + 1)
        self.own_blocked_since: float | None = None
        self.own_free_since: float | None = None
        self.other_free_since: float | None = None
        self.t_beside: float | None = None  # when the robot was sent back beside
        self.pending: str | None = None  # a side asked for (request_side), reached round the person's back
        self.blend = 1.0  # 1 beside, 0 in tandem; moves at 1 / shift_time per second
        self.t_prev: float | None = None

    def slot_segments(self, person: PersonState, robot: Pose) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
        """The slot check's segments (starts, ends) and n: rows [0, n) are the own side's
        (the person's predicted walk to the slot beside it, then the robot to the slot
        now), rows [n, 2n) the other side's, in that order."""
        horizon = self.p.lookahead if math.hypot(person.vx, person.vy) > STANDING else 0.0
        x, y, th = predict_walk(person, horizon, CHECK_STEP)
        k = len(x)
        n = k + 1
        # the robot has to get to the slot too: from behind a doorway the person has just
        # walked through, the slot beyond it is free but out of reach
        starts = np.empty((2 * n, 2))
        starts[:k, 0], starts[:k, 1] = x, y
        starts[k] = robot.x, robot.y
        starts[n:] = starts[:n]
        ends = np.empty_like(starts)
        for i, side in ((0, self.side), (n, OTHER[self.side])):
            sx, sy = slots(x, y, th, side, self.rho_d)
            ends[i:i + k, 0], ends[i:i + k, 1] = sx, sy
            ends[i + k] = sx[0], sy[0]
        return starts, ends, n

    def _slots_blocked(self, person: PersonState, robot: Pose,
                       obstacles: NDArray[np.float64]) -> tuple[bool, bool, bool]:
        """(own slot blocked anywhere over the lookahead, own slot blocked where it is now,
        the other side's slot blocked anywhere over the lookahead): :func:`blocked` on
        the segments of :meth:`slot_segments`, on plain floats and stopping at the first
        blocked segment of each side while there are few obstacles."""
        clearance = self.robot_radius + self.p.margin
        if len(obstacles) > FEW_ROWS:
            starts, ends, n = self.slot_segments(person, robot)
            b = blocked(starts, ends, obstacles, clearance)
            return bool(b[:n].any()), bool(b[0]), bool(b[n:].any())
        obs = obstacles.tolist()
        horizon = self.p.lookahead if math.hypot(person.vx, person.vy) > STANDING else 0.0
        walk = walk_samples(person, horizon, CHECK_STEP)
        rho_d, out = self.rho_d, []
        for side in (self.side, OTHER[self.side]):
            ad = alpha_desired(side)
            now = hit = False
            for k, (x, y, th) in enumerate(walk):
                if _segment_blocked(x, y, x + rho_d * math.cos(th + ad), y + rho_d * math.sin(th + ad), obs, clearance):
                    hit, now = True, k == 0
                    break
            if not hit:
                x, y, th = walk[0]
                hit = _segment_blocked(robot.x, robot.y, x + rho_d * math.cos(th + ad), y + rho_d * math.sin(th + ad),
                                       obs, clearance)
            out.append((hit, now))
        return out[0][0], out[0][1], out[1][0]

    def reach(self, person: PersonState, robot: Pose) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The two discs (x, y, radius) every segment of the slot check lies in: the
        predicted walk (samples up to the horizon, each no farther along the arc than half
        of it from the arc's midpoint) with the slot rho_d beside it; and round the person,
        the robot's way to the slot now, both grown by the clearance (and REACH_SLACK for
        rounding). An obstacle whose edge is outside both flips no result of the check."""
        speed = math.hypot(person.vx, person.vy)
        half = 0.5 * (self.p.lookahead if speed > STANDING else 0.0)
        clearance = self.robot_radius + self.p.margin + REACH_SLACK
        mx, my = _walk_point(person, speed, half)
        walk = speed * (half + 1e-9) + self.rho_d + clearance
        here = max(math.hypot(robot.x - person.x, robot.y - person.y), self.rho_d) + clearance
        return (mx, my, walk), (person.x, person.y, here)

    def _in_reach(self, person: PersonState, robot: Pose, obstacles: NDArray[np.float64]) -> NDArray[np.float64]:
        """The obstacles that can block the slot on either side (an exact pre-filter:
        :meth:`_slots_blocked` says the same with only these, and with none needs no
        prediction): those reaching into one of the discs of :meth:`reach`."""
        n = len(obstacles)
        if n == 0:
            return obstacles
        (mx, my, walk), (px, py, here) = self.reach(person, robot)
        if n <= FEW_ROWS:
            keep = [i for i, (ox, oy, r) in enumerate(obstacles.tolist())
                    if math.hypot(ox - mx, oy - my) - r < walk or math.hypot(ox - px, oy - py) - r < here]
            return obstacles if len(keep) == n else obstacles[keep]
        x, y, r = obstacles[:, 0], obstacles[:, 1], obstacles[:, 2]
        return obstacles[(np.hypot(x - mx, y - my) - r < walk) | (np.hypot(x - px, y - py) - r < here)]

    def _between(self, person: PersonState, blend: float) -> Pose:
        """The target ``blend`` of the way from behind (0) to beside (1), on a polar path
        round the person's back on the current side (a straight line would cut through
        the intimate zone; round the front would cross the person's way)."""
        behind = self._behind(person)
        bx, by = behind.x - person.x, behind.y - person.y
        r_b = math.hypot(bx, by)
        a_side = alpha_desired(self.side)
        a_b = math.atan2(by, bx) - person.th  # near pi; unwrap it onto the side's half
        a_b = math.fmod(a_b, 2.0 * math.pi)
        if a_side > 0.0 and a_b < 0.0:
            a_b += 2.0 * math.pi
        elif a_side < 0.0 and a_b > 0.0:
            a_b -= 2.0 * math.pi
        a = blend * a_side + (1.0 - blend) * a_b + person.th
        r = blend * self.rho_d + (1.0 - blend) * r_b
        return Pose(person.x + r * math.cos(a), person.y + r * math.sin(a), person.th)

    def _behind(self, person: PersonState) -> Pose:
        """The point of the person's trail ``tandem_distance`` behind them (straight back
        while the trail is shorter)."""
        want = self.p.tandem_distance
        px, py = person.x, person.y
        walked = 0.0
        for x, y in reversed(self.trail):
            step = math.hypot(x - px, y - py)
            if walked + step >= want and step > 0.0:
                u = (want - walked) / step
                tx, ty = px + u * (x - px), py + u * (y - py)
                return Pose(tx, ty, math.atan2(person.y - ty, person.x - tx) if walked > 0.0 else person.th)
            walked += step
            px, py = x, y
        return Pose(person.x - want * math.cos(person.th), person.y - want * math.sin(person.th), person.th)

    def relevant(self, obstacles: NDArray[np.float64], robot: Pose, person: PersonState) -> NDArray[np.float64]:
        """The obstacles avoidance should steer round: all of them beside the person; in
        tandem only those the robot would touch following the person's trail from where
        it is (the jambs of a doorway the person walks through are the safety limiter's
        business, not reasons to swerve)."""
        if not self.tandem or len(obstacles) == 0:
            return obstacles
        pts = [(person.x, person.y)]
        rx, ry, reach = robot.x, robot.y, self.p.tandem_distance * 2
        for x, y in reversed(self.trail):
            pts.append((x, y))
            if math.hypot(x - rx, y - ry) < TRAIL_STEP * 2 or len(pts) * TRAIL_STEP > reach:
                break
        pts.append((robot.x, robot.y))
        if len(obstacles) <= FEW_ROWS:  # plain floats: a few obstacles, a few dozen segments
            touched = [any(_segment_blocked(ax, ay, bx, by, [o], self.robot_radius)
                           for (ax, ay), (bx, by) in zip(pts, pts[1:], strict=False))
                       for o in obstacles.tolist()]
            return obstacles if all(touched) else obstacles[touched]
        path = np.array(pts)
        # every (segment, obstacle) pair at once: (S, 1) against (1, N)
        d = point_segment_distance(obstacles[None, :, 0], obstacles[None, :, 1], path[:-1, :1], path[:-1, 1:],
                                   path[1:, :1], path[1:, 1:]).min(axis=0)
        keep = d - obstacles[:, 2] < self.robot_radius
        kept: NDArray[np.float64] = obstacles[keep]
        return kept

    def request_side(self, side: str) -> None:
        """Go to ``side`` round the person's back (rule side_change_behind): tandem first,
        then, once the target is behind the person, beside on the new side. Straight to
        the new slot the robot crossed in front of a walking person (0.567 m, 13-18 s at
        1 m/s); with the formation rule off it still goes straight."""
        if side == self.side and self.pending is None:
            return
        self.pending = side
        self.tandem, self.forced, self.t_beside = True, True, None

    def give_way_bystander(self, t: float, active: bool) -> None:
        """The controller is giving way to a bystander (:mod:`accompany_ros.core.give_way_bystander`):
        forced from then on, and the way back beside after it counts as after tandem."""
        if active:
            self.forced, self.t_beside = True, None
        elif self.forced and self.t_beside is None and not self.tandem:
            self.t_beside = t

    def update(self, t: float, person: PersonState, robot: Pose, obstacles: NDArray[np.float64],
               beside: Pose, beside_vel: tuple[float, float, float]) -> FormationTarget:
        """The target for this step; ``beside`` is X_d on the current side, ``beside_vel`` its rate."""
        p = self.p
        if not self.trail or math.hypot(person.x - self.trail[-1][0], person.y - self.trail[-1][1]) >= TRAIL_STEP:
            self.trail.append((person.x, person.y))
        if not p.enabled:
            return FormationTarget(beside, beside_vel, False, False, self.side)
        near = self._in_reach(person, robot, obstacles)
        if len(near):
            own, own_now, other = self._slots_blocked(person, robot, near)
        else:
            own = own_now = other = False
        # "blocked for long" counts where the slot is now, not the lookahead: a post ahead
        # blocks the lookahead for seconds before the pair reaches it
        self.own_blocked_since = (self.own_blocked_since if self.own_blocked_since is not None else t) \
            if own_now else None
        self.own_free_since = None if own else (self.own_free_since if self.own_free_since is not None else t)
        self.other_free_since = None if other else (self.other_free_since if self.other_free_since is not None else t)
        if not self.tandem and own:
            self.tandem, self.forced, self.t_beside = True, True, None
        elif self.tandem and self.pending is not None:
            if self.blend <= 0.0:  # behind the person: beside on the asked side from here
                self.side, self.pending = self.pending, None
                self.own_blocked_since, self.own_free_since = None, t - p.hold
        elif self.tandem:
            side = choose_side(self.side, True, _since(t, self.own_blocked_since), _since(t, self.other_free_since), p)
            if side != self.side:  # leave tandem next step, beside on the new side (free for hold)
                self.side = side
                self.own_blocked_since, self.own_free_since = None, t - p.hold
            elif _since(t, self.own_free_since) >= p.hold:
                self.tandem, self.t_beside = False, t
        dt = 0.0 if self.t_prev is None else max(t - self.t_prev, 0.0)
        self.t_prev = t
        rate = dt / p.shift_time if p.shift_time > 0.0 else 1.0
        self.blend = max(self.blend - rate, 0.0) if self.tandem else min(self.blend + rate, 1.0)
        if self.blend < 1.0:
            target = self._between(person, self.blend)
            return FormationTarget(target, (person.vx, person.vy, person.w), self.tandem, True, self.side)
        if self.forced and self.t_beside is not None:
            rho = math.hypot(robot.x - person.x, robot.y - person.y)
            bearing = math.atan2(robot.y - person.y, robot.x - person.x) - person.th
            err = math.atan2(math.sin(bearing - alpha_desired(self.side)), math.cos(bearing - alpha_desired(self.side)))
            back = abs(rho - self.rho_d) <= RETURN_TOL[0] and abs(err) <= RETURN_TOL[1]
            if back or t - self.t_beside > RETURN_TIME:
                self.forced = False
        return FormationTarget(beside, beside_vel, False, self.forced, self.side)


#: back beside: |rho - rho_d| (m) and |alpha - alpha_d| (rad) within these (as metrics.RETURN_TOL)
RETURN_TOL = (0.2, 0.35)
#: the return after a forced formation counts as forced for at most this long (s)
RETURN_TIME = 5.0
