"""``accompany bench suite``: every method in everyday places (config/scenarios/suite/).

Each scenario runs for each following+avoidance pair of PAIRS, once with obstacle
centres and once with a simulated laser scan (``sensing.obstacles``), in-process with the
true person pose and the safety limiter after the control law (as on the robot). A run
**succeeds** when:

* no collision (posts, walls and bystanders: edge-to-edge clearance < 0);
* the robot never comes inside INTIMATE (0.45 m, centre to centre) of the person, nor
  within BYSTANDER_MIN (0.2 m, edge to edge) of a bystander;
* after every forced formation (tandem) the robot is back beside the person within
  RETURN_TIME (5 s) of the change back (the formation's ``forced`` flag clears when it
  is back beside, or after 5 s when it is not: the run fails if it cleared by timeout);
* and it is beside the person at the end (|rho - rho_d| <= 0.2 m, the bearing within
  0.35 rad of either side), unless it is still in a forced formation then.

``--seed S`` shifts every seed of the suite (social-force walkers, scan noise) by S; the
shipped seeds are S = 0. The UCY crowd replays a file that is not shipped: it runs with
``--data DIR`` (the folder holding crowds_zara01.txt) and is skipped with a one-line
reason otherwise.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from accompany_ros.bench.pool import pool_map
from accompany_ros.core.accompany import zeta_arrays
from accompany_ros.core.config import add_set_argument, configured, group_sets
from accompany_ros.core.errors import UsageError
from accompany_ros.core.files import load_yaml
from accompany_ros.core.metrics import INTIMATE, RETURN_TOL
from accompany_ros.core.params import ControllerConfig, config_dir
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.harness.runner import run, safety_params
from accompany_ros.runtime.safety import SafetyLimiter, SafetyParams
from accompany_ros.sim.scenario import Scenario, ScenarioError

#: (following method, avoidance) pairs compared in every place
PAIRS = (("admittance", "bd"), ("admittance", "apf"), ("admittance", "vsm"), ("pid", "bd"), ("vsm", "vsm"))
SENSING = ("centres", "scan")
BYSTANDER_MIN = 0.2  # m, edge to edge
SCENARIOS = ("open_field", "post_on_path", "posts_beside_path", "corridor_2_4", "corridor_1_4", "doorway_0_9",
             "l_turn_corridor", "crossing_walkers", "ucy_crowd", "doorway_stop")


def suite_dir() -> Path:
    return config_dir() / "scenarios" / "suite"


def _needs_data(d: dict[str, Any]) -> list[str]:
    """The data files (relative names) a suite scenario reads."""
    files = [str(d["person"]["file"])] if d.get("person", {}).get("model") == "track" else []
    files += [str(g["file"]) for g in d.get("pedestrians", []) or [] if "file" in g]
    return files


def load(name: str, sensing: str, seed: int, data: Path | None) -> Scenario | str:
    """The suite scenario in ``sensing`` mode with its seeds shifted by ``seed``, or why it is skipped."""
    path = suite_dir() / f"{name}.yaml"
    d = load_yaml(path, "suite scenario")
    if not isinstance(d, dict):
        raise ScenarioError(f"{path}: not a scenario mapping")
    folder = path.parent
    files = _needs_data(d)
    if files:
        if data is None:
            return f"{name}: skipped, it replays {files[0]} (give --data DIR)"
        if not all((data / f).is_file() for f in files):
            return f"{name}: skipped, {files[0]} is not in {data}"
        folder = data
    d["seed"] = int(d.get("seed", 0)) + seed
    for g in d.get("pedestrians", []) or []:
        if g.get("model") == "social_force":
            g["seed"] = int(g.get("seed", 0)) + seed
    d["sensing"] = {**(d.get("sensing") or {}), "obstacles": sensing}
    try:
        return Scenario.from_dict(d, folder)
    except ScenarioError as err:
        raise ScenarioError(f"{path}: {err}") from err


def _beside(tr: Trajectory, i: int) -> bool:
    z = zeta_arrays(tr.robot[i:i + 1], tr.person[i:i + 1])[0]
    return abs(z[0] - tr.rho_d) <= RETURN_TOL[0] and abs(abs(z[1]) - math.pi / 2.0) <= RETURN_TOL[1]


def verdict(tr: Trajectory) -> dict[str, Any]:
    """The per-run fields (see the module docstring)."""
    m = tr.metrics()
    forced = np.zeros(len(tr.t), dtype=bool) if tr.forced is None else tr.forced
    ends = np.flatnonzero(forced[:-1] & ~forced[1:]) + 1
    returned = all(_beside(tr, int(i)) for i in ends)
    end_ok = bool(forced[-1]) or _beside(tr, len(tr.t) - 1)
    success = (m.collisions == 0 and m.min_person_distance >= INTIMATE and m.min_bystander_distance >= BYSTANDER_MIN
               and returned and end_ok)
    return {"success": bool(success), "t_uc": m.t_uc, "t_forced": m.t_forced, "collisions": m.collisions,
            "min_person_distance": m.min_person_distance, "min_bystander_distance": m.min_bystander_distance,
            "v_rms": m.v_rms, "path_length": m.path_length,
            "min_obstacle_clearance": m.min_obstacle_clearance}


def _job(job: tuple[Scenario, ControllerConfig, SafetyParams]) -> dict[str, Any]:
    sc, cfg, safety = job
    tr = run(sc, cfg, safety=SafetyLimiter(safety, cfg.limits, cfg.robot_radius))
    return verdict(tr)


def suite(cfg: ControllerConfig, seed: int, data: Path | None, workers: int,
          scenarios: tuple[str, ...] = SCENARIOS, pairs: tuple[tuple[str, str], ...] = PAIRS,
          sensing: tuple[str, ...] = SENSING, safety: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every scenario x pair x sensing mode; ``safety`` overrides the safety limiter's parameters."""
    limiter = safety_params(safety) or SafetyParams()
    jobs: list[tuple[dict[str, Any], tuple[Scenario, ControllerConfig, SafetyParams]]] = []
    skipped: list[str] = []
    for name in scenarios:
        for sense in sensing:
            sc = load(name, sense, seed, data)
            if isinstance(sc, str):
                if sc not in skipped:
                    skipped.append(sc)
                continue
            for method, avoidance in pairs:
                c = dataclasses.replace(cfg, method=method, avoidance=avoidance)
                jobs.append(({"scenario": name, "method": method, "avoidance": avoidance, "sensing": sense},
                             (sc, c, limiter)))
    results = pool_map(_job, [j[1] for j in jobs], workers)
    runs = [{**head, **res} for (head, _), res in zip(jobs, results, strict=True)]
    rate: dict[str, float] = {}
    for method, avoidance in pairs:
        mine = [r["success"] for r in runs if r["method"] == method and r["avoidance"] == avoidance]
        rate[f"{method}+{avoidance}"] = float(np.mean(mine)) if mine else math.nan
    return {"seed": seed, "runs": runs, "success_rate": rate, "skipped": skipped}


def _fmt(res: dict[str, Any]) -> str:
    lines = [f"Suite (seed {res['seed']}): success, T_uc / forced s, collisions, min person / bystander m",
             f"{'scenario':18} {'sensing':8} " + " ".join(f"{m + '+' + a:>22}" for m, a in PAIRS)]
    keys = sorted({(r["scenario"], r["sensing"]) for r in res["runs"]},
                  key=lambda k: (SCENARIOS.index(k[0]) if k[0] in SCENARIOS else 99, k[1]))
    for name, sense in keys:
        cells = []
        for m, a in PAIRS:
            r = next((r for r in res["runs"] if (r["scenario"], r["sensing"], r["method"], r["avoidance"])
                      == (name, sense, m, a)), None)
            cells.append(f"{'-':>22}" if r is None else
                         f"{'ok' if r['success'] else 'FAIL':>4} {r['t_uc']:4.1f}/{r['t_forced']:4.1f} "
                         f"{r['collisions']:1d} {min(r['min_person_distance'], 9.9):3.1f}/"
                         f"{min(r['min_bystander_distance'], 9.9):3.1f}")
        lines.append(f"{name:18} {sense:8} " + " ".join(cells))
    lines.append("success rate: " + ", ".join(f"{k} {v:.0%}" for k, v in res["success_rate"].items()))
    lines += res["skipped"]
    return "\n".join(lines)


def cmd_suite(args: argparse.Namespace) -> int:
    data = Path(args.data) if args.data else None
    if data is not None and not data.is_dir():
        raise UsageError(f"--data {data}: not a folder")
    names = tuple(args.scenarios.split(",")) if args.scenarios else SCENARIOS
    unknown = [n for n in names if not (suite_dir() / f"{n}.yaml").is_file()]
    if unknown:
        raise UsageError(f"unknown suite scenario {unknown[0]!r} ({', '.join(SCENARIOS)})")
    t0 = time.perf_counter()
    workers = int(args.workers) if args.workers else (os.cpu_count() or 1)
    res = suite(configured(args, runs=("safety",)), args.seed, data, workers, names, safety=group_sets(args, "safety"))
    res["elapsed_s"] = time.perf_counter() - t0
    print(json.dumps(res) if args.json else _fmt(res) + f"\n({res['elapsed_s']:.1f} s on {os.cpu_count()} cores)")
    return 0


def add_suite_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seed", type=int, default=0, help="shift every seed of the suite by this much")
    p.add_argument("--data", help="folder with crowds_zara01.txt (UCY) for the crowd scenario")
    p.add_argument("--scenarios", help="comma-separated subset of the suite scenarios")
    p.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    add_set_argument(p)
    p.set_defaults(func=cmd_suite)
