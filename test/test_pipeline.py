"""The runtime pipeline: the one chain the node and the benches drive."""

from __future__ import annotations

import math

import numpy as np

from accompany_ros.core.config import default_config
from accompany_ros.core.types import Pose
from accompany_ros.runtime.pipeline import Pipeline
from accompany_ros.runtime.safety import SafetyParams
from accompany_ros.runtime.supervisor import State

CFG = default_config()
DT = 1.0 / CFG.rate_hz


def _walk_beside(pipe: Pipeline, seconds: float, t0: float = 0.0) -> float:
    """Person walks +x at 1 m/s, the robot holds its place 1 m to the left (odometry says so)."""
    t = t0
    for _ in range(int(seconds / DT)):
        pipe.on_odom(t, Pose(t, 1.0, 0.0), 1.0, 0.0, t)
        pipe.on_person(t, t, 0.0, False, t)
        pipe.tick(t)
        t += DT
    return t


def test_lost_person_stops_through_the_safety_limiter() -> None:
    """With the person lost, the stop ramp brakes, and the safety limiter still acts on it:
    a post straight ahead caps the speed below what the ramp alone would command, and
    the robot stops short of it."""
    pipe = Pipeline(CFG, safety=SafetyParams())
    t = _walk_beside(pipe, 3.0)
    assert pipe.sup.state in (State.ACCOMPANYING, State.AVOIDING)
    v0 = pipe.sup.cmd[0]
    assert v0 > 0.5
    x = t  # the robot's position along +x
    # a post 0.5 m ahead edge to edge, and the person gone: at walking pace (1 m/s) the
    # clearance rule caps the speed there (its stopping speed for 0.4 m is 0.9 m/s)
    post_x = x + 1.1
    pipe.set_obstacles(np.array([[post_x, 1.0, 0.3]]))
    ramp_only = v0
    stops = []
    for _ in range(int(2.5 / DT)):
        pipe.on_odom(t, Pose(x, 1.0, 0.0), pipe.sup.cmd[0], 0.0, t)
        cmd = pipe.tick(t)
        ramp_only = max(ramp_only - min(pipe.sup.p.stop_a, CFG.limits.a_max) * DT, 0.0)
        stops.append((cmd, ramp_only))
        x += cmd.v * DT
        t += DT
    lost = [(c, r) for c, r in stops if c.state == State.PERSON_LOST]
    assert lost, "the person was never declared lost"
    assert all(c.stopping and c.output is None for c, _ in lost)
    assert any(c.v < r - 1e-6 for c, r in lost), "the safety limiter never acted on the stop ramp"
    assert pipe.safety.scaled_steps > 0
    assert x + CFG.robot_radius < post_x - 0.3, "the robot ran into the post while stopping"


def test_refusals_are_counted_and_named() -> None:
    pipe = Pipeline(CFG)
    assert pipe.on_person(0.0, 1.0, 0.0, True, 0.0) == "no_odom_at_stamp"
    assert pipe.on_odom(0.0, Pose(0.0, 0.0, math.nan), 0.0, 0.0, 0.0) == "non_finite"
    assert pipe.on_odom(0.0, Pose(0.0, 0.0, 0.0), 0.0, 0.0, 0.0) is None
    assert pipe.on_odom(0.0, Pose(0.0, 0.0, 0.0), 0.0, 0.0, 0.0) == "duplicate"
    assert pipe.on_odom(5.0, Pose(0.0, 0.0, 0.0), 0.0, 0.0, 0.0) == "future"
    assert pipe.rejects["person_no_odom_at_stamp"] == 1 and pipe.rejects["odom_duplicate"] == 1


def test_reference_starts_at_the_robot_against_a_measured_person_velocity() -> None:
    """A new person track starts with velocity zero (unknown) and converges within a few
    samples. The admittance reference must start at the robot's velocity (at rest)
    against the *measured* walking velocity: started against the zero, it takes the
    person's 1.2 m/s the moment the estimate converges, with the robot still at rest.
    The robot stays put here (odometry at rest), so the reference's own motion is what
    is measured: from rest, the filter (m 1, b 2, k 1) accelerates it at about 2.4
    m/s^2, so it is far below walking pace 0.2 s after the start."""
    assert CFG.method == "admittance"
    pipe = Pipeline(CFG)
    refs = []
    t = 0.0
    for _ in range(int(0.3 / DT)):
        pipe.on_odom(t, Pose(0.0, 2.0, 0.0), 0.0, 0.0, t)
        pipe.on_person(t, 1.2 * t, 0.0, False, t)
        out = pipe.tick(t).output
        assert out is not None
        refs.append((t, out.reference.x, out.reference.y))
        t += DT
    assert pipe.estimator.velocity_known
    r = np.array(refs)
    i = int(round(0.2 / DT))
    speed = math.hypot(*(r[i, 1:] - r[i - 5, 1:])) / (r[i, 0] - r[i - 5, 0])
    assert speed < 0.6, f"the reference already moves at {speed:.2f} m/s beside a robot at rest"
