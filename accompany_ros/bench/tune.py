"""``accompany bench tune-avoidance``: the same automatic tuning for every avoidance method.

An equal budget: each of BD, APF and VSM avoidance gets

* the generic help BD has: a side committed per obstacle (BD's own rule; APF and VSM
  with ``committed_side: true``) and the pose loop's target shaped on that side
  (``target_margin``, every method);
* the same random search: CANDIDATES gain sets of the method's four gains (the shipped
  gains first, then draws in SPACES, log-uniform for gains and uniform for distances,
  from a generator seeded with the training seed), each run on the same ``--train``
  Table 4 placements drawn with the training seed (0: the tables report seeds 1, 1234
  and 99, never the training one). Score: lowest P_fail, then fewest collisions, then
  the shortest median return.

``--write`` puts each method's winner into ``config/tuned_avoidance.yaml`` (a controller
params overlay, with the budget it came from in its header); ``accompany bench table4
--tuned --seed S`` then adds the rows ``bd_tuned``, ``apf_tuned`` and ``vsm_tuned`` from
it to the shipped rows (bench/table4_rows.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from accompany_ros.bench.pool import pool_map
from accompany_ros.bench.table4_rows import FIELD, tuned_path
from accompany_ros.bench.tables import fast_trial, random_placements
from accompany_ros.core.config import default_config
from accompany_ros.core.errors import UsageError
from accompany_ros.core.metrics import p_fail
from accompany_ros.core.params import ControllerConfig

#: the gains searched per method: (low, high, log-uniform)
SPACES: dict[str, dict[str, tuple[float, float, bool]]] = {
    "bd": {"k0": (10.0, 200.0, True), "c1": (0.1, 2.0, True), "c2": (0.02, 1.0, True), "d_s": (0.6, 2.5, False)},
    "apf": {"eta": (0.05, 3.0, True), "d0": (0.6, 2.5, False), "k_v": (0.1, 3.0, True), "k_w": (0.5, 12.0, True)},
    "vsm": {"k_spring": (0.5, 12.0, True), "d_s": (0.6, 2.5, False), "k_v": (0.1, 3.0, True), "k_w": (0.5, 12.0, True)},
}
CANDIDATES = 8
TRAIN_TRIALS = 20
TRAIN_SEED = 0


def with_gains(cfg: ControllerConfig, method: str, gains: dict[str, float]) -> ControllerConfig:
    """``cfg`` following by admittance, avoiding by ``method`` with ``gains`` and the generic help."""
    base = getattr(cfg, FIELD[method])
    extra = {"committed_side": True} if method in ("apf", "vsm") else {}
    return dataclasses.replace(cfg, method="admittance", avoidance=method,
                               **{FIELD[method]: dataclasses.replace(base, **gains, **extra)})


def candidates(cfg: ControllerConfig, method: str, n: int, seed: int) -> list[dict[str, float]]:
    """The shipped gains, then n - 1 seeded draws in SPACES[method]."""
    base = getattr(cfg, FIELD[method])
    out = [{k: float(getattr(base, k)) for k in SPACES[method]}]
    rng = np.random.default_rng([seed, list(SPACES).index(method)])
    for _ in range(n - 1):
        draw = {}
        for k, (lo, hi, log) in SPACES[method].items():
            u = float(rng.uniform())
            draw[k] = round(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))) if log else lo + u * (hi - lo), 3)
        out.append(draw)
    return out


def tune(cfg: ControllerConfig, methods: tuple[str, ...], n: int, trials: int, seed: int,
         workers: int) -> dict[str, Any]:
    """Every candidate of every method on the same training placements; the winners."""
    placements = random_placements(cfg, trials, seed)
    cands = {m: candidates(cfg, m, n, seed) for m in methods}
    jobs = [(m, k, (with_gains(cfg, m, g), p, True)) for m in methods for k, g in enumerate(cands[m]) for p in placements]
    verdicts = pool_map(fast_trial, [j[2] for j in jobs], workers)
    out: dict[str, Any] = {"candidates": n, "train_trials": trials, "train_seed": seed, "methods": {}}
    for m in methods:
        rows = []
        for k, g in enumerate(cands[m]):
            vs = [v for (mm, kk, _), v in zip(jobs, verdicts, strict=True) if mm == m and kk == k]
            ret = [v.t_return for v in vs if math.isfinite(v.t_return)]
            rows.append({"gains": g, "p_fail": p_fail(vs), "collisions": sum(v.collision for v in vs),
                         "median_return_s": float(np.median(ret)) if ret else math.inf})
        best = min(range(len(rows)), key=lambda i: (rows[i]["p_fail"], rows[i]["collisions"], rows[i]["median_return_s"]))
        out["methods"][m] = {"best": best, "gains": rows[best]["gains"], "train_p_fail": rows[best]["p_fail"],
                             "candidates": rows}
    return out


def write_tuned(res: dict[str, Any], path: Path) -> None:
    lines = ["# Avoidance gains from `accompany bench tune-avoidance --write` (bench/tune.py): for each of",
             f"# BD, APF and VSM the same random search, {res['candidates']} candidates (the shipped gains first),",
             f"# each on the same {res['train_trials']} Table 4 placements of the training seed {res['train_seed']};",
             "# the winner has the lowest P_fail there, then the fewest collisions, then the shortest median return.",
             "# APF and VSM pass on a committed side (BD's rule). Tables on held-out seeds:",
             "# `accompany bench table4 --tuned --seed 1234` (and 99). Usable as a controller overlay too.",
             "controller:", "  ros__parameters:"]
    for m, r in res["methods"].items():
        lines.append(f"    {FIELD[m]}:  # training P_fail {r['train_p_fail']:.1%} (candidate {r['best']})")
        lines += [f"      {k}: {float(v)}" for k, v in r["gains"].items()]
        if m in ("apf", "vsm"):
            lines.append("      committed_side: true")
    path.write_text("\n".join(lines) + "\n")


def cmd_tune(args: argparse.Namespace) -> int:
    methods = tuple(args.methods.split(",")) if args.methods else tuple(SPACES)
    if any(m not in SPACES for m in methods) or args.candidates < 1 or args.train < 1:
        raise UsageError(f"--methods: each of {', '.join(SPACES)}; --candidates and --train at least 1")
    t0 = time.perf_counter()
    res = tune(default_config(), methods, args.candidates, args.train, args.seed, args.workers or 2)
    res["elapsed_s"] = time.perf_counter() - t0
    if args.write:
        write_tuned(res, Path(args.output) if args.output else tuned_path())
    if args.json:
        print(json.dumps(res))
        return 0
    for m, r in res["methods"].items():
        print(f"{m}: " + "; ".join(f"{'*' if i == r['best'] else ''}{c['p_fail']:.0%}" for i, c in enumerate(r["candidates"]))
              + f"  -> {r['gains']}")
    print(f"({res['elapsed_s']:.0f} s)")
    return 0


def add_tune_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--candidates", type=int, default=CANDIDATES, help="gain sets per method (the shipped one first)")
    p.add_argument("--train", type=int, default=TRAIN_TRIALS, help="training placements per candidate")
    p.add_argument("--seed", type=int, default=TRAIN_SEED, help="training seed (placements and draws)")
    p.add_argument("--methods", help="comma-separated subset of bd,apf,vsm")
    p.add_argument("--write", action="store_true", help="write the winners to config/tuned_avoidance.yaml")
    p.add_argument("--output", help="write them here instead")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--workers", type=int, default=0, help="processes (default 2)")
    p.set_defaults(func=cmd_tune)
