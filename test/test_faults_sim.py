"""Fault injection of the simulated world and the fault-sweep bench (no ROS)."""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
import pytest

from accompany_ros.bench import faults, tables
from accompany_ros.core.config import default_config
from accompany_ros.core.geometry import wrap
from accompany_ros.harness.runner import amfitrack_estimator, run_sensed
from accompany_ros.runtime.estimator import EstimatorParams, PersonEstimator
from accompany_ros.sim.scenario import Scenario
from accompany_ros.sim.world import PoseSample, SensorParams, SimWorld, WorldParams

STRAIGHT = Scenario.from_dict({"duration": 10.0, "side": "left", "person": {"model": "straight", "start": [1.0, 0.0, 0.0]},
                               "robot": {"start": [1.0, 1.0, 0.0]}})


def _samples(sensor: SensorParams, world: WorldParams | None = None, steps: int = 1000,
             v: float = 1.0) -> tuple[SimWorld, list[tuple[float, PoseSample]]]:
    w = SimWorld(STRAIGHT, sensor, world or WorldParams())
    out = []
    for _ in range(steps):
        out += [(w.t, s) for s in w.sense()]
        w.step(v, 0.0)
    return w, out


def test_dropout_latency_jitter_and_noise() -> None:
    _, clean = _samples(SensorParams(source="vicon", vicon_noise=0.0))
    _, lost = _samples(SensorParams(source="vicon", dropout=0.3, vicon_noise=0.0))
    assert 0.6 < len(lost) / len(clean) < 0.8
    _, late = _samples(SensorParams(source="vicon", latency=0.1, jitter=0.02))
    delays = np.array([t - s.stamp for t, s in late])
    assert delays.min() >= 0.1 - 1e-9 and 0.1 < delays.mean() < 0.15
    w, noisy = _samples(SensorParams(source="vicon", vicon_noise=0.0, noise=0.03), steps=500, v=0.0)
    ys = np.array([s.y for _, s in noisy])  # person walks along y = 0
    assert 0.02 < ys.std() < 0.04


def test_bursts_range_limit_and_glitch() -> None:
    _, burst = _samples(SensorParams(source="vicon", burst_rate=0.5, burst_duration=2.0))
    gaps = np.diff([s.stamp for _, s in burst])
    assert gaps.max() >= 1.9  # several seconds without a sample
    _, ranged = _samples(SensorParams(source="vicon", range_limit=1.2), v=0.0)  # the robot stays, the person walks off
    assert max(s.x for _, s in ranged) < 1.0 + 1.2 and ranged
    _, glitch = _samples(SensorParams(source="vicon", vicon_noise=0.0, glitch_at=3.0, glitch_size=2.0))
    jumped = [s for _, s in glitch if abs(s.y) > 1.0]
    assert len(jumped) == 1 and jumped[0].stamp == pytest.approx(3.0)


def test_slip_bias_delayed_and_dead_base() -> None:
    straight, _ = _samples(SensorParams(), steps=300)
    slip, _ = _samples(SensorParams(), WorldParams(slip=0.2), steps=300)
    assert slip.robot.x - 1.0 == pytest.approx(0.8 * (straight.robot.x - 1.0), rel=0.02)
    bias, _ = _samples(SensorParams(), WorldParams(wheel_bias_right=0.1), steps=300)
    assert bias.robot.th > 0.1  # right wheel faster: veers left
    late = SimWorld(STRAIGHT, SensorParams(), WorldParams(base_delay=0.2))
    for _ in range(20):
        late.step(1.0, 0.0)
    assert late.base.v == 0.0  # nothing reached the wheels yet
    dead = SimWorld(STRAIGHT, SensorParams(), WorldParams(odom_dead_after=0.5))
    alive = []
    for _ in range(100):
        alive.append(dead.odom_alive())
        dead.step(0.0, 0.0)
    assert sum(alive) == 50


def test_estimator_holds_the_direction_walked_when_the_person_stops() -> None:
    rng = np.random.default_rng(0)
    est = PersonEstimator()
    th = 0.7
    for k in range(300):  # walk at 1 m/s, then a 1 s stop ramp, then stand; 3 cm noise, 30 % lost
        t = k * 0.01
        s = min(t, 1.5) + (min(max(t - 1.5, 0.0), 1.0) - 0.5 * min(max(t - 1.5, 0.0), 1.0) ** 2)
        if rng.random() < 0.3:
            continue
        ex, ey = rng.normal(0.0, 0.03, 2)
        est.update(t, s * math.cos(th) + ex, s * math.sin(th) + ey)
    assert abs(est.state().th - th) < 0.1



def test_walking_direction_never_flips_as_the_person_stops() -> None:
    """A filter lagging a stop overshoots it and its speed goes negative; read as walking
    backwards that flipped the direction by pi and the robot drove round the person to
    the other side (AmfiTrack faults, figure-8 end). A stop at 1 m/s^2, 3 cm noise, 30 %
    lost, both the default and the AmfiTrack tracker: the direction stays the one walked."""
    th = -2.5
    for params in (EstimatorParams(), amfitrack_estimator()):
        for seed in range(6):
            rng = np.random.default_rng(seed)
            est = PersonEstimator(params, initial_heading=th)
            worst = 0.0
            for k in range(600):  # 3 s at 1 m/s, a 1 s stop at 1 m/s^2, then 2 s standing
                t = k * 0.01
                tb = min(max(t - 3.0, 0.0), 1.0)
                s = min(t, 3.0) + tb - 0.5 * tb * tb
                if rng.random() < 0.3:
                    continue
                ex, ey = rng.normal(0.0, 0.03, 2)
                if est.update(t, s * math.cos(th) + ex, s * math.sin(th) + ey) and t > 1.0:
                    worst = max(worst, abs(wrap(est.state(t).th - th)))
            assert worst < 0.3, (params, seed, worst)

def test_fault_sweep_small(capsys: pytest.CaptureFixture[str]) -> None:
    cfg = default_config()
    log = run_sensed(tables.straight_scenario("left", (0.0, 2.0, 0.0)), cfg,
                                  faults.Faults().sensor("vicon", True), seed=1)
    conv, _, t_uc = faults.t_uc_after_convergence(log)
    assert conv and t_uc == 0.0
    args = argparse.Namespace(trials=0, seeds=1, dropout=0.3, latency=0.1, jitter=0.0, noise=0.03)
    with pytest.raises(faults.FaultsError):
        faults.run_faults(args)
    assert dataclasses.asdict(faults.Faults()) == {"dropout": 0.3, "latency": 0.1, "jitter": 0.0, "noise": 0.03}


@pytest.mark.slow
def test_sensing_noise_does_not_push_the_robot_outward() -> None:
    """The interaction force acts on the admittance filter's own pose, so a robot that
    wobbles about rho_d under pose noise gets no one-sided push. Evaluated at the measured
    robot, 5 cm of noise biased rho by +1.6 to +2.1 cm on this walk; now within 0.3 cm."""
    cfg = default_config()
    sc = Scenario.from_dict({"duration": 40.0, "side": "left", "robot": {"start": [1.0, 1.0, 0.0]},
                             "person": {"model": "straight", "speed": 1.0, "start": [1.0, 0.0, 0.0]}})
    for seed in range(3):
        log = run_sensed(sc, cfg, SensorParams(source="vicon", noise=0.05), seed)
        rho = np.hypot(*(log.robot[:, :2] - log.person[:, :2]).T)
        walking = (log.t > 5.0) & (log.t < 35.0)
        assert abs(float(np.mean(rho[walking])) - cfg.rho_d) < 0.008, seed
