"""What the controller node decides without ROS: input validation, watchdogs, stop ramp.

States::

    waiting       no valid person pose yet (or no odometry yet): hold still
    accompanying  fresh person and odometry: run the controller
    avoiding      as accompanying, with an obstacle term active (or within ``avoid_hold`` of it)
    person_lost   no valid person pose for ``person_timeout``: brake to a stop, hold
    odom_lost     no odometry for ``odom_timeout``: brake to a stop, hold
    recovering    inputs fresh, but the control law gave no usable command (non-finite):
                  brake for this step, restart the controller from the robot's state on
                  the next one. "accompanying" is never reported for a zero command
                  that comes from missing or unusable data.

A command is computed from inputs only while both are fresh; otherwise the node publishes
the stop ramp, which decelerates the last command within the acceleration limits. When
the inputs come back the controller is re-initialised from the robot's state (``reset``),
so the command resumes from the robot's actual (near zero) velocity without a jump.

No gate locks an input out for good. A :class:`StampGate` that refused ``reseed_after``
samples in a row, out of order but increasing among themselves (a source that restarted
its clock), takes that stream as the new one; the pipeline's odometry jump gate re-seeds
after a gap longer than ``odom_timeout`` (the base rolled on while its odometry was
silent) or after ``reseed_after`` consecutive jumps that agree with each other (an
odometry reset). Each re-seed is counted and logged. Staleness is a watchdog, not a
gate: fresh data ends ``person_lost``/``odom_lost`` at once.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses
import enum
import math
from collections.abc import Iterable

from accompany_ros.core.geometry import wrap
from accompany_ros.core.params import LimitParams, param
from accompany_ros.core.types import Pose


class State(str, enum.Enum):
    WAITING = "waiting"
    ACCOMPANYING = "accompanying"
    AVOIDING = "avoiding"
    PERSON_LOST = "person_lost"
    ODOM_LOST = "odom_lost"
    RECOVERING = "recovering"


#: states in which the control law's command is published
RUNNING = (State.ACCOMPANYING, State.AVOIDING)
#: a person pose older than this is stale whatever ``person_timeout`` says (a peer may set
#: that to 60 s): at walking speed the person has moved over a metre since (s)
STALE_PERSON = 1.0
#: a control loop below this fraction of ``rate_hz`` is reported as degraded
MIN_RATE_FRACTION = 0.9


def health(state: State, rate_hz: float, loop_hz: float | None, person_age: float | None) -> tuple[bool, str]:
    """(ok, message) for the diagnostics: ok only while the control law runs, the loop
    keeps 90 % of ``rate_hz`` (``loop_hz`` None: not measured yet) and the person pose is
    younger than STALE_PERSON. The message is the state, then what is wrong."""
    problems = []
    if loop_hz is not None and loop_hz < MIN_RATE_FRACTION * rate_hz:
        problems.append(f"loop at {loop_hz:.1f} Hz, below {MIN_RATE_FRACTION:.0%} of {rate_hz:g} Hz")
    if state in RUNNING and (person_age is None or person_age > STALE_PERSON):
        age = "no" if person_age is None else f"{person_age:.1f} s old"
        problems.append(f"person pose {age} (stale beyond {STALE_PERSON:g} s)")
    ok = state in RUNNING and not problems
    return ok, "; ".join([state.value, *problems])


@dataclasses.dataclass(frozen=True)
class SupervisorParams:
    """Watchdogs and input validation of the controller node."""

    person_timeout: float = param(0.5, "person counts as lost after this long without a valid pose", "s", 0.01, 60.0)
    odom_timeout: float = param(0.3, "odometry counts as stale after this long", "s", 0.01, 60.0)
    max_future: float = param(0.05, "refuse stamps further than this ahead of the clock", "s", 0.0, 10.0)
    odom_jump: float = param(1.0, "refuse odometry that moves faster than this many m per step", "m", 0.01, 100.0)
    stop_a: float = param(1.0, "deceleration of the stop ramp (capped by limits.a_max)", "m/s^2", 0.01, 50.0)
    stop_dw: float = param(3.0, "angular deceleration of the stop ramp (capped by limits.dw_max)", "rad/s^2", 0.01, 100.0)
    avoid_hold: float = param(0.5, "stay 'avoiding' this long after the obstacle term let go", "s", 0.0, 10.0)
    reseed_after: int = param(10, "consecutive refusals from a self-consistent stream (stamps going back, "
                              "odometry jumped) after which it is taken as the new stream", "", 2, 10000)
    max_coord: float = param(1.0e4, "refuse positions further than this from the odom origin (a broken or "
                             "hostile value, not a place)", "m", 1.0, 1.0e7)
    max_odom_rate: float = param(20.0, "refuse odometry velocities above this (m/s and rad/s)", "", 0.1, 1000.0)
    person_max_rate: float = param(500.0, "person samples closer than 1/this to the last one taken are dropped "
                                   "(a flood costs a gate check each, not a filter update)", "Hz", 10.0, 1.0e5)
    max_obstacles: int = param(64, "obstacles kept per update, nearest edge first (bounds the work per step)",
                               "", 1, 10000)
    clock_timeout: float = param(1.0, "wall time without a control step (a stopped /clock under use_sim_time) "
                                 "before one zero command and a diagnostics error", "s", 0.05, 60.0)


#: reasons an input is refused; each is counted in diagnostics
REASONS = ("non_finite", "absurd", "quaternion", "future", "out_of_order", "duplicate", "too_soon", "frame",
           "jump", "no_odom_at_stamp")
#: a quaternion whose norm is further than this from 1 is refused, a nearer one normalised
QUATERNION_TOLERANCE = 0.1


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float | None:
    """Yaw of a quaternion, normalised first; None for a non-finite one, a zero one or one
    whose norm is off by more than QUATERNION_TOLERANCE (a broken driver: its direction
    is no evidence of the heading). A zero quaternion read as-is gave yaw 0 at any pose."""
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not math.isfinite(n) or abs(n - 1.0) > QUATERNION_TOLERANCE:
        return None
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


class StampGate:
    """Refuses non-finite values and stamps from the future, going backwards or repeated.

    ``reseed_after`` refusals in a row for going back (or repeating), whose stamps still
    increase among themselves, are a source that restarted its clock, not a fault: the
    gate takes that stream (``reseeded`` is set for the caller, ``reseeds`` counts)."""

    def __init__(self, max_future: float, reseed_after: int = 10, min_interval: float = 0.0) -> None:
        self.max_future = max_future
        self.reseed_after = reseed_after
        self.min_interval = min_interval  # s; samples closer to the last one taken are dropped
        self.last: float | None = None
        self.rejects: collections.Counter[str] = collections.Counter()
        self.reseeds = 0
        self.reseeded = False  # the last accepted sample re-seeded the gate
        self._behind = 0  # consecutive samples behind ``last``, increasing among themselves
        self._behind_last: float | None = None

    def check(self, stamp: float, now: float, values: Iterable[float] = ()) -> str | None:
        """The reason to refuse the sample, or None (and the sample's stamp is taken)."""
        reason: str | None = None
        self.reseeded = False
        if not math.isfinite(stamp) or not all(math.isfinite(v) for v in values):
            reason = "non_finite"
        elif stamp > now + self.max_future:
            reason = "future"
        elif self.last is not None and stamp == self.last:
            reason = "duplicate"
        elif self.last is not None and stamp < self.last:
            reason = "out_of_order"
        elif self.last is not None and stamp - self.last < self.min_interval - 1e-6:  # 1 us: stamp rounding
            reason = "too_soon"
        if reason in ("duplicate", "out_of_order"):
            consistent = self._behind_last is not None and stamp > self._behind_last
            self._behind = self._behind + 1 if consistent else 1
            self._behind_last = stamp
            if self._behind >= self.reseed_after:
                reason = None
                self.reseeded = True
                self.reseeds += 1
        if reason is None:
            self.last = stamp
            self._behind, self._behind_last = 0, None
        else:
            self.rejects[reason] += 1
        return reason

    def reset(self) -> None:
        self.last = None
        self._behind, self._behind_last = 0, None


class ClockWatchdog:
    """Wall time since the last control step: a ROS timer on a /clock that stopped never
    fires, so a wall-time check must notice. Fires once per stall."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.last: float | None = None
        self.stalled = False
        self.stalls = 0

    def tick(self, wall: float) -> bool:
        """A control step ran at wall time ``wall``; True if it ends a stall."""
        ended = self.stalled
        self.last, self.stalled = wall, False
        return ended

    def check(self, wall: float) -> bool:
        """True once when no step ran for ``timeout``."""
        if self.last is None or self.stalled or wall - self.last <= self.timeout:
            return False
        self.stalled = True
        self.stalls += 1
        return True


class OdomHistory:
    """Recent robot poses, to place a robot-frame measurement at its own stamp."""

    def __init__(self, horizon: float = 2.0, max_extrapolate: float = 0.1) -> None:
        self.horizon = horizon
        self.max_extrapolate = max_extrapolate
        self.t: collections.deque[float] = collections.deque()
        self.poses: collections.deque[tuple[Pose, float, float]] = collections.deque()

    def add(self, t: float, pose: Pose, v: float, w: float) -> None:
        if self.t and t <= self.t[-1]:
            return
        self.t.append(t)
        self.poses.append((pose, v, w))
        while self.t and self.t[0] < t - self.horizon:
            self.t.popleft()
            self.poses.popleft()

    def clear(self) -> None:
        self.t.clear()
        self.poses.clear()

    def at(self, t: float) -> Pose | None:
        """Pose at ``t``: interpolated inside the history, extrapolated with the last
        velocity for at most ``max_extrapolate`` after it, None otherwise."""
        if not self.t or t < self.t[0]:
            return None
        if t >= self.t[-1]:
            dt = t - self.t[-1]
            if dt > self.max_extrapolate:
                return None
            p, v, w = self.poses[-1]
            return Pose(p.x + v * dt * math.cos(p.th), p.y + v * dt * math.sin(p.th), wrap(p.th + w * dt))
        i = bisect.bisect_right(self.t, t)
        t0, t1 = self.t[i - 1], self.t[i]
        p0, p1 = self.poses[i - 1][0], self.poses[i][0]
        s = (t - t0) / (t1 - t0)
        return Pose(p0.x + s * (p1.x - p0.x), p0.y + s * (p1.y - p0.y), wrap(p0.th + s * wrap(p1.th - p0.th)))


@dataclasses.dataclass(frozen=True)
class Decision:
    state: State
    run: bool  # compute a command from the inputs
    reset: bool  # re-initialise the controller before this step
    changed: bool  # state differs from the previous tick (log once)


class Supervisor:
    """Watchdogs over the person and odometry streams, and the stop ramp."""

    def __init__(self, params: SupervisorParams, limits: LimitParams) -> None:
        self.p = params
        self.limits = limits
        self.state = State.WAITING
        self.cmd = (0.0, 0.0)  # last published command
        self._need_reset = False
        self._t_avoid: float | None = None  # last step with an active obstacle term

    def tick(self, now: float, t_person: float | None, t_odom: float | None) -> Decision:
        """Decide this control step from the stamps of the latest valid inputs."""
        prev = self.state
        if t_odom is None:
            state = State.WAITING
        elif now - t_odom > self.p.odom_timeout:
            state = State.ODOM_LOST
        elif t_person is None:
            state = State.WAITING
        elif now - t_person > self.p.person_timeout:
            state = State.PERSON_LOST
        else:
            # running: avoiding or not is refined after the step (set_avoiding); a
            # recovering controller is tried again and stays "recovering" until a step works
            state = prev if prev in (*RUNNING, State.RECOVERING) else State.ACCOMPANYING
        run = state in (*RUNNING, State.RECOVERING)
        if not run and prev in RUNNING:
            self._need_reset = True
        reset = run and self._need_reset
        if reset:
            self._need_reset = False
        self.state = state
        return Decision(state, run, reset, state != prev)

    def recovering(self) -> bool:
        """This running step produced no usable command: report it, restart the controller
        on the next step. True if the state changed."""
        changed = self.state != State.RECOVERING
        self.state = State.RECOVERING
        self._need_reset = True
        return changed

    def recovered(self) -> bool:
        """A step worked again after ``recovering``; True if the state changed."""
        if self.state is not State.RECOVERING:
            return False
        self.state = State.ACCOMPANYING
        return True

    def set_avoiding(self, avoiding: bool, now: float) -> bool:
        """Refine a running state after the step; True if the state changed. The
        avoidance term switches on and off from cycle to cycle while the robot's heading
        grazes an obstacle's edge; "avoiding" is left only after ``avoid_hold`` without
        it, so a pass is one state change (and one log line), not one per cycle."""
        if self.state not in RUNNING:
            return False
        if avoiding:
            self._t_avoid = now
        held = self._t_avoid is not None and now - self._t_avoid < self.p.avoid_hold
        new = State.AVOIDING if avoiding or (self.state == State.AVOIDING and held) else State.ACCOMPANYING
        changed = new != self.state
        self.state = new
        return changed

    def stop_command(self, dt: float, floor: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
        """One step of the stop ramp from the last published command, braking at least
        at ``floor`` (the emergency deceleration, linear and angular) whatever the limits."""
        a = max(_cap(self.p.stop_a, self.limits.a_max), floor[0])
        dw = max(_cap(self.p.stop_dw, self.limits.dw_max), floor[1])
        v, w = self.cmd
        v = math.copysign(max(abs(v) - a * dt, 0.0), v)
        w = math.copysign(max(abs(w) - dw * dt, 0.0), w)
        self.cmd = (v, w)
        return self.cmd

    def published(self, v: float, w: float) -> None:
        self.cmd = (v, w)


def _cap(value: float, limit: float) -> float:
    """``value`` capped by an acceleration limit (NaN or 0 = limit off)."""
    if math.isnan(limit) or limit <= 0.0:
        return value
    return min(value, limit)
