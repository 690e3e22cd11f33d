"""``accompany sweep SPEC.yaml``: controller parameters x scenarios x seeds, in-process runs.

A spec names the scenarios (shipped names, files, or ``table4:K``: the figure-8 with
Table 4's K-th post), the parameters (dotted names of config/controller.yaml: a list is a
grid axis, a scalar is fixed, ``{uniform: [lo, hi]}`` / ``{loguniform: [lo, hi]}`` are
drawn when ``samples`` is given), the seeds, and optionally the sensor and a duration cap
(docs/modules.md, sweep, has the schema). Every point (parameter set, scenario, seed) runs
the shipped configuration with its values on top, validated before anything runs,
through the robot's pipeline (a sensor) or on the true person (``truth``); a point with
obstacles also gets Table 4's P_fail verdict.

With ``--out DIR`` each finished point is a row in ``DIR/part-*.parquet``, flushed every
FLUSH_PERIOD s and on Ctrl-C; a rerun skips the points already there (each known by a
hash of its inputs), and ``DIR/tradeoff.png`` plots V_RMS against P_fail or T_uc with the
Pareto front marked.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from accompany_ros.core.config import default_config
from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.files import key_name, load_yaml, number, shown
from accompany_ros.core.metrics import trial_verdict
from accompany_ros.core.params import (
    ControllerConfig,
    ParameterError,
    build,
    config_dir,
    read_ros_params,
    specs,
)
from accompany_ros.evaluate import parallel
from accompany_ros.harness.runner import run, run_sensed
from accompany_ros.sim.scenario import MAX_DURATION, Scenario, resolve
from accompany_ros.sim.world import SensorParams

SPEC_KEYS = {"scenarios", "params", "seeds", "samples", "sample_seed", "sensor", "duration"}
TABLE4_PREFIX = "table4:"
TABLE4_SEED = 1  # Table 4's default seed (accompany bench table4 --seed 1)
FLUSH_PERIOD = 2.0  # s between Parquet parts while a sweep runs
FLUSH_ROWS = 64  # or this many finished points, whichever comes first
PLOT_NAME = "tradeoff.png"
#: points in one sweep at most (parameter sets x scenarios x seeds), checked before any is built
MAX_POINTS = 10_000
MAX_SEED = 2**32 - 1
MAX_TABLE4 = 10_000  # placements


class SweepSpecError(AccompanyError):
    """A malformed sweep spec: one line, exit 2."""


@dataclasses.dataclass(frozen=True)
class Spec:
    param_sets: list[dict[str, Any]]
    scenarios: list[str]
    seeds: list[int]
    sensor: dict[str, Any] | None  # None: the true person
    duration: float | None


# -- the spec --------------------------------------------------------------------------------


@functools.cache
def _controller_defaults() -> tuple[tuple[str, Any], ...]:
    """The shipped controller.yaml as dotted names the controller dataclass knows (read
    once per process: a sweep builds one config per point)."""
    known = {s.name for s in specs(ControllerConfig)}
    flat = read_ros_params(config_dir() / "controller.yaml", "controller")
    return tuple((k, v) for k, v in flat.items() if k in known)


def controller_config(params: Mapping[str, Any]) -> ControllerConfig:
    """The shipped defaults with ``params`` (dotted names) on top; ParameterError if invalid."""
    return build(ControllerConfig, {**dict(_controller_defaults()), **params})


def _axis(name: str, value: Any, sampled: bool) -> Any:
    if isinstance(value, Mapping):
        if not sampled:
            raise SweepSpecError(f"params.{name}: a range ({', '.join(value)}) needs 'samples: N'")
        if len(value) != 1 or next(iter(value)) not in ("uniform", "loguniform"):
            raise SweepSpecError(f"params.{name}: expected {{uniform: [lo, hi]}} or {{loguniform: [lo, hi]}}")
        kind, bounds = next(iter(value.items()))
        if (not isinstance(bounds, list) or len(bounds) != 2
                or not all(isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b) for b in bounds)
                or not bounds[0] <= bounds[1] or (kind == "loguniform" and bounds[0] <= 0)):
            raise SweepSpecError(f"params.{name}.{kind}: expected finite [lo, hi] with lo <= hi (lo > 0 for loguniform)")
        return (kind, float(bounds[0]), float(bounds[1]))
    if isinstance(value, list):
        if not value:
            raise SweepSpecError(f"params.{name}: an empty list gives no points")
        return list(value)
    return [value]


def _param_sets(params: Mapping[str, Any], samples: int | None, sample_seed: int) -> list[dict[str, Any]]:
    axes = {str(k): _axis(str(k), v, samples is not None) for k, v in params.items()}
    if samples is None:
        names = list(axes)
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(axes[n] for n in names))]
    rng = np.random.default_rng(sample_seed)
    out = []
    for _ in range(samples):
        d: dict[str, Any] = {}
        for name, ax in axes.items():
            if isinstance(ax, tuple):
                kind, lo, hi = ax
                d[name] = float(rng.uniform(lo, hi)) if kind == "uniform" else float(
                    math.exp(rng.uniform(math.log(lo), math.log(hi))))
            else:
                d[name] = ax[int(rng.integers(len(ax)))]
        out.append(d)
    return out


def _sensor(value: Any) -> dict[str, Any] | None:
    if value is None:
        value = "vicon"
    if value == "truth":
        return None
    if isinstance(value, str):
        value = {"source": value}
    if not isinstance(value, Mapping):
        raise SweepSpecError(f"sensor: expected truth, amfitrack, vicon or a mapping of sensor parameters, got {shown(value, choice=True)}")
    try:
        build(SensorParams, dict(value))
    except ParameterError as err:
        raise SweepSpecError(f"sensor: {err}") from err
    return dict(value)


def load_spec(path: Path) -> Spec:
    """Read and validate a spec; every point's parameters and scenario are checked here."""
    doc = load_yaml(path, "sweep spec")
    if not isinstance(doc, Mapping):
        raise SweepSpecError(f"{path}: expected a mapping with scenarios, params, seeds")
    return parse_spec(doc, Path(path).parent)


def parse_spec(doc: Mapping[str, Any], folder: Path = Path(".")) -> Spec:
    unknown = sorted((k for k in doc if k not in SPEC_KEYS), key=str)
    if unknown:
        raise SweepSpecError(f"unknown key(s) {', '.join(key_name(k, quote=False) for k in unknown)} "
                             f"(expected {', '.join(sorted(SPEC_KEYS))})")
    scenarios = doc.get("scenarios")
    if isinstance(scenarios, str):
        scenarios = [scenarios]
    if not isinstance(scenarios, list) or not scenarios or not all(isinstance(s, str) for s in scenarios):
        raise SweepSpecError("scenarios: expected a non-empty list of names or files")
    if len(scenarios) > MAX_POINTS:
        raise SweepSpecError(f"scenarios: {len(scenarios)}, more than the {MAX_POINTS} points allowed")
    seeds = doc.get("seeds", [0])
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        seeds = [seeds]
    if (not isinstance(seeds, list) or not seeds or len(seeds) > MAX_POINTS
            or not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED for s in seeds)):
        raise SweepSpecError(f"seeds: expected a list of 1 to {MAX_POINTS} integers in [0, {MAX_SEED}]")
    params = doc.get("params") or {}
    if not isinstance(params, Mapping):
        raise SweepSpecError("params: expected a mapping of dotted parameter names")
    samples = doc.get("samples")
    if samples is not None and (not isinstance(samples, int) or isinstance(samples, bool)
                                or not 1 <= samples <= MAX_POINTS):
        raise SweepSpecError(f"samples: expected an integer in [1, {MAX_POINTS}]")
    sample_seed = doc.get("sample_seed", 0)
    if not isinstance(sample_seed, int) or isinstance(sample_seed, bool):
        raise SweepSpecError("sample_seed: expected an integer")
    duration = doc.get("duration")
    if duration is not None:
        duration = number(duration, "duration", 0.0, MAX_DURATION, "s", lo_open=True, error=SweepSpecError)
    n_sets = samples if samples is not None else math.prod(len(v) if isinstance(v, list) else 1
                                                           for v in params.values())
    if n_sets * len(scenarios) * len(seeds) > MAX_POINTS:
        raise SweepSpecError(f"{n_sets} parameter sets x {len(scenarios)} scenarios x {len(seeds)} seeds: "
                             f"more than the {MAX_POINTS} points allowed")
    sets = _param_sets(params, samples, sample_seed)
    for ps in sets:
        try:
            controller_config(ps)
        except ParameterError as err:
            raise SweepSpecError(f"params: {err}") from err
    names = [_scenario_ref(s, folder) for s in scenarios]
    for n in names:
        scenario(n)  # a missing or malformed scenario is refused before any run
    return Spec(sets, names, list(seeds), _sensor(doc.get("sensor")), None if duration is None else float(duration))


def _scenario_ref(name: str, folder: Path) -> str:
    """A shipped name or table4:K as given; a scenario file as an absolute path (taken from
    the working directory, else from the spec's folder), since a worker opens it itself."""
    if name.startswith(TABLE4_PREFIX):
        k = name[len(TABLE4_PREFIX):]
        if not (k.isdigit() and len(k) <= 5 and int(k) < MAX_TABLE4):
            raise SweepSpecError(f"scenarios: {shown(name, choice=True)}: expected table4:K with K a placement index "
                                 f"in [0, {MAX_TABLE4 - 1}]")
        return name
    p = Path(name)
    if resolve(name) == p:  # a path, not a shipped name
        if not p.is_absolute() and not p.is_file() and (folder / p).is_file():
            p = folder / p
        return str(p.resolve())
    return name


@functools.cache
def _table4_placements(n: int) -> tuple[tuple[float, float], ...]:
    from accompany_ros.bench.tables import random_placements

    return tuple(random_placements(default_config(), n, TABLE4_SEED))


def scenario(ref: str) -> Scenario:
    if ref.startswith(TABLE4_PREFIX):
        from accompany_ros.bench.tables import OBSTACLE_RADIUS, figure8_scenario

        k = int(ref[len(TABLE4_PREFIX):])
        x, y = _table4_placements(k + 1)[k]
        sc = figure8_scenario((0.0, default_config().rho_d, 0.0))
        return dataclasses.replace(sc.with_obstacles(np.array([[x, y, OBSTACLE_RADIUS]])), name=ref)
    return Scenario.load_named(ref)


# -- points ------------------------------------------------------------------------------------


def points(spec: Spec) -> list[dict[str, Any]]:
    """Every (parameter set, scenario, seed) as a small, self-describing job."""
    out = []
    for ps, sc, seed in itertools.product(spec.param_sets, spec.scenarios, spec.seeds):
        p = {"params": ps, "scenario": sc, "seed": seed, "sensor": spec.sensor, "duration": spec.duration}
        p["id"] = point_id(p)
        out.append(p)
    return out


def point_id(p: Mapping[str, Any]) -> str:
    ident = {k: p[k] for k in ("params", "scenario", "seed", "sensor", "duration")}
    return hashlib.sha1(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def run_point(p: Mapping[str, Any]) -> dict[str, Any]:
    """One point, in whatever process (or Dask worker) this runs in -> one result row."""
    cfg = controller_config(p["params"])
    sc = scenario(p["scenario"])
    if p["duration"] is not None:
        sc = dataclasses.replace(sc, duration=min(sc.duration, float(p["duration"])))
    sensor = p["sensor"]
    if sensor is None:
        log = run(sc, cfg)
    else:
        log = run_sensed(sc, cfg, build(SensorParams, sensor), int(p["seed"]))
    m = log.metrics()
    row: dict[str, Any] = {
        "id": p["id"], "params": dict(p["params"]), "scenario": p["scenario"], "seed": int(p["seed"]),
        "sensor": "truth" if sensor is None else str(sensor.get("source", SensorParams.source)),
        "t_uc": m.t_uc, "e_rms": dict(m.e_rms), "v_rms": dict(m.v_rms), "collisions": m.collisions,
        "converged": m.converged, "t_converge": m.t_converge, "min_person_distance": m.min_person_distance,
        "min_obstacle_clearance": _finite(m.min_obstacle_clearance), "failed": None, "returned": None,
    }
    if len(sc.obstacles):
        v = trial_verdict(log.t, log.robot, log.person, log.side, log.rho_d, sc.obstacles, log.robot_radius)
        row["failed"], row["returned"] = v.failed, v.returned
    return row


# -- Parquet -----------------------------------------------------------------------------------

FLAT = [("e_rms", ("rho", "alpha", "beta")), ("v_rms", ("v", "w"))]
#: a row's keys in the order they are printed, fresh or read back from Parquet
ROW_KEYS = ("id", "params", "scenario", "seed", "sensor", "t_uc", "e_rms", "v_rms", "collisions", "converged",
            "t_converge", "min_person_distance", "min_obstacle_clearance", "failed", "returned")


def _flat(row: Mapping[str, Any]) -> dict[str, Any]:
    d = {k: v for k, v in row.items() if k not in ("params", "e_rms", "v_rms")}
    d["params"] = json.dumps(row["params"], sort_keys=True)
    for group, keys in FLAT:
        for k in keys:
            d[f"{group}_{k}"] = float(row[group][k])
    for name, value in row["params"].items():  # one column per parameter, for analysis
        d[f"param:{name}"] = value
    return d


def _unflat(d: Mapping[str, Any]) -> dict[str, Any]:
    row = {k: v for k, v in d.items() if not k.startswith("param:") and not any(k.startswith(g + "_") for g, _ in FLAT)}
    row["params"] = json.loads(d["params"])
    for group, keys in FLAT:
        row[group] = {k: d[f"{group}_{k}"] for k in keys}
    return {k: row.get(k) for k in ROW_KEYS}


def write_part(out: Path, rows: list[dict[str, Any]]) -> Path:
    """One Parquet file of ``rows``, written under a temporary name and renamed (a kill
    mid-write leaves no half file that a resume would trust)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out.mkdir(parents=True, exist_ok=True)
    name = f"part-{time.time_ns()}-{rows[0]['id'][:8]}.parquet"
    tmp = out / f".{name}.tmp"
    pq.write_table(pa.Table.from_pylist([_flat(r) for r in rows]), tmp)
    tmp.rename(out / name)
    return out / name


#: a row read back must have these as numbers (the summary averages them)
NUMERIC = ("t_uc", "collisions")


def _complete(row: Mapping[str, Any]) -> bool:
    return (all(isinstance(row.get(k), (int, float)) for k in NUMERIC)
            and all(isinstance(v, (int, float)) for g, _ in FLAT for v in row[g].values()))


def read_rows(out: Path) -> dict[str, dict[str, Any]]:
    """Rows already in ``out`` by point id. A file that does not read, or a row with a
    missing metric (a null t_uc), is reported in one line and its points run again."""
    import pyarrow.parquet as pq

    rows: dict[str, dict[str, Any]] = {}
    if not out.is_dir():
        return rows
    for f in sorted(out.glob("part-*.parquet")):
        try:
            got = [_unflat(d) for d in pq.read_table(f).to_pylist()]
        except (OSError, ValueError, KeyError, TypeError) as err:  # pyarrow raises ArrowInvalid (a ValueError)
            print(f"accompany sweep: {f}: unreadable, its points run again ({type(err).__name__})", file=sys.stderr)
            continue
        bad = [r for r in got if not _complete(r)]
        if bad:
            print(f"accompany sweep: {f}: {len(bad)} row(s) with a missing metric, those points run again",
                  file=sys.stderr)
        for r in got:
            if _complete(r):
                rows.setdefault(r["id"], r)
    return rows


def check_out(out: Path) -> None:
    """Refuse an output folder the sweep could not write, before the first point runs:
    an existing file, a folder under a file, a read-only or immutable folder (found by
    writing and removing a probe file, which also catches a read-only file system)."""
    if out.exists() and not out.is_dir():
        raise SweepSpecError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".probe-{os.getpid()}.tmp"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise SweepSpecError(f"--out {out}: cannot write there ({err.strerror or type(err).__name__})") from None


# -- running ----------------------------------------------------------------------------------


@dataclasses.dataclass
class SweepResult:
    rows: list[dict[str, Any]]  # in the order of the points
    reused: int  # points found in --out
    ran: int  # points run now


def sweep(pts: list[dict[str, Any]], out: Path | None = None, workers: int = 1, scheduler: str | None = None,
          progress: bool = False, always: bool = False) -> SweepResult:
    """Run the points not yet in ``out``; a KeyboardInterrupt keeps the finished ones."""
    done = read_rows(out) if out is not None else {}
    todo = [p for p in pts if p["id"] not in done]
    reused = len(pts) - len(todo)
    buffer: list[dict[str, Any]] = []
    last = time.monotonic()
    ran = 0

    def flush() -> None:
        nonlocal buffer, last
        if out is not None and buffer:
            write_part(out, buffer)
        buffer, last = [], time.monotonic()

    keys = [f"accompany-sweep-{p['id']}" for p in todo]
    try:
        for i, row in parallel.imap_unordered(run_point, todo, workers=workers, scheduler=scheduler, keys=keys,
                                              progress=progress, desc="sweep", always=always):
            if todo[i]["id"] in done:  # a job reported twice (never expected): keep the first
                continue
            done[todo[i]["id"]] = row
            buffer.append(row)
            ran += 1
            if len(buffer) >= FLUSH_ROWS or time.monotonic() - last >= FLUSH_PERIOD:
                flush()
    finally:  # Ctrl-C included: what finished is on disk
        flush()
    return SweepResult([done[p["id"]] for p in pts], reused, ran)


# -- the trade-off ------------------------------------------------------------------------------


def summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per parameter set: mean T_uc, E_rho, V_RMS over its points, collisions, P_fail."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(json.dumps(r["params"], sort_keys=True), []).append(r)
    out = []
    for key, rs in groups.items():
        trials = [r["failed"] for r in rs if r["failed"] is not None]
        out.append({
            "params": json.loads(key), "points": len(rs),
            "t_uc": float(np.mean([r["t_uc"] for r in rs])),
            "e_rho": float(np.mean([r["e_rms"]["rho"] for r in rs])),
            "v_rms_v": float(np.mean([r["v_rms"]["v"] for r in rs])),
            "v_rms_w": float(np.mean([r["v_rms"]["w"] for r in rs])),
            "collisions": int(sum(r["collisions"] for r in rs)),
            "p_fail": float(np.mean(trials)) if trials else None,
        })
    return out


def pareto(xy: list[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats on both coordinates (lower is better)."""
    front = []
    for i, (x, y) in enumerate(xy):
        if not any((a <= x and b <= y) and (a < x or b < y) for j, (a, b) in enumerate(xy) if j != i):
            front.append(i)
    return front


def plot(groups: list[dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    use_pfail = all(g["p_fail"] is not None for g in groups)
    xname = "p_fail" if use_pfail else "t_uc"
    xy = [(float(g[xname]), float(g["v_rms_v"])) for g in groups]
    front = sorted(pareto(xy), key=lambda i: xy[i])
    fig, ax = plt.subplots(figsize=(7, 5), dpi=110)
    ax.scatter([p[0] for p in xy], [p[1] for p in xy], s=18, color="0.55", label="parameter sets")
    ax.plot([xy[i][0] for i in front], [xy[i][1] for i in front], "o-", color="C3", label="Pareto front")
    for i in front:
        label = ", ".join(f"{k.rsplit('.', 1)[-1]}={v:.3g}" if isinstance(v, float) else f"{k.rsplit('.', 1)[-1]}={v}"
                          for k, v in groups[i]["params"].items())
        ax.annotate(label, xy[i], textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("P_fail" if use_pfail else "mean T_uc (s)")
    ax.set_ylabel("mean V_RMS v (m/s per step)")
    ax.set_title("accompany sweep: smoothness against " + ("failure rate" if use_pfail else "discomfort time"))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


# -- command line ----------------------------------------------------------------------------------


SPEC_HELP = """spec example:
  scenarios: [figure8, straight_left]     # shipped names, scenario files, or table4:K
  params: {admittance.k_xy: [0.5, 1.0]}   # dotted names as in config/controller.yaml; list = grid axis
  seeds: [0, 1, 2]
optional: samples: N (random draw; ranges as {uniform: [lo, hi]} or {loguniform: [lo, hi]}),
  sample_seed, sensor: truth|amfitrack|vicon or {source: vicon, dropout: 0.1}, duration: S (cap)"""


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.description = "Controller parameters x scenarios x seeds, each point an in-process run."
    p.epilog = SPEC_HELP
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("spec", type=Path, help="sweep spec YAML (see below)")
    p.add_argument("--json", action="store_true", help='print {"points": N, "rows": [...]}')
    p.add_argument("--out", type=Path, metavar="DIR", help="Parquet rows and the trade-off plot; resumable")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on an existing Dask cluster, e.g. tcp://host:8786 (default: $DASK_SCHEDULER_ADDRESS)")
    p.add_argument("--workers", type=int, default=0, help="local processes (default: all cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="a progress bar even when stderr is not a terminal")
    p.set_defaults(func=cmd_sweep)


def _fmt(groups: list[dict[str, Any]]) -> str:
    lines = [f"{'points':>6} {'T_uc s':>7} {'E_rho m':>8} {'V_RMS v':>8} {'V_RMS w':>8} {'coll':>5} {'P_fail':>7}  params"]
    for g in groups:
        pf = "-" if g["p_fail"] is None else f"{g['p_fail']:.1%}"
        ps = " ".join(f"{k}={v}" for k, v in g["params"].items()) or "(defaults)"
        lines.append(f"{g['points']:6d} {g['t_uc']:7.2f} {g['e_rho']:8.4f} {g['v_rms_v']:8.5f} {g['v_rms_w']:8.5f} "
                     f"{g['collisions']:5d} {pf:>7}  {ps}")
    return "\n".join(lines)


def cmd_sweep(args: argparse.Namespace) -> int:
    if args.workers < 0:
        raise SweepSpecError("--workers must not be negative")
    spec = load_spec(args.spec)
    if args.out is not None:
        check_out(args.out)
    pts = points(spec)
    scheduler = parallel.scheduler_address(args.scheduler)
    workers = args.workers or parallel.default_workers()
    try:
        res = sweep(pts, args.out, workers=workers, scheduler=scheduler, progress=not args.no_progress,
                    always=args.progress)
    except KeyboardInterrupt:
        kept = f"{len(read_rows(args.out))} finished points are in {args.out}; the same command resumes" \
            if args.out else "nothing kept (no --out)"
        print(f"accompany sweep: interrupted; {kept}", file=sys.stderr)
        return 130
    where = f" on {scheduler}" if scheduler else f" in {workers} local process(es)"
    print(f"accompany sweep: {len(pts)} points, {res.reused} already in {args.out}, ran {res.ran}{where}"
          if args.out else f"accompany sweep: {len(pts)} points, ran {res.ran}{where}", file=sys.stderr)
    groups = summary(res.rows)
    if args.out is not None:
        print(f"wrote {plot(groups, args.out / PLOT_NAME)}", file=sys.stderr)
    if args.json:
        print(json.dumps({"points": len(pts), "rows": res.rows}))
    else:
        print(_fmt(groups))
    return 0
