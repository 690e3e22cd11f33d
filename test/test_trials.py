"""Table 4's trials simulated only where the post matters (:mod:`accompany_ros.harness.trials`)
give the same verdict, field for field, as full runs of the walk."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from accompany_ros.bench.tables import (
    OBSTACLE_RADIUS,
    TABLE4_METHODS,
    _trial,
    random_placements,
    snap_paper_placements,
    trial_walk,
)
from accompany_ros.core.config import default_config
from accompany_ros.harness.trials import ObstacleTrials


@pytest.mark.slow
@pytest.mark.parametrize("method", TABLE4_METHODS)
def test_verdicts_equal_full_runs(method: str) -> None:
    cfg = dataclasses.replace(default_config(), method="admittance", avoidance=method)
    trials = ObstacleTrials(trial_walk(cfg), cfg, True)
    # random placements (some near the figure-8's crossing, passed twice) and the paper's
    placements = random_placements(cfg, 6, 1) + snap_paper_placements(cfg)[::2]
    for x, y in placements:
        assert trials.verdict((x, y, OBSTACLE_RADIUS)) == _trial((cfg, (x, y), True)), (method, x, y)


def test_far_post_changes_nothing_and_walls_are_refused() -> None:
    cfg = default_config()
    sc = trial_walk(cfg)
    trials = ObstacleTrials(sc, cfg, True)
    far = trials.verdict((100.0, 100.0, OBSTACLE_RADIUS))  # never within reach: the obstacle-free walk itself
    assert far == _trial((cfg, (100.0, 100.0), True)) and not far.failed
    with pytest.raises(ValueError, match="without obstacles"):
        ObstacleTrials(sc.with_obstacles(np.array([[1.0, 1.0, 0.3]])), cfg, True)
