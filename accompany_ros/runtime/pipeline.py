"""The one sensing-to-command chain: what the controller node runs, and every bench too.

Inputs arrive as plain numbers with their stamps (s) and the clock reading ``now``:
odometry (:meth:`Pipeline.on_odom`, gated and kept in an :class:`OdomHistory` so that a
robot-frame measurement is placed with the robot pose at its own stamp), the person
(:meth:`Pipeline.on_person`: moved into odom with the fixed
:class:`~accompany_ros.core.frames.Frames`, gated, tracked by the :class:`PersonEstimator`),
a motion-capture robot pose (:meth:`Pipeline.on_robot_pose`), obstacles
(:meth:`Pipeline.set_obstacles`) and scans (:meth:`Pipeline.on_scan`, through
:class:`~accompany_ros.runtime.perception.ScanPerception`).

:meth:`Pipeline.tick` is one control step: the :class:`Supervisor` decides from the input
ages, the controller computes a command while the inputs are fresh, else the stop ramp
brakes the last one; either passes the :class:`SafetyLimiter`. No ROS here: the node
converts messages and the clock, the in-process runner calls the same methods with sim
time. Disabled or idle, one zero is published and then nothing (teleop can drive).
Nothing poisons the chain for good: absurd coordinates are refused, a non-finite step
restarts the controller, obstacles are capped at ``max_obstacles``.
docs/modules.md (pipeline) has each input's gates and the output etiquette.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.behaviour import BIT
from accompany_ros.core.controller import NO_OBSTACLES, AccompanyController, ControlOutput
from accompany_ros.core.frames import FrameParams, Frames
from accompany_ros.core.geometry import to_world
from accompany_ros.core.params import ControllerConfig
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.runtime.estimator import EstimatorParams, PersonEstimator
from accompany_ros.runtime.perception import PerceptionParams, ScanPerception
from accompany_ros.runtime.safety import SafetyLimiter, SafetyParams
from accompany_ros.runtime.supervisor import (
    Decision,
    OdomHistory,
    StampGate,
    State,
    Supervisor,
    SupervisorParams,
)

#: the robot moves this far before the kept nearest obstacles are chosen again (m)
RESELECT_DISTANCE = 0.5


@dataclasses.dataclass(frozen=True)
class Command:
    """One control step's result."""

    v: float  # m/s, after the safety limiter
    w: float  # rad/s
    state: State
    state_changed: bool  # log it once
    output: ControlOutput | None  # what the control law produced (None on the stop ramp)
    stopping: bool  # the stop ramp, not the control law, made the command
    publish: bool = True  # False: disabled or idle after the final zero, send nothing
    acted: int = 0  # the rules that acted at this step, the controller's and the pipeline's (core/behaviour.py BIT)


class Pipeline:
    """Gates, placement, person tracking, supervision, control law and safety, in that order."""

    def __init__(self, cfg: ControllerConfig, supervisor: SupervisorParams | None = None,
                 estimator: EstimatorParams | None = None, safety: SafetyParams | None = None,
                 frames: FrameParams | None = None, external_pose: bool = False, publish_idle: bool = True,
                 perception: PerceptionParams | None = None) -> None:
        self.cfg = cfg
        self.perception = ScanPerception(perception)
        self.centre_tracks = ScanPerception(perception)  # tracks of the detector's discs
        self.frames = Frames(frames)
        self.external_pose = external_pose
        self.publish_idle = publish_idle
        self.enabled = True
        self._zero_sent = False  # the final zero of an idle or disabled spell went out
        self._resume = False  # start the soft ramp when the control law next runs
        sup_p = supervisor or SupervisorParams()
        self.sup = Supervisor(sup_p, cfg.limits)
        self.estimator = PersonEstimator(estimator or EstimatorParams(), rules=cfg.rules)
        self.safety = SafetyLimiter(safety or SafetyParams(), cfg.limits, cfg.robot_radius)
        self.ctrl = AccompanyController(cfg)
        self.person_gate = StampGate(sup_p.max_future, sup_p.reseed_after, 1.0 / sup_p.person_max_rate)
        self.odom_gate = StampGate(sup_p.max_future, sup_p.reseed_after)
        self.pose_gate = StampGate(sup_p.max_future, sup_p.reseed_after)  # the external robot pose
        self.history = OdomHistory()
        self.robot: Pose | None = None
        self.robot_vel = (0.0, 0.0)
        self.t_odom: float | None = None
        self.t_person: float | None = None
        self.obstacles: NDArray[np.float64] = NO_OBSTACLES  # the kept ones (at most max_obstacles)
        self._all_obstacles: NDArray[np.float64] = NO_OBSTACLES
        self._selected_at: tuple[float, float] | None = None  # robot position of the last choice
        self.rejects: collections.Counter[str] = collections.Counter()  # "<input>_<reason>"
        self.reseeds: collections.Counter[str] = collections.Counter()  # "<input>_<why>"
        self.last_tick: float | None = None
        self.last_out: ControlOutput | None = None
        self._restart_ctrl = False  # the person track restarted elsewhere
        self._odom_jumps: list[tuple[float, float]] = []  # consecutive refused jumps, (x, y)
        self._acted = 0  # the pipeline's rules that acted since the last tick (core/behaviour.py BIT)

    # --- inputs ------------------------------------------------------------------------
    def _refuse(self, what: str, reason: str) -> str:
        self.rejects[f"{what}_{reason}"] += 1
        return reason

    def _absurd(self, *xy: float) -> bool:
        return any(abs(c) > self.sup.p.max_coord for c in xy)

    def on_odom(self, stamp: float, pose: Pose, v: float, w: float, now: float) -> str | None:
        """The robot pose and velocity at ``stamp``; the refusal reason, or None if taken.
        With ``external_pose`` only the velocity is used."""
        p = self.sup.p
        values = (pose.x, pose.y, pose.th, v, w)
        if all(math.isfinite(c) for c in values) and \
                (self._absurd(pose.x, pose.y) or max(abs(v), abs(w)) > p.max_odom_rate):
            return self._refuse("odom", "absurd")
        reason = self.odom_gate.check(stamp, now, values)
        if reason is None and not self.external_pose:
            reason = self._jump_check(stamp, pose, self.odom_gate)
        if reason is not None:
            return self._refuse("odom", reason)
        self.robot_vel = (v, w)
        if not self.external_pose:
            self._take_pose(stamp, pose)
        return None

    def on_robot_pose(self, stamp: float, pose: Pose, now: float, in_world_frame: bool = True) -> str | None:
        """The robot pose from motion capture (``external_pose``), in the VICON world frame
        (moved into odom) or already in odom. The odometry watchdog then watches this
        stream; the velocity stays odometry's."""
        if math.isfinite(pose.x) and math.isfinite(pose.y) and self._absurd(pose.x, pose.y):
            return self._refuse("robot_pose", "absurd")
        reason = self.pose_gate.check(stamp, now, (pose.x, pose.y, pose.th))
        odom_pose = self.frames.world_pose_to_odom(pose) if in_world_frame else pose
        if reason is None:
            reason = self._jump_check(stamp, odom_pose, self.pose_gate)
        if reason is not None:
            return self._refuse("robot_pose", reason)
        self._take_pose(stamp, odom_pose)
        return None

    def _jump_check(self, stamp: float, pose: Pose, gate: StampGate) -> str | None:
        """None if the pose may be taken; "jump" if it is further from the last one than
        ``odom_jump`` (see :meth:`_odom_jump` for when a jump is taken after all)."""
        if gate.reseeded:
            self._reseed_odom("clock_back")
            return None
        if self.robot is not None and math.hypot(pose.x - self.robot.x, pose.y - self.robot.y) > self.sup.p.odom_jump:
            return self._odom_jump(stamp, pose)
        self._odom_jumps.clear()
        return None

    def _take_pose(self, stamp: float, pose: Pose) -> None:
        self.robot = pose
        self.t_odom = stamp
        self.history.add(stamp, pose, *self.robot_vel)

    def _odom_jump(self, stamp: float, pose: Pose) -> str | None:
        """A jump is refused, unless the pose stream was silent longer than ``odom_timeout``
        (the base rolled on meanwhile) or ``reseed_after`` jumps in a row agree with each
        other (the odometry was reset): then the stream is taken from here."""
        p = self.sup.p
        if self.t_odom is not None and stamp - self.t_odom > p.odom_timeout:
            self._reseed_odom("gap")
            return None
        if self._odom_jumps and math.hypot(pose.x - self._odom_jumps[-1][0],
                                           pose.y - self._odom_jumps[-1][1]) > p.odom_jump:
            self._odom_jumps.clear()  # not one stream: start counting again
        self._odom_jumps.append((pose.x, pose.y))
        if len(self._odom_jumps) >= p.reseed_after:
            self._reseed_odom("consistent")
            return None
        # the gate took the stamp; a refused jump must not block the next sample's stamp
        return "jump"

    def _reseed_odom(self, why: str) -> None:
        self.reseeds[f"odom_{why}"] += 1
        self.history.clear()
        self._odom_jumps.clear()
        self._restart_ctrl = True

    def robot_at(self, stamp: float) -> Pose | None:
        """The robot pose at ``stamp`` from the odometry history (None outside it)."""
        return self.history.at(stamp)

    def on_person(self, stamp: float, x: float, y: float, in_robot_frame: bool, now: float,
                  in_world_frame: bool = False) -> str | None:
        """A person position at ``stamp``: in the receiver frame on the robot
        (``in_robot_frame``), in the VICON world (``in_world_frame``) or in odom; the
        refusal reason, or None."""
        if math.isfinite(x) and math.isfinite(y) and self._absurd(x, y):
            return self._refuse("person", "absurd")
        reason = self.person_gate.check(stamp, now, (x, y))
        if self.person_gate.reseeded:
            self.reseeds["person_clock_back"] += 1
            self.estimator.reset()
        if reason is not None:
            return self._refuse("person", reason)
        if in_robot_frame:
            robot = self.history.at(stamp)
            if robot is None:
                return self._refuse("person", "no_odom_at_stamp")
            dx, dy = to_world(*self.frames.receiver_to_base(x, y), robot.th)
            x, y = robot.x + dx, robot.y + dy
        elif in_world_frame:
            x, y = self.frames.world_to_odom(x, y)
        if not self.estimator.initialised:
            # until the person walks, assume they face the way the robot does: a track
            # started before the first odometry faced 0 rad and, with the robot facing
            # the other way, put the desired pose on the person's other side
            if self.robot is None:
                return self._refuse("person", "no_odom_at_stamp")
            self.estimator.reset(initial_heading=self.robot.th)
        restarts = self.estimator.restarts
        if not self.estimator.update(stamp, x, y):
            return self._refuse("person", "jump")
        if self.estimator.restarts != restarts:
            # the track restarted elsewhere: a controller still integrating toward the
            # old place would need seconds to let go of it (rule track_restart)
            self.reseeds["person_track"] += 1
            if self.cfg.rules.track_restart:
                self._restart_ctrl = True
                self._acted |= BIT["track_restart"]
        self.t_person = stamp
        return None

    def set_obstacles(self, obstacles: NDArray[np.float64], stamp: float | None = None) -> None:
        """Obstacles in odom, rows (x, y, radius); rows with a non-finite or absurd value
        (beyond ``max_coord``, negative radius) are dropped and counted, and at most
        ``max_obstacles`` are kept, nearest edge first. With the detection's ``stamp``
        the discs are also tracked (:meth:`ScanPerception.track`), so people walking by
        get a velocity for the give-way rule."""
        arr = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        m = self.sup.p.max_coord
        with np.errstate(invalid="ignore"):  # comparisons with NaN are False: non-finite rows go too
            ok = (np.abs(arr[:, 0]) <= m) & (np.abs(arr[:, 1]) <= m) & (arr[:, 2] >= 0.0) & (arr[:, 2] <= m)
        kept = int(np.count_nonzero(ok))
        if kept != len(arr):
            self.rejects["obstacles_absurd"] += len(arr) - kept
            arr = arr[ok]
        self._all_obstacles = arr
        self._select_obstacles()
        if stamp is not None and math.isfinite(stamp):
            self.centre_tracks.track(stamp, self.obstacles, self.robot)

    def _select_obstacles(self) -> None:
        arr, cap = self._all_obstacles, self.sup.p.max_obstacles
        if len(arr) <= cap or self.robot is None:
            self.obstacles = arr[:cap]
            self._selected_at = None
            return
        rx, ry = self.robot.x, self.robot.y
        edge = np.hypot(arr[:, 0] - rx, arr[:, 1] - ry) - arr[:, 2]
        keep = np.sort(np.argpartition(edge, cap - 1)[:cap])
        self.obstacles = arr[keep]
        self._selected_at = (rx, ry)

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

    def current_obstacles(self, now: float, robot: Pose | None, predicted: bool = True) -> NDArray[np.float64]:
        """The obstacles set plus the scan's unexpired ones; ``predicted``: with the scan's
        movers at their predicted closest approach too (what avoidance steers round; the
        safety limiter brakes for what is there)."""
        if robot is None or self.perception.stamp is None:
            return self.obstacles
        scan = self.perception.obstacles(now, robot, self.robot_vel[0], self.cfg.robot_radius, predicted)
        return self.obstacles if len(scan) == 0 else np.vstack([self.obstacles, scan])

    def movers(self, now: float) -> NDArray[np.float64]:
        """The tracked movers, rows (x, y, vx, vy, r): the scan's and the detector's."""
        return np.vstack([self.perception.movers(now), self.centre_tracks.movers(now)])

    # --- control step ----------------------------------------------------------------------
    def person(self, now: float) -> PersonState | None:
        return self.estimator.state(now) if self.estimator.initialised else None

    @property
    def silent(self) -> bool:
        """Disabled, or idle after the final zero: someone else may be driving."""
        return not self.enabled or (self._zero_sent and not self.publish_idle)

    def set_enabled(self, enabled: bool) -> None:
        """Disable (publish a final zero, then nothing) or re-enable (soft start from rest)."""
        if enabled and not self.enabled:
            self.ctrl.reset()
            self.safety.reset(0.0, 0.0)
            self.sup.published(0.0, 0.0)
            self._resume = True
        if not enabled and self.last_tick is None:
            self._zero_sent = True  # disabled from the start: nothing to hand over
        self.enabled = enabled

    def tick(self, now: float) -> Command:
        """One control step at clock time ``now``."""
        dt = 1.0 / self.cfg.rate_hz if self.last_tick is None else max(now - self.last_tick, 0.0)
        if self.last_tick is not None and now < self.last_tick:  # clock went back (bag loop, sim restart)
            # every stamp kept is now in the future: start the inputs over
            self.ctrl.reset()
            self.person_gate.reset()
            self.odom_gate.reset()
            self.history.clear()
            self.estimator.reset()
            self.robot = self.t_odom = self.t_person = None
            self.perception.reset()
            self.centre_tracks.reset()
            self.reseeds["clock_back"] += 1
        self.last_tick = now
        self._reselect_if_moved()
        dec: Decision = self.sup.tick(now, self.t_person, self.t_odom)
        robot = None if self.robot is None else (self.history.at(now) or self.robot)
        person = self.person(now)
        out = None
        obstacles = self.current_obstacles(now, robot)
        changed = dec.changed
        if not self.enabled:
            # the operator drives: no command of ours, one zero to hand over
            publish = not self._zero_sent
            self._zero_sent = True
            return Command(0.0, 0.0, dec.state, changed, None, True, publish)
        if dec.run:
            if dec.reset or self._restart_ctrl:
                self.ctrl.reset()
                self._restart_ctrl = False
            if self.cfg.rules.restart_until_velocity and person is not None and not self.estimator.velocity_known:
                # a new track's velocity is the zero it starts from for its first few
                # samples: an admittance reference started against it takes the person's
                # speed the moment the estimate converges, with the robot at rest, and
                # the robot overshoots to catch it. Start over each step until the
                # velocity is measured, so the reference starts at the robot against it.
                self._restart_ctrl = True
                self._acted |= BIT["restart_until_velocity"]
            if robot is not None and person is not None:
                if dec.reset or self._resume:
                    self.safety.start_ramp()
                    self._resume = False
                out = self.ctrl.step(now, robot, self.robot_vel, person, obstacles, self.movers(now))
            if out is not None and not (math.isfinite(out.v) and math.isfinite(out.w)):
                self.rejects["controller_non_finite"] += 1
                out = None
            if out is None:
                changed = self.sup.recovering() or changed
        if out is not None:
            v, w = out.v, out.w
        else:
            p = self.safety.p
            v, w = self.sup.stop_command(dt, (p.emergency_decel, p.emergency_dw))
        # every command, the stop ramp's too, passes the safety limiter (it only lowers |v|)
        if robot is None:
            v, w = self.safety.limit(v, w, dt, braking=out is None)
        else:
            present = self.current_obstacles(now, robot, predicted=False)
            v, w = self.safety(v, w, dt, robot, person, present, braking=out is None)
            if self.safety.status.way_out:
                self._acted |= BIT["way_out"]
        self.sup.published(v, w)
        if out is not None:
            self.last_out = out
            changed = self.sup.recovered() or changed
            changed = self.sup.set_avoiding(out.avoiding, now) or changed
        idle = out is None and v == 0.0 and w == 0.0
        publish = self.publish_idle or not (idle and self._zero_sent)
        self._zero_sent = idle
        acted, self._acted = self._acted | (0 if out is None else out.acted), 0
        return Command(v, w, self.sup.state, changed, out, out is None, publish, acted)

    def _reselect_if_moved(self) -> None:
        if self._selected_at is None or self.robot is None:
            return
        if math.hypot(self.robot.x - self._selected_at[0], self.robot.y - self._selected_at[1]) > RESELECT_DISTANCE:
            self._select_obstacles()

    def zero_published(self) -> None:
        """The node sent a zero command outside the loop (its clock stopped): the stop
        ramp and the limits continue from rest, the controller restarts."""
        self.sup.published(0.0, 0.0)
        self.safety.reset(0.0, 0.0)
        self._restart_ctrl = True

    # --- run-time reconfiguration ---------------------------------------------------------------
    def reconfigure(self, cfg: ControllerConfig, supervisor: SupervisorParams, estimator: EstimatorParams) -> None:
        """New parameters; the controller restarts from the measured velocity. The safety
        limiter is not rebuilt: it keeps the radii, limits and clearances it was given at
        start, whatever a run-time change says (the node also refuses changes to them), so
        no choice of method, avoidance or formation can take the robot into a post or the
        person."""
        only_side = cfg.side != self.cfg.side and dataclasses.replace(self.cfg, side=cfg.side) == cfg
        self.cfg = cfg
        if not (only_side and self.ctrl.request_side(cfg.side)):
            self.ctrl = AccompanyController(cfg)
        self.sup.p = supervisor
        self.person_gate.max_future = self.odom_gate.max_future = supervisor.max_future
        self.person_gate.reseed_after = self.odom_gate.reseed_after = supervisor.reseed_after
        self.person_gate.min_interval = 1.0 / supervisor.person_max_rate
        self.estimator.p = estimator
