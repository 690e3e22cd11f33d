"""What the controller node decides without ROS: input validation, watchdogs, stop ramp.

States::

    waiting       no valid person pose yet (or no odometry yet): hold still
    accompanying  fresh person and odometry: run the controller
    avoiding      as accompanying, with an obstacle term active (or within ``avoid_hold`` of it)
    person_lost   no valid person pose for ``person_timeout``: brake to a stop, hold
    odom_lost     no odometry for ``odom_timeout``: brake to a stop, hold

A command is computed from inputs only while both are fresh; otherwise the node publishes
the stop ramp, which decelerates the last command within the acceleration limits. When
the inputs come back the controller is re-initialised from the robot's state (``reset``),
so the command resumes from the robot's actual (near zero) velocity without a jump.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses
import enum
import math
from collections.abc import Iterable

from accompany_ros.core.accompany import Pose
from accompany_ros.core.geometry import wrap
from accompany_ros.core.params import LimitParams, param


class State(str, enum.Enum):
    WAITING = "waiting"
    ACCOMPANYING = "accompanying"
    AVOIDING = "avoiding"
    PERSON_LOST = "person_lost"
    ODOM_LOST = "odom_lost"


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


#: reasons an input is refused; each is counted in diagnostics
REASONS = ("non_finite", "future", "out_of_order", "duplicate", "frame", "jump", "no_odom_at_stamp")


class StampGate:
    """Refuses non-finite values and stamps from the future, going backwards or repeated."""

    def __init__(self, max_future: float) -> None:
        self.max_future = max_future
        self.last: float | None = None
        self.rejects: collections.Counter[str] = collections.Counter()

    def check(self, stamp: float, now: float, values: Iterable[float] = ()) -> str | None:
        """The reason to refuse the sample, or None (and the sample's stamp is taken)."""
        reason: str | None = None
        if not math.isfinite(stamp) or not all(math.isfinite(v) for v in values):
            reason = "non_finite"
        elif stamp > now + self.max_future:
            reason = "future"
        elif self.last is not None and stamp == self.last:
            reason = "duplicate"
        elif self.last is not None and stamp < self.last:
            reason = "out_of_order"
        if reason is None:
            self.last = stamp
        else:
            self.rejects[reason] += 1
        return reason

    def reset(self) -> None:
        self.last = None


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
            # running: avoiding or not is refined after the step (set_avoiding)
            state = prev if prev in (State.ACCOMPANYING, State.AVOIDING) else State.ACCOMPANYING
        run = state in (State.ACCOMPANYING, State.AVOIDING)
        if not run and prev in (State.ACCOMPANYING, State.AVOIDING):
            self._need_reset = True
        reset = run and self._need_reset
        if reset:
            self._need_reset = False
        self.state = state
        return Decision(state, run, reset, state != prev)

    def set_avoiding(self, avoiding: bool, now: float) -> bool:
        """Refine a running state after the step; True if the state changed. The
        avoidance term switches on and off from cycle to cycle while the robot's heading
        grazes an obstacle's edge; "avoiding" is left only after ``avoid_hold`` without
        it, so a pass is one state change (and one log line), not one per cycle."""
        if self.state not in (State.ACCOMPANYING, State.AVOIDING):
            return False
        if avoiding:
            self._t_avoid = now
        held = self._t_avoid is not None and now - self._t_avoid < self.p.avoid_hold
        new = State.AVOIDING if avoiding or (self.state == State.AVOIDING and held) else State.ACCOMPANYING
        changed = new != self.state
        self.state = new
        return changed

    def stop_command(self, dt: float) -> tuple[float, float]:
        """One step of the stop ramp from the last published command."""
        a = _cap(self.p.stop_a, self.limits.a_max)
        dw = _cap(self.p.stop_dw, self.limits.dw_max)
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
