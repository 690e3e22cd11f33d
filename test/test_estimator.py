"""Person estimator: converges on straight and circular walks, holds heading, gates glitches."""

from __future__ import annotations

import math

import numpy as np
import pytest

from accompany_ros.core.geometry import wrap
from accompany_ros.runtime.estimator import MEAS_FLOOR, NOISE_MARGIN, EstimatorParams, PersonEstimator, SwayNotch


def _irregular_times(duration: float, rate: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    dt = rng.uniform(0.5, 1.5, int(duration * rate * 1.2)) / rate
    t = np.cumsum(dt)
    return t[t < duration]


def test_straight_walk_converges() -> None:
    rng = np.random.default_rng(1)
    est = PersonEstimator(EstimatorParams(meas_sigma=0.02))
    for t in _irregular_times(6.0, 60.0):
        est.update(float(t), 1.2 * t + rng.normal(0, 0.02), 0.5 + rng.normal(0, 0.02))
    s = est.state()
    assert abs(s.vx - 1.2) < 0.1 and abs(s.vy) < 0.1
    assert abs(wrap(s.th)) < 0.1
    assert abs(s.w) < 0.2


#: the filters alone, without the path-direction rule (direction_window 0)
FILTERS = EstimatorParams(direction_window=0.0)


def test_circle_converges() -> None:
    r, v = 3.0, 1.0
    w = v / r
    rng = np.random.default_rng(2)
    est = PersonEstimator(FILTERS)
    errs = []
    for t in _irregular_times(20.0, 100.0):
        a = w * t
        est.update(float(t), r * math.sin(a) + rng.normal(0, 0.005), r * (1 - math.cos(a)) + rng.normal(0, 0.005))
        if t > 5.0:
            s = est.state()
            errs.append((abs(wrap(s.th - a)), abs(s.w - w), abs(math.hypot(s.vx, s.vy) - v)))
    e = np.array(errs).mean(axis=0)
    assert e[0] < 0.1  # heading, rad
    assert e[1] < 0.1  # turn rate, rad/s
    assert e[2] < 0.1  # speed, m/s


def test_holds_heading_when_standing() -> None:
    rng = np.random.default_rng(3)
    est = PersonEstimator()
    t = 0.0
    for _ in range(200):  # walk along +y, then stop
        t += 0.01
        est.update(t, 0.0, 1.0 * t)
    y_stop = 1.0 * t
    for _ in range(500):
        t += 0.01
        est.update(t, rng.normal(0, 0.03), y_stop + rng.normal(0, 0.03))
    s = est.state()
    assert abs(wrap(s.th - math.pi / 2)) < 0.2
    assert s.w == 0.0


def test_rejects_a_2m_glitch() -> None:
    est = PersonEstimator()
    t = 0.0
    for _ in range(300):
        t += 0.01
        est.update(t, 1.0 * t, 0.0)
    before = est.state()
    t += 0.01
    assert not est.update(t, 1.0 * t, 2.0)
    for _ in range(50):
        t += 0.01
        assert est.update(t, 1.0 * t, 0.0)
    after = est.state()
    assert abs(after.y) < 0.02 and abs(wrap(after.th - before.th)) < 0.05


def test_reacquires_after_long_jump() -> None:
    est = PersonEstimator(EstimatorParams(reinit_after=5.0))
    t = 0.0
    for _ in range(100):
        t += 0.01
        est.update(t, 0.0, 0.0)
    for _ in range(10):  # the person really is 5 m away now
        t += 0.01
        est.update(t, 5.0, 0.0)
    assert abs(est.state().x - 5.0) < 0.1


def test_extrapolates_bounded() -> None:
    est = PersonEstimator()
    for k in range(1, 200):
        est.update(k * 0.01, k * 0.01, 0.0)
    s = est.state(est.t + 10.0 if est.t is not None else 0.0)
    assert s.x < 1.99 + 0.5 * 1.1 + 0.05


def _circle_heading_errors(params: EstimatorParams, noise: float, seed: int) -> np.ndarray:
    r, v = 3.0, 1.0
    rng = np.random.default_rng(seed)
    est = PersonEstimator(params)
    errs = []
    for t in _irregular_times(30.0, 100.0, seed):
        a = v / r * t
        est.update(float(t), r * math.sin(a) + rng.normal(0, noise), r * (1 - math.cos(a)) + rng.normal(0, noise))
        if t > 5.0:
            errs.append(wrap(est.state().th - a))
    return np.array(errs)


def test_turn_model_removes_the_lag_on_a_curve() -> None:
    """The constant-velocity track lags a turning walk; the coordinated-turn model does not,
    and it is no noisier with 3 cm of position noise."""
    with_turn = _circle_heading_errors(FILTERS, 0.03, 4)
    without = _circle_heading_errors(EstimatorParams(turn_model_speed=20.0, direction_window=0.0), 0.03, 4)
    assert abs(with_turn.mean()) < 0.01 < abs(without.mean()) / 2.0  # bias, rad (lag x turn rate)
    assert np.sqrt(np.mean(with_turn**2)) < 0.5 * np.sqrt(np.mean(without**2))


def test_direction_held_after_a_stop_is_the_one_walked() -> None:
    """A 1 m/s^2 stop with 3 cm noise and 30 % of the samples lost, 12 seeds: the held
    direction is the last 0.3 m walked, and a speed hovering about the hold threshold
    does not restart the track with a noisy direction (the half-second displacement and
    no hysteresis held up to 0.30 rad off here, 0.58 at the figure-8's end)."""
    worst = 0.0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        est = PersonEstimator(initial_heading=0.0)
        x, v = 0.0, 1.0
        for k in range(700):  # 4 s walking along +x, the stop, then standing
            t = k * 0.01
            if t > 4.0:
                v = max(v - 0.01, 0.0)
            x += v * 0.01
            if rng.random() < 0.3:
                continue
            ex, ey = rng.normal(0.0, 0.03, 2)
            est.update(t, x + ex, ey)
        worst = max(worst, abs(wrap(est.state().th)))
    assert worst < 0.15, worst


def test_path_direction_tracks_a_circle_without_lag() -> None:
    """The documented reading: while walking, the direction is the chord over the last
    direction_window of path, which on a circle points the way the path went half a
    window back (window / 2r behind the tangent, 0.13 rad here); once the turn has held
    for STEADY_WINDOWS windows it is turned on by its rate over the time the last half
    window took, and the lag is gone. The turn rate is the circle's."""
    r, v = 3.0, 1.0
    rng = np.random.default_rng(2)
    est = PersonEstimator()
    errs = []
    for t in _irregular_times(20.0, 100.0):
        a = v / r * t
        est.update(float(t), r * math.sin(a) + rng.normal(0, 0.005), r * (1 - math.cos(a)) + rng.normal(0, 0.005))
        if t > 5.0:
            s = est.state()
            errs.append((wrap(s.th - a), s.w - v / r))
    e = np.array(errs)
    assert abs(e[:, 0].mean()) < 0.01 and np.abs(e[:, 0]).max() < 0.05
    assert abs(e[:, 1].mean()) < 0.02


def _bend(s: float, turn: float, r: float) -> tuple[float, float]:
    """The point ``s`` (m) along a straight walk that bends by ``turn`` (rad) on an arc
    of radius ``r`` (m) starting at s = 0."""
    arc = turn * r
    if s < 0.0:
        return s, 0.0
    if s < arc:
        return r * math.sin(s / r), r * (1.0 - math.cos(s / r))
    return (r * math.sin(turn) + (s - arc) * math.cos(turn), r * (1.0 - math.cos(turn)) + (s - arc) * math.sin(turn))


def test_path_direction_does_not_overshoot_a_bend() -> None:
    """A walk at 1 m/s that bends by 0.6 rad on a 0.3 m arc (a pedestrian's change of
    course), 2 mm noise, 10 seeds: the direction moves from the old course to the new
    one without passing it by more than 0.05 rad, and it settles within 0.03 rad of the
    new course 0.3 m after the window has left the bend: a bend is not a steady turn, and
    the chord is not extrapolated through it. (Turned on by its low-passed rate
    whatever the turn, the chord passed the new course by 0.28 rad here, and back: the
    desired pose swung past the person's direction, and the robot was thrown out of the
    band.)"""
    turn, r, v = 0.6, 0.5, 1.0
    arc = turn * r
    worst, settled = 0.0, 0.0
    for seed in range(10):
        rng = np.random.default_rng(seed)
        est = PersonEstimator()
        for t in _irregular_times(8.0, 100.0, seed):
            s = v * t - 3.0  # arc length from the start of the bend
            x, y = _bend(s, turn, r)
            est.update(float(t), x + rng.normal(0, 0.002), y + rng.normal(0, 0.002))
            th = est.state().th
            worst = max(worst, wrap(th - turn))
            if s > arc + EstimatorParams().direction_window + 0.3:
                settled = max(settled, abs(wrap(th - turn)))
    assert worst < 0.05, worst
    assert settled < 0.03, settled


def test_path_direction_ignores_a_sway() -> None:
    """A straight walk at 1 m/s with a 0.05 m sideways sway at 1.25 Hz (the wobble of a
    2.5 Hz track annotation, or a gait): the velocity swings by about 0.4 rad, the
    walking direction of the path rule stays within 0.1 rad of the walk's, and within
    half of the filters' own direction error."""
    def worst(params: EstimatorParams) -> float:
        rng = np.random.default_rng(3)
        est = PersonEstimator(params)
        out = 0.0
        for t in _irregular_times(15.0, 100.0):
            y = 0.05 * math.sin(2.0 * math.pi * 1.25 * t)
            est.update(float(t), float(t) + rng.normal(0, 0.002), y + rng.normal(0, 0.002))
            if t > 3.0:
                out = max(out, abs(wrap(est.state().th)))
        return out

    path, filters = worst(EstimatorParams()), worst(FILTERS)
    assert path < 0.1 and path < 0.5 * filters, (path, filters)


def _sway_rate_rms(params: EstimatorParams, stride: float, speed: float) -> float:
    """RMS of the reported turn rate (rad/s) on a straight walk at ``speed`` whose path
    sways 3 cm sideways once a ``stride`` (m), 2 mm noise."""
    rng = np.random.default_rng(3)
    est = PersonEstimator(params)
    rates = []
    for t in np.arange(0.0, 20.0, 0.01):
        s = speed * t
        y = 0.03 * math.sin(2.0 * math.pi * s / stride)
        est.update(float(t), s + rng.normal(0, 0.002), y + rng.normal(0, 0.002))
        if t > 4.0:
            rates.append(est.state().w)
    return float(np.sqrt(np.mean(np.square(rates))))


@pytest.mark.slow
def test_the_gaits_sway_is_notched_out_of_the_turn_rate_but_no_turn_is() -> None:
    """The sway of a gait repeats once a stride (``sway_stride``, 1.4 m): on a straight
    walk at 0.8 and 1.2 m/s the reported turn rate's RMS is under a fifth of the plain
    chord's (sway_stride 0), and under two thirds of it at strides of 1.0 and 2.0 m (a
    wide notch: strides differ between people and paces). No turn is lost: on a 3 m
    circle at 1 m/s the turn rate is 1/3 rad/s within 1 %, and over a 0.6 rad bend the
    reported rate integrates to the same turn as the chord's, within 0.02 rad. (The
    rate drives the inner loop's feed-forward, which carried the sway 0.25 s late into
    a weave of the robot, docs/design.md.)"""
    plain, notched = EstimatorParams(sway_stride=0.0), EstimatorParams()
    for speed in (0.8, 1.2):
        assert _sway_rate_rms(notched, 1.4, speed) < 0.2 * _sway_rate_rms(plain, 1.4, speed)
        for stride in (1.0, 2.0):
            assert _sway_rate_rms(notched, stride, speed) < 0.67 * _sway_rate_rms(plain, stride, speed)

    def circle_rate(params: EstimatorParams) -> float:
        rng = np.random.default_rng(3)
        est = PersonEstimator(params)
        rates = []
        for t in np.arange(0.0, 30.0, 0.01):
            a = t / 3.0
            est.update(float(t), 3.0 * math.sin(a) + rng.normal(0, 0.002), 3.0 * (1.0 - math.cos(a)) + rng.normal(0, 0.002))
            if t > 10.0:
                rates.append(est.state().w)
        return float(np.mean(rates))

    assert circle_rate(notched) == pytest.approx(1.0 / 3.0, rel=0.01)

    def bend_turned(params: EstimatorParams) -> float:
        rng = np.random.default_rng(0)
        est = PersonEstimator(params)
        turned = 0.0
        for t in np.arange(0.0, 8.0, 0.01):
            x, y = _bend(t - 3.0, 0.6, 0.5)
            est.update(float(t), x + rng.normal(0, 0.002), y + rng.normal(0, 0.002))
            turned += est.state().w * 0.01
        return turned

    assert abs(bend_turned(notched) - bend_turned(plain)) < 0.02


def test_the_sway_notch_is_stable_at_any_stride_and_any_gap_between_samples() -> None:
    """A 0.6 rad turn of the walking direction, seen within one sample of 1.5 cm of path
    or of 1 m (after a dropout), then a straight walk sampled every 1.5 cm: at strides
    from 5 cm to 5 m the notched direction ends 0.6 rad turned and never passes 0.7 rad.
    (Stepped once per sample, the filter diverged below a 0.1 m stride, and after a 1 m
    gap at the shipped 1.4 m it swung through 7 rad.)"""
    for stride in (0.05, 0.3, 1.4, 5.0):
        for gap in (0.015, 1.0):
            notch = SwayNotch(stride)
            notch.start(0.0)
            turned = [notch.update(0.6, gap)] + [notch.update(0.0, 0.015) for _ in range(2000)]
            path = np.cumsum(turned)
            assert path[-1] == pytest.approx(0.6, abs=1e-6) and np.abs(path).max() < 0.7, (stride, gap)


def _assumed_noise(noise: float, times: np.ndarray, seed: int = 3) -> float:
    """The noise (m) the filters assume after a walk that speeds up from 0.5 to 1.5 m/s
    over 4 s and walks on, seen at ``times`` with white position noise ``noise`` (m)."""
    rng = np.random.default_rng(seed)
    est = PersonEstimator()
    for t in times:
        x = 0.5 * t + 0.125 * min(t, 4.0) ** 2 + max(t - 4.0, 0.0)
        est.update(float(t), x + rng.normal(0.0, noise), 2.0 + rng.normal(0.0, noise))
    return math.sqrt(est.meas_var())


def test_filters_assume_the_sources_own_noise_where_it_is_lower_than_configured() -> None:
    """The estimator measures the source's noise from its second differences, on regular
    and irregular sample intervals alike, and assumes NOISE_MARGIN times it, between
    MEAS_FLOOR and the configured meas_sigma: a 2 mm motion-capture source is filtered
    as 5 mm (not 3 cm, which trailed the walk), a 1 cm one as 2 cm, a 5 cm one as the
    configured 3 cm (never less smoothing than configured)."""
    vicon = np.arange(0.0, 8.0, 0.01)
    jittery = _irregular_times(8.0, 60.0)
    assert _assumed_noise(0.002, vicon) == pytest.approx(MEAS_FLOOR)
    for times in (vicon, jittery):
        assert _assumed_noise(0.01, times) == pytest.approx(NOISE_MARGIN * 0.01, rel=0.15)
        assert _assumed_noise(0.05, times) == pytest.approx(EstimatorParams().meas_sigma)


def test_a_restarted_track_does_not_count_its_jump_as_noise() -> None:
    """The restart after ``reinit_after`` rejections begins a new noise history: the
    first second difference after it must not span the jump (here 5 rejections, so the
    interval across it is shorter than NOISE_MAX_DT), which would inflate the assumed
    noise to the configured maximum for about NOISE_TAU."""
    est = PersonEstimator(EstimatorParams(reinit_after=5.0))
    t = 0.0
    for _ in range(300):
        t += 0.01
        est.update(t, 0.0, 0.0)
    assert math.sqrt(est.meas_var()) == pytest.approx(MEAS_FLOOR)
    restarts = est.restarts
    while est.restarts == restarts:  # the person really is 5 m away now
        t += 0.01
        est.update(t, 5.0, 0.0)
    for _ in range(3):
        t += 0.01
        assert est.update(t, 5.0, 0.0)
    assert math.sqrt(est.meas_var()) == pytest.approx(MEAS_FLOOR)
