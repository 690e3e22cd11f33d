"""Real walking: the track replay's walking direction, the side-change rule, scripted
people (stand, turn about, step back, stop and go) through the robot's sensing chain,
and ``accompany bench walks`` / ``table3``'s steady smoothness figure. All in-process."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from accompany_ros.bench import real_walks, tables
from accompany_ros.core.config import default_config, parse_sets
from accompany_ros.core.controller import AccompanyController
from accompany_ros.core.geometry import wrap_array
from accompany_ros.core.metrics import COMFORT_BAND, INTIMATE
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.harness.runner import run_sensing
from accompany_ros.sim.person import HEADING_STEP, MAX_TURN_RATE, TrackWalk
from accompany_ros.sim.scenario import MAX_DURATION, Scenario
from accompany_ros.sim.world import SensorParams

ZARA = real_walks.DEFAULT_FOLDER / "crowds_zara01.txt"
HOTEL = real_walks.DEFAULT_FOLDER / "biwi_hotel.txt"
needs_data = pytest.mark.skipif(not ZARA.is_file() or not HOTEL.is_file(), reason="shared pedestrian data missing")


@needs_data
def test_track_heading_turns_at_a_human_rate_and_holds_while_standing() -> None:
    # zara01 track 8 stands most of its 78 s and shuffles: the raw direction stepped by 3.1 rad in 10 ms
    walk = TrackWalk.from_file(ZARA, 8, (0.0, 0.0))
    ts = np.arange(0.0, walk.duration, HEADING_STEP)
    states = [walk.state(float(t)) for t in ts]
    th = np.unwrap([s.th for s in states])
    assert np.max(np.abs(np.diff(th))) <= MAX_TURN_RATE * HEADING_STEP + 1e-9
    speed = np.hypot([s.vx for s in states], [s.vy for s in states])
    still = speed < 0.05
    assert np.count_nonzero(still) > 1000  # it does stand
    # and faces one way while it stands (it may still finish turning to the held direction)
    turning = np.abs(np.diff(th)[still[1:] & still[:-1]]) > 1e-9
    assert np.mean(turning) < 0.1
    end = walk.state(walk.duration)
    assert math.hypot(end.vx, end.vy) < 1e-9  # it comes to a stand past the last sample


@needs_data
def test_selection_reads_only_the_motion() -> None:
    assert (len(real_walks.select_tracks(HOTEL)), len(real_walks.select_tracks(ZARA))) == (10, 86)


def _engage(ctrl: AccompanyController, person: PersonState) -> None:
    beside = Pose(person.x - ctrl.cfg.rho_d * math.sin(person.th), person.y + ctrl.cfg.rho_d * math.cos(person.th),
                  person.th)
    ctrl.step(0.0, beside, (0.0, 0.0), person)
    assert ctrl.engaged and ctrl.side == "left"


def test_side_changes_when_the_person_turns_about_not_on_noise_or_a_wrong_side_start() -> None:
    cfg = default_config()
    robot = Pose(0.0, 1.0, 0.0)
    ctrl = AccompanyController(cfg)
    _engage(ctrl, PersonState(0.0, 0.0, 0.0))
    for k, th in enumerate(np.linspace(0.0, 0.5, 20)):  # heading noise and a curve: no change
        ctrl.step(0.01 * (k + 1), robot, (0.0, 0.0), PersonState(0.0, 0.0, float(th)))
    assert ctrl.side == "left"
    out = ctrl.step(1.0, robot, (0.0, 0.0), PersonState(0.0, 0.0, math.pi))  # turned about
    assert ctrl.side == "right" and out.side == "right"
    # the reference restarts at the robot: no command toward the far side
    assert math.hypot(out.reference.x - robot.x, out.reference.y - robot.y) < 0.05
    # a start on the wrong side (the paper's Fig. 5 RIGHT start at (0.5, 0.5)) keeps the configured side
    fresh = AccompanyController(default_config().__class__(**{**cfg.__dict__, "side": "right"}))
    fresh.step(0.0, Pose(0.5, 0.5, 0.0), (0.0, 0.0), PersonState(1.0, 0.0, 0.0))
    assert fresh.side == "right"


def test_side_changes_ahead_of_a_walking_person_across_their_path_never_behind_them() -> None:
    """The crossing rule: a robot in the way of a walking person, on the far side of
    their path line (or heading there), takes that side; behind the person, or with
    the person standing, it keeps its side (going round their back crosses nothing)."""
    cfg = default_config()

    def after(robot: Pose, person: PersonState) -> str:
        ctrl = AccompanyController(cfg)
        _engage(ctrl, PersonState(0.0, 0.0, 0.0))
        ctrl.step(0.01, robot, (0.0, 0.0), person)
        return ctrl.side

    walking_north = PersonState(0.0, 0.0, math.pi / 2, 0.0, 1.0)  # turned left, toward the robot
    assert after(Pose(-0.3, 0.8, math.pi), walking_north) == "left"  # ahead, on the left of the path
    assert after(Pose(0.3, 0.8, 0.0), walking_north) == "right"  # ahead, across the line: right
    assert after(Pose(0.05, 0.8, 0.0), walking_north) == "right"  # in the path, driving to the right
    assert after(Pose(0.05, 0.8, math.pi / 2), walking_north) == "left"  # in the path, heading along it
    assert after(Pose(0.2, -0.8, 0.0), walking_north) == "left"  # behind them: round their back
    assert after(Pose(0.3, 0.8, 0.0), PersonState(0.0, 0.0, math.pi / 2)) == "left"  # standing


SCRIPTS: dict[str, list[list[Any]]] = {
    "stand": [["walk", 6.0, 1.0], ["stand", 20.0]],
    "turn_about": [["walk", 8.0, 1.0], ["stand", 1.0], ["turn", math.pi], ["walk", 8.0, 1.0]],
    "step_back": [["walk", 8.0, 1.0], ["stand", 1.0], ["back", 1.0, 0.5], ["stand", 1.0], ["walk", 6.0, 1.0]],
    "stop_and_go": [["walk", 4.0, 1.0], ["stand", 3.0]] * 5 + [["walk", 4.0, 1.0]],
}


def _scripted(name: str, sensing: str) -> tuple[Any, Any]:
    sc = Scenario.from_dict({"name": name, "duration": MAX_DURATION, "side": "left",
                             "person": {"model": "script", "start": [0.0, 0.0, 0.0], "steps": SCRIPTS[name]},
                             "robot": {"start_relative": [0.0, 1.0, 0.0]}})
    log = run_sensing(sc, default_config(), sensing, seed=1, sensor=SensorParams(noise=0.03))
    return log, log.metrics()


def _rho(log: Any) -> Any:
    return np.hypot(*(log.robot[:, :2] - log.person[:, :2]).T)


def _in_band_after(log: Any, t: float) -> bool:
    rho = _rho(log)[log.t >= t]
    return bool(np.all((rho >= COMFORT_BAND[0]) & (rho <= COMFORT_BAND[1])))


@pytest.mark.parametrize("sensing", ["vicon", "amfitrack"])
def test_standing_person_is_accompanied(sensing: str) -> None:
    log, m = _scripted("stand", sensing)
    last = log.t > log.t[-1] - 10.0  # the last 10 of the 20 s standing
    assert m.t_uc == 0.0
    assert np.max(np.abs(_rho(log)[last] - log.rho_d)) <= 0.1
    assert np.max(np.abs(wrap_array(log.robot[last, 2] - log.person[last, 2]))) < 0.2  # facing their way


@pytest.mark.parametrize("sensing", ["vicon", "amfitrack"])
def test_turn_about_never_enters_the_intimate_zone(sensing: str) -> None:
    log, _ = _scripted("turn_about", sensing)
    assert np.min(_rho(log)) >= INTIMATE
    assert log.alpha_d is not None  # it changed sides instead of driving round


@pytest.mark.parametrize("sensing", ["vicon", "amfitrack"])
def test_turn_about_back_in_band_within_5_s(sensing: str) -> None:
    log, _ = _scripted("turn_about", sensing)
    t_turned = 8.0 + 1.0 + 1.0 + 1.0  # walk, brake, stand, turn (pi at MAX_TURN_RATE)
    assert _in_band_after(log, t_turned + 5.0)
    end = log.t > log.t[-1] - 1.0
    assert np.max(np.abs(wrap_array(log.robot[end, 2] - log.person[end, 2]))) < 0.3  # facing their new way


@pytest.mark.parametrize("sensing", ["vicon", "amfitrack"])
def test_step_back_never_enters_the_intimate_zone(sensing: str) -> None:
    log, _ = _scripted("step_back", sensing)
    assert np.min(_rho(log)) >= INTIMATE
    t_walks_on = 8.0 + 1.0 + 2.5 + 1.0  # walk, brake, 1 m back at 0.5 m/s, stand
    assert _in_band_after(log, t_walks_on + 5.0)


def test_a_person_stepping_back_is_accompanied_backwards_where_their_facing_is_known() -> None:
    """With the person's true state (their facing kept through the step back) the robot
    reverses beside them: in the band throughout, no side change, never closer than 0.9 m.
    A position-only source reads the step back as a walk the other way (covered above)."""
    log, m = _scripted("step_back", "truth")
    assert m.t_uc == 0.0 and log.alpha_d is None
    assert np.min(_rho(log)) >= 0.9
    assert np.min(log.cmd[:, 0]) < -0.3  # it did reverse, at about the person's pace
    assert np.min(log.cmd[:, 0]) >= -default_config().give_way_bystander.reverse_speed - 1e-9


def test_the_robot_reverses_only_from_beside_a_person_stepping_back() -> None:
    """Stepping back needs the robot beside the person and facing their way, and the
    person backing without turning: ahead of them, facing away, or with the heading
    turning (a turn-about under way) it does not reverse."""
    cfg = default_config()
    backing = PersonState(0.0, 0.0, 0.0, -0.5, 0.0)  # facing +x, walking back at 0.5 m/s

    def first_v(robot: Pose, person: PersonState) -> float:
        ctrl = AccompanyController(cfg)
        _engage(ctrl, PersonState(0.0, 0.0, 0.0))
        return min(ctrl.step(0.01 * k, robot, (0.0, 0.0), person).v for k in range(1, 30))

    assert first_v(Pose(0.0, 1.0, 0.0), backing) < -0.1  # beside, facing their way: backs with them
    assert first_v(Pose(0.0, 1.0, math.pi), backing) >= 0.0  # beside, facing away
    assert first_v(Pose(1.5, 0.3, 0.0), backing) >= 0.0  # ahead of them
    turning = PersonState(0.0, 0.0, 0.0, -0.5, 0.0, 1.0)
    assert first_v(Pose(0.0, 1.0, 0.0), turning) >= 0.0


@pytest.mark.parametrize("sensing", ["vicon", "amfitrack"])
def test_stop_and_go_five_times(sensing: str) -> None:
    log, m = _scripted("stop_and_go", sensing)
    assert m.t_uc == 0.0
    assert np.min(_rho(log)) >= INTIMATE


#: a walker faster than the robot (v_max 2 m/s): accompanied at 1 m/s, 8 s at 2.5 m/s, 1 m/s again
FAST_WALK: list[list[Any]] = [["walk", 4.0, 1.0], ["walk", 8.0, 2.5], ["walk", 10.0, 1.0]]


def _outpaced_time(log: Any, v_max: float, on_its_line: bool) -> float:
    """Kinematic bounds on the out-of-band time of a robot beside a person who walks
    straight along x and becomes faster than it. From where it was when that began (s0
    along the walk, ahead of them if positive, d across), at best it drives at v_max
    along the walk, so it falls back by D(t) = integral of (v_person - v_max)^+ (caught
    up at v_max - v_person once the person is slower). Out of the band once D - s0
    exceeds the band's reach: on its own line (``on_its_line``), sqrt(1.2^2 - d^2), the
    time of a robot that keeps its side; moving across (into the person's trail) the
    reach grows to at most 1.2 m, a lower bound no robot beats."""
    dt = np.diff(log.t, append=log.t[-1])
    speed = np.hypot(*np.gradient(log.person[:, :2], log.t, axis=0).T)
    i0 = int(np.argmax(speed > v_max))
    s0, d = log.robot[i0, :2] - log.person[i0, :2]
    gap = np.zeros(len(speed))
    for i in range(1, len(speed)):
        gap[i] = max(gap[i - 1] + (speed[i - 1] - v_max) * dt[i - 1], 0.0)
    reach = math.sqrt(COMFORT_BAND[1] ** 2 - d**2) if on_its_line else COMFORT_BAND[1]
    return float(np.sum(dt[gap - s0 > reach]))


@pytest.mark.parametrize("sensing", ["truth", "vicon", "amfitrack"])
def test_a_walker_faster_than_the_robot_is_out_of_band_only_as_long_as_physics_demands(sensing: str) -> None:
    sc = Scenario.from_dict({"name": "fast", "duration": MAX_DURATION, "side": "left",
                             "person": {"model": "script", "start": [0.0, 0.0, 0.0], "steps": FAST_WALK},
                             "robot": {"start_relative": [0.0, 1.0, 0.0]}})
    cfg = default_config()
    log = run_sensing(sc, cfg, sensing, seed=1, sensor=SensorParams(noise=0.03))
    t_uc = log.metrics().t_uc
    assert _outpaced_time(log, cfg.limits.v_max, on_its_line=False) > 5.0  # the walk does outpace the robot
    # the robot drives flat out behind them: no longer out than a robot keeping its line
    # (sensing adds its latency; the anticipation's detour into the person's trail and
    # back to the side costs up to 0.7 s more through VICON and AmfiTrack at 3 cm noise)
    # and never shorter than physics allows
    assert _outpaced_time(log, cfg.limits.v_max, on_its_line=False) <= t_uc
    assert t_uc <= _outpaced_time(log, cfg.limits.v_max, on_its_line=True) + (0.25 if sensing == "truth" else 1.5)
    rho = _rho(log)
    out = np.flatnonzero((rho < COMFORT_BAND[0]) | (rho > COMFORT_BAND[1]))
    # ... out once, behind them, and after catching up it stays beside: no overshoot
    # (one stretch, but for a graze of the band's edge, back in for under 0.1 s, on the way in)
    gaps = np.flatnonzero(np.diff(out) > 1)
    assert all(log.t[out[g + 1]] - log.t[out[g]] < 0.1 for g in gaps)
    assert np.min(rho) >= COMFORT_BAND[0] + 0.2
    assert _in_band_after(log, float(log.t[out[-1]]) + 0.01)


def test_bench_walks_missing_data_is_one_line_and_exit_2(tmp_path: Any) -> None:
    r = subprocess.run([sys.executable, "-m", "accompany_ros.cli", "bench", "walks", "--files",
                        str(tmp_path / "nope.txt")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "nope.txt" in r.stderr


@pytest.mark.slow
@needs_data
def test_bench_walks_json_shape_on_one_short_file(tmp_path: Any) -> None:
    # two hotel tracks in a file of their own keep this fast; the full bench is a benchmark
    data = np.loadtxt(HOTEL)
    keep = real_walks.select_tracks(HOTEL)[:1]
    f = tmp_path / "two.txt"
    np.savetxt(f, data[np.isin(data[:, 1], keep)], fmt="%.2f", delimiter="\t")
    assert real_walks.WALKS_METHODS == ("admittance", "pid", "vsm", "mpc")
    res = real_walks.walks([f], default_config(), "truth", workers=1, methods=("vsm", "mpc"), bound=True)
    assert res["tracks"] == 1 and len(res["runs"]) == 4 and len(res["bound_runs"]) == 2
    bound = res["bound"]
    for m in ("vsm", "mpc", real_walks.BOUND):
        s = res["methods"][m] if m != real_walks.BOUND else bound
        assert s["runs"] == 2 and 0.0 <= s["t_uc_zero_frac"] <= 1.0
        assert set(s["e_rms_median"]) == {"rho", "alpha", "beta"} and set(s["v_rms_median"]) == {"v", "w"}
        assert s["min_person_distance"] > 0.0
        assert sum(s["t_uc_by_situation"].values()) == pytest.approx(s["t_uc_sum"], abs=1e-9)
        assert 0.0 <= s["t_uc_far"] <= s["t_uc_sum"] + 1e-9 and s["far_excess_median"] >= 0.0
        assert 0.5 < s["time_in_band_frac"] <= 1.0  # the approach from 2 m is out of the band
        if m != real_walks.BOUND:
            assert s["gap_to_bound"] == pytest.approx(s["t_uc_sum"] - bound["t_uc_sum"])
    assert all(r["max_person_distance"] >= r["min_person_distance"] for r in res["runs"])
    by_side = {r["side"]: r["t_uc"] for r in res["bound_runs"]}
    assert all(r["t_uc_bound"] == by_side[r["side"]] for r in res["runs"])
    # the bound adds keys only: a method's figures are those of a run without it
    alone = real_walks.walks([f], default_config(), "truth", workers=1, methods=("vsm",))
    assert "bound" not in alone and "gap_to_bound" not in alone["methods"]["vsm"]
    with_bound = {k: v for k, v in res["methods"]["vsm"].items() if k != "gap_to_bound"}
    assert alone["methods"]["vsm"] == with_bound
    assert [{k: v for k, v in r.items() if k != "t_uc_bound"} for r in res["runs"] if r["method"] == "vsm"] == \
        alone["runs"]
    text = real_walks.format_walks(res)
    assert "gap to bound" in text and "time in band" in text and real_walks.BOUND in text


def test_table3_reports_the_steady_reduction() -> None:
    res = tables.table3(default_config(), accel_limit=False, workers=1)
    steady, full = res["v_rms_reduction_steady"], res["v_rms_reduction"]
    # the first command's jump from rest is charged to PID and VSM only: without it the
    # reduction is smaller, but admittance still moves more smoothly
    for b in ("pid", "vsm"):
        assert 0.0 < steady[b] < full[b]


def _person_path(t: Any, speed: Any, heading: Any) -> Any:
    """(N, 3) person poses walking at ``speed`` (N,) along ``heading`` (N,)."""
    dt = np.diff(t, prepend=t[0])
    return np.column_stack([np.cumsum(speed * np.cos(heading) * dt), np.cumsum(speed * np.sin(heading) * dt), heading])


def test_out_of_band_time_is_split_by_what_the_person_does() -> None:
    """A robot held 1 m to the person's left that drifts out to 1.3 m in four 1 s
    windows: before it first reached its place (approach), with the person standing,
    turning, and walking straight; each second lands in its own situation and the
    parts sum to T_uc."""
    t = np.arange(0.0, 40.0, 0.01)
    speed = np.where((t >= 10.0) & (t < 16.0), 0.0, 1.0)  # stands 10-16 s
    heading = np.where(t < 24.0, 0.0, np.minimum(t - 24.0, 0.8))  # turns 0.8 rad over 24-24.8 s
    person = _person_path(t, speed, heading)
    rho = np.full(len(t), 1.0)
    for t0 in (1.0, 13.0, 24.4, 33.0):  # approach, standing, turning, walking
        rho[(t >= t0) & (t < t0 + 1.0)] = 1.3
    lag = np.where(t < 3.0, 0.5, 0.0)  # in the band but behind its place (alpha) until 3 s
    a = heading + math.pi / 2 + lag
    robot = np.column_stack([person[:, 0] + rho * np.cos(a), person[:, 1] + rho * np.sin(a), heading])
    tr = real_walks.Trajectory(t=t, robot=robot, person=person, cmd=np.zeros((len(t), 2)))
    parts = real_walks.situations(tr)
    assert parts == pytest.approx({"approach": 1.0, "standing": 1.0, "turning": 1.0, "walking": 1.0}, abs=0.02)
    assert sum(parts.values()) == pytest.approx(tr.metrics().t_uc, abs=1e-9)


def test_too_far_counts_lagging_not_intruding() -> None:
    """A robot 1 m beside a walking person, drifting out to 1.35 m for 1 s and in to
    0.5 m for 0.5 s: the second is too far, the half second is not, and the farthest
    distance after the first entry into the band is 1.35 m."""
    t = np.arange(0.0, 20.0, 0.01)
    person = _person_path(t, np.ones(len(t)), np.zeros(len(t)))
    rho = np.full(len(t), 1.0)
    rho[t < 1.0] = 2.0  # the approach: not counted
    rho[(t >= 5.0) & (t < 6.0)] = 1.35
    rho[(t >= 10.0) & (t < 10.5)] = 0.5
    robot = np.column_stack([person[:, 0], person[:, 1] + rho, np.zeros(len(t))])
    tr = real_walks.Trajectory(t=t, robot=robot, person=person, cmd=np.zeros((len(t), 2)))
    t_far, farthest = real_walks.too_far(tr)
    assert t_far == pytest.approx(1.0, abs=0.02)
    assert tr.metrics().t_uc == pytest.approx(1.5, abs=0.02)
    assert farthest == pytest.approx(1.35)


def test_walks_set_overrides_the_shipped_parameters_and_checks_them() -> None:
    from accompany_ros.core.params import ParameterError

    sets = parse_sets(["rules.anticipate=true", "rho_d=1.1", "side=right"])
    assert sets == {"rules.anticipate": True, "rho_d": 1.1, "side": "right"}
    cfg = default_config(sets)
    assert cfg.rules.anticipate and cfg.rho_d == 1.1 and cfg.side == "right"
    assert not default_config().rules.anticipate  # shipped off
    assert cfg.admittance == default_config().admittance  # the rest as shipped
    with pytest.raises(ParameterError):
        default_config(parse_sets(["rho_d=9"]))  # out of range
    with pytest.raises(ParameterError):
        default_config(parse_sets(["rules.anticipat=true"]))  # unknown


def test_estimator_and_safety_sets_reach_a_sensed_run_and_a_bench_without_them_refuses_them() -> None:
    import argparse

    from accompany_ros.core.config import configured, group_sets
    from accompany_ros.core.errors import UsageError
    from accompany_ros.core.params import ParameterError
    from accompany_ros.harness.runner import amfitrack_estimator, estimator_params, safety_params

    args = argparse.Namespace(set=["estimator.direction_window=0", "rho_d=1.0", "safety.way_out_horizon=0"])
    assert group_sets(args, "estimator") == {"direction_window": 0}
    assert group_sets(args, "safety") == {"way_out_horizon": 0}
    assert configured(args, runs=("estimator", "safety")).rho_d == 1.0
    with pytest.raises(UsageError, match="estimator.direction_window"):
        configured(args, runs=("safety",))  # the true person: no estimator the name could reach
    with pytest.raises(UsageError, match="safety.way_out_horizon: this bench runs no safety limiter"):
        configured(args, runs=("estimator",))
    limiter = safety_params({"way_out_horizon": 0.0})
    assert limiter is not None and limiter.way_out_horizon == 0.0 and safety_params({}) is None
    with pytest.raises(ParameterError, match="safety: person_min"):
        safety_params({"person_min": -1.0})
    assert estimator_params("vicon", {}) is None  # the source's own tracker, as without --set
    amfi = estimator_params("amfitrack", {"direction_window": 0.0})
    assert amfi is not None and amfi.direction_window == 0.0
    assert amfi.accel_sigma == amfitrack_estimator().accel_sigma != estimator_params("vicon", {"turn_tau": 0.3}).accel_sigma
    with pytest.raises(ParameterError, match="estimator: direction_window"):
        estimator_params("vicon", {"direction_window": -1.0})
    sc = dataclasses.replace(tables.figure8_scenario(), duration=20.0)
    on = run_sensing(sc, default_config(), "vicon")
    off = run_sensing(sc, default_config(), "vicon", estimator={"direction_window": 0.0})
    assert np.max(np.abs(on.robot[:, :2] - off.robot[:, :2])) > 1e-6  # the chord rule switched off changes the walk
