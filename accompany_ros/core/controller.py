"""The accompanying controller: one following method, one avoidance term, the limiter.

    formation   beside (X_d, the paper) | tandem where there is no room   -> target
    method      admittance (eq 6-13) | pid | vsm         -> u_0 = (v, w)
    avoidance   bd (eq 14-16) | bd2 | apf | vsm | none   -> u = u_0 + sum u_ob
    limiter     velocity box, optional acceleration limit -> published command

Time enters as numbers (``t`` in seconds); the controller never reads a clock, so the
same object runs in the in-process scenario runner, on bag replay and in the ROS node.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.accompany import PersonState, Pose, desired_pose, desired_velocity, predict
from accompany_ros.core.admittance import AdmittanceFilter
from accompany_ros.core.avoidance import clear_target, condense_points
from accompany_ros.core.avoidance.apf import apf_term
from accompany_ros.core.avoidance.bd import PREDICT_HORIZON, PREDICT_STEP, BDAvoider
from accompany_ros.core.avoidance.vsm import vsm_term
from accompany_ros.core.following.pid import pid_follow
from accompany_ros.core.following.vsm import vsm_follow
from accompany_ros.core.formation import Formation
from accompany_ros.core.inner_loop import InnerLoop
from accompany_ros.core.limits import Limiter
from accompany_ros.core.params import ControllerConfig

NO_OBSTACLES: NDArray[np.float64] = np.zeros((0, 3))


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


class AccompanyController:
    """Stateful controller; call :meth:`reset` to start over (e.g. after person lost)."""

    def __init__(self, cfg: ControllerConfig, accel_limit: bool | None = None) -> None:
        self.cfg = cfg
        self.inner = InnerLoop(cfg.inner, heading_compensation=cfg.avoidance != "bd2")
        self.admittance = AdmittanceFilter(cfg.admittance, cfg.rho_d)
        self.limiter = Limiter(cfg.limits, accel_limit)
        self.bd = BDAvoider(cfg.bd)
        self.formation = Formation(cfg.formation, cfg.side, cfg.rho_d, cfg.robot_radius)
        self.t_prev: float | None = None

    @property
    def side(self) -> str:
        """The side the robot walks on (explicit state: the formation rule may change it)."""
        return self.formation.side

    def reset(self) -> None:
        self.t_prev = None
        self.admittance.initialised = False
        self.inner.reset()
        self.limiter.prev = None
        self.bd.reset()
        self.formation.reset(self.cfg.side)

    def step(
        self,
        t: float,
        robot: Pose,
        robot_vel: tuple[float, float],
        person: PersonState,
        obstacles: NDArray[np.float64] = NO_OBSTACLES,
    ) -> ControlOutput:
        """Compute the command at time ``t`` from the latest robot and person state.

        ``robot_vel`` is the measured (v, w) of the base; obstacles are rows (x, y, r).
        """
        cfg = self.cfg
        dt = 1.0 / cfg.rate_hz if self.t_prev is None else t - self.t_prev
        first = self.t_prev is None
        self.t_prev = t
        side = self.side
        target = self.formation.update(t, person, robot, obstacles, desired_pose(person, side, cfg.rho_d),
                                       desired_velocity(person, side, cfg.rho_d))
        xd, xd_vel = target.pose, target.velocity
        obstacles = self.formation.relevant(obstacles, robot, person)
        dv, dw = self._avoidance(robot, condense_points(robot, obstacles, cfg.robot_radius), person)
        # in tandem the target is on the person's own trail, where they could walk: moved
        # out of a walker's disc it was pushed toward the walkers, not out of their way
        if len(obstacles) and cfg.avoidance != "none" and cfg.target_margin > 0.0 and not target.tandem:
            sides = self.bd.sides(obstacles) if cfg.avoidance in ("bd", "bd2") else None
            xd = clear_target(xd, robot, obstacles, cfg.robot_radius, cfg.target_margin, sides)
        force = (0.0, 0.0)
        ref, sigma = xd, False
        if cfg.method == "admittance":
            if first or not self.admittance.initialised:
                v, w = robot_vel
                vel = (v * math.cos(robot.th), v * math.sin(robot.th), w)
                self.admittance.reset(robot, vel, xd, xd_vel)
            ref, ref_vel = self.admittance.step(dt, (person.x, person.y), xd, xd_vel)
            force = self.admittance.force
            out = self.inner.step(dt, robot, ref, ref_vel)
            v0, w0, sigma = out.v, out.w, out.sigma_active
        elif cfg.method == "pid":
            out = pid_follow(self.inner, dt, robot, xd, xd_vel)
            v0, w0, sigma = out.v, out.w, out.sigma_active
        elif cfg.method == "vsm":
            v0, w0 = vsm_follow(cfg.vsm_follow, robot, xd, xd_vel)
        else:
            raise ValueError(f"unknown method {cfg.method!r}")
        if first:
            self.limiter.reset(*robot_vel)
        v, w = self.limiter(v0 + dv, w0 + dw, dt)
        return ControlOutput(v, w, xd, ref, force, sigma, dv != 0.0 or dw != 0.0, target.forced, self.side)

    def _avoidance(self, robot: Pose, obstacles: NDArray[np.float64], person: PersonState) -> tuple[float, float]:
        cfg = self.cfg
        if len(obstacles) == 0 or cfg.avoidance == "none":
            return 0.0, 0.0
        if cfg.avoidance in ("bd", "bd2"):
            return self.bd(robot, obstacles, cfg.robot_radius,
                           lambda: predict(person, self.side, cfg.rho_d, PREDICT_HORIZON, PREDICT_STEP))
        if cfg.avoidance == "apf":
            return apf_term(robot, obstacles, cfg.robot_radius, cfg.apf)
        if cfg.avoidance == "vsm":
            return vsm_term(robot, obstacles, cfg.robot_radius, cfg.vsm_avoid)
        raise ValueError(f"unknown avoidance {cfg.avoidance!r}")
