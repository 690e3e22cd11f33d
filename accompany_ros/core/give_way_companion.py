"""Giving way to the companion, the accompanied person: a short look ahead at the
follower's command.

The follower tracks a place beside the person, and nothing in it moves the robot out of
the person's own way: a person who turns into the robot's side, or walks off from a
stand toward it, meets a robot that holds or turns on the spot, and the safety limiter
only slows the robot. Every step the person walks on for ``horizon`` seconds (at their
turn rate, and straight on) and the robot follows the follower's command, or brakes, at
the acceleration limits. When both bring the two within ``intimate_radius + margin``,
the rule takes, of the follower's command and a dynamic window about the measured
velocity, the one that keeps the most distance (counted up to ``intimate_radius +
clear``; ties go to the one ending nearest X_d; obstacle contact scores lowest) and
steps toward it at the acceleration limits. While it acts the trigger is RELEASE
farther out; the safety limiter's rule way_out lets such a command pass the person's
cap where it checks, itself, that the command keeps more distance than the capped one.

The robot never reverses for it: backing blind from a person who walks at it is no
safer than turning away. docs/modules.md (giving way to the companion) has the reasons.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.accompany import walk_samples
from accompany_ros.core.give_way_bystander import OBSTACLE_MARGIN
from accompany_ros.core.limits import clamp, step_toward
from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import GiveWayCompanionParams, LimitParams
from accompany_ros.core.segments import point_segment
from accompany_ros.core.types import PersonState, Pose

#: prediction step, s
STEP = 0.05
#: candidate changes of the forward speed and turn rate, as fractions of what the
#: acceleration limits reach within WINDOW (s) from the measured velocity
STEPS = (-1.0, -0.5, 0.0, 0.5, 1.0)
WINDOW = 0.25
#: while acting, the check stays on until the follower's command keeps this much more, m
RELEASE = 0.1
#: weight of how far a candidate ends from the follower's target (m) against the
#: distance it keeps from the person (m): small, it only breaks ties
TARGET_WEIGHT = 0.01

Path = list[tuple[float, float]]


def person_paths(person: PersonState, horizon: float, step: float = STEP) -> list[Path]:
    """The person's positions every ``step`` over ``horizon``: at their turn rate from
    the direction of their velocity (accompany.walk_samples), and straight on at their
    velocity."""
    n = max(int(round(horizon / step)), 1)
    straight = [(person.x + person.vx * step * k, person.y + person.vy * step * k) for k in range(1, n + 1)]
    if abs(person.w) < 1e-6:
        return [straight]
    if person.vx != 0.0 or person.vy != 0.0:
        person = dataclasses.replace(person, th=math.atan2(person.vy, person.vx))
    turning = [(x, y) for x, y, _ in walk_samples(person, step * n, step)[1:n + 1]]
    return [turning, straight]


def segment_distance(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float,
                     dy: float) -> float:
    """Smallest distance between segments AB and CD (0 where they cross)."""
    def side(px: float, py: float, qx: float, qy: float, rx: float, ry: float) -> float:
        return (qx - px) * (ry - py) - (qy - py) * (rx - px)
    d1, d2 = side(ax, ay, bx, by, cx, cy), side(ax, ay, bx, by, dx, dy)
    d3, d4 = side(cx, cy, dx, dy, ax, ay), side(cx, cy, dx, dy, bx, by)
    if d1 * d2 < 0.0 and d3 * d4 < 0.0:
        return 0.0
    return min(point_segment(ax, ay, cx, cy, dx, dy), point_segment(bx, by, cx, cy, dx, dy),
               point_segment(cx, cy, ax, ay, bx, by), point_segment(dx, dy, ax, ay, bx, by))


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class GiveWayCompanion:
    """Replace a follower command that the person's own walk would run into."""

    def __init__(self, p: GiveWayCompanionParams, limits: LimitParams, intimate_radius: float, robot_radius: float) -> None:
        self.p = p
        self.limits = limits
        self.trigger = intimate_radius + p.margin
        self.clear = intimate_radius + p.clear
        self.robot_radius = robot_radius
        self.active = False

    def reset(self) -> None:
        self.active = False

    def __call__(self, dt: float, robot: Pose, vel: tuple[float, float], person: PersonState, v: float, w: float,
                 last: tuple[float, float], target: Pose, target_vel: tuple[float, float, float],
                 obstacles: NDArray[np.float64]) -> tuple[float, float] | None:
        """The command that makes way (the follower's own (v, w) where it does best),
        or None when the person's walk does not call for it; ``vel`` is the measured
        velocity, ``last`` the last command, ``target`` the follower's X_d, moving at
        ``target_vel``."""
        p, lim = self.p, self.limits
        limit = self.trigger + (RELEASE if self.active else 0.0)
        if not p.enabled or self._braking_clear(robot, vel, person, limit):
            self.active = False
            return None
        v = clamp(v, 0.0, lim.v_max)
        w = clamp(w, -lim.w_max, lim.w_max)
        paths = person_paths(person, p.horizon)
        # braking first: where it keeps the distance the follower's command is not looked at
        if self._closest(robot, vel, 0.0, 0.0, paths, [])[0] >= limit or \
                self._closest(robot, vel, v, w, paths, [])[0] >= limit:
            self.active = False
            return None
        self.active = True
        h = p.horizon
        gx, gy = target.x + target_vel[0] * h, target.y + target_vel[1] * h
        best: tuple[float, float] | None = None
        best_score = -math.inf
        dv, dw = lim.a_max * WINDOW, lim.dw_max * WINDOW
        grid = [(clamp(vel[0] + sv * dv, 0.0, lim.v_max), clamp(vel[1] + sw * dw, -lim.w_max, lim.w_max))
                for sv in STEPS for sw in STEPS]
        discs = [(float(o[0]), float(o[1]), float(o[2])) for o in obstacles]
        for cv, cw in [(v, w)] + grid:
            d, x, y = self._closest(robot, vel, cv, cw, paths, discs)
            score = min(d, self.clear) - TARGET_WEIGHT * math.hypot(x - gx, y - gy)
            if score > best_score:
                best, best_score = (cv, cw), score
        if best is None or best == (v, w):
            return v, w  # the follower's own command makes way: the person must not stop it
        # a step from the last command toward it at the acceleration limits: continuous,
        # whether or not the command limiter runs
        return step_toward(last[0], best[0], lim.a_max * dt), step_toward(last[1], best[1], lim.dw_max * dt)

    def _braking_clear(self, robot: Pose, vel: tuple[float, float], person: PersonState, limit: float) -> bool:
        """A cheap sufficient test that braking keeps ``limit`` (most steps end here):
        the braking robot stays on the segment of its stopping distance along its heading,
        within the sideways drift of its stopping turn, and the person within the sag of
        their turn off their straight path; the distance between the two segments, less
        both allowances, bounds the closest approach from below whatever the timing."""
        lim, h = self.limits, self.p.horizon
        v0, w0 = vel[0], abs(vel[1])
        d_b = v0 * abs(v0) / (2.0 * lim.a_max)  # backward while reversing
        drift = abs(d_b) * min(w0 * w0 / (2.0 * lim.dw_max), math.pi)
        speed = math.hypot(person.vx, person.vy)
        sag = 0.5 * speed * min(abs(person.w), lim.w_max) * h * h
        c, s = math.cos(robot.th), math.sin(robot.th)
        gap = segment_distance(robot.x, robot.y, robot.x + d_b * c, robot.y + d_b * s,
                               person.x, person.y, person.x + person.vx * h, person.y + person.vy * h)
        return gap - drift - sag >= limit

    def _closest(self, robot: Pose, vel: tuple[float, float], v_cmd: float, w_cmd: float, paths: list[Path],
                 obstacles: list[tuple[float, float, float]]) -> tuple[float, float, float]:
        """The robot's closest approach to the person's paths under the command (m),
        -inf where it comes within OBSTACLE_MARGIN of an obstacle disc (x, y, r), and
        where it ends (x, y)."""
        lim = self.limits
        x, y, th = robot.x, robot.y, robot.th
        v0, w0 = vel
        best = math.inf
        for k in range(len(paths[0])):
            t = STEP * (k + 1)
            vk = step_toward(v0, v_cmd, lim.a_max * t)
            wk = step_toward(w0, w_cmd, lim.dw_max * t)
            th += wk * STEP
            x += vk * math.cos(th) * STEP
            y += vk * math.sin(th) * STEP
            for path in paths:
                px, py = path[k]
                best = min(best, math.hypot(x - px, y - py))
            for ox, oy, r in obstacles:
                if math.hypot(x - ox, y - oy) - r - self.robot_radius < OBSTACLE_MARGIN:
                    return -math.inf, x, y
        return best, x, y
