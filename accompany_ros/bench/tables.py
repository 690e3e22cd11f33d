"""The paper's Tables 3 and 4 in simulation, and ``accompany run``.

Table 3: straight walks from the start poses of the paper's Fig. 5 (person from (1, 0)
along +x at 1.0 m/s; robot at (0, 2) with headings 0 and +-1 rad in LEFT mode, at (2, 0)
in RIGHT mode, and behind at (0.5, 0.5) in both modes) and the figure-8 walk with the
robot starting 2 m to the person's left. A trajectory's row pools its runs: E_RMS and
V_RMS are the root mean square of the per-run values, T_uc and collisions their sums.

``v_rms_reduction[b]`` = 1 - mean over the four V_RMS entries (straight v, straight w,
figure-8 v, figure-8 w) of ours / b's: each entry weighs the same, which makes the
figure unit-free (v and w have different units). Every run starts at rest and V_RMS
charges the first command's jump from it (u_prev = (0, 0)); admittance never makes that
jump (its filter starts at the robot), PID and VSM do, and at 100 Hz that one sample
dominates their V_RMS. ``v_rms_reduction_steady`` is the same figure with u_prev = None:
V_RMS over the differences between the run's own commands, the jump from rest not charged.

Table 4: one obstacle per trial on the robot's expected (LEFT) path of the figure-8,
at a seeded random time in [PLACE_FROM, end - PLACE_MARGIN] s and a lateral offset
within +-PLACE_JITTER m; placements that would stand on the person's own path (closer
than r + PERSON_RADIUS to it) are redrawn, since a person does not walk through a post, and
so are those within START_CLEARANCE of the robot's start pose (the trial would begin in
contact).
The paper's ten placements are snapped to the nearest point of our expected path.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import accompany_ros
from accompany_ros.bench.pool import pool_map
from accompany_ros.bench.table4_rows import literal_rows, tuned_rows
from accompany_ros.core.accompany import desired_pose
from accompany_ros.core.behaviour import paper_literal
from accompany_ros.core.config import add_set_argument, configured, default_config
from accompany_ros.core.errors import UsageError
from accompany_ros.core.metrics import Metrics, TrialVerdict, p_fail, rms, trial_verdict
from accompany_ros.core.params import METHODS, ControllerConfig
from accompany_ros.harness.runner import SENSING, run, run_sensing
from accompany_ros.harness.trials import ObstacleTrials
from accompany_ros.sim.scenario import Scenario

PAPER_TABLE3 = {
    ("straight", "admittance"): (0.010, 0.042, 0.032, 0.002, 0.005, 0.0),
    ("straight", "pid"): (0.006, 0.031, 0.020, 0.008, 0.028, 0.4),
    ("straight", "vsm"): (0.026, 0.112, 0.068, 0.006, 0.021, 1.1),
    ("figure8", "admittance"): (0.017, 0.039, 0.053, 0.009, 0.004, 0.0),
    ("figure8", "pid"): (0.018, 0.023, 0.034, 0.021, 0.018, 0.9),
    ("figure8", "vsm"): (0.077, 0.135, 0.091, 0.019, 0.016, 1.6),
}
PAPER_PLACEMENTS = [(7.3, 0.5), (0.5, -1.7), (5.0, -1.4), (2.5, -3.0), (0.5, -7.5), (4.0, -10.0),
                    (8.5, -9.0), (7.0, -3.0), (6.5, -2.3), (4.0, -1.0)]
PAPER_PFAIL = {"bd": 0.10, "apf": 0.40, "vsm": 0.50}
TABLE4_METHODS = ("bd", "apf", "vsm", "bd2")
STRAIGHT_STARTS = [("left", (0.0, 2.0, 0.0)), ("left", (0.0, 2.0, 1.0)), ("left", (0.0, 2.0, -1.0)),
                   ("right", (2.0, 0.0, 0.0)), ("left", (0.5, 0.5, 0.0)), ("right", (0.5, 0.5, 0.0))]
OBSTACLE_RADIUS = 0.3  # m, the paper's simulation
PLACE_FROM = 8.0  # s, after the robot has converged
PLACE_MARGIN = 8.0  # s, leave time to return before the walk ends
PLACE_JITTER = 0.15  # m
PERSON_RADIUS = 0.3  # m
START_CLEARANCE = 1.5  # m, obstacle centre to the robot's start position


def straight_scenario(side: str, start: tuple[float, float, float]) -> Scenario:
    return Scenario.from_dict({"name": "straight", "duration": 15.0, "side": side,
                               "person": {"model": "straight", "speed": 1.0, "start": [1.0, 0.0, 0.0]},
                               "robot": {"start": list(start)}})


def figure8_scenario(start_relative: tuple[float, float, float] = (0.0, 2.0, 0.0)) -> Scenario:
    return Scenario.from_dict({"name": "figure8", "duration": 60.0, "side": "left",
                               "person": {"model": "figure8", "speed": 1.0},
                               "robot": {"start_relative": list(start_relative)}})


def _run_metrics(job: tuple[Scenario, ControllerConfig, bool]) -> tuple[Metrics, Metrics]:
    """The run's metrics with the first command charged from rest, and without it."""
    sc, cfg, accel = job
    log = run(sc, cfg, accel_limit=accel)
    return log.metrics(), log.metrics(u_prev=None)


def table3(cfg: ControllerConfig, accel_limit: bool, workers: int, paper: bool = False) -> dict[str, Any]:
    """``paper``: add the rows ``<method>_paper``, every rule beyond the paper off
    (core/behaviour.py paper_literal)."""
    jobs: list[tuple[str, str, tuple[Scenario, ControllerConfig, bool]]] = []
    rows = {m: dataclasses.replace(cfg, method=m, avoidance="none") for m in METHODS}
    if paper:
        rows.update({f"{m}_paper": paper_literal(c) for m, c in list(rows.items())})
    for method, c in rows.items():
        for side, start in STRAIGHT_STARTS:
            jobs.append(("straight", method, (straight_scenario(side, start), c, accel_limit)))
        jobs.append(("figure8", method, (figure8_scenario(), c, accel_limit)))
    results = pool_map(_run_metrics, [j[2] for j in jobs], workers)
    runs: list[dict[str, Any]] = []
    for traj in ("straight", "figure8"):
        for method in rows:
            both = [r for (tr, me, _), r in zip(jobs, results, strict=False) if tr == traj and me == method]
            ms: list[Metrics] = [m for m, _ in both]
            runs.append({
                "trajectory": traj, "method": method,
                "e_rms": {k: rms(np.array([m.e_rms[k] for m in ms])) for k in ("rho", "alpha", "beta")},
                "v_rms": {k: rms(np.array([m.v_rms[k] for m in ms])) for k in ("v", "w")},
                "v_rms_steady": {k: rms(np.array([m.v_rms[k] for _, m in both])) for k in ("v", "w")},
                "t_uc": float(sum(m.t_uc for m in ms)),
                "collisions": int(sum(m.collisions for m in ms)),
                "converged": all(m.converged for m in ms),
                "t_converge": float(np.mean([m.t_converge for m in ms])),
                "min_person_distance": float(min(m.min_person_distance for m in ms)),
                "peak_accel": {k: float(max(m.peak_accel[k] for m in ms)) for k in ("v", "w")},
                "n_runs": len(ms),
            })

    def entry(method: str, key: str) -> list[float]:
        return [r[key][k] for r in runs if r["method"] == method for k in ("v", "w")]

    def reduction(key: str) -> dict[str, float]:
        ours = entry("admittance", key)
        return {b: 1.0 - float(np.mean([o / t for o, t in zip(ours, entry(b, key), strict=False)]))
                for b in ("pid", "vsm")}

    return {"rate_hz": cfg.rate_hz, "accel_limit": accel_limit, "runs": runs,
            "v_rms_reduction": reduction("v_rms"), "v_rms_reduction_steady": reduction("v_rms_steady")}


def expected_path(cfg: ControllerConfig, sc: Scenario, dt: float = 0.05) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Times, the robot's expected path X_d and the person's path of a scenario."""
    model = sc.person_model()
    ts = np.arange(0.0, model.duration, dt)
    people = [model.state(float(t)) for t in ts]
    xd = np.array([[(d := desired_pose(p, sc.side, cfg.rho_d)).x, d.y] for p in people])
    return ts, xd, np.array([[p.x, p.y] for p in people])


def random_placements(cfg: ControllerConfig, n: int, seed: int) -> list[tuple[float, float]]:
    ts, xd, person = expected_path(cfg, trial_walk(cfg))
    rng = np.random.default_rng(seed)
    ok = (ts >= PLACE_FROM) & (ts <= ts[-1] - PLACE_MARGIN)
    idx = np.flatnonzero(ok)
    out: list[tuple[float, float]] = []
    while len(out) < n:
        i = int(rng.choice(idx))
        tangent = xd[min(i + 1, len(xd) - 1)] - xd[max(i - 1, 0)]
        normal = np.array([-tangent[1], tangent[0]]) / max(float(np.hypot(*tangent)), 1e-9)
        c = xd[i] + normal * rng.uniform(-PLACE_JITTER, PLACE_JITTER)
        if np.min(np.hypot(*(person - c).T)) < OBSTACLE_RADIUS + PERSON_RADIUS:
            continue
        if float(np.hypot(*(xd[0] - c))) < START_CLEARANCE:
            continue
        out.append((float(c[0]), float(c[1])))
    return out


def snap_paper_placements(cfg: ControllerConfig) -> list[tuple[float, float]]:
    _, xd, _ = expected_path(cfg, trial_walk(cfg))
    return [tuple(map(float, xd[int(np.argmin(np.hypot(*(xd - np.array(p)).T)))])) for p in PAPER_PLACEMENTS]  # type: ignore[misc]


def trial_walk(cfg: ControllerConfig) -> Scenario:
    """Table 4's figure-8: the robot starts at its place beside the person, rho_d to the left."""
    return figure8_scenario((0.0, cfg.rho_d, 0.0))


def trial_scenario(cfg: ControllerConfig, xy: tuple[float, float]) -> Scenario:
    """Table 4's figure-8 with its one post at ``xy``."""
    return trial_walk(cfg).with_obstacles(np.array([[xy[0], xy[1], OBSTACLE_RADIUS]]))


def _trial(job: tuple[ControllerConfig, tuple[float, float], bool]) -> TrialVerdict:
    """One trial as a full run of the walk (the reference :func:`fast_trial` is checked against)."""
    cfg, xy, accel = job
    sc = trial_scenario(cfg, xy)
    log = run(sc, cfg, accel_limit=accel)
    return trial_verdict(log.t, log.robot, log.person, log.side, log.rho_d, sc.obstacles, log.robot_radius)


@functools.lru_cache(maxsize=16)
def _trials(cfg: ControllerConfig, accel: bool) -> ObstacleTrials:
    """The figure-8's obstacle-free walk for ``cfg``, once per process."""
    return ObstacleTrials(trial_walk(cfg), cfg, accel)


def fast_trial(job: tuple[ControllerConfig, tuple[float, float], bool]) -> TrialVerdict:
    """One trial's verdict, simulated only where its post matters (:mod:`accompany_ros.harness.trials`)."""
    cfg, (x, y), accel = job
    return _trials(cfg, accel).verdict((x, y, OBSTACLE_RADIUS))


def table4(cfg: ControllerConfig, trials: int, seed: int, workers: int, progress: bool,
           methods: tuple[str, ...] = TABLE4_METHODS, rows: dict[str, ControllerConfig] | None = None) -> dict[str, Any]:
    """P_fail per avoidance method (admittance following); ``rows`` (name -> config)
    replaces ``methods`` with named configurations (tuned and paper-literal variants)."""
    placements = random_placements(cfg, trials, seed)
    paper = snap_paper_placements(cfg)
    out: dict[str, Any] = {"trials": trials, "seed": seed, "rate_hz": cfg.rate_hz, "methods": {}, "paper_placements": []}
    configs = rows if rows is not None else {m: dataclasses.replace(cfg, method="admittance", avoidance=m) for m in methods}
    methods = tuple(configs)
    jobs = []
    for m, c in configs.items():
        jobs += [(m, "random", (c, p, True)) for p in placements]
        jobs += [(m, "paper", (c, p, True)) for p in paper]
    verdicts = pool_map(fast_trial, [j[2] for j in jobs], workers, progress, "table4")
    for m in methods:
        vs = [v for (mm, kind, _), v in zip(jobs, verdicts, strict=False) if mm == m and kind == "random"]
        pv = [v for (mm, kind, _), v in zip(jobs, verdicts, strict=False) if mm == m and kind == "paper"]
        out["methods"][m] = {
            "p_fail": p_fail(vs), "collisions": sum(v.collision for v in vs),
            "not_returned": sum((not v.returned) and not v.collision for v in vs),
            "paper_p_fail": PAPER_PFAIL.get(m), "paper_placements_p_fail": p_fail(pv),
            "median_return_s": float(np.nanmedian([v.t_return for v in vs])) if any(
                math.isfinite(v.t_return) for v in vs) else None,
            "returned_within_10s": sum(v.t_return <= 10.0 and not v.collision for v in vs),
        }
    for i, (orig, snapped) in enumerate(zip(PAPER_PLACEMENTS, paper, strict=False)):
        row: dict[str, Any] = {"paper": list(orig), "mapped": [round(snapped[0], 3), round(snapped[1], 3)]}
        for m in methods:
            v = [vv for (mm, kind, _), vv in zip(jobs, verdicts, strict=False) if mm == m and kind == "paper"][i]
            row[m] = "fail" if v.failed else "ok"
        out["paper_placements"].append(row)
    return out


def _fmt_table3(res: dict[str, Any]) -> str:
    head = f"{'trajectory':10} {'method':10} {'E rho':>7} {'E alpha':>8} {'E beta':>7} {'V v':>7} {'V w':>7} {'T_uc':>5}  | paper: E rho/alpha/beta, V v/w, T_uc"
    lines = [f"Table 3 (rate {res['rate_hz']:.0f} Hz, acceleration limiter {'on' if res['accel_limit'] else 'off'})", head]
    for r in res["runs"]:
        p = PAPER_TABLE3[(r["trajectory"], r["method"].removesuffix("_paper"))]
        e, v = r["e_rms"], r["v_rms"]
        lines.append(f"{r['trajectory']:10} {r['method']:10} {e['rho']:7.3f} {e['alpha']:8.3f} {e['beta']:7.3f} "
                     f"{v['v']:7.4f} {v['w']:7.4f} {r['t_uc']:5.2f}  | {p[0]:.3f}/{p[1]:.3f}/{p[2]:.3f}, {p[3]:.3f}/{p[4]:.3f}, {p[5]:.1f}")
    red, steady = res["v_rms_reduction"], res["v_rms_reduction_steady"]
    lines.append(f"V_RMS reduction vs PID {red['pid']:.1%} (paper 69.6%), vs VSM {red['vsm']:.1%} (paper 67.1%); "
                 f"steady (first command from rest not charged): vs PID {steady['pid']:.1%}, vs VSM {steady['vsm']:.1%}")
    return "\n".join(lines)


def _fmt_table4(res: dict[str, Any]) -> str:
    lines = [f"Table 4: {res['trials']} random placements (seed {res['seed']}), admittance following",
             f"{'method':10} {'P_fail':>7} {'collide':>8} {'no return':>10} {'paper':>6} {'paper 10':>9} "
             f"{'median return s':>16} {'back in 10 s':>13}"]
    for m, r in res["methods"].items():
        paper = "-" if r["paper_p_fail"] is None else f"{r['paper_p_fail']:.0%}"
        med = "-" if r["median_return_s"] is None else f"{r['median_return_s']:.1f}"
        lines.append(f"{m:10} {r['p_fail']:7.1%} {r['collisions']:8d} {r['not_returned']:10d} {paper:>6} "
                     f"{r['paper_placements_p_fail']:9.0%} {med:>16} {r['returned_within_10s']:13d}")
    lines.append("paper's placements (mapped onto our figure-8):")
    for row in res["paper_placements"]:
        verdicts = " ".join(f"{m}={row[m]}" for m in res["methods"])
        lines.append(f"  ({row['paper'][0]:4.1f}, {row['paper'][1]:5.1f}) -> ({row['mapped'][0]:5.2f}, {row['mapped'][1]:6.2f})  {verdicts}")
    return "\n".join(lines)


def _workers(args: argparse.Namespace) -> int:
    return int(args.workers) if args.workers else (os.cpu_count() or 1)


def cmd_table3(args: argparse.Namespace) -> int:
    cfg = configured(args)
    t0 = time.perf_counter()
    plain = table3(cfg, accel_limit=False, workers=_workers(args), paper=args.paper)
    limited = table3(cfg, accel_limit=True, workers=_workers(args), paper=args.paper)
    elapsed = time.perf_counter() - t0
    if args.json:
        print(json.dumps({**plain, "with_accel_limit": limited, "elapsed_s": elapsed}))
    else:
        print(_fmt_table3(plain))
        print()
        print(_fmt_table3(limited))
        print(f"\n({elapsed:.1f} s on {os.cpu_count()} cores)")
    return 0


def cmd_table4(args: argparse.Namespace) -> int:
    if args.trials < 1:
        raise UsageError("--trials must be at least 1")
    t0 = time.perf_counter()
    methods = tuple(args.methods.split(",")) if args.methods else TABLE4_METHODS
    if any(m not in TABLE4_METHODS for m in methods):
        raise UsageError(f"--methods: each of {', '.join(TABLE4_METHODS)}")
    rows = None
    if args.tuned or args.literal or args.paper:  # the shipped rows, then the equally tuned / paper-literal ones (bench/table4_rows.py)
        cfg = configured(args)
        rows = {m: dataclasses.replace(cfg, method="admittance", avoidance=m) for m in methods}
        if args.tuned:
            rows.update(tuned_rows(cfg, Path(args.tuned_file) if args.tuned_file else None))
        if args.literal:
            rows.update(literal_rows(cfg))
        if args.paper:
            rows.update({m.replace("_literal", "_paper"): paper_literal(c) for m, c in literal_rows(cfg).items()})
    res = table4(configured(args), args.trials, args.seed, _workers(args),
                 progress=not args.json and sys.stderr.isatty() or args.progress, methods=methods, rows=rows)
    res["elapsed_s"], res["compiled"] = time.perf_counter() - t0, accompany_ros.COMPILED
    print(json.dumps(res) if args.json else _fmt_table4(res) + f"\n({res['elapsed_s']:.1f} s on {os.cpu_count()} cores, "
          f"{accompany_ros.BUILD})")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    sc = Scenario.load(Path(args.scenario))
    cfg = default_config()
    if args.method:
        cfg = dataclasses.replace(cfg, method=args.method)
    if args.avoidance:
        cfg = dataclasses.replace(cfg, avoidance=args.avoidance)
    tr = run_sensing(sc, cfg, args.sensing)
    m = tr.metrics()
    d = {"scenario": sc.name, "method": cfg.method, "avoidance": cfg.avoidance, "sensing": args.sensing,
         "rate_hz": cfg.rate_hz, **m.to_dict(),
         "time_per_mode": {k: round(v, 3) for k, v in tr.time_per_mode().items() if v > 0.0}}
    nan = [k for k, v in d.items() if any(isinstance(x, float) and math.isnan(x)
                                          for x in (v.values() if isinstance(v, dict) else [v]))]
    if nan:  # the scenario's values are checked, so this is a bug; never a silent exit 0
        raise RuntimeError(f"{args.scenario}: the run gave NaN for {', '.join(nan)}")
    if args.json:  # a minimum over nothing (no bystanders) is null: Infinity is not JSON
        print(json.dumps({k: None if isinstance(v, float) and math.isinf(v) else v for k, v in d.items()}))
    else:
        for k, v in d.items():
            if isinstance(v, dict):
                v = "  ".join(f"{kk}={vv:.4g}" if isinstance(vv, float) else f"{kk}={vv}" for kk, vv in v.items())
            elif isinstance(v, float):
                v = "none" if math.isinf(v) else f"{v:.4g}"  # a minimum over nothing (no bystanders)
            print(f"{k:24} {v}")
    return 0


def add_parsers(sub: Any) -> None:
    t3 = sub.add_parser("table3", help="Table 3: admittance vs PID vs VSM following")
    t3.add_argument("--json", action="store_true", help="print one JSON object")
    t3.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    t3.add_argument("--paper", action="store_true",
                    help="add the rows <method>_paper: every rule beyond the paper off (accompany rules)")
    add_set_argument(t3)
    t3.set_defaults(func=cmd_table3)
    t4 = sub.add_parser("table4", help="Table 4: P_fail of BD, APF, VSM, BD2 avoidance")
    t4.add_argument("--trials", type=int, default=200)
    t4.add_argument("--seed", type=int, default=1)
    t4.add_argument("--json", action="store_true", help="print one JSON object")
    t4.add_argument("--progress", action="store_true", help="show a progress bar even when not on a terminal")
    t4.add_argument("--methods", help=f"comma-separated subset of {','.join(TABLE4_METHODS)}")
    t4.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    t4.add_argument("--tuned", action="store_true",
                    help="add the rows bd_tuned, apf_tuned, vsm_tuned (config/tuned_avoidance.yaml, bench tune-avoidance)")
    t4.add_argument("--tuned-file", help="tuned gains file instead of config/tuned_avoidance.yaml")
    t4.add_argument("--literal", action="store_true",
                    help="add the rows bd_literal, apf_literal, vsm_literal (influence 0.6 m, no target shaping,"
                         " no formation change)")
    t4.add_argument("--paper", action="store_true",
                    help="add the rows bd_paper, apf_paper, vsm_paper: the literal rows with every rule beyond the"
                         " paper off (accompany rules)")
    add_set_argument(t4)
    t4.set_defaults(func=cmd_table4)


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    from accompany_ros.core.params import AVOIDANCE

    p.add_argument("scenario", help="scenario YAML (see config/scenarios/)")
    p.add_argument("--method", choices=METHODS)
    p.add_argument("--avoidance", choices=AVOIDANCE)
    p.add_argument("--sensing", choices=SENSING, default="vicon",
                   help="how the controller sees the person: a pose source through the robot's estimator "
                        "and supervisor (default vicon), or truth (the true person state, as in the paper's tables)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_run)


