"""``accompany bench step``: the in-process runner's cost per control step.

What is timed: each call of :meth:`accompany_ros.harness.runner.InProcessRun.step`, i.e. one
control period of :func:`~accompany_ros.harness.runner.run` (person model state, controller
step with its avoidance term and limiter, base integration, the log row), with
``time.perf_counter_ns`` around the call. Scenario loading, the controller's construction
and the metrics are not timed. A run that ends before ``--steps`` is restarted from a
fresh :class:`InProcessRun`, so any number of steps can be sampled.

``real_time_factor`` = simulated time / timed wall time (the mean step against the
control period ``1 / rate_hz``), on one core. ``compiled``: whether the step ran the
mypyc-compiled modules (:mod:`accompany_ros.core._compiled`; ``make`` builds them).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any

import numpy as np

import accompany_ros
from accompany_ros.core.config import default_config
from accompany_ros.core.errors import UsageError
from accompany_ros.core.params import ControllerConfig
from accompany_ros.harness.runner import InProcessRun
from accompany_ros.sim.scenario import Scenario

DEFAULT_SCENARIO = "figure8_obstacles"


@dataclasses.dataclass(frozen=True)
class StepCost:
    scenario: str
    steps: int
    p50_us: float
    p99_us: float
    real_time_factor: float
    compiled: bool

    def to_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "steps": self.steps,
                "us_per_step": {"p50": self.p50_us, "p99": self.p99_us},
                "real_time_factor": self.real_time_factor, "compiled": self.compiled}


def step_cost(sc: Scenario, cfg: ControllerConfig, steps: int | None = None) -> StepCost:
    """Time ``steps`` runner steps of ``sc`` (default: one whole run)."""
    sim = InProcessRun(sc, cfg)
    total = sim.n if steps is None else steps
    ns = np.empty(total, dtype=np.int64)
    i = 0
    clock = time.perf_counter_ns
    for k in range(total):
        if i == sim.n:
            sim, i = InProcessRun(sc, cfg), 0
        t0 = clock()
        sim.step(i)
        ns[k] = clock() - t0
        i += 1
    us = ns / 1e3
    return StepCost(sc.name, total, float(np.percentile(us, 50)), float(np.percentile(us, 99)),
                    total * sim.dt / (float(ns.sum()) / 1e9), accompany_ros.COMPILED)


def add_step_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO, help="scenario file or shipped name")
    parser.add_argument("--steps", type=int, default=None, help="timed steps (default: one whole run)")
    parser.set_defaults(func=run_step)


def run_step(args: argparse.Namespace) -> int:
    if args.steps is not None and args.steps < 1:
        raise UsageError("--steps must be at least 1")
    res = step_cost(Scenario.load_named(args.scenario), default_config(), args.steps)
    if args.json:
        print(json.dumps(res.to_dict()))
    else:
        print(f"{res.scenario}: {res.steps} steps, p50 {res.p50_us:.1f} us, p99 {res.p99_us:.1f} us per step, "
              f"{res.real_time_factor:.0f}x real time on one core ({accompany_ros.BUILD})")
    return 0
