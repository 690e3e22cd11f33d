"""Process-graph tests: the real ``sim``, ``controller`` and ``record`` executables on a
private localhost ROS domain, in sim time and lockstep, evaluated from the recorded bag.

Tolerances for bag vs in-process runner (same scenario, VICON source): the node sees
noisy poses through the estimator, so the runs are close, not identical.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from accompany_ros.bench.graph import GraphBag, GraphRun, pick_domain, read_bag, run_graph
from accompany_ros.core.metrics import COMFORT_BAND, errors
from accompany_ros.core.params import ControllerConfig, config_dir, read_ros_params
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.harness.runner import run
from accompany_ros.sim.scenario import Scenario

# starts processes or a DDS graph; one worker runs the module (its fixture runs four graphs)
pytestmark = [pytest.mark.graph, pytest.mark.xdist_group("nodes_graph")]

CFG = ControllerConfig()
#: bag vs in-process (m, rad, s)
TOL_RHO_RMS = 0.03
TOL_T_CONVERGE = 2.0
TOL_T_UC = 0.5


#: AmfiTrack's range-dependent noise needs a smoother person track than VICON: the shipped overlay
AMFITRACK_ESTIMATOR = read_ros_params(config_dir() / "amfitrack.yaml", "controller")


def graph(tmp: Path, scenario: str, source: str, **kw: object) -> tuple[GraphRun, GraphBag]:
    if source == "amfitrack":
        kw["controller"] = {**AMFITRACK_ESTIMATOR, **kw.get("controller", {})}  # type: ignore[dict-item]
    r = run_graph(scenario, tmp, source=source, domain_id=pick_domain(), **kw)  # type: ignore[arg-type]
    assert r.returncodes["sim"] == 0, r.logs["sim"]
    assert not any(bad in "".join(r.logs.values()) for bad in ("Traceback", "[FATAL]")), r.logs
    return r, read_bag(r.bag, CFG)


def t_uc_after(data: Trajectory, t_from: float) -> float:
    rho = np.hypot(*(data.robot[:, :2] - data.person[:, :2]).T)
    out = (rho < COMFORT_BAND[0]) | (rho > COMFORT_BAND[1])
    return float(np.sum(out[data.t >= t_from]) * 0.01)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], tuple[GraphRun, GraphBag]]:
    out = {}
    for scenario, source in [("straight_left", "amfitrack"), ("straight_right", "vicon"),
                             ("straight_left", "vicon"), ("straight_right", "amfitrack")]:
        out[scenario, source] = graph(tmp_path_factory.mktemp(f"{scenario}_{source}"), scenario, source)
    return out


@pytest.mark.parametrize("scenario,source", [("straight_left", "amfitrack"), ("straight_right", "vicon"),
                                             ("straight_left", "vicon"), ("straight_right", "amfitrack")])
def test_converges_to_the_side(runs: dict[tuple[str, str], tuple[GraphRun, GraphBag]], scenario: str, source: str) -> None:
    _, bag = runs[scenario, source]
    data = bag.log
    side = scenario.split("_")[1]
    m = dataclasses.replace(data, side=side).metrics()
    assert m.converged, m.to_dict()
    assert m.e_rms["rho"] < 0.1 and m.e_rms["alpha"] < 0.2, m.to_dict()
    e = errors(data.robot, data.person, side, CFG.rho_d)
    assert abs(float(np.median(e[data.t > m.t_converge, 1]))) < 0.1  # on the requested side
    # both sources hold the strict T_uc == 0 since the inner-loop retune (kpv 5, kdv 0.5,
    # kpw 5, kdw 0.5) and the estimator's uncertainty-aware heading hold (0 s in 6 of 6
    # AmfiTrack runs, earlier up to 0.28 s)
    assert t_uc_after(data, m.t_converge) == 0.0
    assert m.collisions == 0


def test_bag_agrees_with_in_process_runner(runs: dict[tuple[str, str], tuple[GraphRun, GraphBag]]) -> None:
    _, bag = runs["straight_left", "vicon"]
    data = bag.log
    sc = Scenario.load(Path(__file__).parents[1] / "config" / "scenarios" / "straight_left.yaml")
    ref = run(sc, CFG).metrics()
    got = dataclasses.replace(data, side="left").metrics()
    assert bag.counts["/odom"] == bag.counts["/cmd_vel"] - 1 or abs(bag.counts["/odom"] - bag.counts["/cmd_vel"]) <= 2
    assert abs(got.t_converge - ref.t_converge) < TOL_T_CONVERGE, (got.to_dict(), ref.to_dict())
    assert abs(got.e_rms["rho"] - ref.e_rms["rho"]) < TOL_RHO_RMS
    assert abs(got.t_uc - ref.t_uc) < TOL_T_UC
    assert got.collisions == ref.collisions == 0
    assert abs(got.duration_s - ref.duration_s) < 0.05


def test_no_collision_with_a_post_by_the_path(tmp_path: Path) -> None:
    sc = yaml.safe_load((Path(__file__).parents[1] / "config" / "scenarios" / "straight_left.yaml").read_text())
    sc.update(duration=14.0, obstacles=[[8.0, 1.3, 0.3]])  # passed at about 8 s
    f = tmp_path / "post.yaml"
    f.write_text(yaml.safe_dump(sc))
    _, bag = graph(tmp_path / "run", str(f), "vicon")
    m = dataclasses.replace(bag.log, side="left").metrics()
    assert m.collisions == 0 and m.min_obstacle_clearance > 0.0, m.to_dict()
    assert "avoiding" in {s for _, s in bag.states} or m.min_obstacle_clearance < CFG.bd.d_s


def test_person_lost_for_3s_stops_and_resumes_smoothly(tmp_path: Path) -> None:
    blackout = (6.0, 3.0)
    _, bag = graph(tmp_path, "straight_left", "vicon",
                    sim={"blackout_start": blackout[0], "blackout_duration": blackout[1]})
    data = bag.log
    lim = CFG.limits
    dt = np.diff(data.t)
    acc = np.abs(np.diff(data.cmd[:, 0])) / dt
    # no command spike anywhere, including the stop and the resume
    assert acc.max() <= lim.a_max + 1e-6, acc.max()
    assert (np.abs(np.diff(data.cmd[:, 1])) / dt).max() <= lim.dw_max + 1e-6
    t_lost = blackout[0] + 0.5 + 1.5 / 1.0 + 0.2  # person_timeout + v_max / stop_a + margin
    stopped = (data.t > t_lost) & (data.t < blackout[0] + blackout[1])
    assert np.abs(data.cmd[stopped]).max() < 1e-9
    assert "person_lost" in {s for _, s in bag.states}
    assert data.cmd[data.t > data.t[-1] - 2.0, 0].mean() > 0.5  # walking along again
    assert math.isfinite(float(data.cmd.sum()))
