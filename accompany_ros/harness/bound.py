"""The physical bound: the sampling MPC of :mod:`accompany_ros.core.planner` given the
person's true future, in closed loop through the robot's own limiter and base.

The same start pose, control rate, run length and log as :class:`~accompany_ros.harness.runner.InProcessRun`
(so :meth:`Trajectory.metrics() <accompany_ros.core.trajectory.Trajectory.metrics>` counts
T_uc by the same rule); what differs is only where the command comes from: no following
law, no formation, avoidance or make-way rules, just the plan, through
:class:`~accompany_ros.core.limits.Limiter` (velocity box and slew) and
:class:`~accompany_ros.sim.base.DiffDriveBase` (wheel saturation, lag). The planner sees the
person model sampled along its horizon, including past the walk's end, where the model
stands. Scenarios without posts, walls or bystanders only (the real walks).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.limits import Limiter
from accompany_ros.core.params import BaseParams, ControllerConfig, MPCParams
from accompany_ros.core.planner import Planner, RobotState
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.sim.base import DiffDriveBase
from accompany_ros.sim.scenario import Scenario


def run_bound(sc: Scenario, cfg: ControllerConfig, params: MPCParams | None = None,
              base: BaseParams | None = None) -> Trajectory:
    """The clairvoyant planner's run of ``sc`` (see the module docstring); ``params``
    default to ``cfg.mpc``."""
    if len(sc.obstacles) or len(sc.walls) or sc.pedestrians:
        raise ValueError("the bound plans for the person alone: no posts, walls or bystanders")
    cfg = dataclasses.replace(cfg, side=sc.side)
    params = params or cfg.mpc
    base = base or BaseParams()
    model = sc.person_model()
    dt = 1.0 / cfg.rate_hz
    duration = min(sc.duration, model.duration + 5.0)
    n = int(round(duration / dt)) + 1
    # the person at every control step and on to a horizon past the end: a replan reads its future here
    extra = int(np.ceil(params.horizon / dt)) + 1
    person: NDArray[np.float64] = np.array([(s.x, s.y, s.th) for s in (model.state(i * dt) for i in range(n + extra))])

    def future(times: NDArray[np.float64]) -> NDArray[np.float64]:
        return person[np.minimum(np.rint(times / dt).astype(int), len(person) - 1)]

    robot = DiffDriveBase(base, sc.robot_pose(model.state(0.0)))
    limiter = Limiter(cfg.limits)
    limiter.reset(0.0, 0.0)  # at rest, as the controller's first step resets it to the base's velocity
    planner = Planner(params, cfg.limits, base, cfg.rho_d, cfg.intimate_radius, sc.side)
    log = np.zeros((n, 9))
    for i in range(n):
        t = i * dt
        pose = robot.pose
        prev = limiter.prev or (0.0, 0.0)
        v, w = planner.command(t, RobotState(pose, robot.v, robot.w, prev), future)
        v, w = limiter(v, w, dt)
        log[i] = (t, pose.x, pose.y, pose.th, *person[i], v, w)
        robot.step(v, w, dt)
    return Trajectory(t=log[:, 0], robot=log[:, 1:4], person=log[:, 4:7], cmd=log[:, 7:9], side=sc.side,
                      rho_d=cfg.rho_d, robot_radius=cfg.robot_radius)
