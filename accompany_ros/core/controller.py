"""The accompanying controller: one following method, one avoidance term, the limiter.

    formation   beside (X_d, the paper) | tandem where there is no room   -> target
    method      admittance (eq 6-13) | pid | vsm         -> u_0 = (v, w)
    avoidance   bd (eq 14-16) | bd2 | apf | vsm | none   -> u = u_0 + sum u_ob
    limiter     velocity box, optional acceleration limit -> published command

The rules beyond the paper, their order and their switches are declared in
:mod:`accompany_ros.core.behaviour` (``accompany rules``); :meth:`AccompanyController.step`
runs them in its stages, the same help for every method, and reports the mode and the
rules that acted.

Time enters as numbers (``t`` in seconds); the controller never reads a clock, so the
same object runs in the in-process scenario runner, on bag replay and in the ROS node.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.accompany import alpha_desired, desired_pose, desired_velocity, predict, zeta
from accompany_ros.core.admittance import AdmittanceFilter
from accompany_ros.core.anticipation import Anticipation
from accompany_ros.core.avoidance.apf import apf_term
from accompany_ros.core.avoidance.bd import PREDICT_HORIZON, PREDICT_STEP, BDAvoider
from accompany_ros.core.avoidance.obstacles import clear_target, condense_points
from accompany_ros.core.avoidance.vsm import vsm_term
from accompany_ros.core.behaviour import BIT, FACTS, mode_of
from accompany_ros.core.following.pid import pid_follow
from accompany_ros.core.following.vsm import vsm_follow
from accompany_ros.core.formation import Formation
from accompany_ros.core.geometry import to_body, wrap
from accompany_ros.core.give_way_bystander import GiveWayBystander
from accompany_ros.core.give_way_companion import GiveWayCompanion
from accompany_ros.core.inner_loop import STAND_DECEL, InnerLoop
from accompany_ros.core.limits import Limiter, arc_speed, stopping_speed
from accompany_ros.core.metrics import COMFORT_BAND
from accompany_ros.core.motion import STANDING, WALKING
from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import ControllerConfig
from accompany_ros.core.planner import MPCFollower
from accompany_ros.core.types import PersonState, Pose

NO_OBSTACLES: NDArray[np.float64] = np.zeros((0, 3))

#: the robot counts as accompanying (may change sides from then on) within this of rho_d, m
ENGAGED_RHO = 0.2
#: ... and this of alpha_d, rad
ENGAGED_ALPHA = math.pi / 4.0
#: it changes sides once it is beside the person on the other side: within this of
#: that side's alpha_d, rad
SIDE_SWITCH_ALPHA = math.pi / 4.0
#: ... and within this distance of the person, m
SIDE_SWITCH_RANGE = 2.0
#: ... and after the person's walking direction turned this much since it was on its side, rad
SIDE_SWITCH_TURN = math.pi / 2.0
#: ... and not within this long after the avoidance term acted, s (Table 4's return time)
SIDE_SWITCH_QUIET = 5.0
#: ahead of a walking person, the robot takes the side of their path it is on once it is
#: this far across the path line from its own side, m (hysteresis about the line) ...
PATH_SWITCH_Y = 0.15
#: ... or, nearer the line, the side it is heading for once its heading points this much
#: across the path (|sin beta|)
PATH_SWITCH_HEADING = 0.5


#: the person steps back (walks backwards, facing their way) when their velocity points
#: within this of straight behind them, rad ...
BACK_CONE = math.pi / 4.0
#: ... at least at core/motion.py STANDING (slower is standing), with a heading that turns
#: at most this fast, rad/s (one that turns fast is a turn-about under way: a walk the
#: other way, not a step back)
BACK_TURN = 0.5
#: the robot steps back with them while it faces within this of their way, rad
BACK_FACING = 0.5


def stepping_back(robot: Pose, person: PersonState) -> bool:
    """The person walks backwards, facing their way, and the robot faces that way too:
    it steps back with them (see :meth:`AccompanyController._step_back`)."""
    speed = math.hypot(person.vx, person.vy)
    if speed < STANDING or abs(person.w) > BACK_TURN or abs(wrap(robot.th - person.th)) > BACK_FACING:
        return False
    return -(person.vx * math.cos(person.th) + person.vy * math.sin(person.th)) >= speed * math.cos(BACK_CONE)


def closing_cap(robot: Pose, ref_vel: tuple[float, float, float], e_x: float) -> float:
    """Fastest forward command that still lets the robot match the speed of the point it
    tracks (admittance's reference, PID's and VSM's X_d) by the time it reaches it: that
    point's speed along the robot's heading plus sqrt(2 STAND_DECEL e_x), ``e_x`` the
    point ahead of the robot (m). A following law closes a gap in proportion to it (the
    PD at K_pv times the speed difference), which asks for more braking than the base
    has (a_max) once the robot is catching up at speed: it overran a point it had caught
    up with (the person slowing to a stop, the approach from 2 m) and then fell behind
    it out of the comfort band. Near the point (for the PD, e_x below 2 STAND_DECEL /
    K_pv^2: 8 cm with the shipped K_pv) the law asks for less and the cap never acts."""
    v_ref = ref_vel[0] * math.cos(robot.th) + ref_vel[1] * math.sin(robot.th)
    return v_ref + stopping_speed(e_x, STAND_DECEL, 0.0)


def influence(cfg: ControllerConfig) -> float:
    """The avoidance's reach, edge to edge (m): BD's d_s, APF's d0, VSM's rest length; 0 without."""
    if cfg.avoidance in ("bd", "bd2"):
        return cfg.bd.d_s
    if cfg.avoidance == "apf":
        return cfg.apf.d0
    if cfg.avoidance == "vsm":
        return cfg.vsm_avoid.d_s
    return 0.0


@dataclasses.dataclass(frozen=True)
class ControlOutput:
    """One control step: the command and what produced it (for markers and logs)."""

    v: float
    w: float
    desired: Pose
    reference: Pose
    force: tuple[float, float]
    sigma_active: bool
    avoiding: bool
    forced: bool = False  # in a formation the place forced (tandem, or coming back from it)
    side: str = "left"  # the side the robot walks on now
    giving_way_bystander: bool = False  # core/give_way_bystander.py: may reverse (to the safety limiter's bound)
    mode: str = "beside"  # what the robot is doing (core/behaviour.py MODES)
    acted: int = 0  # the rules that acted at this step, core/behaviour.py BIT per rule

    @property
    def formation(self) -> str:
        """The formation state as the node publishes it (``~/formation``): ``giving_way``
        (to a bystander),
        ``forced`` (tandem or the way back beside) or ``beside``; anything but
        ``beside`` counts as forced (t_forced)."""
        return "giving_way" if self.giving_way_bystander else "forced" if self.forced else "beside"


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class AccompanyController:
    """Stateful controller; call :meth:`reset` to start over (e.g. after person lost)."""

    def __init__(self, cfg: ControllerConfig, accel_limit: bool | None = None) -> None:
        self.cfg = cfg
        self.inner = InnerLoop(cfg.inner, heading_compensation=cfg.avoidance != "bd2",
                               hold=cfg.rules.hold_standing, wait=cfg.rules.wait_for_reference)
        self.admittance = AdmittanceFilter(cfg.admittance, cfg.rho_d)
        self.limiter = Limiter(cfg.limits, accel_limit)
        self.bd = BDAvoider(cfg.bd)
        self.formation = Formation(cfg.formation, cfg.side, cfg.rho_d, cfg.robot_radius)
        self.give_way_bystander = GiveWayBystander(cfg.give_way_bystander, cfg.robot_radius, cfg.intimate_radius,
                                                   cfg.limits.w_max)
        self.give_way_companion = GiveWayCompanion(cfg.give_way_companion, cfg.limits, cfg.intimate_radius,
                                                   cfg.robot_radius)
        self.anticipation = Anticipation(cfg.limits, cfg.rho_d, cfg.robot_radius, influence(cfg))
        # APF and VSM with a committed side: the side per obstacle is BD's rule (self.bd keeps it)
        self._committed = (cfg.avoidance == "apf" and cfg.apf.committed_side) or \
            (cfg.avoidance == "vsm" and cfg.vsm_avoid.committed_side)
        self.t_prev: float | None = None
        self.engaged = False  # the robot has reached its side once
        self.placed = False  # ... and is there again since the avoidance last acted
        self._side_heading = 0.0  # the person's walking direction when the robot was last on its side
        self._t_avoided = -math.inf  # the last time the avoidance term acted, s
        self._requested = False  # a side change asked at run time and not yet begun (request_side)
        self.mpc: MPCFollower | None = MPCFollower(cfg) if cfg.method == "mpc" else None

    @property
    def side(self) -> str:
        """The side the robot walks on (explicit state: the formation rule may change it)."""
        return self.formation.side

    def reset(self) -> None:
        """Start over; the side is kept (the robot is still where it was), and it must
        be reached again before the side may change (see :meth:`_update_side`)."""
        self.t_prev = None
        self.engaged = self.placed = False
        self.admittance.initialised = False
        self.inner.reset()
        self.limiter.prev = None
        self.bd.reset()
        self.give_way_bystander.reset()
        self.give_way_companion.reset()
        self.anticipation.reset()
        # the robot is still where it was; a side asked for and not yet reached is taken now
        self.formation.reset(self.formation.pending or self.side)

    def step(
        self,
        t: float,
        robot: Pose,
        robot_vel: tuple[float, float],
        person: PersonState,
        obstacles: NDArray[np.float64] = NO_OBSTACLES,
        movers: NDArray[np.float64] | None = None,
    ) -> ControlOutput:
        """Compute the command at time ``t`` from the latest robot and person state.

        ``robot_vel`` is the measured (v, w) of the base; obstacles are rows (x, y, r);
        ``movers`` the tracked bystanders, rows (x, y, vx, vy, r), for the give-way rule
        (they are among the obstacles too, as discs).

        The stages of core/behaviour.py, in its order: side, target (formation, the
        avoidance's obstacles, target shaping), follow (the method and its rules), shape
        (closing_cap, arc_cap, anticipate), override (give_way_bystander >
        give_way_companion > step_back), then the
        avoidance term and the command limiter. Each rule that acts sets its bit in
        ``acted``.
        """
        cfg, rules = self.cfg, self.cfg.rules
        dt = 1.0 / cfg.rate_hz if self.t_prev is None else t - self.t_prev
        first = self.t_prev is None
        self.t_prev = t
        # the person stands: judged on their own speed, not the target's (the slot on the
        # inside of a turn walked at 1 m/s nearly stands still)
        standing = math.hypot(person.vx, person.vy) < STANDING
        rho = math.hypot(robot.x - person.x, robot.y - person.y)
        acted = 0

        # --- side ---------------------------------------------------------------------------
        changed = self._update_side(t, robot, person)
        if changed:
            acted |= BIT[changed]
        if self.formation.pending is not None or self._requested:
            acted |= BIT["side_change_behind"]
            self._requested = False
        side = self.side

        # --- target -------------------------------------------------------------------------
        target = self.formation.update(t, person, robot, obstacles, desired_pose(person, side, cfg.rho_d),
                                       desired_velocity(person, side, cfg.rho_d))
        if target.forced or target.tandem or target.side != side:
            acted |= BIT["formation"]
        xd, xd_vel = target.pose, target.velocity
        # the give-way decision reads the unshaped X_d; it is applied in the override stage
        bystander = self.give_way_bystander.step(t, robot, robot_vel, person, xd, movers, obstacles)
        every_obstacle = obstacles
        if rules.relevant_obstacles:
            obstacles = self.formation.relevant(obstacles, robot, person)
            if len(obstacles) != len(every_obstacle):
                acted |= BIT["relevant_obstacles"]
        pushing = obstacles
        if rules.condense_points:
            pushing = condense_points(robot, obstacles, cfg.robot_radius)
            if len(pushing) != len(obstacles):
                acted |= BIT["condense_points"]
        dv, dw = self._avoidance(robot, pushing, person)
        # in tandem the target is on the person's own trail, where they could walk: moved
        # out of a walker's disc it was pushed toward the walkers, not out of their way
        if len(obstacles) and cfg.avoidance != "none" and cfg.target_margin > 0.0 and not target.tandem:
            sides = self.bd.sides(obstacles) if cfg.avoidance in ("bd", "bd2") or self._committed else None
            xd = clear_target(xd, robot, obstacles, cfg.robot_radius, cfg.target_margin, sides)
            if xd != target.pose:
                acted |= BIT["target_shaping"]

        # --- follow -------------------------------------------------------------------------
        force = (0.0, 0.0)
        ref, sigma = xd, False
        if cfg.method == "admittance":
            if first or not self.admittance.initialised:
                v, w = robot_vel
                vel = (v * math.cos(robot.th), v * math.sin(robot.th), w)
                self.admittance.reset(robot, vel, xd, xd_vel)
            if rules.confine and dv == 0.0 and dw == 0.0 and xd == target.pose and not target.forced \
                    and not target.tandem:
                # the reference never leads farther out than the robot already is, nor
                # beyond the outer half of the band (see AdmittanceFilter.confine);
                # not while an obstacle shapes the motion or the target
                r_max = max(0.5 * (cfg.rho_d + COMFORT_BAND[1]), rho)
                if self.admittance.confine(xd, xd_vel, (person.x, person.y, person.vx, person.vy), r_max):
                    acted |= BIT["confine"]
            ref, ref_vel = self.admittance.step(dt, (person.x, person.y), xd, xd_vel)
            force = self.admittance.force
            out = self.inner.step(dt, robot, ref, ref_vel, standing, xd.th)
            v0, w0, sigma = out.v, out.w, out.sigma_active
            acted |= out.acted
        elif cfg.method == "pid":
            ref_vel = xd_vel
            out = pid_follow(self.inner, dt, robot, xd, xd_vel, standing)
            v0, w0, sigma = out.v, out.w, out.sigma_active
            acted |= out.acted
        elif cfg.method == "vsm":
            ref_vel = xd_vel
            v0, w0 = vsm_follow(cfg.vsm_follow, robot, xd, xd_vel)
        elif cfg.method == "mpc" and self.mpc is not None:  # core/planner.py: replans at mpc.replan, holds between
            ref_vel = xd_vel
            v0, w0 = self.mpc(t, robot, robot_vel, self.limiter.prev or robot_vel, person, side, first)
        else:
            raise ValueError(f"unknown method {cfg.method!r}")

        # --- shape: every method gets these ---------------------------------------------------
        if not standing:
            if rules.closing_cap:  # the base's braking limit (see closing_cap)
                cap = closing_cap(robot, ref_vel, to_body(ref.x - robot.x, ref.y - robot.y, robot.th)[0])
                if cap < v0:
                    v0 = cap
                    acted |= BIT["closing_cap"]
            # a turn beyond w_max keeps its arc (slower) in the band's outer half: at full
            # speed on the turn cut to w_max the robot swung wide, out of the band, after
            # a bend toward its side. Closer in, speed carries it out of the person's way
            # (slowed, a person turning into it came within 0.31 m); out of the band,
            # back into it (slowed, the paper-literal avoidance returned later)
            if rules.arc_cap and abs(w0) > cfg.limits.w_max and v0 > 0.0 and cfg.rho_d < rho < COMFORT_BAND[1]:
                v0 = arc_speed(v0, w0, cfg.limits.w_max)
                acted |= BIT["arc_cap"]
        # the person's plausible futures (core/anticipation.py): once the robot has reached its
        # place (the approach is the follower's, and so is the return after an avoidance), not
        # while an obstacle shapes the motion or the place is forced
        if rules.anticipate and self.placed and not first and dv == 0.0 and dw == 0.0 and not target.forced and not target.tandem:
            shaped = self.anticipation(t, robot, robot_vel, person, v0, w0, obstacles)
            if shaped is not None:
                v0, w0 = shaped
                acted |= BIT["anticipate"]
        if first:
            self.limiter.reset(*robot_vel)

        # --- override, in precedence order: giving way to a bystander, then to the person's own
        # walk into the robot (core/give_way_companion.py), then the step back ----------------------
        reverse = None
        companion = None if bystander is not None else self.give_way_companion(
            dt, robot, robot_vel, person, v0 + dv, w0 + dw, self.limiter.prev or robot_vel, xd, xd_vel, every_obstacle)
        if bystander is not None:  # a bystander is on a collision course: their way first
            v0, w0, dv, dw = bystander[0], bystander[1], 0.0, 0.0
            reverse = -cfg.give_way_bystander.reverse_speed
            acted |= BIT["give_way_bystander"]
        elif companion is not None:
            v0, w0, dv, dw = companion[0], companion[1], 0.0, 0.0
            acted |= BIT["give_way_companion"]
        elif rules.step_back and self._beside(*zeta(robot, person)[:2]) and stepping_back(robot, person):
            v0, w0 = self._step_back(robot, xd, xd_vel, person)
            reverse = -cfg.give_way_bystander.reverse_speed
            acted |= BIT["step_back"]
        self.formation.give_way_bystander(t, bystander is not None)
        v, w = self.limiter(v0 + dv, w0 + dw, dt, reverse)
        avoiding = dv != 0.0 or dw != 0.0 or bystander is not None
        if avoiding:
            self._t_avoided = t
            self.placed = False
        facts = (FACTS["forced"] if target.tandem or target.forced else 0) | \
            (FACTS["side_changed"] if changed else 0) | (FACTS["standing"] if standing else 0) | \
            (FACTS["engaged"] if self.engaged else 0)
        mode = mode_of(acted, facts)
        return ControlOutput(v, w, xd, ref, force, sigma, avoiding, target.forced or bystander is not None,
                             self.side, bystander is not None, mode, acted)

    def request_side(self, side: str) -> bool:
        """A new side at run time: round the person's back (rule side_change_behind, with
        the formation rule on); False where the controller must start over on the new
        side instead."""
        if not (self.cfg.rules.side_change_behind and self.cfg.formation.enabled):
            return False
        self.cfg = dataclasses.replace(self.cfg, side=side)
        self.formation.request_side(side)
        self._requested = True
        return True

    def _beside(self, rho: float, alpha: float) -> bool:
        """Within ENGAGED_RHO of rho_d and ENGAGED_ALPHA of the side's alpha_d."""
        return abs(rho - self.cfg.rho_d) <= ENGAGED_RHO and abs(wrap(alpha - alpha_desired(self.side))) <= ENGAGED_ALPHA

    def _step_back(self, robot: Pose, xd: Pose, xd_vel: tuple[float, float, float],
                   person: PersonState) -> tuple[float, float]:
        """Step back beside a person who steps back: a companion beside someone who steps
        back steps back too. The robot, which otherwise never reverses beside a person
        (``limits.v_min`` 0), backs along its heading at the desired pose's speed plus
        K_pv times the error along it, down to ``give_way_bystander.reverse_speed``, and holds the
        person's heading; the same for every method, and the safety limiter caps it for
        what is behind. Only from beside them (``_beside``): reversing from ahead or
        behind is no step beside anyone, and brought VSM's robot close to a person walking
        to and fro. Without it the robot held its place (or, seeing a walk the other way,
        changed sides twice) and was out of the band for most of a 1 m step back.
        ``stepping_back`` says when: a velocity within BACK_CONE of straight behind the
        person's heading, so only a source that gives the body's orientation (or the true
        state) shows one; a position-only heading turns to the way they walk."""
        p = self.cfg.inner
        e_x = to_body(xd.x - robot.x, xd.y - robot.y, robot.th)[0]
        v = xd_vel[0] * math.cos(robot.th) + xd_vel[1] * math.sin(robot.th) + p.kpv * e_x
        return v, p.kpth * wrap(person.th - robot.th)

    def _update_side(self, t: float, robot: Pose, person: PersonState) -> str:
        """The turn-about and crossing side rules (the blocked-side rule and tandem are
        in :mod:`accompany_ros.core.formation`, which owns the side).

        Crossing rule: the robot never crosses in front of a walking person (faster
        than WALKING) to get back to its side. Ahead of them (alpha within pi/2 of
        their walking direction) and more than PATH_SWITCH_Y across their path line on
        the other side, or nearer the line but heading for the other side
        (|sin beta| > PATH_SWITCH_HEADING), it takes the other side: a person who turns
        toward the robot's side, or walks on from a stand toward it, has put the robot
        in their way, and the way out that does not cut across them is the side it is
        on or driving to. The +-PATH_SWITCH_Y band about the line and the heading
        condition are the hysteresis; behind the person the robot goes round their back
        to its own side instead (no crossing in front). Both rules need the robot to
        have been accompanying, no forced formation, SIDE_SWITCH_RANGE and
        SIDE_SWITCH_QUIET (below).

        Turn-about rule: a robot that has been accompanying (within ENGAGED_RHO and ENGAGED_ALPHA of its
        desired pose) and then, after the person's walking direction has turned by more
        than SIDE_SWITCH_TURN since, finds itself beside them on the other side (within
        SIDE_SWITCH_ALPHA of that side's alpha_d and SIDE_SWITCH_RANGE), takes that side:
        the person turned about or walked back past it, and going round to the old side
        means crossing in front of them or through their intimate zone; with a robot
        that may not reverse it also means a loop. The half-plane between the two
        sides' pi/4 sectors is the hysteresis (heading noise never flips the side); the
        sector and turn conditions keep an avoidance manoeuvre that leaves the robot
        behind the person (on a curve of the walk) from changing the formation (Table 4
        counts a robot that does not come back to its side as failed; a mere "across
        the walking line" rule failed VSM- and APF-avoidance trials that way), and so
        does SIDE_SWITCH_QUIET: an obstacle pass is not a reason to change formation.
        and the rule never acts before the robot has reached its side, so a start on
        the wrong side (the paper's Fig. 5 starts) still goes to the configured side.
        The admittance reference restarts at the robot's pose and velocity (no jump in
        the command); keeping it continuous kept it where the turn had swung it, on the
        old side, and the robot drove through the person to get there.
        """
        rho, alpha, beta = zeta(robot, person)
        if self._beside(rho, alpha):
            self.engaged, self.placed, self._side_heading = True, True, person.th
            return ""
        if not self.engaged or self.formation.forced:  # a forced formation is the formation rule's
            return ""
        if t - self._t_avoided < SIDE_SWITCH_QUIET or rho > SIDE_SWITCH_RANGE:
            return ""
        rules = self.cfg.rules
        other = "right" if self.side == "left" else "left"
        if rules.side_turn_about and abs(wrap(alpha - alpha_desired(other))) <= SIDE_SWITCH_ALPHA and \
                abs(wrap(person.th - self._side_heading)) >= SIDE_SWITCH_TURN:
            rule = "side_turn_about"
        elif rules.side_crossing and self._in_path_other_side(rho, alpha, beta, person, other):
            rule = "side_crossing"
        else:
            return ""
        self.formation.side = other
        self._side_heading = person.th
        # the admittance reference restarts at the robot, as at the start: before the
        # change it swung round with the person's turn toward the old side's pose
        self.admittance.initialised = False
        self.bd.reset()
        return rule

    @staticmethod
    def _in_path_other_side(rho: float, alpha: float, beta: float, person: PersonState, other: str) -> bool:
        """Ahead of a walking person and across their path toward ``other``: going back
        to its side would cross in front of them (see :meth:`_update_side`)."""
        if math.hypot(person.vx, person.vy) <= WALKING or math.cos(alpha) <= 0.0:
            return False
        toward = math.copysign(1.0, alpha_desired(other))
        across = rho * math.sin(alpha) * toward  # > 0: on the other side of the path line
        if across > PATH_SWITCH_Y:
            return True
        return across > -PATH_SWITCH_Y and math.sin(beta) * toward > PATH_SWITCH_HEADING

    def _avoidance(self, robot: Pose, obstacles: NDArray[np.float64], person: PersonState) -> tuple[float, float]:
        cfg = self.cfg
        if len(obstacles) == 0 or cfg.avoidance == "none":
            return 0.0, 0.0
        pair = functools.partial(predict, person, self.side, cfg.rho_d, PREDICT_HORIZON, PREDICT_STEP)
        if cfg.avoidance in ("bd", "bd2"):
            return self.bd(robot, obstacles, cfg.robot_radius, pair)
        if cfg.avoidance == "apf":
            sides = self.bd.commit(robot, obstacles, cfg.robot_radius, pair, cfg.apf.d0) if self._committed else None
            return apf_term(robot, obstacles, cfg.robot_radius, cfg.apf, sides)
        if cfg.avoidance == "vsm":
            sides = self.bd.commit(robot, obstacles, cfg.robot_radius, pair, cfg.vsm_avoid.d_s) if self._committed else None
            return vsm_term(robot, obstacles, cfg.robot_radius, cfg.vsm_avoid, sides)
        raise ValueError(f"unknown avoidance {cfg.avoidance!r}")
