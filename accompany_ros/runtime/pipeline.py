"""The one sensing-to-command chain: what the controller node runs, and every bench too.

Inputs arrive as plain numbers with their stamps (s) and the clock reading ``now``:

* :meth:`Pipeline.on_odom`: the robot pose in the odom frame and its velocity; gated
  (non-finite, from the future, out of order, repeated, a jump) and kept in an
  :class:`OdomHistory` so that a robot-frame measurement is placed with the robot pose
  at its own stamp;
* :meth:`Pipeline.on_person`: a person position, in the robot frame (AmfiTrack beacon)
  or in odom (VICON); gated, placed, then tracked by the :class:`PersonEstimator`;
* :meth:`Pipeline.set_obstacles`: obstacles in odom as rows (x, y, radius);
* :meth:`Pipeline.on_scan`: a LaserScan's ranges, turned into obstacles by
  :class:`~accompany_ros.runtime.perception.ScanPerception` (placed with the robot pose
  at the scan's stamp, the accompanied person removed, expiring); each tick uses the
  obstacles set plus the scan's unexpired ones.

:meth:`Pipeline.tick` is one control step: the :class:`Supervisor` decides from the input
ages, the controller computes a command from the estimate while the inputs are fresh,
otherwise the stop ramp brakes the last command; either command then passes the
:class:`SafetyLimiter` (person and obstacle clearance, velocity and acceleration limits).
No ROS here: the node converts messages and the clock, the in-process runner calls the
same methods with sim time.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.accompany import PersonState, Pose
from accompany_ros.core.controller import NO_OBSTACLES, AccompanyController, ControlOutput
from accompany_ros.core.geometry import to_world
from accompany_ros.core.params import ControllerConfig
from accompany_ros.runtime.estimator import EstimatorParams, PersonEstimator
from accompany_ros.runtime.perception import PerceptionParams, ScanPerception
from accompany_ros.runtime.safety import SafetyLimiter, SafetyParams
from accompany_ros.runtime.supervisor import Decision, OdomHistory, StampGate, State, Supervisor, SupervisorParams


@dataclasses.dataclass(frozen=True)
class Command:
    """One control step's result."""

    v: float  # m/s, after the safety limiter
    w: float  # rad/s
    state: State
    state_changed: bool  # log it once
    output: ControlOutput | None  # what the control law produced (None on the stop ramp)
    stopping: bool  # the stop ramp, not the control law, made the command


class Pipeline:
    """Gates, placement, person tracking, supervision, control law and safety, in that order."""

    def __init__(self, cfg: ControllerConfig, supervisor: SupervisorParams | None = None,
                 estimator: EstimatorParams | None = None, safety: SafetyParams | None = None,
                 perception: PerceptionParams | None = None) -> None:
        self.cfg = cfg
        self.perception = ScanPerception(perception)
        sup_p = supervisor or SupervisorParams()
        self.sup = Supervisor(sup_p, cfg.limits)
        self.estimator = PersonEstimator(estimator or EstimatorParams())
        self.safety = SafetyLimiter(safety or SafetyParams(), cfg.limits, cfg.robot_radius)
        self.ctrl = AccompanyController(cfg)
        self.person_gate = StampGate(sup_p.max_future)
        self.odom_gate = StampGate(sup_p.max_future)
        self.history = OdomHistory()
        self.robot: Pose | None = None
        self.robot_vel = (0.0, 0.0)
        self.t_odom: float | None = None
        self.t_person: float | None = None
        self.obstacles: NDArray[np.float64] = NO_OBSTACLES
        self.rejects: collections.Counter[str] = collections.Counter()  # "<input>_<reason>"
        self.last_tick: float | None = None
        self.last_out: ControlOutput | None = None

    # --- inputs ------------------------------------------------------------------------
    def _refuse(self, what: str, reason: str) -> str:
        self.rejects[f"{what}_{reason}"] += 1
        return reason

    def on_odom(self, stamp: float, pose: Pose, v: float, w: float, now: float) -> str | None:
        """The robot pose and velocity at ``stamp``; the refusal reason, or None if taken."""
        reason = self.odom_gate.check(stamp, now, (pose.x, pose.y, pose.th, v, w))
        if reason is None and self.robot is not None and \
                math.hypot(pose.x - self.robot.x, pose.y - self.robot.y) > self.sup.p.odom_jump:
            reason = "jump"
        if reason is not None:
            return self._refuse("odom", reason)
        self.robot = pose
        self.robot_vel = (v, w)
        self.t_odom = stamp
        self.history.add(stamp, pose, v, w)
        return None

    def robot_at(self, stamp: float) -> Pose | None:
        """The robot pose at ``stamp`` from the odometry history (None outside it)."""
        return self.history.at(stamp)

    def on_person(self, stamp: float, x: float, y: float, in_robot_frame: bool, now: float) -> str | None:
        """A person position at ``stamp``, in the robot frame or in odom; the refusal reason, or None."""
        reason = self.person_gate.check(stamp, now, (x, y))
        if reason is not None:
            return self._refuse("person", reason)
        if in_robot_frame:
            robot = self.history.at(stamp)
            if robot is None:
                return self._refuse("person", "no_odom_at_stamp")
            dx, dy = to_world(x, y, robot.th)
            x, y = robot.x + dx, robot.y + dy
        if not self.estimator.initialised:
            # until the person walks, assume they face the way the robot does: a track
            # started before the first odometry faced 0 rad and, with the robot facing
            # the other way, put the desired pose on the person's other side
            if self.robot is None:
                return self._refuse("person", "no_odom_at_stamp")
            self.estimator.reset(initial_heading=self.robot.th)
        if not self.estimator.update(stamp, x, y):
            return self._refuse("person", "jump")
        self.t_person = stamp
        return None

    def set_obstacles(self, obstacles: NDArray[np.float64]) -> None:
        """Obstacles in odom, rows (x, y, radius); rows with a non-finite value are dropped."""
        arr = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        self.obstacles = arr[np.isfinite(arr).all(axis=1)]

    def on_scan(self, stamp: float, ranges: NDArray[np.float64], angle_min: float, angle_increment: float,
                range_min: float, range_max: float, now: float) -> str | None:
        """A LaserScan in the robot frame at ``stamp``; the refusal reason, or None if taken."""
        if not math.isfinite(stamp) or stamp > now + self.sup.p.max_future:
            return self._refuse("scan", "future" if math.isfinite(stamp) else "non_finite")
        robot = self.history.at(stamp) or self.robot
        if robot is None:
            return self._refuse("scan", "no_odom_at_stamp")
        person = self.person(stamp)
        reason = self.perception.on_scan(stamp, robot, ranges, angle_min, angle_increment, range_min, range_max,
                                         None if person is None else (person.x, person.y))
        return None if reason is None else self._refuse("scan", reason)

    def current_obstacles(self, now: float, robot: Pose | None) -> NDArray[np.float64]:
        """The obstacles set plus the scan's unexpired ones."""
        if robot is None or self.perception.stamp is None:
            return self.obstacles
        scan = self.perception.obstacles(now, robot, self.robot_vel[0], self.cfg.robot_radius)
        return self.obstacles if len(scan) == 0 else np.vstack([self.obstacles, scan])

    # --- control step ----------------------------------------------------------------------
    def person(self, now: float) -> PersonState | None:
        return self.estimator.state(now) if self.estimator.initialised else None

    def tick(self, now: float) -> Command:
        """One control step at clock time ``now``."""
        dt = 1.0 / self.cfg.rate_hz if self.last_tick is None else max(now - self.last_tick, 0.0)
        if self.last_tick is not None and now < self.last_tick:  # clock went back (bag loop, sim restart)
            self.ctrl.reset()
        self.last_tick = now
        dec: Decision = self.sup.tick(now, self.t_person, self.t_odom)
        robot = None if self.robot is None else (self.history.at(now) or self.robot)
        person = self.person(now)
        out = None
        obstacles = self.current_obstacles(now, robot)
        if dec.run and robot is not None and person is not None:
            if dec.reset:
                self.ctrl.reset()
            out = self.ctrl.step(now, robot, self.robot_vel, person, obstacles)
            v, w = out.v, out.w
        else:
            v, w = self.sup.stop_command(dt)
        # every command, the stop ramp's too, passes the safety limiter (it only lowers |v|)
        if robot is None:
            v, w = self.safety.limiter(v, w, dt)
        else:
            v, w = self.safety(v, w, dt, robot, person, obstacles)
        self.sup.published(v, w)
        changed = dec.changed
        if out is not None:
            self.last_out = out
            changed = self.sup.set_avoiding(out.avoiding, now) or changed
        return Command(v, w, self.sup.state, changed, out, out is None)

    # --- run-time reconfiguration ---------------------------------------------------------------
    def reconfigure(self, cfg: ControllerConfig, supervisor: SupervisorParams, estimator: EstimatorParams,
                    safety: SafetyParams) -> None:
        """New parameters; the controller restarts from the measured velocity, the limits
        keep counting from the last published command."""
        self.cfg = cfg
        self.ctrl = AccompanyController(cfg)
        self.sup.p, self.sup.limits = supervisor, cfg.limits
        self.person_gate.max_future = self.odom_gate.max_future = supervisor.max_future
        self.estimator.p = estimator
        prev = self.safety.limiter.prev
        self.safety = SafetyLimiter(safety, cfg.limits, cfg.robot_radius)
        if prev is not None:
            self.safety.reset(*prev)
