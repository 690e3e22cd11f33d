"""``accompany bench faults``: the controller under sensing faults, clean vs. faulty.

In-process, not the process graph (a graph run costs ~10 s of wall time per minute of
sim; the sweep needs ~50 runs): :func:`accompany_ros.harness.runner.run_sensed` runs the sim
world's person-pose source with its faults (dropout, latency and jitter, noise, range
limit...) into the same runtime pipeline the ``controller`` node runs (gates, placement
at the stamp, estimator, supervisor, control law, safety limiter). The metrics use the
true person. Only DDS transport is left out.

Reported, clean vs. faulty (default 30 % random dropout, 100 ms latency, 3 cm noise):

* T_uc after convergence of the admittance controller on the figure-8 and the straight
  walk (time out of the 0.6-1.2 m comfort band after the run's convergence time, s),
  per seed; must be 0.
* P_fail on Table 4-style random placements (``tables.random_placements``), BD avoidance;
  must be within 5 points of the clean run.

The person's final stop is part of the T_uc window: a tracker that overshoots the stop
must not turn the walking direction round (it did: the robot, which may not reverse,
drove round the person to the other side; see ``runtime.estimator.TurnTracker``).
``t_uc_walking`` reports the walk without that final stop.

Exit status 1 if a criterion fails, 2 for a bad argument.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time
from typing import Any

import numpy as np

from accompany_ros.bench import tables
from accompany_ros.bench.pool import pool_map
from accompany_ros.core.config import add_set_argument, configured, group_sets
from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.metrics import COMFORT_BAND, compute, sample_dt, trial_verdict
from accompany_ros.core.params import ControllerConfig
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.harness.runner import estimator_params, run_sensed, safety_params
from accompany_ros.runtime.estimator import EstimatorParams
from accompany_ros.runtime.safety import SafetyParams
from accompany_ros.sim.world import SOURCES, SensorParams

#: P_fail may differ from the clean run by at most this much (fraction)
PFAIL_TOLERANCE = 0.05


class FaultsError(AccompanyError):
    """A bad argument of the fault sweep."""


@dataclasses.dataclass(frozen=True)
class Faults:
    dropout: float = 0.3  # probability a pose sample is lost
    latency: float = 0.1  # s
    jitter: float = 0.0  # s
    noise: float = 0.03  # m

    def sensor(self, source: str, on: bool) -> SensorParams:
        if not on:
            return SensorParams(source=source)
        return SensorParams(source=source, dropout=self.dropout, latency=self.latency, jitter=self.jitter,
                            noise=self.noise)


def t_uc_after_convergence(log: Trajectory, t_end: float = math.inf) -> tuple[bool, float, float]:
    """(converged, T_converge, time out of the comfort band after it and before ``t_end``) in s."""
    m = compute(log.t, log.robot, log.person, log.cmd, log.side, log.rho_d, None, log.robot_radius)
    rho = np.hypot(*(log.robot[:, :2] - log.person[:, :2]).T)
    out = ((rho < COMFORT_BAND[0]) | (rho > COMFORT_BAND[1])) & (log.t >= log.t[0] + m.t_converge) & (log.t <= t_end)
    return m.converged, m.t_converge, float(np.sum(sample_dt(log.t)[out]))


@dataclasses.dataclass(frozen=True)
class FollowRun:
    """One following run of the sweep (figure-8 or straight walk, one fault seed)."""

    scenario: str
    seed: int
    converged: bool
    t_converge: float  # s
    t_uc_after: float  # s out of the comfort band after convergence
    t_uc_walking: float  # the same without the person's final stop


@dataclasses.dataclass(frozen=True)
class SweepArm:
    """The clean or the faulty half of the sweep."""

    follow: list[FollowRun]
    p_fail: float  # fraction of the placements

    @property
    def t_uc_after_max(self) -> float:
        return max(r.t_uc_after for r in self.follow)

    @property
    def t_uc_walking_max(self) -> float:
        return max(r.t_uc_walking for r in self.follow)

    @property
    def all_converged(self) -> bool:
        return all(r.converged for r in self.follow)

    def to_dict(self) -> dict[str, Any]:
        return {"follow": [dataclasses.asdict(r) for r in self.follow], "t_uc_after_max": self.t_uc_after_max,
                "t_uc_walking_max": self.t_uc_walking_max, "all_converged": self.all_converged,
                "p_fail": self.p_fail}


@dataclasses.dataclass(frozen=True)
class SweepResult:
    source: str
    faults: Faults
    trials: int
    seed: int
    clean: SweepArm
    faulty: SweepArm
    elapsed_s: float = 0.0
    runner: str = "in-process (SimWorld sensing + runtime pipeline: gates, estimator, supervisor, controller, safety)"

    @property
    def passed(self) -> dict[str, bool]:
        c, f = self.clean, self.faulty
        return {"t_uc_after_zero": f.t_uc_after_max == 0.0 and c.t_uc_after_max == 0.0,
                "p_fail_within_5_points": abs(f.p_fail - c.p_fail) <= PFAIL_TOLERANCE + 1e-12}

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "faults": dataclasses.asdict(self.faults), "trials": self.trials,
                "seed": self.seed, "runner": self.runner, "clean": self.clean.to_dict(),
                "faulty": self.faulty.to_dict(), "pass": self.passed, "elapsed_s": self.elapsed_s}


#: what each run takes beyond the scenario: the tracker and the safety limiter (None: shipped)
Parts = tuple[EstimatorParams | None, SafetyParams | None]


def _follow_job(job: tuple[str, ControllerConfig, SensorParams, int, Parts]) -> FollowRun:
    name, cfg, sensor, seed, (est, saf) = job
    sc = tables.figure8_scenario() if name == "figure8" else tables.straight_scenario("left", (0.0, 2.0, 0.0))
    log = run_sensed(sc, cfg, sensor, seed, est, saf)
    conv, t_conv, t_uc = t_uc_after_convergence(log)
    # the walk alone, without the person's final stop (see the module notes)
    t_uc_walk = t_uc_after_convergence(log, sc.person_model().duration)[2]
    return FollowRun(name, seed, conv, round(t_conv, 2), t_uc, t_uc_walk)


def _trial_job(job: tuple[ControllerConfig, tuple[float, float], SensorParams, int, Parts]) -> bool:
    cfg, xy, sensor, seed, (est, saf) = job
    sc = tables.trial_scenario(cfg, xy)
    log = run_sensed(sc, cfg, sensor, seed, est, saf)
    return trial_verdict(log.t, log.robot, log.person, log.side, log.rho_d, sc.obstacles, log.robot_radius).failed


def sweep(cfg: ControllerConfig, faults: Faults, source: str, trials: int, seed: int, seeds: int,
          workers: int, estimator: dict[str, Any] | None = None, safety: dict[str, Any] | None = None
          ) -> SweepResult:
    """The clean and the faulty arm; ``estimator`` and ``safety`` override the person
    tracker's and the safety limiter's parameters."""
    cfg = dataclasses.replace(cfg, method="admittance")
    est = (estimator_params(source, estimator), safety_params(safety))
    placements = tables.random_placements(cfg, trials, seed)
    arms = {}
    for label, on in (("clean", False), ("faulty", True)):
        sensor = faults.sensor(source, on)
        follow = [(name, cfg, sensor, seed + k, est) for name in ("figure8", "straight") for k in range(seeds)]
        rows = pool_map(_follow_job, follow, workers)
        fails = pool_map(_trial_job, [(cfg, p, sensor, seed + i, est) for i, p in enumerate(placements)], workers)
        arms[label] = SweepArm(rows, sum(fails) / len(fails))
    return SweepResult(source, faults, trials, seed, arms["clean"], arms["faulty"])


def format_sweep(res: SweepResult) -> str:
    fl = res.faults
    lines = [f"Fault sweep ({res.runner}, {res.source}): faulty = {fl.dropout:.0%} dropout, "
             f"{fl.latency * 1e3:.0f} ms latency (+{fl.jitter * 1e3:.0f} ms jitter), {fl.noise * 100:.0f} cm noise",
             f"{'':8} {'T_uc after conv. max [s]':>25} {'(walking only)':>15} {'converged':>10} {'P_fail':>7}"
             f"  ({res.trials} placements)"]
    for label, r in (("clean", res.clean), ("faulty", res.faulty)):
        lines.append(f"{label:8} {r.t_uc_after_max:25.2f} {r.t_uc_walking_max:15.2f} {str(r.all_converged):>10} "
                     f"{r.p_fail:7.0%}")
    for label, r in (("clean", res.clean), ("faulty", res.faulty)):
        per = "  ".join(f"{f.scenario}#{f.seed} conv {f.t_converge:.1f} s T_uc {f.t_uc_after:.2f}" for f in r.follow)
        lines.append(f"  {label}: {per}")
    lines.append("pass: " + ", ".join(f"{k}={v}" for k, v in res.passed.items()))
    return "\n".join(lines)


def add_faults_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--trials", type=int, default=20, help="random obstacle placements for P_fail")
    parser.add_argument("--seed", type=int, default=1, help="placement and fault seed")
    parser.add_argument("--seeds", type=int, default=3, help="fault seeds per following scenario")
    parser.add_argument("--source", choices=SOURCES, default="vicon", help="person pose source")
    parser.add_argument("--dropout", type=float, default=0.3, help="probability a pose sample is lost")
    parser.add_argument("--latency", type=float, default=0.1, help="added pose latency (s)")
    parser.add_argument("--jitter", type=float, default=0.0, help="standard deviation of the latency (s)")
    parser.add_argument("--noise", type=float, default=0.03, help="added Gaussian pose noise (m)")
    parser.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    add_set_argument(parser)
    parser.set_defaults(func=run_faults)


def run_faults(args: argparse.Namespace) -> int:
    if args.trials < 1 or args.seeds < 1:
        raise FaultsError("--trials and --seeds must be at least 1")
    if not (0.0 <= args.dropout < 1.0) or args.latency < 0.0 or args.jitter < 0.0 or args.noise < 0.0:
        raise FaultsError("--dropout must be in [0, 1), --latency, --jitter and --noise >= 0")
    faults = Faults(args.dropout, args.latency, args.jitter, args.noise)
    workers = args.workers or (os.cpu_count() or 1)
    t0 = time.perf_counter()
    res = sweep(configured(args, runs=("estimator", "safety")), faults, args.source, args.trials, args.seed, args.seeds,
                workers, group_sets(args, "estimator"), group_sets(args, "safety"))
    res = dataclasses.replace(res, elapsed_s=round(time.perf_counter() - t0, 1))
    print(json.dumps(res.to_dict()) if args.json else format_sweep(res) + f"\n({res.elapsed_s} s on {workers} workers)")
    return 0 if all(res.passed.values()) else 1
