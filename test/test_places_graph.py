"""Process graph, laser only (issue 14): the sim publishes a LaserScan of a corridor and a
post and no obstacle centres; the controller sees them only through its scan perception."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from accompany_ros.bench.graph import pick_domain, read_bag, run_graph
from accompany_ros.core.accompany import zeta_arrays
from accompany_ros.core.params import ControllerConfig
from accompany_ros.sim.scenario import Scenario

pytestmark = pytest.mark.graph  # starts processes or a DDS graph

CFG = ControllerConfig()


def test_laser_only_corridor_and_post(tmp_path: Path) -> None:
    sc = Scenario.load_named("corridor_post_scan")
    r = run_graph("corridor_post_scan", tmp_path, source="vicon", domain_id=pick_domain(),
                  controller={"scan_topic": "scan"})
    assert r.returncodes["sim"] == 0, r.logs["sim"]
    assert "Traceback" not in "".join(r.logs.values()), r.logs
    data = read_bag(r.bag, CFG)
    assert data.counts.get("/obstacles", 0) == 0  # no centres: the scan is all it had
    log = data.log
    log.obstacles, log.walls = sc.obstacles, sc.walls
    m = log.metrics()
    assert m.collisions == 0
    assert m.min_obstacle_clearance > 0.0
    assert log.person[-1, 0] > 20.0  # the walk went past the post
    z = zeta_arrays(log.robot[-1:], log.person[-1:])[0]
    assert abs(z[0] - CFG.rho_d) < 0.2 and abs(z[1] - math.pi / 2) < 0.35  # back beside, on the left
    passing = (log.person[:, 0] > 15.0) & (log.person[:, 0] < 19.0)
    assert np.all(np.hypot(*(log.robot[passing, :2] - log.person[passing, :2]).T) > 0.45)
