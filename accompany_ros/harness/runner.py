"""The in-process runners: person, controller and base stepped at the controller's rate.

:func:`run` feeds the controller the true person state (the paper's tables);
:func:`run_sensed` sees the person through the sim world's pose source (VICON or
AmfiTrack, with its faults) and drives the same :class:`~accompany_ros.runtime.pipeline.Pipeline`
as the controller node: gates, placement at the stamp, estimator, supervisor, control law,
safety limiter. Only DDS transport is left out. Both step at the controller's fixed rate
(100 Hz by default, the same for every method) and are deterministic for a given
scenario and seed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.accompany import alpha_desired
from accompany_ros.core.behaviour import BIT, MODE_INDEX
from accompany_ros.core.controller import NO_OBSTACLES, AccompanyController, ControlOutput
from accompany_ros.core.frames import FrameParams
from accompany_ros.core.params import BaseParams, ControllerConfig, ParameterError, build, config_dir, load_params_file
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.runtime.estimator import EstimatorParams
from accompany_ros.runtime.perception import PerceptionParams, ScanPerception, predicted_discs
from accompany_ros.runtime.pipeline import Pipeline
from accompany_ros.runtime.safety import SafetyLimiter, SafetyParams
from accompany_ros.runtime.supervisor import SupervisorParams
from accompany_ros.sim.base import DiffDriveBase
from accompany_ros.sim.pedestrians import BYSTANDER_RADIUS
from accompany_ros.sim.person import PersonModel
from accompany_ros.sim.places import SENSOR_RANGE, Places
from accompany_ros.sim.scenario import Scenario, check_steps
from accompany_ros.sim.world import SOURCES, SensorParams, SimWorld, WorldParams

T = TypeVar("T")

#: how the controller sees the person: a sim pose source through the robot's chain, or the truth
SENSING = (*SOURCES, "truth")


class _Surroundings:
    """The scenario's places as the controller sees them, in its sensing mode: obstacle
    discs (``centres``, bystanders also at their predicted closest approach) or a scan
    through :class:`~accompany_ros.runtime.perception.ScanPerception` (``scan``); and the
    bystander log for the metrics."""

    def __init__(self, sc: Scenario, cfg: ControllerConfig, perception: PerceptionParams | None, seed: int) -> None:
        self.sc, self.cfg = sc, cfg
        self.places = Places(sc, cfg.robot_radius)
        self.scan_mode = sc.sensing.obstacles == "scan"
        self.perception = ScanPerception(perception)
        self.rng = np.random.default_rng([seed, 1])
        self.next_scan = 0.0
        self.log: list[NDArray[np.float64]] = []
        self.cache: NDArray[np.float64] | None = None  # static scenes in centres mode: posts only, once

    def step(self, t: float, dt: float, person: PersonState, robot: Pose) -> None:
        if dt > 0.0:
            self.places.step(t, dt, person, robot)
        if not self.places.static:  # a static scene has no bystanders to log
            self.log.append(self.places.bystanders[:, :2].copy())

    def obstacles(self, t: float, robot: Pose, v: float, person: PersonState | None) -> NDArray[np.float64]:
        pl = self.places
        if self.scan_mode:
            spec = self.sc.sensing.scan
            if t + 1e-9 >= self.next_scan:
                self.next_scan += 1.0 / spec.rate
                ranges = pl.scan(robot, person, spec, self.rng)
                self.perception.on_scan(t, robot, ranges, -math.pi, spec.angle_increment, 0.05, spec.range_max,
                                        None if person is None else (person.x, person.y))
            return self.perception.obstacles(t, robot, v, self.cfg.robot_radius)
        if len(pl.walls) == 0 and pl.static:
            return self.sc.obstacles
        movers = self.movers(t, robot)
        pred = predicted_discs(movers, robot, v, self.cfg.robot_radius, PerceptionParams().predict_horizon)
        return np.vstack([pl.centres(robot), pred])

    def present(self, t: float, robot: Pose, v: float) -> NDArray[np.float64]:
        """The obstacles there now (no predicted discs), for the safety limiter; call
        after :meth:`obstacles` (which takes the scan due)."""
        if self.scan_mode:
            return self.perception.obstacles(t, robot, v, self.cfg.robot_radius, predicted=False)
        if len(self.places.walls) == 0 and self.places.static:
            return self.sc.obstacles
        return self.places.centres(robot)

    def movers(self, t: float, robot: Pose) -> NDArray[np.float64]:
        """The bystanders the robot tracks, rows (x, y, vx, vy, r): with ``scan``, the
        perception's tracked movers; with ``centres``, the true ones within the detector's range."""
        if self.scan_mode:
            return self.perception.movers(t)
        b = self.places.bystanders
        m = np.column_stack([b, np.full(len(b), BYSTANDER_RADIUS)])
        return m[np.hypot(m[:, 0] - robot.x, m[:, 1] - robot.y) - BYSTANDER_RADIUS <= SENSOR_RANGE]

    def bystanders(self) -> NDArray[np.float64] | None:
        """(N, K, 2) bystander positions per sample, NaN where fewer were present."""
        if self.places.static:
            return None
        k = max((len(b) for b in self.log), default=0)
        out = np.full((len(self.log), k, 2), np.nan)
        for i, b in enumerate(self.log):
            out[i, : len(b)] = b
        return out


class InProcessRun:
    """One scenario stepped in-process: :meth:`step` is one control period (person model,
    controller, optional safety filter, base), returning that period's log row. :func:`run`
    drives it to the end; ``accompany bench step`` times each call."""

    def __init__(self, scenario: Scenario, cfg: ControllerConfig, base: BaseParams | None = None,
                 accel_limit: bool | None = None, safety: SafetyLimiter | None = None,
                 perception: PerceptionParams | None = None, person_model: PersonModel | None = None) -> None:
        """``person_model``: the scenario's walk, already built (a model is a function of
        time only, so runs of the same walk may share one)."""
        self.scenario = scenario
        self.cfg = dataclasses.replace(cfg, side=scenario.side)
        self.person_model = scenario.person_model() if person_model is None else person_model
        duration = min(scenario.duration, self.person_model.duration + 5.0)
        self.dt = 1.0 / self.cfg.rate_hz
        self.n = check_steps(int(round(duration / self.dt)) + 1, duration, self.cfg.rate_hz)
        self.ctrl = AccompanyController(self.cfg, accel_limit)
        self.robot = DiffDriveBase(base or BaseParams(), scenario.robot_pose(self.person_model.state(0.0)))
        self.safety = safety
        self.env = _Surroundings(scenario, self.cfg, perception, scenario.seed)

    def step(self, i: int) -> tuple[float, ...]:
        """Step ``i`` (at t = i dt): the row (t, robot x y th, person x y th, v, w,
        desired x y, reference x y, alpha_d of the side accompanied, forced, the rules that
        acted (core/behaviour.py BIT), the mode's index in MODES) logged before the base moves."""
        t = i * self.dt
        ps = self.person_model.state(t)
        robot = self.robot
        pose = robot.pose
        self.env.step(t, self.dt if i else 0.0, ps, pose)
        obstacles = self.env.obstacles(t, pose, robot.v, ps)
        movers = None if self.env.places.static else self.env.movers(t, pose)
        out = self.ctrl.step(t, pose, (robot.v, robot.w), ps, obstacles, movers)
        v, w = out.v, out.w
        acted = out.acted
        if self.safety is not None:
            present = obstacles if self.env.places.static else self.env.present(t, pose, robot.v)
            v, w = self.safety(v, w, self.dt, pose, ps, present)
            if self.safety.status.way_out:  # the limiter's own rule, logged as the pipeline logs it
                acted |= BIT["way_out"]
        robot.step(v, w, self.dt)
        return (t, pose.x, pose.y, pose.th, ps.x, ps.y, ps.th, v, w,
                out.desired.x, out.desired.y, out.reference.x, out.reference.y, alpha_desired(out.side), _forced(out),
                float(acted), float(MODE_INDEX[out.mode]))


def run(scenario: Scenario, cfg: ControllerConfig, base: BaseParams | None = None,
        accel_limit: bool | None = None, safety: SafetyLimiter | None = None,
        perception: PerceptionParams | None = None) -> Trajectory:
    """Run one scenario in-process, far faster than real time; ``safety`` (if given)
    filters every command after the controller, as in the node. The controller sees the
    true person and the scenario's obstacles in its sensing mode (centres or scan)."""
    sim = InProcessRun(scenario, cfg, base, accel_limit, safety, perception)
    log = np.array([sim.step(i) for i in range(sim.n)], dtype=float)
    return _trajectory(log, scenario, sim.cfg, sim.env.bystanders())


def _forced(out: ControlOutput | None) -> float:
    return float(out is not None and out.forced)


def _trajectory(log: NDArray[np.float64], sc: Scenario, cfg: ControllerConfig,
                bystanders: NDArray[np.float64] | None = None) -> Trajectory:
    """Rows (t, robot x y th, person x y th, v, w, desired x y, reference x y, alpha_d, forced,
    acted, mode index; -1 where the stop ramp, not the control law, made the command)."""
    alpha_d = log[:, 13]
    changed = bool(np.any(alpha_d != alpha_desired(sc.side)))
    return Trajectory(
        alpha_d=alpha_d if changed else None,
        t=log[:, 0], robot=log[:, 1:4], person=log[:, 4:7], cmd=log[:, 7:9],
        desired=np.column_stack([log[:, 9:11], log[:, 6]]),
        reference=np.column_stack([log[:, 11:13], log[:, 3]]),
        obstacles=sc.obstacles, side=sc.side, rho_d=cfg.rho_d, robot_radius=cfg.robot_radius,
        walls=sc.walls if len(sc.walls) else None, bystanders=bystanders,
        forced=log[:, 14] > 0.5, acted=log[:, 15].astype(np.int64), mode=log[:, 16].astype(np.int64),
    )




@functools.cache
def amfitrack_estimator() -> EstimatorParams:
    """The person tracker for AmfiTrack's range-dependent noise: ``config/amfitrack.yaml``,
    the overlay the controller node loads on the robot."""
    return load_params_file(EstimatorParams, config_dir() / "amfitrack.yaml", "controller", "estimator.")


def estimator_params(source: str, overrides: Mapping[str, Any] | None = None) -> EstimatorParams | None:
    """The person tracker for ``source`` with ``overrides`` (names without ``estimator.``,
    as ``--set`` gives them; a bad one is a ParameterError). None without overrides:
    :func:`run_sensed` then picks the source's own tracker."""
    if not overrides:
        return None
    if source == "amfitrack":
        return _named("estimator", lambda: load_params_file(EstimatorParams, config_dir() / "amfitrack.yaml",
                                                            "controller", "estimator.", overrides=overrides))
    return _named("estimator", lambda: build(EstimatorParams, overrides))


def safety_params(overrides: Mapping[str, Any] | None = None) -> SafetyParams | None:
    """The safety limiter's parameters with ``overrides`` (names without ``safety.``; a
    bad one is a ParameterError); None without overrides: the shipped limiter."""
    if not overrides:
        return None
    return _named("safety", lambda: build(SafetyParams, overrides))


def _named(group: str, make: Callable[[], T]) -> T:
    """``make()``, a bad parameter's error naming its ``--set`` group."""
    try:
        return make()
    except ParameterError as err:
        raise ParameterError(f"{group}: {err}") from err


def run_sensed(sc: Scenario, cfg: ControllerConfig, sensor: SensorParams, seed: int,
               estimator: EstimatorParams | None = None, safety: SafetyParams | None = None,
               supervisor: SupervisorParams | None = None, world_params: WorldParams | None = None,
               frames: FrameParams | None = None, robot_pose: bool = False,
               on_step: Callable[[float, Pipeline], None] | None = None) -> Trajectory:
    """One scenario with the person seen through ``sensor`` and the robot's whole chain.
    ``on_step(t, pipeline)`` runs before each control step: a scripted run-time change
    (``pipeline.reconfigure``, as a peer's set_parameters reaches the node).

    The controller gets the base's odometry (which drifts under ``world_params.slip``);
    with ``robot_pose`` also the true robot pose, as motion capture gives it, for the
    pose. ``frames`` are the controller's fixed transforms. The log holds the truth."""
    cfg = dataclasses.replace(cfg, side=sc.side)
    world_params = dataclasses.replace(world_params or WorldParams(), step_hz=cfg.rate_hz, seed=seed)
    world = SimWorld(sc, sensor, world_params)
    if estimator is None and sensor.source == "amfitrack":
        estimator = amfitrack_estimator()
    pipe = Pipeline(cfg, supervisor, estimator, safety, frames, external_pose=robot_pose)
    scan_mode = sc.sensing.obstacles == "scan"
    static = len(sc.walls) == 0 and world.places.static
    pipe.set_obstacles(sc.obstacles if not scan_mode else NO_OBSTACLES)
    spec = sc.sensing.scan
    n = check_steps(int(round(world.duration * world.world.step_hz)) + 1, world.duration, world.world.step_hz)
    log = np.zeros((n, 17))
    side = alpha_desired(sc.side)
    seen: list[NDArray[np.float64]] = []
    for i in range(n):
        t, robot = world.t, world.robot
        pipe.on_odom(t, world.base.odom, world.base.v, world.base.w, t)
        if robot_pose:
            pipe.on_robot_pose(t, robot, t)
        for s in world.sense():
            pipe.on_person(s.stamp, s.x, s.y, s.in_robot_frame, t)
        if scan_mode:
            if (ranges := world.scan()) is not None:
                pipe.on_scan(t, ranges, -math.pi, spec.angle_increment, 0.05, spec.range_max, t)
        elif not static:
            pipe.set_obstacles(world.obstacle_centres(), t)
        seen.append(world.places.bystanders[:, :2].copy())
        if on_step is not None:
            on_step(t, pipe)
        cmd = pipe.tick(t)
        p = world.person
        out = cmd.output
        d = (math.nan, math.nan) if out is None else (out.desired.x, out.desired.y)
        ref = (math.nan, math.nan) if out is None else (out.reference.x, out.reference.y)
        side = side if out is None else alpha_desired(out.side)  # the stop ramp keeps the last side
        mode = -1.0 if out is None else float(MODE_INDEX[out.mode])
        log[i] = (t, robot.x, robot.y, robot.th, p.x, p.y, p.th, cmd.v, cmd.w, *d, *ref, side, _forced(out),
                  float(cmd.acted), mode)
        if i < n - 1:
            world.step(cmd.v, cmd.w)
    bys = None
    if not world.places.static:
        k = max(len(b) for b in seen)
        bys = np.full((len(seen), k, 2), np.nan)
        for j, b in enumerate(seen):
            bys[j, : len(b)] = b
    return _trajectory(log, sc, cfg, bys)


def run_sensing(sc: Scenario, cfg: ControllerConfig, sensing: str, seed: int | None = None,
                sensor: SensorParams | None = None, estimator: Mapping[str, Any] | None = None,
                safety: Mapping[str, Any] | None = None) -> Trajectory:
    """One scenario as the robot would see it: ``sensing`` is a pose source of
    :data:`SENSING` (:func:`run_sensed`, the node's pipeline) or ``truth`` (:func:`run`, the
    true person state straight into the controller, as in the paper's tables). ``sensor``
    overrides the source's parameters (noise, faults); its ``source`` field is replaced.
    ``estimator`` and ``safety`` override the tracker's and the safety limiter's parameters
    (:func:`estimator_params`, :func:`safety_params`; truth runs neither)."""
    if sensing == "truth":
        return run(sc, cfg)
    if sensing not in SOURCES:
        raise ValueError(f"sensing must be one of {SENSING}, got {sensing!r}")
    sensor = dataclasses.replace(sensor or SensorParams(), source=sensing)
    return run_sensed(sc, cfg, sensor, sc.seed if seed is None else seed, estimator_params(sensing, estimator),
                      safety_params(safety))
