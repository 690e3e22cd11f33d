"""The person-model estimators (evaluate/person_model.py) on synthetic tracks with known
motion, and ``accompany bench person-model``'s one-line errors on bad input. Fast, no
data needed."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from accompany_ros import cli
from accompany_ros.bench.person_fit import person_model_files
from accompany_ros.core.errors import AccompanyError
from accompany_ros.evaluate import person_model as pm
from accompany_ros.sim.person import STANDING, WALKING

DT = 0.4  # ETH/UCY: frame step 10 = 0.4 s
FINE = 0.002  # integration step of the synthetic motions, s
CFG = pm.Settings(standing=STANDING, walking=WALKING)


def _track(duration: float, speed: Callable[[float], float], heading: Callable[[float], float]) -> np.ndarray:
    """Positions at 2.5 Hz of a person with the given speed and walking direction over time."""
    t = np.arange(0.0, duration, FINE)
    v = np.array([speed(x) for x in t])
    th = np.array([heading(x) for x in t])
    xy = np.column_stack([np.cumsum(v * np.cos(th)) * FINE, np.cumsum(v * np.sin(th)) * FINE])
    return xy[:: round(DT / FINE)]


def _figures(*tracks: np.ndarray) -> dict[str, Any]:
    """The pooled figures of one scene of these tracks."""
    scene = {tid: (np.arange(len(xy)) * DT, xy) for tid, xy in enumerate(tracks)}
    return pm.person_model({"synthetic": scene}, CFG)["pooled"]


def _write(path: Path, tracks: list[np.ndarray]) -> Path:
    rows = [f"{10 * k}\t{tid + 1}\t{x:.4f}\t{y:.4f}" for tid, xy in enumerate(tracks) for k, (x, y) in enumerate(xy)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_a_constant_speed_walker_has_its_speed_and_no_acceleration_turn_or_stop() -> None:
    xy = _track(30.0, lambda t: 1.3, lambda t: 0.7)
    res = _figures(xy)
    assert res["speed"]["walking"]["p50"] == pytest.approx(1.3, abs=0.01)
    assert res["speed"]["walking"]["p99"] == pytest.approx(1.3, abs=0.01)
    assert res["acceleration"]["speed_up"]["p99"] < 0.02
    assert res["turn_rate"][2]["p99"] < 0.02  # the 1.0-1.4 m/s bin
    assert res["stops"]["count"] == 0 and res["walk_off"]["count"] == 0
    assert res["reach"]["1.0"]["cv_error"]["p99"] < 0.01


def _stop_and_walk_off(angle: float, accel: float) -> np.ndarray:
    """Walk +x at 1.2 m/s for 10 s, brake at 1 m/s^2 to a stand, stand 5 s, then walk off
    at ``angle`` from +x at ``accel`` up to 1.2 m/s and walk on for 10 s."""
    t_stop = 10.0 + 1.2
    t_go = t_stop + 5.0

    def speed(t: float) -> float:
        if t < 10.0:
            return 1.2
        if t < t_go:
            return max(1.2 - (t - 10.0), 0.0)
        return min(accel * (t - t_go), 1.2)

    return _track(t_go + 1.2 / accel + 10.0, speed, lambda t: 0.0 if t < t_go else angle)


def test_a_walk_off_at_a_known_angle_and_acceleration_is_recovered() -> None:
    accel = 0.5
    res = _figures(_stop_and_walk_off(math.radians(60.0), accel))
    wo = res["walk_off"]
    assert res["stops"]["count"] == 1 and wo["count"] == 1 and wo["angle"]["count"] == 1
    assert wo["angle"]["p50"] == pytest.approx(60.0, abs=3.0)
    assert wo["angle"]["turn_about_frac"] == 0.0
    assert wo["peak_accel"]["p50"] == pytest.approx(accel, abs=0.05)
    # 0.2 -> 0.8 m/s at 0.5 m/s^2 takes 1.2 s
    assert wo["time_to_speed"]["p50"] == pytest.approx(0.6 / accel, abs=0.1)
    assert wo["time_to_speed_raw"]["p50"] == pytest.approx(0.6 / accel, abs=0.05)
    for h in pm.HORIZONS:  # from the 0.2 m/s crossing: 0.2 t + a t^2 / 2
        known = 0.2 * h + 0.5 * accel * h * h
        assert res["reach"][str(h)]["from_standing_raw"]["p95"] == pytest.approx(known, abs=0.02)
        # the centred smoother starts the walk-off early: its reach is a lower bound
        assert 0.85 * known < res["reach"][str(h)]["from_standing"]["p95"] < known
    assert pm.recommended(res, CFG)["walk_off_accel"] == pytest.approx(accel, abs=0.05)
    # the stand: 5 s plus 0.2 s braking below 0.2 m/s and 0.4 s accelerating to it
    assert res["stops"]["stand_s"]["p50"] == pytest.approx(5.6, abs=0.3)
    assert res["stops"]["peak_decel"]["p50"] == pytest.approx(1.0, abs=0.25)
    assert res["stops"]["time_from_speed_raw"]["p50"] == pytest.approx(0.6, abs=0.1)  # 0.8 -> 0.2 m/s at 1 m/s^2


def test_a_walk_off_back_the_way_they_came_is_a_turn_about() -> None:
    res = _figures(_stop_and_walk_off(math.radians(-170.0), 1.0))
    assert res["walk_off"]["angle"]["p50"] == pytest.approx(170.0, abs=3.0)
    assert res["walk_off"]["angle"]["turn_about_frac"] == 1.0
    assert res["walk_off"]["peak_accel"]["p50"] == pytest.approx(1.0, abs=0.15)
    # 1 m/s^2 to 1.2 m/s: 0.2 + 0.5 in the first second
    assert res["reach"]["1.0"]["from_standing_raw"]["p95"] == pytest.approx(0.7, abs=0.03)


def test_a_constant_turn_gives_its_turn_rate_and_heading_change() -> None:
    v, radius = 1.2, 2.0
    omega = v / radius
    xy = _track(40.0, lambda t: v, lambda t: omega * t)
    res = _figures(xy)
    rate = res["turn_rate"][2]  # 1.0-1.4 m/s
    assert rate["samples"] > 50
    assert rate["p95"] == pytest.approx(omega, rel=0.03)
    assert res["lateral_accel"]["p99"] == pytest.approx(v * omega, rel=0.03)
    for span in pm.HEADING_SPANS:
        assert res["heading_change"][str(span)]["p99"] == pytest.approx(math.degrees(omega * span), rel=0.03)
    assert res["stops"]["count"] == 0


def test_the_speed_histogram_dip_lies_between_standing_and_walking() -> None:
    rng = np.random.default_rng(1)
    speeds = np.concatenate([np.abs(rng.normal(0.03, 0.03, 2000)), rng.normal(1.2, 0.2, 4000)])
    dip = pm.histogram_dip(speeds.tolist())
    assert dip is not None and 0.15 < dip["dip"] < 0.7 and dip["dip_depth"] < 0.05
    assert pm.histogram_dip(rng.normal(1.2, 0.2, 4000).tolist()) is None  # nobody stands: no dip


def test_statistics_pool_over_files_and_use_every_track_with_enough_samples(tmp_path: Path) -> None:
    a = _write(tmp_path / "a.txt", [_track(20.0, lambda t: 1.0, lambda t: 0.0), np.zeros((3, 2))])
    b = _write(tmp_path / "b.txt", [_track(20.0, lambda t: 1.6, lambda t: 0.0)])
    res = person_model_files([a, b])
    assert res["scenes"]["a.txt"]["tracks"] == 1 and res["scenes"]["a.txt"]["tracks_skipped"] == 1
    assert res["pooled"]["tracks"] == 2
    assert res["pooled"]["samples"] == res["scenes"]["a.txt"]["samples"] + res["scenes"]["b.txt"]["samples"]
    assert res["recommended"]["max_walking_speed"] == pytest.approx(1.6, abs=0.01)
    assert res["recommended_max_over_scenes"]["max_walking_speed"] == pytest.approx(1.6, abs=0.01)
    # left out, the faster scene is not covered by the slower one's set, and the other way round
    assert res["held_out"]["b.txt"]["walking speed (p99)"] == 0.0
    assert res["held_out"]["a.txt"]["walking speed (p99)"] == 1.0
    assert "| pooled |" in pm.format_person_model(res).splitlines()[0]


@pytest.mark.parametrize("content", [None, "", "0\t1\t0.0\t0.0\n10\t1\t0.1\t0.0\n", "1 2 3\n"])
def test_bad_input_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | None) -> None:
    path = tmp_path / "people.txt"
    if content is not None:
        path.write_text(content)
    with pytest.raises(AccompanyError):
        person_model_files([path])
    assert cli.main(["bench", "person-model", "--files", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("accompany: ") and err.count("\n") == 1


def test_an_even_window_is_refused() -> None:
    scene = {1: (np.arange(50) * DT, _track(20.0, lambda t: 1.0, lambda t: 0.0))}
    with pytest.raises(pm.PersonDataError, match="odd"):
        pm.person_model({"walk": scene}, pm.Settings(STANDING, WALKING, window=4))
