"""The robot-laptop path without ROS: fixed frames (beacon receiver mounting, VICON world
in odom, a motion-capture robot pose over drifting odometry), the soft start after a
re-acquisition, and the output etiquette (silent when disabled or idle)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from accompany_ros.core.frames import FrameParams, Frames
from accompany_ros.core.params import BaseParams, ControllerConfig
from accompany_ros.core.types import Pose
from accompany_ros.harness.runner import run_sensed
from accompany_ros.runtime.pipeline import Pipeline
from accompany_ros.runtime.safety import SafetyParams
from accompany_ros.sim.base import DiffDriveBase
from accompany_ros.sim.scenario import Scenario
from accompany_ros.sim.world import SensorParams, SimWorld, WorldParams

CFG = ControllerConfig()


def test_frames_round_trip_and_world_to_odom() -> None:
    f = Frames(FrameParams(receiver_x=0.3, receiver_y=-0.1, receiver_yaw=0.5, odom_x=2.0, odom_y=1.0,
                           odom_yaw=math.pi / 2))
    bx, by = f.receiver_to_base(*f.base_to_receiver(1.2, 0.7))
    assert (bx, by) == pytest.approx((1.2, 0.7))
    assert f.receiver_to_base(0.0, 0.0) == pytest.approx((0.3, -0.1))  # the receiver's origin on the base
    # odom rotated +90 deg at (2, 1) in the world: world (2, 2) is 1 m along odom's x
    assert f.world_to_odom(2.0, 2.0) == pytest.approx((1.0, 0.0))
    p = f.world_pose_to_odom(Pose(2.0, 2.0, math.pi / 2))
    assert (p.x, p.y, p.th) == pytest.approx((1.0, 0.0, 0.0))


def test_beacon_receiver_mounted_off_centre_accompanies_as_at_the_origin() -> None:
    """Receiver at (0.3, 0, 0) on the base, told to the controller: the same run as at the
    origin. Not told (the old assumption): the person is placed 0.3 m off."""
    sc = Scenario.load_named("straight_left")
    at_origin = run_sensed(sc, CFG, SensorParams(source="amfitrack"), 1).metrics()
    mounted = run_sensed(sc, CFG, SensorParams(source="amfitrack", receiver_x=0.3), 1,
                         frames=FrameParams(receiver_x=0.3)).metrics()
    assert mounted.t_uc == at_origin.t_uc == 0.0
    assert mounted.e_rms == pytest.approx(at_origin.e_rms, abs=1e-6)
    assert mounted.t_converge == pytest.approx(at_origin.t_converge, abs=0.02)
    unaware = run_sensed(sc, CFG, SensorParams(source="amfitrack", receiver_x=0.3), 1).metrics()
    assert unaware.t_converge > at_origin.t_converge + 5.0 or unaware.e_rms["rho"] > 5 * at_origin.e_rms["rho"]


def test_base_odometry_drifts_under_slip_and_the_truth_lags() -> None:
    base = DiffDriveBase(BaseParams(), Pose(0.0, 0.0, 0.0), slip=0.1)
    for _ in range(1000):  # 10 s at 1 m/s
        base.step(1.0, 0.0, 0.01)
    assert base.odom.x == pytest.approx(base.pose.x / 0.9, rel=1e-6)
    assert base.odom.x - base.pose.x > 0.9


def test_vicon_robot_pose_over_drifting_odometry_keeps_the_band() -> None:
    """10 % wheel slip: odometry alone walks the robot out of the comfort band; the
    motion-capture robot pose for the pose (odometry still gives the velocity) keeps T_uc 0."""
    sc = Scenario.load_named("straight_left")
    slip = WorldParams(slip=0.1)
    odom_only = run_sensed(sc, CFG, SensorParams(source="vicon"), 1, world_params=slip).metrics()
    with_pose = run_sensed(sc, CFG, SensorParams(source="vicon"), 1, world_params=slip, robot_pose=True).metrics()
    assert odom_only.t_uc > 5.0
    assert with_pose.t_uc == 0.0 and with_pose.converged
    assert with_pose.collisions == 0


def test_resume_after_person_lost_ramps_up_from_rest() -> None:
    """3 s blackout on a straight walk: the person is metres ahead when found again. With
    the soft start, every command of the ramp stays under the linearly growing cap (half
    the limits after 1 s); without it the first second reaches v_max."""
    sc = Scenario.load_named("straight_left")
    sensor = SensorParams(source="vicon", blackout_start=6.0, blackout_duration=3.0)
    ramp = SafetyParams().resume_ramp
    lim = CFG.limits
    soft = run_sensed(sc, CFG, sensor, 1, safety=SafetyParams())
    hard = run_sensed(sc, CFG, sensor, 1, safety=SafetyParams(resume_ramp=0.0))
    stopped = 6.0 + 0.5 + 2.0  # blackout start + person_timeout + the stop ramp from ~1 m/s at 1 m/s^2
    assert np.abs(soft.cmd[(soft.t > stopped) & (soft.t < 9.0)]).max() == 0.0
    t_resume = float(soft.t[(soft.t > stopped) & (np.abs(soft.cmd[:, 0]) > 0.0)][0])  # first motion after the stop
    assert 9.0 <= t_resume < 9.5
    first = (soft.t >= t_resume) & (soft.t < t_resume + 1.0)
    assert np.abs(soft.cmd[first, 0]).max() <= 0.5 * lim.v_max + 1e-9
    assert np.abs(soft.cmd[first, 1]).max() <= 0.5 * lim.w_max + 1e-9
    cap = lim.v_max * np.clip((soft.t - t_resume + 0.01) / ramp, 0.0, 1.0)
    during = (soft.t >= t_resume) & (soft.t < t_resume + ramp)
    assert np.all(np.abs(soft.cmd[during, 0]) <= cap[during] + 1e-9)
    assert np.abs(hard.cmd[(hard.t >= t_resume) & (hard.t < t_resume + 1.0), 0]).max() > 0.9 * lim.v_max
    assert soft.cmd[soft.t > soft.t[-1] - 2.0, 0].mean() > 0.5  # walking along again afterwards


def _fed(pipe: Pipeline, t: float, person: bool = True) -> None:
    pipe.on_odom(t, Pose(0.0, 0.0, 0.0), 0.0, 0.0, t)
    if person:
        pipe.on_person(t, 3.0, 1.0, False, t)


def test_idle_and_disabled_pipeline_publishes_one_zero_then_nothing() -> None:
    pipe = Pipeline(CFG, publish_idle=False)
    dt = 1.0 / CFG.rate_hz
    published = []
    for k in range(20):  # odometry, no person: waiting
        pipe.on_odom(k * dt, Pose(0.0, 0.0, 0.0), 0.0, 0.0, k * dt)
        published.append(pipe.tick(k * dt).publish)
    assert published == [True] + [False] * 19
    t = 20 * dt
    for k in range(50):  # the person appears: commands flow
        _fed(pipe, t + k * dt)
        cmd = pipe.tick(t + k * dt)
        assert cmd.publish and cmd.output is not None
    assert abs(cmd.v) > 0.0
    pipe.set_enabled(False)
    t += 50 * dt
    out = []
    for k in range(30):
        _fed(pipe, t + k * dt)
        out.append(pipe.tick(t + k * dt))
    assert [c.publish for c in out] == [True] + [False] * 29 and out[0].v == out[0].w == 0.0
    pipe.set_enabled(True)
    t += 30 * dt
    vs = []
    for k in range(100):
        _fed(pipe, t + k * dt)
        c = pipe.tick(t + k * dt)
        assert c.publish
        vs.append(c.v)
    assert vs[0] == 0.0 and max(vs) <= 0.5 * CFG.limits.v_max + 1e-9 and max(vs) > 0.0  # soft start from rest
    always = Pipeline(CFG)  # publish_idle (lockstep sims): zeros keep coming
    assert all(always.tick(k * dt).publish for k in range(5))


def test_sim_world_holds_the_person_and_loops_the_walk() -> None:
    sc = Scenario.load_named("figure8")
    w = SimWorld(sc, SensorParams(source="vicon"), WorldParams())
    w.hold_person = True
    start = w.person
    for _ in range(100):
        w.step(0.0, 0.0)
    assert (w.person.x, w.person.y) == (start.x, start.y)
    loop = SimWorld(sc, SensorParams(source="vicon"), WorldParams(loop=True))
    n = int(round(loop.person_model.duration / loop.dt))
    for _ in range(n + 200):
        loop.step(0.0, 0.0)
    assert loop.person_t == pytest.approx(199 * loop.dt, abs=2 * loop.dt)
    assert math.hypot(loop.person.vx, loop.person.vy) > 0.5  # walking its second lap, not standing at the end
