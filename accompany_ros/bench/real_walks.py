"""``accompany bench walks``: every real pedestrian walk of a set of ETH/UCY files, each
following method side by side on the same tracks.

Every track with enough walking (MIN_DURATION of track and MIN_WALKED walked; the rule
reads only the motion, never a track id) runs on both sides, the robot starting
ROBOT_OFFSET beside the person, for each method (admittance, PID, VSM, ``mpc``), through
the chosen sensing (default ``vicon``: the robot's own chain; ``truth``: the true person
state), with one configuration for every track. Per method it reports how often T_uc is
0 and its sum, the closest approach, the medians of E_RMS and V_RMS, the worst runs,
where the T_uc comes from (:func:`situations`, :func:`too_far`) and the time in the
band. ``--bound`` adds the physical bound (harness/bound.py) and each method's gap to it.
docs/modules.md (bench walks) defines each figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from accompany_ros.bench.pool import pool_map
from accompany_ros.core.config import add_set_argument, configured, group_sets
from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.metrics import COMFORT_BAND, INTIMATE, errors, sample_dt
from accompany_ros.core.params import FOLLOW_METHODS, ControllerConfig, config_dir
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.harness.bound import run_bound
from accompany_ros.harness.runner import SENSING, estimator_params, run_sensing, safety_params
from accompany_ros.sim.person import STANDING, WALKING, read_tracks
from accompany_ros.sim.scenario import MAX_DURATION, Scenario

#: shortest track taken, s
MIN_DURATION = 12.0
#: least walking (steps faster than STANDING) taken, m
MIN_WALKED = 5.0
#: the robot starts this far beside the person, on the accompanying side, m
ROBOT_OFFSET = 2.0
#: worst runs named per method
WORST = 5
#: the methods compared by default: every following method
WALKS_METHODS = FOLLOW_METHODS
#: the method name of the clairvoyant planner's runs (``--bound``)
BOUND = "bound"
#: the default pedestrian files: the shared data folder next to the project checkout
DEFAULT_FOLDER = config_dir().parent.parent / "shared" / "data" / "pedestrians"
DEFAULT_FILES = ("biwi_hotel.txt", "crowds_zara01.txt")


#: what the person was doing while the robot was out of the comfort band (:func:`situations`)
SITUATIONS = ("approach", "standing", "turning", "walking")
#: the robot has reached its place once within this of rho_d (m) and of alpha_d (rad)
REACHED = (0.1, 0.2)
#: the person's speed is their displacement over this long (s): a 2.5 Hz track's steps are noise
SPEED_WINDOW = 0.5
#: a person who turned their walking direction more than this (rad) over the last
#: TURN_WINDOW (s) is turning
TURN_ANGLE, TURN_WINDOW = 0.3, 1.0


class WalksError(AccompanyError):
    """Pedestrian files missing or unreadable."""


def select_tracks(path: Path) -> list[int]:
    """Ids of the tracks in ``path`` with MIN_DURATION of track and MIN_WALKED of walking."""
    out = []
    for tid, (t, xy) in read_tracks(path).items():
        step = np.hypot(*np.diff(xy, axis=0).T)
        dt = np.diff(t)
        walked = float(np.sum(step[step > STANDING * dt]))
        if t[-1] - t[0] >= MIN_DURATION and walked >= MIN_WALKED:
            out.append(tid)
    return out


def track_scenario(path: Path, track_id: int, side: str) -> Scenario:
    offset = ROBOT_OFFSET if side == "left" else -ROBOT_OFFSET
    return Scenario.from_dict({
        "name": f"{path.stem}#{track_id}", "duration": MAX_DURATION, "side": side,  # as long as the walk
        "person": {"model": "track", "file": str(path), "track_id": track_id, "origin": [0.0, 0.0]},
        "robot": {"start_relative": [0.0, offset, 0.0]}})


def _counted(tr: Trajectory) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """The tracking errors, rho, and the samples T_uc counts from: the first entry into
    the band on (none if the robot never got there)."""
    err = errors(tr.robot, tr.person, tr.sides, tr.rho_d)
    rho = err[:, 0] + tr.rho_d
    inside = (rho >= COMFORT_BAND[0]) & (rho <= COMFORT_BAND[1])
    return err, rho, np.cumsum(inside) > 0


def too_far(tr: Trajectory) -> tuple[float, float]:
    """The part of T_uc with the robot beyond the band (rho > 1.2 m: lagging, not
    intruding), and the farthest it got from the person once in the band (m; 0 if never)."""
    _, rho, since = _counted(tr)
    far = since & (rho > COMFORT_BAND[1])
    return float(np.sum(sample_dt(tr.t)[far])), float(np.max(rho[since])) if since.any() else 0.0


def situations(tr: Trajectory) -> dict[str, float]:
    """T_uc split by what the person was doing at each out-of-band sample, first match:
    ``approach`` before the robot first reached its place (REACHED), ``standing`` with
    the person slower than sim.person.WALKING now or TURN_WINDOW before (a stop and the
    walk-off after it), ``turning`` with their walking direction turned by more than
    TURN_ANGLE over the last TURN_WINDOW, else ``walking``. Samples count from the first
    entry into the band, as T_uc does; the parts sum to T_uc."""
    t = tr.t
    err, rho, since = _counted(tr)
    out = since & ((rho < COMFORT_BAND[0]) | (rho > COMFORT_BAND[1]))
    reached = (np.abs(err[:, 0]) <= REACHED[0]) & (np.abs(err[:, 1]) <= REACHED[1])
    approach = np.arange(len(t)) < (int(np.argmax(reached)) if reached.any() else len(t))

    def before(window: float) -> NDArray[np.int64]:  # index of the sample `window` earlier
        return np.clip(np.searchsorted(t, t - window), 0, len(t) - 1)

    back = before(SPEED_WINDOW)
    span = t - t[back]
    speed = np.hypot(*(tr.person[:, :2] - tr.person[back, :2]).T) / np.where(span > 0.0, span, np.inf)
    turned = np.abs(np.angle(np.exp(1j * (tr.person[:, 2] - tr.person[before(TURN_WINDOW), 2]))))
    standing = (speed < WALKING) | (speed[before(TURN_WINDOW)] < WALKING)
    turning = turned > TURN_ANGLE
    dt = sample_dt(t)
    parts: dict[str, float] = {}
    left = out.copy()
    for name, mask in zip(SITUATIONS, (approach, standing, turning, np.ones(len(t), dtype=bool)), strict=True):
        hit = left & mask
        parts[name] = float(np.sum(dt[hit]))
        left &= ~hit
    return parts


def time_in_band(tr: Trajectory) -> float:
    """The share of the run's time with 0.6 m <= rho <= 1.2 m, from the first sample on
    (each sample counts its own dt, as T_uc does)."""
    _, rho, _ = _counted(tr)
    dt = sample_dt(tr.t)
    inside = (rho >= COMFORT_BAND[0]) & (rho <= COMFORT_BAND[1])
    return float(np.sum(dt[inside]) / np.sum(dt))


def _job(job: tuple[str, int, str, str, ControllerConfig, str, dict[str, Any], dict[str, Any]]) -> dict[str, Any]:
    path, tid, side, method, cfg, sensing, est, saf = job
    sc = track_scenario(Path(path), tid, side)
    tr = run_bound(sc, cfg) if method == BOUND else run_sensing(sc, dataclasses.replace(cfg, method=method), sensing,
                                                                  estimator=est, safety=saf)
    m = tr.metrics()
    t_far, farthest = too_far(tr)
    return {"file": Path(path).name, "track": tid, "side": side, "method": method, "duration_s": m.duration_s,
            "t_uc": m.t_uc, "min_person_distance": m.min_person_distance, "e_rms": m.e_rms, "v_rms": m.v_rms,
            "converged": m.converged, "t_uc_by_situation": situations(tr), "t_uc_far": t_far,
            "max_person_distance": farthest, "time_in_band": time_in_band(tr)}


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    t_uc = np.array([r["t_uc"] for r in runs])
    worst = sorted(runs, key=lambda r: (-r["t_uc"], r["min_person_distance"]))[:WORST]
    far = [r["max_person_distance"] - COMFORT_BAND[1] for r in runs if r["t_uc_far"] > 0.0]
    return {
        "runs": len(runs),
        "t_uc_zero_frac": float(np.mean(t_uc == 0.0)),
        "t_uc_sum": float(np.sum(t_uc)),
        "t_uc_by_situation": {k: float(sum(r["t_uc_by_situation"][k] for r in runs)) for k in SITUATIONS},
        "t_uc_far": float(sum(r["t_uc_far"] for r in runs)),
        "far_excess_median": float(np.median(far)) if far else 0.0,
        "min_person_distance": float(min(r["min_person_distance"] for r in runs)),
        "closer_than_intimate": int(sum(r["min_person_distance"] < INTIMATE for r in runs)),
        "e_rms_median": {k: float(np.median([r["e_rms"][k] for r in runs])) for k in ("rho", "alpha", "beta")},
        "v_rms_median": {k: float(np.median([r["v_rms"][k] for r in runs])) for k in ("v", "w")},
        "worst": [{"file": r["file"], "track": r["track"], "side": r["side"], "t_uc": r["t_uc"],
                   "min_person_distance": r["min_person_distance"]} for r in worst],
        "time_in_band_frac": float(np.mean([r["time_in_band"] for r in runs])),
    }


def walks(files: list[Path], cfg: ControllerConfig, sensing: str, workers: int,
          methods: tuple[str, ...] = WALKS_METHODS, bound: bool = False,
          estimator: dict[str, Any] | None = None, safety: dict[str, Any] | None = None) -> dict[str, Any]:
    """The bench's result (see the module docstring); ``bound`` adds the clairvoyant planner;
    ``estimator`` and ``safety`` override the person tracker's and the safety limiter's
    parameters (``harness.runner.estimator_params``, ``safety_params``)."""
    est, saf = estimator or {}, safety or {}
    estimator_params(sensing, est)  # a bad override fails here, not in a worker
    safety_params(saf)
    tracks = [(p, tid) for p in files for tid in select_tracks(p)]
    if not tracks:
        raise WalksError(f"no track in {', '.join(map(str, files))} has {MIN_DURATION:.0f} s and "
                         f"{MIN_WALKED:.0f} m of walking")
    jobs = [(str(p), tid, side, m, cfg, sensing, est, saf) for p, tid in tracks for side in ("left", "right")
            for m in methods]
    # the bound once per track and side, in the same pool (its runs are the longest: first)
    extra = [(str(p), tid, side, BOUND, cfg, sensing, est, saf) for p, tid in tracks for side in ("left", "right")
             ] if bound else []
    done = pool_map(_job, extra + jobs, workers)
    bound_runs, runs = done[: len(extra)], done[len(extra):]
    summaries = {m: _summary([r for r in runs if r["method"] == m]) for m in methods}
    res: dict[str, Any] = {"tracks": len(tracks), "sensing": sensing, "files": [p.name for p in files],
                           "runs": runs, "methods": summaries}
    if bound:
        t_uc = {(r["file"], r["track"], r["side"]): r["t_uc"] for r in bound_runs}
        for r in runs:
            r["t_uc_bound"] = t_uc[(r["file"], r["track"], r["side"])]
        res["bound"] = _summary(bound_runs)
        res["bound_runs"] = bound_runs
        for s in summaries.values():
            s["gap_to_bound"] = s["t_uc_sum"] - res["bound"]["t_uc_sum"]
    return res


def format_walks(res: dict[str, Any]) -> str:
    ms = dict(res["methods"])
    if "bound" in res:
        ms[BOUND] = res["bound"]
    cols = list(ms)
    rows = [
        ("runs", lambda s: f"{s['runs']}"),
        ("runs with T_uc 0", lambda s: f"{s['t_uc_zero_frac']:.1%}"),
        ("summed T_uc (s)", lambda s: f"{s['t_uc_sum']:.1f}"),
        *((f"  T_uc {k} (s)", lambda s, k=k: f"{s['t_uc_by_situation'][k]:.1f}") for k in SITUATIONS),
        ("  T_uc too far (s)", lambda s: f"{s['t_uc_far']:.1f}"),
        ("  too far: median peak (m)", lambda s: f"+{s['far_excess_median']:.2f}"),
        ("closest approach (m)", lambda s: f"{s['min_person_distance']:.2f}"),
        (f"runs closer than {INTIMATE} m", lambda s: f"{s['closer_than_intimate']}"),
        ("E_RMS rho median (m)", lambda s: f"{s['e_rms_median']['rho']:.3f}"),
        ("E_RMS alpha median (rad)", lambda s: f"{s['e_rms_median']['alpha']:.3f}"),
        ("E_RMS beta median (rad)", lambda s: f"{s['e_rms_median']['beta']:.3f}"),
        ("V_RMS v median", lambda s: f"{s['v_rms_median']['v']:.4f}"),
        ("V_RMS w median", lambda s: f"{s['v_rms_median']['w']:.4f}"),
        ("time in band", lambda s: f"{s['time_in_band_frac']:.1%}"),
        *((("gap to bound (s)", lambda s: f"{s.get('gap_to_bound', 0.0):+.1f}"),) if "bound" in res else ()),
    ]
    lines = [f"Real walks: {res['tracks']} tracks of {', '.join(res['files'])}, both sides, "
             f"sensing {res['sensing']}",
             f"{'':26}" + "".join(f"{c:>12}" for c in cols)]
    lines += [f"{label:26}" + "".join(f"{fn(ms[c]):>12}" for c in cols) for label, fn in rows]
    for c in cols:
        worst = ", ".join(f"{w['file']}#{w['track']} {w['side']} ({w['t_uc']:.1f} s, {w['min_person_distance']:.2f} m)"
                          for w in ms[c]["worst"] if w["t_uc"] > 0.0 or w["min_person_distance"] < INTIMATE)
        lines.append(f"worst {c}: {worst or 'none out of the band'}")
    return "\n".join(lines)


def add_walks_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sensing", choices=SENSING, default="vicon",
                        help="how the controller sees the person (default vicon, the robot's chain)")
    parser.add_argument("--files", nargs="+", type=Path,
                        help=f"ETH/UCY 'frame id x y' files (default: {', '.join(DEFAULT_FILES)} in {DEFAULT_FOLDER})")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    parser.add_argument("--bound", action="store_true",
                        help="add the physical bound: the sampling MPC given the person's true future")
    parser.add_argument("--methods", help=f"comma-separated subset of {','.join(WALKS_METHODS)} (default: all)")
    add_set_argument(parser)
    parser.set_defaults(func=run_walks)


def run_walks(args: argparse.Namespace) -> int:
    files = args.files or [DEFAULT_FOLDER / f for f in DEFAULT_FILES]
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise WalksError(f"pedestrian file(s) not found: {', '.join(missing)}")
    workers = args.workers or (os.cpu_count() or 1)
    t0 = time.perf_counter()
    methods = tuple(args.methods.split(",")) if args.methods else WALKS_METHODS
    if any(m not in WALKS_METHODS for m in methods):
        raise WalksError(f"--methods: each of {', '.join(WALKS_METHODS)}")
    runs = ("estimator", "safety") if args.sensing != "truth" else ()  # truth: neither runs
    res = walks(files, configured(args, runs=runs), args.sensing, workers, methods, args.bound,
                group_sets(args, "estimator"), group_sets(args, "safety"))
    if args.set:
        res["set"] = args.set
    res["elapsed_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(res) if args.json else format_walks(res) + f"\n({res['elapsed_s']} s on {workers} workers)")
    return 0
