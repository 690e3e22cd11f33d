"""Safety limiter: the last word on every published command, whatever the control law said.

Applied after the controller (and after the stop ramp), in this order:

1. **Clearance**: the robot's own motion may close the distance to the person or to an
   obstacle only as fast as it can still stop before the hard minimum: the closing
   speed ``v cos(phi)`` is capped at the speed from which a brake at ``decel`` after
   ``reaction_time`` stops within the free distance (a person walking toward the robot
   uses up part of it). It only scales ``v`` toward zero, never creates motion. While
   the controller gives way to the companion (core/give_way_companion.py) the person
   does not cap the command, chosen as it keeps more distance than stopping; obstacles
   still do.
2. **Soft start** (:meth:`SafetyLimiter.start_ramp`): when the controller takes over
   again, the velocity box grows over ``resume_ramp`` from the last command's speed.
3. **Limits**: the velocity box and acceleration limits of
   :class:`~accompany_ros.core.limits.Limiter` from the last published command; the stop
   path brakes at least at ``emergency_decel`` / ``emergency_dw``.

``safety.*`` and ``limits.*`` are read-only once the node runs. Distances: person centre
to robot centre (``person_min``), obstacle edge to robot edge (``obstacle_min``), with
``buffer`` on top of both. docs/modules.md (safety limiter) has the reasons.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.limits import Limiter, clamp, ramp, stopping_speed
from accompany_ros.core.params import LimitParams, param
from accompany_ros.core.types import PersonState, Pose

NO_OBSTACLES: NDArray[np.float64] = np.zeros((0, 3))


@dataclasses.dataclass(frozen=True)
class SafetyParams:
    """Clearance rule of the safety limiter (the limits come from ``limits.*``)."""

    enabled: bool = param(True, "apply the clearance rule (the velocity and acceleration limits always apply)")
    person_min: float = param(0.45, "hard minimum robot-person distance, centre to centre", "m", 0.0, 3.0)
    obstacle_min: float = param(0.05, "hard minimum obstacle clearance, edge to edge", "m", 0.0, 3.0)
    buffer: float = param(0.05, "extra distance kept on top of both minima", "m", 0.0, 1.0)
    decel: float = param(1.5, "deceleration the stop is planned with (capped by limits.a_max)", "m/s^2", 0.05, 50.0)
    reaction_time: float = param(0.15, "delay before braking takes effect (control period + base lag)", "s", 0.0, 2.0)
    person_motion: bool = param(True, "count a person walking toward the robot against the stopping budget")
    resume_ramp: float = param(2.0, "after a re-acquisition or re-enable, the speed limits grow to full over this time"
                               " (0 = off)", "s", 0.0, 30.0)
    emergency_decel: float = param(1.0, "the stop path brakes at least this hard, whatever limits.a_max", "m/s^2",
                                   0.1, 50.0)
    reverse_max: float = param(1.0, "fastest reverse the limiter lets through (the control law reverses to give way "
                               "or step back), clearance behind permitting; 0 = never reverse", "m/s", 0.0, 5.0)
    emergency_dw: float = param(3.0, "the stop path stops turning at least this hard, whatever limits.dw_max",
                                "rad/s^2", 0.1, 100.0)


@dataclasses.dataclass(frozen=True)
class SafetyStatus:
    """What the limiter did on the last step (for diagnostics)."""

    v_cap: float  # largest forward/backward speed the clearance rule allowed (m/s)
    limiting: str  # "", "person" or "obstacle": which object set v_cap
    clearance_person: float  # centre distance minus person_min (m)
    clearance_obstacle: float  # smallest edge clearance minus obstacle_min (m)
    scaled: bool  # the clearance rule changed v


class SafetyLimiter:
    """Call with the controller's command and the world as the node sees it."""

    def __init__(self, params: SafetyParams, limits: LimitParams, robot_radius: float) -> None:
        self.p = params
        self.limits = limits
        self.robot_radius = robot_radius
        self.limiter = Limiter(limits, accel_limit=True)
        # the limiter's own reverse bound: whatever the control law asks, no command backs
        # faster than reverse_max (or limits.v_min, if that allows more), and the clearance
        # rule caps it for what is behind
        self.v_min = min(limits.v_min, -params.reverse_max)
        self._brake_limits = dataclasses.replace(limits, a_max=max(limits.a_max, params.emergency_decel),
                                                 dw_max=max(limits.dw_max, params.emergency_dw))
        self.limiter.reset(0.0, 0.0)  # a base starts at rest; the node resets to the measured velocity
        self.status = SafetyStatus(math.inf, "", math.inf, math.inf, False)
        self.scaled_steps = 0
        # soft start: (time into the ramp, |v| and |w| it starts from), None when off
        self._ramp: tuple[float, float, float] | None = None

    @property
    def decel(self) -> float:
        a = self.limits.a_max
        return self.p.decel if not math.isfinite(a) or a <= 0.0 else min(self.p.decel, a)

    def reset(self, v: float = 0.0, w: float = 0.0) -> None:
        """Start the acceleration limit from (v, w), e.g. the measured velocity at start."""
        self.limiter.reset(v, w)

    def start_ramp(self) -> None:
        """Begin the soft start from the last published command (see the module docstring)."""
        if self.p.resume_ramp <= 0.0:
            return
        pv, pw = self.limiter.prev or (0.0, 0.0)
        self._ramp = (-1.0, abs(pv), abs(pw))  # t < 0: not started; its first step is t = 0

    @property
    def ramping(self) -> bool:
        return self._ramp is not None

    def _soft_start(self, v: float, w: float, dt: float) -> tuple[float, float]:
        if self._ramp is None:
            return v, w
        t, v0, w0 = self._ramp
        # the ramp's clock starts at its first step: dt before it (a late tick after an
        # enable call) is no time spent ramping
        t = 0.0 if t < 0.0 else t + dt
        s = min(t / self.p.resume_ramp, 1.0)
        lim = self.limits
        v_cap = ramp(v0, max(lim.v_max, -lim.v_min), s)
        w_cap = ramp(w0, lim.w_max, s)
        v = clamp(v, -v_cap, v_cap)
        w = clamp(w, -w_cap, w_cap)
        self._ramp = None if s >= 1.0 else (t, v0, w0)
        return v, w
    def limit(self, v: float, w: float, dt: float, braking: bool = False) -> tuple[float, float]:
        """The velocity and acceleration limits alone (no robot pose to judge clearance by):
        the velocity box with the limiter's own reverse bound (``reverse_max``); on the
        stop path ``limits.v_min``."""
        if not braking:
            return self.limiter(*self._soft_start(v, w, dt), dt, self.v_min)
        # the stop ramp only lowers |v| and |w|: the raised limits only let it fall faster
        self.limiter.p = self._brake_limits
        try:
            return self.limiter(v, w, dt)
        finally:
            self.limiter.p = self.limits

    def __call__(self, v: float, w: float, dt: float, robot: Pose, person: PersonState | None,
                 obstacles: NDArray[np.float64] = NO_OBSTACLES, braking: bool = False,
                 giving_way_companion: bool = False) -> tuple[float, float]:
        """``giving_way_companion``: the controller is moving out of the person's own way
        (core/give_way_companion.py), with a command chosen to keep more distance over its look
        ahead than stopping would: the person does not cap it (obstacles still do)."""
        if not (math.isfinite(v) and math.isfinite(w)):
            v, w = 0.0, 0.0
        v_in = v
        if self.p.enabled:
            v = self._clearance(v, robot, person, obstacles, giving_way_companion)
        if v != v_in:
            self.scaled_steps += 1
        self.status = dataclasses.replace(self.status, scaled=v != v_in)
        return self.limit(v, w, dt, braking)

    def _clearance(self, v: float, robot: Pose, person: PersonState | None,
                   obstacles: NDArray[np.float64], giving_way_companion: bool = False) -> float:
        p = self.p
        hx, hy = math.cos(robot.th), math.sin(robot.th)
        cap = math.inf
        limiting = ""
        c_person = c_obst = math.inf
        if person is not None and all(math.isfinite(x) for x in (person.x, person.y)):
            dx, dy = person.x - robot.x, person.y - robot.y
            dist = math.hypot(dx, dy)
            c_person = dist - p.person_min
            # the person's own approach (u . v_p < 0) eats into the budget
            toward = 0.0
            if p.person_motion and dist > 1e-9:
                toward = max(-(dx * person.vx + dy * person.vy) / dist, 0.0)
            c = math.inf if giving_way_companion else self._cap(dx, dy, dist, c_person - p.buffer, toward, hx, hy, v)
            if c < cap:
                cap, limiting = c, "person"
        for ox, oy, r in obstacles:
            dx, dy = float(ox) - robot.x, float(oy) - robot.y
            dist = math.hypot(dx, dy)
            clear = dist - float(r) - self.robot_radius - p.obstacle_min
            c_obst = min(c_obst, clear)
            c = self._cap(dx, dy, dist, clear - p.buffer, 0.0, hx, hy, v)
            if c < cap:
                cap, limiting = c, "obstacle"
        self.status = SafetyStatus(cap, limiting, c_person, c_obst, False)
        if abs(v) > cap:
            v = math.copysign(cap, v)
        return v

    def _cap(self, dx: float, dy: float, dist: float, gap: float, toward: float, hx: float, hy: float,
             v: float) -> float:
        """Largest |v| whose closing speed toward this object is still stoppable."""
        if dist <= 1e-9:
            return 0.0
        cos_phi = (dx * hx + dy * hy) / dist
        closing_per_v = cos_phi if v >= 0.0 else -cos_phi  # distance lost per unit of |v|
        if closing_per_v <= 0.0:
            return math.inf  # the object is not in the direction of motion
        allowed = stopping_speed(gap, self.decel, self.p.reaction_time) - toward
        return max(allowed, 0.0) / closing_per_v
