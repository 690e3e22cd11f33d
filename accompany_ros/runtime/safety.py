"""Safety limiter: the last word on every published command, whatever the control law said.

Applied after the controller (and after the stop ramp), in this order:

1. **Clearance**: the robot's own motion may close the distance to the person or to an
   obstacle only as fast as it can still stop before the hard minimum: the closing
   speed ``v cos(phi)`` is capped at the speed from which a brake at ``decel`` after
   ``reaction_time`` stops within the free distance (a person walking toward the robot
   uses up part of it). It only scales ``v`` toward zero, never creates motion.
   **Way out** (rule ``way_out``, switch ``safety.way_out_horizon``): the person does not
   cap a command the limiter itself finds keeps WAY_OUT_GAIN more distance than the
   capped one over that look-ahead with the person walking on, and no less (or beyond
   ``person_min + buffer``) should they stop as hard as people do (the person model's
   STOP_DECEL, docs/person-model.md). Moving out of the way of a
   person who walks at the robot (core/give_way_companion.py chooses such commands) is
   safer than stopping in it. Obstacles always cap.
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

from accompany_ros.core.limits import Limiter, clamp, ramp, step_toward, stopping_speed
from accompany_ros.core.motion import STOP_DECEL
from accompany_ros.core.params import LimitParams, param
from accompany_ros.core.types import PersonState, Pose

NO_OBSTACLES: NDArray[np.float64] = np.zeros((0, 3))
#: time step of the way-out check's look-ahead, s
WAY_OUT_STEP = 0.05
#: a way out keeps at least this much more distance than the capped command, m: where both
#: meet the person, the two closest approaches differ by the look-ahead's discretisation
WAY_OUT_GAIN = 0.05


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
    way_out_horizon: float = param(1.0, "rule way_out: the person does not cap a command that keeps more distance "
                                   "than the capped one over this look-ahead with the person walking on, and no "
                                   "less should they stop (0 = off)", "s", 0.0, 5.0)


@dataclasses.dataclass(frozen=True)
class SafetyStatus:
    """What the limiter did on the last step (for diagnostics)."""

    v_cap: float  # largest forward/backward speed the clearance rule allowed (m/s)
    limiting: str  # "", "person" or "obstacle": which object set v_cap
    clearance_person: float  # centre distance minus person_min (m)
    clearance_obstacle: float  # smallest edge clearance minus obstacle_min (m)
    scaled: bool  # the clearance rule changed v
    way_out: bool = False  # the person's cap was lifted for a way out (rule way_out)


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
                 obstacles: NDArray[np.float64] = NO_OBSTACLES, braking: bool = False) -> tuple[float, float]:
        if not (math.isfinite(v) and math.isfinite(w)):
            v, w = 0.0, 0.0
        v_in = v
        if self.p.enabled:
            v = self._clearance(v, w, robot, person, obstacles, way_out=not braking)
        if v != v_in:
            self.scaled_steps += 1
        self.status = dataclasses.replace(self.status, scaled=v != v_in)
        return self.limit(v, w, dt, braking)

    def _clearance(self, v: float, w: float, robot: Pose, person: PersonState | None,
                   obstacles: NDArray[np.float64], way_out: bool) -> float:
        """The clearance rule; ``way_out``: rule way_out may lift the person's cap (not on
        the stop path, whose person may be stale)."""
        p = self.p
        allow_way_out = way_out and p.way_out_horizon > 0.0
        hx, hy = math.cos(robot.th), math.sin(robot.th)
        cap = math.inf
        limiting = ""
        c_person = c_obst = math.inf
        lifted = False
        if person is not None and all(math.isfinite(x) for x in (person.x, person.y)):
            dx, dy = person.x - robot.x, person.y - robot.y
            dist = math.hypot(dx, dy)
            c_person = dist - p.person_min
            # the person's own approach (u . v_p < 0) eats into the budget
            toward = 0.0
            if p.person_motion and dist > 1e-9:
                toward = max(-(dx * person.vx + dy * person.vy) / dist, 0.0)
            c = self._cap(dx, dy, dist, c_person - p.buffer, toward, hx, hy, v)
            if c < abs(v) and allow_way_out and self._way_out(v, w, c, robot, person):
                c, lifted = math.inf, True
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
        self.status = SafetyStatus(cap, limiting, c_person, c_obst, False, lifted)
        if abs(v) > cap:
            v = math.copysign(cap, v)
        return v

    def _way_out(self, v: float, w: float, cap: float, robot: Pose, person: PersonState) -> bool:
        """Rule way_out: (v, w) keeps WAY_OUT_GAIN more than the distance the person's cap
        would keep with the person walking on at their velocity, and no less (or beyond
        person_min + buffer) should they stop at STOP_DECEL; the robot starts from the last published command
        and moves at the acceleration limits (module docstring)."""
        lim = self.limits
        v, w = clamp(v, self.v_min, lim.v_max), clamp(w, -lim.w_max, lim.w_max)  # as the limits will pass it
        walk_cmd, stop_cmd = self._closest(v, w, robot, person)
        walk_cap, stop_cap = self._closest(math.copysign(cap, v), w, robot, person)
        return walk_cmd >= walk_cap + WAY_OUT_GAIN and \
            (stop_cmd >= stop_cap or stop_cmd >= self.p.person_min + self.p.buffer)

    def _closest(self, v: float, w: float, robot: Pose, person: PersonState) -> tuple[float, float]:
        """The robot's closest approach under (v, w) over way_out_horizon to the person
        walking on at their velocity, and to the person stopping on their line as hard as
        people do (STOP_DECEL, m)."""
        lim = self.limits
        v0, w0 = self.limiter.prev or (0.0, 0.0)
        x, y, th = robot.x, robot.y, robot.th
        walking = stopping = math.inf
        speed = math.hypot(person.vx, person.vy)
        t_stop = speed / STOP_DECEL
        n = max(int(round(self.p.way_out_horizon / WAY_OUT_STEP)), 1)
        for k in range(1, n + 1):
            t = k * WAY_OUT_STEP
            vk = step_toward(v0, v, lim.a_max * t)
            th += step_toward(w0, w, lim.dw_max * t) * WAY_OUT_STEP
            x += vk * math.cos(th) * WAY_OUT_STEP
            y += vk * math.sin(th) * WAY_OUT_STEP
            walking = min(walking, math.hypot(x - person.x - person.vx * t, y - person.y - person.vy * t))
            tb = min(t, t_stop)
            f = (tb - 0.5 * STOP_DECEL * tb * tb / max(speed, 1e-9)) if speed > 0.0 else 0.0  # share of v walked
            stopping = min(stopping, math.hypot(x - person.x - person.vx * f, y - person.y - person.vy * f))
        return walking, stopping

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
