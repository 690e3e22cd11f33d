"""Anticipation (rule ``anticipate``): keep the robot where every plausible next motion
of the person stays within reach of the comfort band.

The following method's command (admittance, PID, VSM, MPC) is the nominal motion. Every
PERIOD this shaper rolls the base's unicycle (limits and LAG) HORIZON seconds forward
under candidate commands (the follower's and a window about the measured velocity, each
held COMMIT s, then a recourse pursuit of the place) against the person's futures
(:func:`futures`, from the person model fitted over whole data files: on at their
velocity and turn rate, speeding up at SPEED_UP to TOP_SPEED, or WALK_OFF_ACCEL below
WALK_OFF_SPEED, stopping at STOP_DECEL; a standing person stays). Cost: time outside the
comfort band (NEAR_WEIGHT inside it, CLOSE_WEIGHT more inside CLOSE); score: the worst
future plus MEAN_WEIGHT times the mean. The follower's command is kept unless another
scores TOLERANCE better (HYSTERESIS on the way back).

Constraints on every candidate and future: never nearer the person than the follower's
command within GUARD; never toward the person faster than the base brakes in the room
left (CLOSING_GUARD); never nearer an obstacle than the follower's command within the
avoidance's reach (the avoidance term does not act on a shaped command). The controller
calls it only once the robot is beside the person again after the avoidance last acted,
and not while an obstacle shapes the motion or the place is forced.

The walk-off cone from standing (STANDING_FUTURES 2) and the walker's turn-about
(TURN_ABOUT) are coded and off; docs/anticipation.md has the measured variants and why.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.metrics import COMFORT_BAND
from accompany_ros.core.motion import SPEED_UP, STANDING, STOP_DECEL, TOP_SPEED, WALK_OFF_ACCEL
from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import LimitParams
from accompany_ros.core.types import PersonState, Pose

CONE = math.radians(121.0)  # the person model's walk_off_cone_half_angle_deg

# --- the look-ahead ---------------------------------------------------------------------
HORIZON = 1.5  # s
STEP = 0.1  # s
COMMIT = 0.3  # s a candidate is held before the recourse law takes over
LAG = 0.1  # s, the base's first-order lag (sim/base.py lag_tau)
PERIOD = 0.1  # s between choices
#: candidate changes of speed and turn rate, as fractions of what the acceleration
#: limits reach within WINDOW (s) from the measured velocity
V_STEPS = (-1.0, 0.0, 1.0)
W_STEPS = (-1.0, -0.5, 0.0, 0.5, 1.0)
WINDOW = 0.25
#: shape beside a standing person too (the walk-off cone): off, the worst case of a wide
#: cone is a walk-off away from the robot, and hedging for it the robot crept toward the
#: person and turned to face them, then met the walk-off ahead turned away
STANDING_FUTURES = 1  # 0: none (no shaping), 1: staying only, 2: staying and the walk-offs
CLOSE = 0.5  # m
CLOSE_WEIGHT = 10.0
NEAR_WEIGHT = 4.0  # within the band's inner edge counts this much more than beyond its outer one
MEAN_WEIGHT = 0.25
#: weight of the distance off rho_d in the most likely future (on at their velocity, or
#: staying), m s per m s of band violation: keeps the hedge for the worst future from
#: moving the robot off its place (0: off)
NOMINAL_WEIGHT = 0.0
TOLERANCE = 0.05  # m s
#: no candidate comes nearer the person than the follower's command, in any future, where
#: that is within this, m
GUARD = COMFORT_BAND[0]
HYSTERESIS = True
#: no candidate (the follower's command included) drives toward the person faster than the
#: base can brake from, after the lag, within the distance left to the band's inner edge
#: plus the person's own stopping travel at STOP_DECEL: speed toward them
#: c <= a_max (sqrt(LAG^2 + 2 room / a_max) - LAG)
CLOSING_GUARD = True
#: a walker's futures include the turn-about (the stop, then a walk-off straight back)
TURN_ABOUT = False
#: a walker slower than this is still walking off: they speed up at WALK_OFF_ACCEL (the
#: person model's walk-off reaches 0.8 m/s), faster at SPEED_UP, m/s
WALK_OFF_SPEED = 0.8
#: recourse law: position gain (1/s), heading gain (1/s), the speed below which it does
#: not turn toward its aim (m/s)
K_POS, K_TH, TURN_SPEED = 2.0, 3.0, 0.2


def futures(person: PersonState, horizon: float = HORIZON, step: float = STEP
            ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The person's positions and velocities (F, K) each, every ``step`` over
    ``horizon``: the futures of the module docstring."""
    k = max(int(round(horizon / step)), 1)
    t = step * np.arange(1, k + 1)
    speed = math.hypot(person.vx, person.vy)
    rows: list[tuple[Any, Any, Any, Any]] = []

    def straight(th: float, s: NDArray[np.float64], d: NDArray[np.float64]) -> None:
        c, si = math.cos(th), math.sin(th)
        rows.append((person.x + d * c, person.y + d * si, s * c, s * si))

    def walk_off(th: float, s0: float) -> None:
        s = np.minimum(s0 + WALK_OFF_ACCEL * t, TOP_SPEED)
        t_top = (TOP_SPEED - s0) / WALK_OFF_ACCEL
        d = np.where(t < t_top, s0 * t + 0.5 * WALK_OFF_ACCEL * t * t,
                     s0 * t_top + 0.5 * WALK_OFF_ACCEL * t_top * t_top + TOP_SPEED * (t - t_top))
        straight(th, s, d)

    if speed < STANDING:
        rows.append((person.x + person.vx * t, person.y + person.vy * t, np.full(k, person.vx),
                     np.full(k, person.vy)))
        if STANDING_FUTURES == 2:
            for a in (0.0, 0.5 * CONE, -0.5 * CONE, CONE, -CONE, math.pi):
                walk_off(person.th + a, 0.0)
    else:
        th = math.atan2(person.vy, person.vx)
        w = person.w
        # on at the turn rate, and speeding up on it
        for accel in (0.0, WALK_OFF_ACCEL if speed < WALK_OFF_SPEED else SPEED_UP):
            top = max(TOP_SPEED, speed)
            s = np.minimum(speed + accel * t, top)
            if accel > 0.0:
                t_top = (top - speed) / accel
                d = np.where(t < t_top, speed * t + 0.5 * accel * t * t,
                             speed * t_top + 0.5 * accel * t_top * t_top + top * (t - t_top))
            else:
                d = speed * t
            if abs(w) > 1e-6:
                # the heading turns at w while walking the distance d (arc length)
                hd = th + w * t
                ds = np.diff(np.concatenate(([0.0], d)))
                hm = th + w * (t - 0.5 * step)
                x = person.x + np.cumsum(ds * np.cos(hm))
                y = person.y + np.cumsum(ds * np.sin(hm))
                rows.append((x, y, s * np.cos(hd), s * np.sin(hd)))
            else:
                straight(th, s, d)
        # slowing to a stop, and turning about: the stop, then a walk-off straight back
        t_stop = speed / STOP_DECEL
        s = np.maximum(speed - STOP_DECEL * t, 0.0)
        d_stop = np.where(t < t_stop, speed * t - 0.5 * STOP_DECEL * t * t, 0.5 * speed * t_stop)
        straight(th, s, d_stop)
        if not TURN_ABOUT:
            return _stack(rows)
        tb = np.maximum(t - t_stop, 0.0)
        sb = np.minimum(WALK_OFF_ACCEL * tb, TOP_SPEED)
        db = 0.5 * WALK_OFF_ACCEL * tb * tb
        straight(th, np.where(t < t_stop, s, -sb), d_stop - db)
    return _stack(rows)


def _stack(rows: list[tuple[Any, Any, Any, Any]]
           ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
            np.array([r[3] for r in rows]))


def _rollout(robot: Pose, vel: tuple[float, float], cand_v: NDArray[np.float64], cand_w: NDArray[np.float64],
             px: NDArray[np.float64], py: NDArray[np.float64], pvx: NDArray[np.float64],
             pvy: NDArray[np.float64], lim: LimitParams, rho_d: float,
             obstacles: NDArray[np.float64] | None = None, robot_radius: float = 0.0
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Cost (C, F): each candidate (held COMMIT s, then the recourse law) against each
    future; the closest it comes to the person in any future (C,); and its least clearance,
    edge to edge, to the ``obstacles`` (rows x, y, r) in any future (C,; inf without).
    Positions and headings are complex numbers (fewer array operations)."""
    c, f = len(cand_v), px.shape[0]
    k = px.shape[1]
    pz = px + 1j * py  # (F, K)
    pv = pvx + 1j * pvy
    z = np.full((c, f), complex(robot.x, robot.y))
    h = np.full((c, f), complex(math.cos(robot.th), math.sin(robot.th)))
    v = np.full((c, f), vel[0])
    w = np.full((c, f), vel[1])
    cv = cand_v[:, None]
    cw = cand_w[:, None]
    gain = STEP / (LAG + STEP)
    dv_max, dw_max = lim.a_max * STEP, lim.dw_max * STEP
    v_lo, v_hi, w_hi = max(lim.v_min, 0.0), lim.v_max, lim.w_max
    rho = np.empty((k, c, f))
    clear = np.full(c, math.inf)
    if obstacles is not None and len(obstacles):
        oz = obstacles[:, 0] + 1j * obstacles[:, 1]
        edge = obstacles[:, 2] + robot_radius
    n_commit = int(round(COMMIT / STEP))
    for i in range(k):
        if i >= n_commit:
            # recourse: the nearest point at rho_d from the person, the person's velocity fed forward
            e = z - pz[:, i]
            d = np.maximum(np.abs(e), 1e-6)
            u = pv[:, i] + K_POS * (e * (rho_d / d - 1.0))
            speed = np.abs(u)
            ang = np.angle(u * h.conjugate())
            cv = np.minimum(np.maximum(speed * np.cos(ang), v_lo), v_hi)
            cw = np.minimum(np.maximum(K_TH * ang * np.minimum(speed * (1.0 / TURN_SPEED), 1.0), -w_hi), w_hi)
        v = v + np.minimum(np.maximum(gain * (cv - v), -dv_max), dv_max)
        w = w + np.minimum(np.maximum(gain * (cw - w), -dw_max), dw_max)
        h = h * np.exp(1j * STEP * w)
        z = z + (STEP * v) * h
        rho[i] = np.abs(z - pz[:, i])
        if obstacles is not None and len(obstacles):
            clear = np.minimum(clear, (np.abs(z[:, :, None] - oz) - edge).min(axis=(1, 2)))
    lo, hi = COMFORT_BAND
    cost = (np.maximum(rho - hi, 0.0) + NEAR_WEIGHT * np.maximum(lo - rho, 0.0) +
            CLOSE_WEIGHT * np.maximum(CLOSE - rho, 0.0)).sum(axis=0) * STEP
    if NOMINAL_WEIGHT > 0.0:  # off rho_d in the most likely future (the first: on, or staying)
        cost = cost + (NOMINAL_WEIGHT * STEP) * np.abs(rho[:, :, :1] - rho_d).sum(axis=0)
    return cost, rho.min(axis=(0, 2)), clear


def closing_speed(robot: Pose, person: PersonState, v: float) -> float:
    """How fast the robot at forward speed ``v`` drives toward the person (m/s, > 0 nearing)."""
    ex, ey = robot.x - person.x, robot.y - person.y
    rho = max(math.hypot(ex, ey), 1e-6)
    return -v * (ex * math.cos(robot.th) + ey * math.sin(robot.th)) / rho


def closing_limit(robot: Pose, person: PersonState, a_max: float) -> float:
    """The speed toward the person from which the base, braking at a_max after the lag,
    stops before the band's inner edge even if the person stops (at STOP_DECEL, the person
    model's p95): the room is the distance left to that edge plus the person's own
    stopping travel along the line (CLOSING_GUARD)."""
    ex, ey = robot.x - person.x, robot.y - person.y
    rho = max(math.hypot(ex, ey), 1e-6)
    toward = (ex * person.vx + ey * person.vy) / rho  # the person's speed toward the robot
    room = rho - COMFORT_BAND[0] - toward * math.hypot(person.vx, person.vy) / (2.0 * STOP_DECEL)
    if room <= 0.0:
        return 0.0
    return a_max * (math.sqrt(LAG * LAG + 2.0 * room / a_max) - LAG)


def guard_speed(robot: Pose, person: PersonState, v: float, c_max: float) -> float:
    """The fastest forward speed up to ``v`` that drives toward the person no faster than ``c_max``."""
    ex, ey = robot.x - person.x, robot.y - person.y
    rho = max(math.hypot(ex, ey), 1e-6)
    toward = -(ex * math.cos(robot.th) + ey * math.sin(robot.th)) / rho  # the heading's share toward them
    if toward <= 1e-6:
        return v
    return min(max(c_max / toward, 0.0), v)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class Anticipation:
    """The predictive shaper of the follower's command (module docstring)."""

    def __init__(self, limits: LimitParams, rho_d: float, robot_radius: float = 0.0, clearance: float = 0.0) -> None:
        self.limits = limits
        self.rho_d = rho_d
        self.robot_radius = robot_radius
        self.clearance = clearance
        self.t_next = -math.inf
        self.choice: tuple[float, float] | None = None

    def reset(self) -> None:
        self.t_next = -math.inf
        self.choice = None

    def __call__(self, t: float, robot: Pose, vel: tuple[float, float], person: PersonState, v: float,
                 w: float, obstacles: NDArray[np.float64] | None = None) -> tuple[float, float] | None:
        """The command to run instead of the follower's (v, w), or None to keep it."""
        if t < self.t_next:
            return self.choice
        if STANDING_FUTURES == 0 and math.hypot(person.vx, person.vy) < STANDING:
            self.t_next, self.choice = -math.inf, None
            return None
        self.t_next = t + PERIOD - 1e-9
        self.choice = self.choose(robot, vel, person, v, w, obstacles)
        return self.choice

    def choose(self, robot: Pose, vel: tuple[float, float], person: PersonState, v: float,
               w: float, obstacles: NDArray[np.float64] | None = None) -> tuple[float, float] | None:
        lim = self.limits
        if obstacles is not None and len(obstacles):  # those the robot can reach within the horizon
            reach = np.hypot(obstacles[:, 0] - robot.x, obstacles[:, 1] - robot.y) - obstacles[:, 2]
            obstacles = obstacles[reach < lim.v_max * HORIZON + self.robot_radius + self.clearance]
        v = min(max(v, max(lim.v_min, 0.0)), lim.v_max)
        w = min(max(w, -lim.w_max), lim.w_max)
        px, py, pvx, pvy = futures(person)
        c_max = closing_limit(robot, person, lim.a_max)
        own_ok = not CLOSING_GUARD or closing_speed(robot, person, v) <= c_max
        # the follower's command first: where it keeps every future within TOLERANCE of the
        # band, no candidate can beat it by more (costs are never negative)
        own, _, _ = _rollout(robot, vel, np.array([v]), np.array([w]), px, py, pvx, pvy, lim, self.rho_d)
        if own_ok and own.max() + MEAN_WEIGHT * own.mean() <= TOLERANCE:
            return None
        dv, dw = lim.a_max * WINDOW, lim.dw_max * WINDOW
        cands = [(v, w)] + [(min(max(vel[0] + sv * dv, 0.0), lim.v_max),
                             min(max(vel[1] + sw * dw, -lim.w_max), lim.w_max))
                            for sv in V_STEPS for sw in W_STEPS]
        if not own_ok:  # the follower's command slowed to the guard's speed (its turn kept)
            cands.append((guard_speed(robot, person, v, c_max), w))
        cand_v = np.array([c[0] for c in cands])
        cand_w = np.array([c[1] for c in cands])
        cost, closest, clear = _rollout(robot, vel, cand_v, cand_w, px, py, pvx, pvy, lim, self.rho_d,
                                        obstacles, self.robot_radius)
        score = cost.max(axis=1) + MEAN_WEIGHT * cost.mean(axis=1)
        # never nearer the person than the follower's command in any future, within the band;
        # never nearer an obstacle than it, within the avoidance's reach (the avoidance term
        # does not act on the shaped command, so a shaped command may not lead into its field)
        score[closest < min(closest[0], GUARD)] = math.inf
        score[clear < min(clear[0], self.clearance)] = math.inf
        if CLOSING_GUARD:
            closing = np.array([closing_speed(robot, person, float(cv)) for cv in cand_v])
            ok = closing <= c_max + 1e-9
            if not ok.any():  # none keeps it: the least closing
                ok = closing <= closing.min() + 1e-9
            if not own_ok:
                ok[0] = False
            score[~ok] = math.inf
            if not own_ok and not np.isfinite(score).any():  # the guard first: the least closing
                best = int(np.argmin(np.where(ok, closing, math.inf)))
                return float(cand_v[best]), float(cand_w[best])
        best = int(np.argmin(score))
        # hysteresis: once shaping, the follower's command takes over again only where it is
        # as good as the best (without, the two alternated every PERIOD and the command
        # chattered)
        if own_ok and score[0] <= score[best] + (TOLERANCE if self.choice is None or not HYSTERESIS else 0.0):
            return None
        return float(cand_v[best]), float(cand_w[best])
