"""A run-time ``side`` change (a peer's set_parameters), measured in-process through the
robot's whole chain: the time until the robot is beside the person on the new side, and
its closest approach to them meanwhile.

The robot goes round the person's back (rule side_change_behind: tandem, then beside on
the new side). Measured (VICON sensing): on a straight walk at 1 m/s 4.75 s and never
nearer than 0.98 m (seeds 0-2); on the figure-8 4.5-5.3 s, 0.90 m; beside a standing
person 4.8 s, 0.71 m. Straight to the new slot (the rule off) the robot crossed the
walking person's front, held off at 0.567 m, and took 12.9-18.4 s."""

from __future__ import annotations

import functools
from typing import Any

import pytest

from accompany_ros.bench.side_change import side_change
from accompany_ros.core.behaviour import without
from accompany_ros.core.config import default_config
from accompany_ros.runtime.safety import SafetyParams
from accompany_ros.sim.scenario import Scenario

#: what the issue asks of a side change
COMPLETE_WITHIN = 8.0  # s
NEVER_NEARER = 0.6  # m

#: one worker runs the module: three tests judge the one straight-walk change (a deterministic run)
pytestmark = pytest.mark.xdist_group("side_change")


def _straight() -> Scenario:
    return Scenario.from_dict({"name": "straight_long", "duration": 40.0, "side": "left",
                               "person": {"model": "straight", "speed": 1.0, "start": [1.0, 0.0, 0.0]},
                               "robot": {"start_relative": [0.0, 1.0, 0.0]}})


@functools.cache
def _straight_change() -> dict[str, Any]:
    """The side change 8 s into the straight walk with the shipped configuration."""
    return side_change(_straight(), default_config(), 8.0)


@pytest.mark.slow
@pytest.mark.parametrize("at", [8.0, 16.0, 24.0])
def test_a_side_change_on_the_figure8_completes_in_time_and_keeps_its_distance(at: float) -> None:
    r = side_change(Scenario.load_named("figure8"), default_config(), at)
    assert r["t_complete"] is not None and r["t_complete"] <= COMPLETE_WITHIN, r
    assert r["min_person_distance"] >= NEVER_NEARER, r


def test_a_side_change_on_a_straight_walk_never_breaks_the_safety_bound() -> None:
    r = _straight_change()
    assert r["t_complete"] is not None and r["min_person_distance"] >= SafetyParams().person_min, r


def test_a_side_change_on_a_straight_walk_completes_in_time_and_keeps_its_distance() -> None:
    r = _straight_change()
    assert r["t_complete"] is not None and r["t_complete"] <= COMPLETE_WITHIN, r
    assert r["min_person_distance"] >= NEVER_NEARER, r


def test_a_side_change_goes_round_the_back_only_with_its_rule() -> None:
    """Switched off, the controller starts over on the new side and crosses the walking
    person's front: slower and nearer than round their back."""
    off = side_change(_straight(), without(default_config(), "side_change_behind"), 8.0)
    on = _straight_change()
    assert off["min_person_distance"] < NEVER_NEARER <= on["min_person_distance"], (off, on)
    assert off["t_complete"] is None or off["t_complete"] > on["t_complete"], (off, on)


def test_a_side_change_beside_a_standing_person_completes_in_time() -> None:
    sc = Scenario.from_dict({"name": "stand", "duration": 40.0, "side": "left",
                             "person": {"model": "script", "start": [0.0, 0.0, 0.0],
                                        "steps": [["walk", 6.0, 1.0], ["stand", 30.0]]},
                             "robot": {"start_relative": [0.0, 1.0, 0.0]}})
    r = side_change(sc, default_config(), 15.0)
    assert r["t_complete"] is not None and r["t_complete"] <= COMPLETE_WITHIN, r
    assert r["min_person_distance"] >= NEVER_NEARER, r
