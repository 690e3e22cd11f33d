"""What a peer may change at run time cannot take the robot into a post (issue 29).

The safety limiter keeps the radii and clearances it was built with at start; a run-time
``avoidance: none`` and ``formation.enabled: false`` leave only it between the robot and a
post on its path, and it still keeps the post at obstacle_min edge to edge."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from accompany_ros.core.avoidance import clearance
from accompany_ros.core.config import default_config
from accompany_ros.core.params import ControllerConfig, FormationParams
from accompany_ros.harness.runner import run_sensed
from accompany_ros.runtime.estimator import EstimatorParams
from accompany_ros.runtime.pipeline import Pipeline
from accompany_ros.runtime.safety import SafetyParams
from accompany_ros.runtime.supervisor import SupervisorParams
from accompany_ros.sim.scenario import Scenario
from accompany_ros.sim.world import SensorParams

#: edge-to-edge clearance the issue asks for with avoidance and formation off
MIN_CLEARANCE = 0.05
POST = (9.0, 1.0, 0.3)  # on the robot's path, 1 m left of a person walking along x


def _bare(cfg: ControllerConfig) -> ControllerConfig:
    """Avoidance and formation off, as a peer may set them."""
    return dataclasses.replace(cfg, avoidance="none", formation=dataclasses.replace(cfg.formation, enabled=False))


@pytest.mark.parametrize("name,post", [("straight_left", POST), ("figure8_post_on_path", None)])
def test_the_limiter_alone_keeps_a_post_on_the_path_clear(name: str, post: tuple[float, float, float] | None) -> None:
    sc = Scenario.load_named(name)
    if post is not None:
        sc = dataclasses.replace(sc.with_obstacles(np.array([post])), duration=18.0)
    cfg = _bare(default_config())
    log = run_sensed(sc, cfg, SensorParams(source="vicon"), seed=0)
    clear = clearance(log.robot[:, :2], sc.obstacles, cfg.robot_radius)
    assert clear.min() >= MIN_CLEARANCE, clear.min()
    # with nothing steering round it the robot stops at the post (0.09 m on this box) and
    # stays: the limiter holds it there, it does not creep on
    assert clear[-1] < 0.5 and abs(log.cmd[-1, 0]) < 0.05


def test_reconfigure_keeps_the_limiter_built_at_start() -> None:
    cfg = default_config()
    pipe = Pipeline(cfg)
    limiter = pipe.safety
    thin = dataclasses.replace(_bare(cfg), robot_radius=0.0, obstacle_radius=0.0)
    pipe.reconfigure(thin, SupervisorParams(), EstimatorParams())
    assert pipe.safety is limiter and pipe.safety.robot_radius == cfg.robot_radius
    assert pipe.safety.p == SafetyParams() and pipe.cfg.avoidance == "none"


def test_the_radii_are_read_only_in_the_node() -> None:
    from accompany_ros.nodes.controller_node import READ_ONLY

    for name in ("robot_radius", "obstacle_radius", "intimate_radius", "limits.v_max", "safety.obstacle_min",
                 "rate_hz"):
        assert name.startswith(READ_ONLY), name
    for name in ("avoidance", "formation.enabled", "side", "rho_d", "method"):
        assert not name.startswith(READ_ONLY), name
    assert FormationParams().enabled
