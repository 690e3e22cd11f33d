"""Behaviour of the control law, its baselines and the limiter (no ROS)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from accompany_ros.bench.tables import straight_scenario, table3
from accompany_ros.core.accompany import desired_pose, zeta
from accompany_ros.core.config import default_config
from accompany_ros.core.force import force_magnitude, interaction_force
from accompany_ros.core.inner_loop import InnerLoop
from accompany_ros.core.limits import Limiter
from accompany_ros.core.metrics import errors
from accompany_ros.core.params import ControllerConfig, InnerLoopParams
from accompany_ros.core.stability import stable_step
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.harness.runner import run
from accompany_ros.sim.scenario import Scenario


def test_force_profile() -> None:
    rho_d, gamma, n = 1.0, 3.0, 3.0
    assert force_magnitude(0.0, rho_d, gamma, n) == pytest.approx(gamma)
    assert force_magnitude(rho_d, rho_d, gamma, n) == pytest.approx(0.0, abs=1e-12)
    assert force_magnitude(1.01, rho_d, gamma, n) == 0.0
    rhos = np.linspace(0.0, rho_d, 50)
    f = [force_magnitude(r, rho_d, gamma, n) for r in rhos]
    assert all(a >= b for a, b in zip(f, f[1:], strict=False)), "force must fall with distance"
    fx, fy = interaction_force((0.5, 0.0), (0.0, 0.0), rho_d, gamma, n)
    assert fx > 0.0 and fy == 0.0, "force pushes the robot away from the person"
    assert interaction_force((0.0, 1.5), (0.0, 0.0), rho_d, gamma, n) == (0.0, 0.0)


def test_admittance_update_stable_at_control_rate() -> None:
    cfg = ControllerConfig()
    a = cfg.admittance
    dt = 1.0 / cfg.rate_hz
    assert dt < stable_step(a.m_xy, a.b_xy, a.k_xy)
    assert dt < stable_step(a.m_th, a.b_th, a.k_th)
    # the force adds stiffness inside rho_d: its steepest slope must still be stable
    h = 1e-4
    slope = max(abs(force_magnitude(r + h, cfg.rho_d, a.gamma, a.n) - force_magnitude(r, cfg.rho_d, a.gamma, a.n)) / h
                for r in np.linspace(0.0, cfg.rho_d - h, 200))
    assert dt < stable_step(a.m_xy, a.b_xy, a.k_xy + slope)


def test_heading_compensation_only_inside_psi() -> None:
    p = InnerLoopParams()
    loop = InnerLoop(p)
    ref = Pose(0.0, 0.0, 0.5)
    near = loop.step(0.01, Pose(-0.1, 0.05, 0.0), ref, (0.0, 0.0, 0.0))
    loop.reset()
    far = loop.step(0.01, Pose(-0.5, 0.0, 0.0), ref, (0.0, 0.0, 0.0))
    loop.reset()
    side = loop.step(0.01, Pose(0.0, -0.3, 0.0), ref, (0.0, 0.0, 0.0))
    assert near.sigma_active and not far.sigma_active and not side.sigma_active
    # inside psi, sigma turns the robot toward the reference heading
    assert near.w > loop.p.kpw * near.e_y - 1e-9
    assert InnerLoop(p, heading_compensation=False).step(0.01, Pose(-0.1, 0.05, 0.0), ref, (0, 0, 0)).sigma_active is False


def test_inner_loop_signs_converge() -> None:
    """Target ahead-left: drive forward and turn left (the printed eq 11 would drive away)."""
    out = InnerLoop(InnerLoopParams(feedforward=False)).step(0.01, Pose(0, 0, 0), Pose(1.0, 0.5, 0.0), (0, 0, 0))
    assert out.v > 0 and out.w > 0


def test_cross_track_loop_is_damped_at_walking_pace() -> None:
    """A robot put 0.3 m off its lateral place beside a reference walking straight at
    1.2 m/s (outside the heading gate psi) comes back with little overshoot and settles
    within 2 s: the cross-track loop is designed for zeta = 1/sqrt(2) there (a 2nd-order
    loop at that damping overshoots by 4 %). With Table 2's retuned K_dw 0.5 it rang:
    29 % overshoot, 3 s to settle, a radial swing across the comfort band's edge."""
    p = InnerLoopParams()
    walk = 1.2
    omega = math.sqrt(p.kpw * walk)
    assert (p.kdw * walk + p.kpth) / (2.0 * omega) == pytest.approx(1.0 / math.sqrt(2.0), abs=0.01)
    loop = InnerLoop(p)
    dt, y0 = 0.01, 0.3
    x, y, th = 0.0, y0, 0.0
    ys = []
    for i in range(600):
        out = loop.step(dt, Pose(x, y, th), Pose(walk * i * dt, 0.0, 0.0), (walk, 0.0, 0.0))
        v, w = min(max(out.v, 0.0), 2.0), min(max(out.w, -2.0), 2.0)
        x, y, th = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + w * dt
        ys.append(y)
    assert -min(ys) < 0.1 * y0, "the robot swung far past its lateral place"
    settled = next(i for i in range(len(ys)) if all(abs(q) < 0.05 * y0 for q in ys[i:]))
    assert settled * dt < 2.0


def test_limiter_never_exceeds_limits() -> None:
    lim_p = ControllerConfig().limits
    lim = Limiter(lim_p, accel_limit=True)
    lim.reset()
    rng = np.random.default_rng(0)
    prev = (0.0, 0.0)
    dt = 0.01
    for _ in range(2000):
        v, w = lim(float(rng.normal(0, 5)), float(rng.normal(0, 10)), dt)
        assert lim_p.v_min <= v <= lim_p.v_max and abs(w) <= lim_p.w_max
        assert abs(v - prev[0]) <= lim_p.a_max * dt + 1e-12 and abs(w - prev[1]) <= lim_p.dw_max * dt + 1e-12
        prev = (v, w)
    assert lim(math.nan, 1.0, dt) != (math.nan, 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["admittance", "pid", "vsm"])
@pytest.mark.parametrize("side", ["left", "right"])
def test_converges_from_grid_of_start_poses(method: str, side: str) -> None:
    cfg = dataclasses.replace(default_config(), method=method, avoidance="none")
    for x in (-1.0, 0.5, 2.0):
        for y in (-2.0, 2.0):
            for th in (-1.5, 0.0, 1.5):
                log = run(straight_scenario(side, (x, y, th)), cfg, accel_limit=False)
                e = errors(log.robot, log.person, side, cfg.rho_d)[-200:]
                assert np.max(np.abs(e[:, 0])) < 0.05, (x, y, th)
                assert np.max(np.abs(e[:, 1])) < 0.1, (x, y, th)
                assert np.max(np.abs(e[:, 2])) < 0.15, (x, y, th)


def test_table3_criteria() -> None:
    res = table3(default_config(), accel_limit=False, workers=1)
    runs = {(r["trajectory"], r["method"]): r for r in res["runs"]}
    for traj in ("straight", "figure8"):
        ours = runs[(traj, "admittance")]
        assert ours["t_uc"] == 0.0 and ours["collisions"] == 0
        assert ours["e_rms"]["rho"] <= 0.03 and ours["e_rms"]["alpha"] <= 0.08 and ours["e_rms"]["beta"] <= 0.10
        for base in ("pid", "vsm"):
            for k in ("v", "w"):
                assert ours["v_rms"][k] < runs[(traj, base)]["v_rms"][k], (traj, base, k)
    for traj in ("straight", "figure8"):
        # the interaction force keeps our robot out of the intimate zone from every start pose;
        # the baselines have no such term (the paper's point) and are only reported
        assert runs[(traj, "admittance")]["min_person_distance"] > 0.45
    assert res["v_rms_reduction"]["pid"] >= 0.6 and res["v_rms_reduction"]["vsm"] >= 0.6


def test_commands_within_limits_in_every_table3_run() -> None:
    cfg = default_config()
    for method in ("admittance", "pid", "vsm"):
        c = dataclasses.replace(cfg, method=method)
        log = run(Scenario.load_named("figure8"), c, accel_limit=True)
        v, w = log.cmd[:, 0], log.cmd[:, 1]
        assert np.all((v >= c.limits.v_min - 1e-12) & (v <= c.limits.v_max + 1e-12)) and np.all(np.abs(w) <= c.limits.w_max + 1e-12)
        dt = np.diff(log.t)
        assert np.all(np.abs(np.diff(v)) <= c.limits.a_max * dt + 1e-9)
        assert np.all(np.abs(np.diff(w)) <= c.limits.dw_max * dt + 1e-9)


def test_zeta_and_desired_pose() -> None:
    person = PersonState(1.0, 2.0, math.pi / 2)
    left = desired_pose(person, "left", 1.0)
    assert (left.x, left.y) == pytest.approx((0.0, 2.0))
    rho, alpha, beta = zeta(Pose(left.x, left.y, left.th), person)
    assert (rho, alpha, beta) == pytest.approx((1.0, math.pi / 2, 0.0))
    right = desired_pose(person, "right", 1.0)
    assert (right.x, right.y) == pytest.approx((2.0, 2.0))


def test_a_robot_past_a_standing_target_holds_or_turns_on_the_spot_never_loops() -> None:
    """Sensing latency leaves the robot a little past the target of a person who just
    stopped: within HOLD_RADIUS (still in the comfort band) it holds, aligned with the
    person's heading. Further past, it turns on the spot (v = 0) to face the target and
    only then drives straight to it: a forward PD arc drove a loop, and holding parked
    it up to 1 m past its place."""
    loop = InnerLoop(InnerLoopParams())
    standing = (0.0, 0.0, 0.0)
    loop.reset()
    out = loop.step(0.01, Pose(0.3, 0.1, 0.0), Pose(0.0, 0.0, 0.0), standing)
    assert out.v <= 0.0 and out.w == 0.0, out  # v <= 0 is a stop after the limiter
    loop.reset()
    out = loop.step(0.01, Pose(0.3, 0.1, 0.4), Pose(0.0, 0.0, 0.0), standing)
    assert out.v <= 0.0 and out.w < 0.0, out  # held, it turns to the person's heading
    for back, side in ((0.6, 0.2), (0.9, 0.2), (1.5, 0.2)):
        loop.reset()
        out = loop.step(0.01, Pose(back, side, 0.0), Pose(0.0, 0.0, 0.0), standing)
        assert out.v == 0.0 and abs(out.w) > 0.5, (back, side, out)
    loop.reset()  # facing it: drive straight there
    out = loop.step(0.01, Pose(1.5, 0.0, math.pi), Pose(0.0, 0.0, 0.0), standing)
    assert out.v > 0.5 and abs(out.w) < 0.1, out


def test_a_robot_ahead_of_a_walking_reference_waits_facing_the_persons_way() -> None:
    """A reference 0.8 m behind the robot walks up to it at 1.2 m/s (where a robot lands
    after it made way or changed sides), the robot facing 1 rad off the person's way:
    it turns toward their heading while it waits, never away round to the point
    behind, and is on its reference within 2 s. The PD alone turned it further away
    first, and was not."""
    loop = InnerLoop(InnerLoopParams())
    x, y, th, v, dt = 0.0, 0.0, -1.0, 0.0, 0.01
    headings, errs = [], []
    for i in range(400):
        ref = Pose(-0.8 + 1.2 * i * dt, 0.4, 0.0)
        out = loop.step(dt, Pose(x, y, th), ref, (1.2, 0.0, 0.0), False, 0.0)
        v = min(max(out.v, 0.0, v - 2.0 * dt), 2.0, v + 2.0 * dt)  # the limiter's a_max 2 m/s^2
        w = min(max(out.w, -2.0), 2.0)
        x, y, th = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + w * dt
        headings.append(th)
        errs.append(math.hypot(ref.x - x, ref.y - y))
    assert min(headings) >= -1.0 - 0.02  # never turned away from the person's way
    assert max(errs[200:]) < 0.1


def test_standing_reference_hold_box_then_turn_drive_turn_without_overshoot() -> None:
    """A standing person's reference: held within HOLD_ACROSS across its heading (the
    rho error), gone to beyond it: turn on the spot, drive straight at most STAND_SPEED
    braking to arrive, then turn to the person's way; never backwards, no overshoot."""
    from accompany_ros.core.inner_loop import ARRIVE, HOLD_ACROSS, STAND_SPEED

    standing = (0.0, 0.0, 0.0)
    ref = Pose(0.0, 0.0, 0.0)
    loop = InnerLoop(InnerLoopParams())
    out = loop.step(0.01, Pose(0.0, HOLD_ACROSS - 0.02, 0.0), ref, standing)
    assert out.v == 0.0 and abs(out.w) < 1e-9  # inside the box: hold, already facing their way
    loop.reset()
    out = loop.step(0.01, Pose(0.0, HOLD_ACROSS + 0.03, 0.0), ref, standing)
    assert out.v == 0.0 and out.w < -0.5  # across the box: turn on the spot toward it
    # a unicycle with the velocity box, from 0.3 m across and 0.3 m behind
    x, y, th, dt = 0.3, 0.3, 0.0, 0.01
    loop.reset()
    dists, vs = [], []
    for _ in range(1000):
        out = loop.step(dt, Pose(x, y, th), ref, standing)
        v, w = min(max(out.v, 0.0), 2.0), min(max(out.w, -2.0), 2.0)
        x, y, th = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + w * dt
        dists.append(math.hypot(x, y))
        vs.append(v)
    assert math.hypot(x, y) < ARRIVE + 0.01 and abs(math.atan2(math.sin(th), math.cos(th))) < 0.05
    assert max(vs) <= STAND_SPEED + 1e-9
    driving = np.array(vs) > 0.0
    assert np.all(np.diff(np.array(dists)[driving]) <= 1e-6)  # it closes in while it drives


def test_admittance_confine_keeps_the_reference_within_reach_of_the_person() -> None:
    from accompany_ros.core.admittance import AdmittanceFilter
    from accompany_ros.core.params import AdmittanceParams

    f = AdmittanceFilter(AdmittanceParams(), 1.0)
    xd, xd_vel = Pose(0.0, 1.0, 0.0), (1.0, 0.0, 0.0)
    # the reference 1.5 m out, moving outward at 0.5 m/s and along at 1.2 m/s (person: 1 m/s)
    f.reset(Pose(0.0, 1.5, 0.0), (1.2, 0.5, 0.0), xd, xd_vel)
    f.confine(xd, xd_vel, (0.0, 0.0, 1.0, 0.0), 1.1)
    assert math.hypot(xd.x + f.xe[0], xd.y + f.xe[1]) == pytest.approx(1.1)
    assert xd_vel[1] + f.ve[1] == pytest.approx(0.0)  # no outward speed left
    assert xd_vel[0] + f.ve[0] == pytest.approx(1.2)  # the along-track speed kept
    # moving inward, or inside the radius: untouched
    for start, vel in ((Pose(0.0, 1.0, 0.0), (1.2, 0.5, 0.0)), (Pose(0.0, 1.05, 0.0), (1.0, -0.3, 0.0))):
        f.reset(start, vel, xd, xd_vel)
        before = (f.xe, f.ve)
        f.confine(xd, xd_vel, (0.0, 0.0, 1.0, 0.0), 1.1)
        assert (f.xe, f.ve) == before
    # beyond the radius but moving inward: moved onto the circle, the inward speed kept
    f.reset(Pose(0.0, 1.5, 0.0), (1.0, -0.3, 0.0), xd, xd_vel)
    f.confine(xd, xd_vel, (0.0, 0.0, 1.0, 0.0), 1.1)
    assert xd.y + f.xe[1] == pytest.approx(1.1) and xd_vel[1] + f.ve[1] == pytest.approx(-0.3)


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("speed", [1.0, 1.3, 1.6])
def test_approach_during_a_swerve_enters_the_band_and_stays(side: str, speed: float) -> None:
    """The robot starts 2 m beside a person who swerves 0.8 m toward or away from it
    while it closes in: once it is inside the comfort band, its admittance reference
    never leads it out again (the reference lagged outside the band while the robot,
    faster, had already cut inside it)."""
    for dev in (-0.8, 0.8):
        pts = [[0.0, 0.0], [1.5, 0.0], [3.5, dev], [5.5, 0.0], [20.0, 0.0]]
        sc = Scenario.from_dict({"name": "swerve", "duration": 12.0, "side": side,
                                 "person": {"model": "path", "speed": speed, "points": pts},
                                 "robot": {"start_relative": [0.0, 2.0 if side == "left" else -2.0, 0.0]}})
        m = run(sc, default_config()).metrics()
        assert m.converged
        assert m.t_uc == 0.0, (dev, m.t_uc)


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("walk", [4.0, 5.0])
def test_catching_up_with_a_person_who_stops_brakes_in_time(side: str, walk: float) -> None:
    """The robot starts 4.5 m behind its place and catches up at speed with a person
    walking 1.2 m/s, who then stops: it brakes so that it ends beside them, past their
    stopping point by less than the standing hold box (HOLD_ALONG), instead of overrunning
    and turning round to come back (the inner loop's PD alone overran by half a metre)."""
    from accompany_ros.core.inner_loop import HOLD_ALONG

    sc = Scenario.from_dict({"name": "stop", "duration": walk + 8.0, "side": side,
                             "person": {"model": "script", "start": [0.0, 0.0, 0.0],
                                        "steps": [["walk", walk, 1.2], ["stand", 8.0]]},
                             "robot": {"start_relative": [-4.5, 1.0 if side == "left" else -1.0, 0.0]}})
    log = run(sc, default_config())
    assert float(np.max(log.robot[:, 0] - log.person[-1, 0])) < HOLD_ALONG
    assert log.metrics().t_uc == 0.0


def test_a_turn_beyond_w_max_keeps_its_arc_in_the_bands_outer_half_and_its_speed_elsewhere() -> None:
    """Where the follower asks for more turn than ``w_max`` (here the person turns away
    at 1.5 rad/s and the robot's heading is off outward), the robot drives the arc it
    asked for, slower, while it is between rho_d and the band's outer edge: at full speed
    on the turn cut to w_max it swung wide and out of the comfort band after a bend
    toward its side. Closer in than rho_d the speed stays, since there it carries the
    robot out of the person's way (slowed, a person who turned into the robot came
    within 0.31 m on the AmfiTrack walks), and out of the band too, where it brings the
    robot back."""
    from accompany_ros.core.accompany import desired_velocity
    from accompany_ros.core.controller import AccompanyController
    from accompany_ros.core.metrics import COMFORT_BAND

    cfg = dataclasses.replace(default_config(), method="pid", avoidance="none")
    w_max = cfg.limits.w_max
    person = PersonState(0.0, 0.0, 0.0, 1.2, 0.0, -1.5)
    for rho, heading in ((1.1, 1.0), (0.9, 1.0), (1.3, 0.6)):
        robot = Pose(0.0, rho, heading)
        out = AccompanyController(cfg, accel_limit=False).step(0.0, robot, (1.2, 0.0), person)
        asked = InnerLoop(cfg.inner).step(0.01, robot, desired_pose(person, "left", cfg.rho_d),
                                          desired_velocity(person, "left", cfg.rho_d), False)
        assert asked.w < -w_max and out.w == -w_max
        if cfg.rho_d < rho < COMFORT_BAND[1]:
            assert out.v / w_max == pytest.approx(asked.v / abs(asked.w), rel=1e-9)
        else:
            assert out.v == pytest.approx(asked.v, abs=0.02)
