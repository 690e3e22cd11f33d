"""``accompany bench report``: the benches docs/results.md and docs/design.md quote, run
and rendered.

Each bench of :data:`BENCHES` runs as its own process (``python -m accompany_ros.cli
bench <name> ... --json``), so the report depends on the command line only, never on
where a bench's code lives. Its JSON is saved, with the command, the date, the commit and
the machine (cores, CPU model, the ``bench step`` p50 measured just before it), as
``<out>/<bench>.json``, written atomically. ``--write`` renders docs/results.md from those
files; ``--from DIR`` renders from saved files without running anything.

``--ablations`` runs, per rule of ``accompany rules`` (``--only`` names a subset), Table 3,
Table 4 and the real walks with that rule's switch at its off value (``--set
<switch>=<off>``), saved as ``<out>/ablations/<rule>.json``; with ``--write`` it renders the
ablation section of docs/design.md (between its two ``ablations`` markers) from whatever
rule files exist. A missing or unreadable file the rendering needs is one line and exit 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from accompany_ros.core.errors import AccompanyError, UsageError

#: the repository: accompany_ros/bench/ -> the checkout
REPO = Path(__file__).resolve().parents[2]
DEFAULT_OUT = Path("build") / "results"
#: the shared pedestrian files, next to the checkout
DEFAULT_DATA = REPO.parent / "shared" / "data" / "pedestrians"
WALK_FILES = ("biwi_hotel.txt", "crowds_zara01.txt")
ABLATIONS = "ablations"
BEGIN_MARK = "<!-- ablations: begin (accompany bench report --ablations --write renders this part) -->"
END_MARK = "<!-- ablations: end -->"


class ReportError(AccompanyError):
    """A bench that failed, or a saved result that is missing or unreadable."""


@dataclasses.dataclass(frozen=True)
class Bench:
    """One bench of the report: its ``accompany bench`` arguments (``{data}`` and ``{walks}``
    stand for the data folder and the walk files) and whether it needs the data folder."""

    name: str
    args: tuple[str, ...]
    needs_data: bool = False
    workers: bool = True  # takes --workers


BENCHES: tuple[Bench, ...] = (
    Bench("step", ("step",), workers=False),
    Bench("table3", ("table3", "--paper")),
    Bench("table4", ("table4", "--trials", "200", "--seed", "1", "--literal", "--paper")),
    Bench("table4-seed1234", ("table4", "--trials", "300", "--seed", "1234", "--tuned", "--literal")),
    Bench("table4-seed99", ("table4", "--trials", "300", "--seed", "99", "--tuned", "--literal")),
    Bench("faults", ("faults",)),
    Bench("faults-amfitrack", ("faults", "--source", "amfitrack")),
    Bench("suite", ("suite", "--data", "{data}"), needs_data=True),
    Bench("walks-truth", ("walks", "--sensing", "truth", "--methods", "admittance,pid,vsm", "--files", "{walks}"),
          needs_data=True),
    Bench("walks-vicon", ("walks", "--sensing", "vicon", "--methods", "admittance,pid,vsm", "--files", "{walks}"),
          needs_data=True),
)
BENCH_NAMES = tuple(b.name for b in BENCHES)


# --- running -------------------------------------------------------------------------


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def commit() -> dict[str, Any]:
    """HEAD's short hash, and the files of the code or configuration that differ from it."""
    changed = [line[3:] for line in _git("status", "--porcelain", "--", "accompany_ros", "config",
                                          "setup.py").splitlines() if line.strip()]
    return {"commit": _git("rev-parse", "--short=10", "HEAD") or "unknown", "dirty": bool(changed),
            "changed": changed}


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    try:
        for line in cpuinfo.read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def machine(step_p50_us: float | None) -> dict[str, Any]:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {"cores": os.cpu_count() or 1, "cpu": cpu_model(), "step_p50_us": step_p50_us,
            "load_avg_1min": None if load is None else round(load, 2)}


def _shown(argv: Sequence[str]) -> str:
    return " ".join(["accompany", "bench", *argv])


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def run_bench(argv: Sequence[str], ok_codes: tuple[int, ...] = (0,)) -> tuple[dict[str, Any], float, int]:
    """One ``accompany bench`` command as its own process: its JSON, wall time and exit code."""
    cmd = [sys.executable, "-m", "accompany_ros.cli", "bench", *argv]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t0
    try:
        res = json.loads(proc.stdout)
    except json.JSONDecodeError:
        res = None
    if proc.returncode not in ok_codes or not isinstance(res, dict):
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise ReportError(f"`{_shown(argv)}` exited {proc.returncode}: {last}")
    return res, wall, proc.returncode


def step_mark() -> float:
    """The speed mark: ``bench step`` p50 (us) on the figure-8 with posts, now."""
    res, _, _ = run_bench(["step", "--json"])
    return float(res["us_per_step"]["p50"])


def save(path: Path, record: dict[str, Any]) -> None:
    """Write ``record`` as JSON to ``path`` atomically (a reader never sees half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, json.dumps(record, indent=1) + "\n")


def bench_argv(bench: Bench, data: Path, workers: int) -> list[str]:
    argv: list[str] = []
    for a in bench.args:
        if a == "{data}":
            argv.append(_rel(data))
        elif a == "{walks}":
            argv += [_rel(data / f) for f in WALK_FILES]
        else:
            argv.append(a)
    if bench.workers:
        argv += ["--workers", str(workers)]
    return [*argv, "--json"]


def _rel(p: Path) -> str:
    try:
        return os.path.relpath(p, REPO)
    except ValueError:
        return str(p)


def _data_missing(data: Path) -> str | None:
    missing = [f for f in ("crowds_zara01.txt", *WALK_FILES) if not (data / f).is_file()]
    return None if not missing else f"the pedestrian data ({_rel(data)}: {', '.join(sorted(set(missing)))}) is missing"


def _log(msg: str) -> None:
    print(f"report: {msg}", file=sys.stderr, flush=True)


def run_benches(names: Sequence[str], out: Path, data: Path, workers: int) -> list[Path]:
    """Run the named benches, saving each record as soon as it is done; a bench that fails
    stops the run (the ones before it are saved)."""
    saved = []
    for bench in (b for b in BENCHES if b.name in names):
        argv = bench_argv(bench, data, workers)
        base = {"bench": bench.name, "command": _shown(argv), "date": _now(), **commit()}
        missing = _data_missing(data) if bench.needs_data else None
        if missing:
            record = {**base, "machine": machine(None), "skipped": missing}
            _log(f"{bench.name}: skipped, {missing}")
        else:
            mark = step_mark()
            _log(f"{bench.name}: {base['command']}")
            res, wall, code = run_bench(argv, (0, 1) if bench.args[0] == "faults" else (0,))
            record = {**base, "machine": machine(mark), "wall_s": round(wall, 1), "exit_code": code, "result": res}
            _log(f"{bench.name}: {wall:.0f} s")
        path = out / f"{bench.name}.json"
        save(path, record)
        saved.append(path)
    return saved


def load_record(path: Path) -> dict[str, Any]:
    """A saved record; a missing or broken one is a :class:`ReportError`."""
    if not path.is_file():
        raise ReportError(f"{path}: missing (run `accompany bench report --only {path.stem}`)")
    try:
        rec = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ReportError(f"{path}: not a saved result ({err})") from err
    if not isinstance(rec, dict) or "command" not in rec or ("result" not in rec and "skipped" not in rec):
        raise ReportError(f"{path}: not a saved result (no command and result)")
    return rec


# --- rendering results.md ------------------------------------------------------------


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x:.1%}"


def _f(x: float | None, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def provenance(rec: dict[str, Any]) -> str:
    """The line under each table: command, date, commit, machine and speed mark."""
    m = rec.get("machine", {})
    mark = m.get("step_p50_us")
    speed = f", `bench step` p50 {mark:.1f} µs" if isinstance(mark, (int, float)) else ""
    load = m.get("load_avg_1min")
    load_s = f", load average {load:.1f}" if isinstance(load, (int, float)) else ""
    wall = f", {rec['wall_s']:.0f} s wall" if isinstance(rec.get("wall_s"), (int, float)) else ""
    dirty = _dirty(rec)
    return (f"*`{rec['command']}`: {rec.get('date', '?')}, commit {rec.get('commit', '?')}{dirty}; "
            f"{m.get('cores', '?')} cores, {m.get('cpu', '?')}{speed}{load_s}{wall}.*")


def _dirty(rec: dict[str, Any]) -> str:
    if not rec.get("dirty"):
        return ""
    changed = rec.get("changed")
    return f" with uncommitted changes to {', '.join(changed)}" if changed else " with uncommitted changes"


def _skipped(rec: dict[str, Any]) -> list[str] | None:
    if "skipped" in rec:
        return [f"Not measured: {rec['skipped']}.", "", f"*`{rec['command']}`: skipped {rec.get('date', '?')}.*"]
    return None


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in rows)]


def _paper_table3() -> Mapping[tuple[str, str], tuple[float, ...]]:
    from accompany_ros.bench.tables import PAPER_TABLE3

    return PAPER_TABLE3


def render_table3(rec: dict[str, Any]) -> list[str]:
    res = rec["result"]
    paper = _paper_table3()
    out = ["## Table 3: following", "",
           "Straight walks from the six start poses of the paper's Fig. 5 pooled, and the figure-8 from 2 m to "
           "the person's left; true person state, 100 Hz. A row pools its runs: E_RMS and V_RMS are the RMS of "
           "the per-run values, T_uc and the closest approach over all runs. `<method>_paper` rows switch every "
           "rule beyond the paper off (`accompany rules`). The V_RMS reduction is 1 - the mean of "
           "admittance / baseline over the four V_RMS entries (straight v and w, figure-8 v and w), each "
           "weighted equally; *steady* does not charge the first command's jump from rest.", ""]
    red = []
    for label, r in (("acceleration limiter on, steady", res["with_accel_limit"]["v_rms_reduction_steady"]),
                     ("acceleration limiter on", res["with_accel_limit"]["v_rms_reduction"]),
                     ("limiter off, steady", res["v_rms_reduction_steady"]),
                     ("limiter off (the paper's conditions; paper 69.6 % / 67.1 %)", res["v_rms_reduction"])):
        red.append([label, _pct(r["pid"]), _pct(r["vsm"])])
    out += _table(["V_RMS reduction vs", "PID", "VSM"], red) + [""]
    head = ["trajectory", "method", "E rho m", "E alpha rad", "E beta rad", "V_RMS v", "V_RMS w", "T_uc s",
            "closest m", "paper E rho / alpha / beta, V v / w, T_uc"]
    for label, part in (("With the acceleration limiter on:", res["with_accel_limit"]), ("Limiter off:", res)):
        rows = []
        for r in part["runs"]:
            p = paper.get((r["trajectory"], r["method"]))
            e, v = r["e_rms"], r["v_rms"]
            rows.append([r["trajectory"], r["method"], f"{e['rho']:.3f}", f"{e['alpha']:.3f}", f"{e['beta']:.3f}",
                         f"{v['v']:.4f}", f"{v['w']:.4f}", f"{r['t_uc']:.1f}", f"{r['min_person_distance']:.2f}",
                         "-" if p is None else f"{p[0]:.3f} / {p[1]:.3f} / {p[2]:.3f}, {p[3]:.3f} / {p[4]:.3f}, "
                                               f"{p[5]:.1f}"])
        out += [label, "", *_table(head, rows), ""]
    return [*out, provenance(rec)]


def _table4_rows(res: dict[str, Any]) -> list[list[str]]:
    rows = []
    for m, r in res["methods"].items():
        rows.append([m, _pct(r["p_fail"]), str(r["collisions"]), str(r["not_returned"]),
                     _f(r["median_return_s"], 1), "-" if r["paper_p_fail"] is None else f"{r['paper_p_fail']:.0%}",
                     f"{r['paper_placements_p_fail']:.0%}"])
    return rows


TABLE4_HEAD = ["avoidance", "P_fail", "collisions", "not returned", "median return s", "paper",
               "paper's 10 placements (mapped)"]


def render_table4(rec: dict[str, Any], held_out: Sequence[dict[str, Any]]) -> list[str]:
    res = rec["result"]
    out = ["## Table 4: avoidance", "",
           "One 0.3 m post per trial on the robot's expected (LEFT) path of the figure-8 at a seeded random time "
           "and offset; admittance following with each avoidance method; true person state, acceleration limiter "
           "on. P_fail = a collision, or not back beside the person (|rho - rho_d| <= 0.2 m, |alpha - alpha_d| <= "
           "0.35 rad held for 1 s) within 5 s of the closest approach to the post. The shipped rows give every "
           "method the same help (target shaping, the formation change to tandem where the post blocks the "
           "side-by-side slot); *literal* rows are the avoidance as printed (influence distance 0.6 m, no target "
           "shaping, no formation change) with the shipped following; *paper* rows are the literal ones with "
           "every rule beyond the paper off; *tuned* rows use `config/tuned_avoidance.yaml` (`accompany bench "
           "tune-avoidance`: the same seeded search of each method's four gains on 20 training placements of "
           "seed 0). The last column runs the paper's ten placements, snapped to the expected path.", "",
           f"Seed {res['seed']}, {res['trials']} trials:", "", *_table(TABLE4_HEAD, _table4_rows(res)), "",
           provenance(rec)]
    for h in held_out:
        if (skip := _skipped(h)) is not None:
            out += ["", *skip]
            continue
        r = h["result"]
        out += ["", f"Held-out seed {r['seed']}, {r['trials']} trials:", "", *_table(TABLE4_HEAD, _table4_rows(r)),
                "", provenance(h)]
    return out


def render_faults(recs: Sequence[dict[str, Any]]) -> list[str]:
    out = ["## Sensing faults", "",
           "`harness.runner.run_sensed`: the sim world's pose source into the runtime pipeline the controller node "
           "runs (gates, estimator, supervisor, controller, safety limiter). T_uc after convergence on the "
           "figure-8 and the straight walk (the largest over the fault seeds; *walking* leaves out the person's "
           "final stop); P_fail with BD on Table 4-style placements.", ""]
    for rec in recs:
        if (skip := _skipped(rec)) is not None:
            out += [*skip, ""]
            continue
        r = rec["result"]
        fl = r["faults"]
        rows = [[r["source"], label, f"{arm['t_uc_after_max']:.2f}", f"{arm['t_uc_walking_max']:.2f}",
                 str(arm["all_converged"]), f"{arm['p_fail']:.0%}"]
                for label, arm in (("clean", r["clean"]), ("faulty", r["faulty"]))]
        out += [f"{r['source']}: faulty = {fl['dropout']:.0%} dropout, {fl['latency'] * 1e3:.0f} ms latency, "
                f"{fl['noise'] * 100:.0f} cm noise; {len(r['clean']['follow'])} following runs and {r['trials']} "
                f"placements per arm.", "",
                *_table(["source", "", "T_uc after convergence, max s", "walking only, max s", "all converged",
                         "P_fail"], rows), "", provenance(rec), ""]
    return out[:-1]


WALKS_HEAD = ["method", "runs with T_uc 0", "summed T_uc s", "of it: approach / standing / turning / walking s",
              "of it too far s (median peak beyond 1.2 m)", "closest m", "runs < 0.45 m",
              "E_RMS median rho / alpha / beta", "V_RMS median v / w", "time in band"]


def _walk_row(name: str, s: dict[str, Any]) -> list[str]:
    sit = s["t_uc_by_situation"]
    e, v = s["e_rms_median"], s["v_rms_median"]
    return [name, _pct(s["t_uc_zero_frac"]), f"{s['t_uc_sum']:.1f}",
            " / ".join(f"{sit[k]:.1f}" for k in ("approach", "standing", "turning", "walking")),
            f"{s['t_uc_far']:.1f} (+{s['far_excess_median']:.2f} m)", f"{s['min_person_distance']:.2f}",
            str(s["closer_than_intimate"]), f"{e['rho']:.3f} / {e['alpha']:.3f} / {e['beta']:.3f}",
            f"{v['v']:.4f} / {v['w']:.4f}", _pct(s.get("time_in_band_frac"))]


def render_walks(recs: Sequence[dict[str, Any]]) -> list[str]:
    out = ["## Real walks", "",
           "Every ETH/UCY track of the files named in the command with at least 12 s and 5 m of walking, the robot "
           "starting 2 m beside the person, both sides. *vicon* is the robot's own chain (the sim's VICON source "
           "into the runtime pipeline: gates, estimator, supervisor, controller, safety limiter), *truth* the "
           "true person state. The summed T_uc is split by what the person is doing at each out-of-band sample "
           "(`bench.real_walks.situations`: approach, until the robot first reaches its place; standing, or "
           "walking off within 1 s of standing; turning, more than 0.3 rad over the last 1 s; else walking); *too far* is the "
           "part with the robot beyond 1.2 m rather than within 0.6 m, with the median over the runs that lagged "
           "of how far beyond 1.2 m each got. *time in band* is the mean share of each run with 0.6 <= rho <= "
           "1.2 m counted from the first sample.", ""]
    for rec in recs:
        if (skip := _skipped(rec)) is not None:
            out += [*skip, ""]
            continue
        r = rec["result"]
        out += [f"{r['sensing']}, {r['tracks']} track{'s' if r['tracks'] != 1 else ''} of {', '.join(r['files'])} (both sides: "
                f"{2 * r['tracks']} runs per method):", "",
                *_table(WALKS_HEAD, [_walk_row(m, s) for m, s in r["methods"].items()]), ""]
        first = next(iter(r["methods"]))
        worst = [f"{w['file'].removesuffix('.txt')} #{w['track']} {w['side']} {w['t_uc']:.1f} s"
                 for w in r["methods"][first]["worst"] if w["t_uc"] > 0.0]
        out += [f"Worst {first} runs: {', '.join(worst) or 'none out of the band'}.", "", provenance(rec), ""]
    return out[:-1]


def render_suite(rec: dict[str, Any]) -> list[str]:
    out = ["## Everyday places", "",
           "The scenarios of `config/scenarios/suite/` x five following+avoidance pairs x two sensing modes "
           "(centres: a perfect detector's discs; scan: only a ray-cast LaserScan through the scan perception); "
           "the person's pose is true, the safety limiter after the control law. Success = no collision (walls "
           "and bystanders count), never inside 0.45 m of the person or 0.2 m (edge to edge) of a bystander, "
           "back beside the person within 5 s of the last forced formation change, and beside them at the end.",
           ""]
    if (skip := _skipped(rec)) is not None:
        return out + skip
    r = rec["result"]
    out += _table(["pair", "success rate"], [[k, f"{v:.0%}"] for k, v in r["success_rate"].items()]) + [""]

    def run(sc: str, sense: str) -> dict[str, Any] | None:
        return next((x for x in r["runs"] if (x["scenario"], x["sensing"], x["method"], x["avoidance"])
                     == (sc, sense, "admittance", "bd")), None)

    def cell(x: dict[str, Any] | None) -> str:
        return "-" if x is None else f"{x['t_uc']:.2f} / {x['t_forced']:.2f}" + ("" if x["success"] else " FAIL")

    def by(x: dict[str, Any] | None) -> str:
        d = None if x is None else x.get("min_bystander_distance")
        return "-" if d is None or d > 1e6 else f"{d:.2f}"

    scenarios = list(dict.fromkeys(x["scenario"] for x in r["runs"]))
    rows = [[sc, cell(run(sc, "centres")), cell(run(sc, "scan")), f"{by(run(sc, 'centres'))} / {by(run(sc, 'scan'))}"]
            for sc in scenarios]
    out += ["admittance+bd per scenario:", "",
            *_table(["scenario", "centres T_uc / forced s", "scan T_uc / forced s",
                     "closest bystander m (centres / scan)"], rows), ""]
    fails = [f"{x['method']}+{x['avoidance']} {x['scenario']} {x['sensing']}" for x in r["runs"] if not x["success"]]
    out += [f"Failures: {', '.join(fails) or 'none'}."]
    if r.get("skipped"):
        out += ["", "Skipped: " + "; ".join(r["skipped"]) + "."]
    return [*out, "", provenance(rec)]


def render_step(rec: dict[str, Any]) -> list[str]:
    r = rec["result"]
    us = r["us_per_step"]
    return ["## The control step", "",
            "Each call of the in-process runner's step (person model, controller step with its avoidance term and "
            "limiter, base integration, the log row) timed with `time.perf_counter_ns`, on one core; real-time "
            "factor = simulated time / timed wall time. This p50 is the speed mark quoted under every table: "
            "wall times scale with it, the metric values do not (every run is deterministic for its seed).", "",
            *_table(["scenario", "steps", "p50 µs", "p99 µs", "real-time factor", "compiled (mypyc)"],
                    [[r["scenario"], str(r["steps"]), f"{us['p50']:.1f}", f"{us['p99']:.1f}",
                      f"{r['real_time_factor']:.0f}", str(r["compiled"])]]),
            "", provenance(rec)]


OTHER_BENCHES = (
    ("accompany bench walks --sensing truth --bound", "the physical bound (a sampling MPC given the person's true "
     "future) and each method's gap to it"),
    ("accompany bench walks --sensing amfitrack", "the real walks through the AmfiTrack beacon's noise"),
    ("accompany demo", "the full ROS graph on the figure-8 with posts, recorded and evaluated from the bag"),
    ("accompany bench latency", "person pose in to cmd_vel out through the controller over DDS"),
    ("accompany bench flood", "the control loop's rate while its inputs are flooded"),
    ("accompany bench record", "what the recorder keeps at multiples of the demo's rates"),
)


def render_results(recs: dict[str, dict[str, Any]]) -> str:
    """docs/results.md from the saved records (``recs`` by bench name)."""
    lines = ["# Results", "",
             "Generated by `make results` (`accompany bench report --write`) from the JSON of the benches below; "
             "each table names the command that made it, when, on which commit and machine. The machine's speed "
             "mark is the `bench step` p50 measured just before each bench: wall times scale with it and with the "
             "load average given beside it, the metric values do not.", "",
             "How the figures are computed (`core/metrics.py`, docs/modules.md): convergence is the first time "
             "from which rho, alpha and beta stay within 0.05 m, 0.10 rad and 0.15 rad of their targets for 2 s; "
             "E_RMS (eq 17) per component over the converged window; V_RMS (eq 18) = RMS of the command's "
             "step-to-step change over the approach, up to convergence; T_uc (eq 19) = time with rho outside "
             "0.6-1.2 m after the first entry into that band; P_fail (eq 20) = a collision, or not back beside "
             "the person within 5 s of the closest approach to the post.", ""]
    lines += [*render_step(recs["step"]), ""]
    lines += [*render_table3(recs["table3"]), ""]
    lines += [*render_table4(recs["table4"], [recs["table4-seed1234"], recs["table4-seed99"]]), ""]
    lines += [*render_faults([recs["faults"], recs["faults-amfitrack"]]), ""]
    lines += [*render_walks([recs["walks-vicon"], recs["walks-truth"]]), ""]
    lines += [*render_suite(recs["suite"]), ""]
    lines += ["## Not in this report", "",
              "These measure the process graph or take long; run them by hand (`--help` and each bench's module "
              "docstring say what they measure):", ""]
    lines += [f"* `{cmd}`: {what}." for cmd, what in OTHER_BENCHES]
    return "\n".join(lines) + "\n"


def load_all(folder: Path) -> dict[str, dict[str, Any]]:
    return {name: load_record(folder / f"{name}.json") for name in BENCH_NAMES}


# --- ablations -----------------------------------------------------------------------


def rules() -> list[dict[str, Any]]:
    """``accompany rules --json``, as its own process like every bench."""
    proc = subprocess.run([sys.executable, "-m", "accompany_ros.cli", "rules", "--json"], capture_output=True,
                          text=True, cwd=REPO)
    if proc.returncode != 0:
        raise ReportError(f"`accompany rules --json` exited {proc.returncode}: {proc.stderr.strip()[-200:]}")
    rows: list[dict[str, Any]] = json.loads(proc.stdout)
    return rows


def off_value(v: Any) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


def sensed(rule: dict[str, Any]) -> bool:
    """Rules of the robot's own chain (the estimator, the pipeline, the safety limiter): the
    truth benches never run them, so their rows are the real walks through VICON alone."""
    return rule["stage"] in ("estimator", "pipeline", "limiter")


def ablation_set(rule: dict[str, Any]) -> tuple[str, str]:
    """The row's label and ``--set``: the rule off, or on where it ships off."""
    if rule["default"] == rule["off"] and isinstance(rule["off"], bool):
        return f"`{rule['name']}` on", f"{rule['switch']}={off_value(not rule['off'])}"
    return f"`{rule['name']}`", f"{rule['switch']}={off_value(rule['off'])}"


def ablation_commands(sets: Sequence[str], data: Path, workers: int, truth: bool = True,
                      vicon: bool = True) -> dict[str, list[str]]:
    extra = [a for s in sets for a in ("--set", s)]
    w = ["--workers", str(workers)]
    files = [_rel(data / f) for f in WALK_FILES]
    cmds: dict[str, list[str]] = {}
    if truth:
        cmds = {"table3": ["table3", *extra, *w, "--json"],
                "table4": ["table4", "--trials", "50", "--seed", "1", *extra, *w, "--json"],
                "walks_truth": ["walks", "--sensing", "truth", "--methods", "admittance", "--files", *files, *extra,
                                *w, "--json"]}
    if vicon:
        cmds["walks_vicon"] = ["walks", "--sensing", "vicon", "--methods", "admittance", "--files", *files, *extra,
                               *w, "--json"]
    return cmds


def _trim(key: str, res: dict[str, Any]) -> dict[str, Any]:
    """What the ablation table reads of a bench's JSON (the walks' per-run rows dropped)."""
    if key == "table3":
        return {"runs": res["with_accel_limit"]["runs"], "v_rms_reduction_steady":
                res["with_accel_limit"]["v_rms_reduction_steady"]}
    if key == "table4":
        return {"trials": res["trials"], "seed": res["seed"], "methods": res["methods"]}
    return {"methods": res["methods"], "tracks": res["tracks"], "files": res["files"]}


def run_ablations(names: Sequence[str], out: Path, data: Path, workers: int) -> list[Path]:
    """The shipped configuration (``shipped``) and each named rule off (on, where it ships
    off); a rule of the robot's own chain (:func:`sensed`) gets only the walks through VICON."""
    if _data_missing(data):
        raise ReportError(f"--ablations needs {_data_missing(data)}")
    by_name = {r["name"]: r for r in rules()}
    saved = []
    for name in names:
        rule = by_name.get(name)
        base: dict[str, Any] = {"rule": name, "date": _now(), **commit()}
        sets: list[str] = []
        if rule is not None:
            label, one = ablation_set(rule)
            sets = [one]
            base.update(switch=rule["switch"], off=rule["off"], stage=rule["stage"], label=label)
        cmds = ablation_commands(sets, data, workers, truth=rule is None or not sensed(rule))
        mark = step_mark()
        results, walls = {}, {}
        for key, argv in cmds.items():
            _log(f"ablation {name}: {_shown(argv)}")
            res, wall, _ = run_bench(argv)
            results[key], walls[key] = _trim(key, res), round(wall, 1)
        rec = {**base, "set": sets, "commands": {k: _shown(v) for k, v in cmds.items()}, "machine": machine(mark),
               "wall_s": walls, **results}
        path = out / ABLATIONS / f"{name}.json"
        save(path, rec)
        saved.append(path)
        _log(f"ablation {name}: {sum(walls.values()):.0f} s")
    return saved


#: the cells of a row whose rule the truth benches never run
AS_SHIPPED = "as shipped (not run)"


def _t3(rec: dict[str, Any], traj: str) -> str:
    if "table3" not in rec:
        return AS_SHIPPED
    r = next(x for x in rec["table3"]["runs"] if x["trajectory"] == traj and x["method"] == "admittance")
    e = r["e_rms"]
    return f"{r['t_uc']:.1f} s; {e['rho']:.3f} / {e['alpha']:.3f} / {e['beta']:.3f}; {r['min_person_distance']:.2f} m"


def _walk_cell(rec: dict[str, Any], key: str) -> str:
    if key not in rec:
        return AS_SHIPPED if key == "walks_truth" else "-"
    s = rec[key]["methods"]["admittance"]
    return f"{s['t_uc_zero_frac']:.1%}, {s['t_uc_sum']:.1f} s, {s['min_person_distance']:.2f} m"


def render_ablations(folder: Path, rule_rows: Sequence[dict[str, Any]]) -> str:
    """The ablation section of docs/design.md from the rule files in ``folder`` (the
    shipped row is required; a rule without a file is named as not measured)."""
    shipped = load_ablation(folder / "shipped.json")
    head = ["rule off", "`--set`", "Table 3 straight: T_uc; E_RMS rho / alpha / beta; closest",
            "Table 3 figure-8: T_uc; E_RMS rho / alpha / beta; closest", "Table 4 P_fail bd / apf / vsm / bd2",
            "walks truth: T_uc 0, summed T_uc, closest", "walks vicon: T_uc 0, summed T_uc, closest"]

    def row(label: str, sets: str, rec: dict[str, Any]) -> list[str]:
        t4 = (" / ".join(f"{m['p_fail']:.0%}" for m in rec["table4"]["methods"].values()) if "table4" in rec
              else AS_SHIPPED)
        return [label, sets, _t3(rec, "straight"), _t3(rec, "figure8"), t4, _walk_cell(rec, "walks_truth"),
                _walk_cell(rec, "walks_vicon")]

    rows = [row("none (shipped)", "-", shipped)]
    measured, unmeasured = [], []
    recs = [shipped]
    for r in rule_rows:
        path = folder / f"{r['name']}.json"
        if not path.is_file():
            unmeasured.append(r["name"])
            continue
        rec = load_ablation(path)
        measured.append(r["name"])
        recs.append(rec)
        label, one = ablation_set(r)
        rows.append(row(label, f"`{one}`", rec))
    cmds = shipped["commands"]
    m = shipped["machine"]
    lines = ["Each row switches one rule off with `--set <switch>=<off value>` (a rule that ships off: on) on "
             "top of the shipped configuration and runs (admittance following; Table 4 with each avoidance "
             "method):", "",
             *(f"* `{c}`" for c in cmds.values()), "",
             "Table 3 with the acceleration limiter on (E_RMS in m / rad / rad); Table 4 P_fail on 50 placements "
             "of seed 1; the walks are admittance's share of runs with T_uc 0, its summed T_uc and its closest "
             "approach. Truth sensing runs neither the estimator, the pipeline nor the safety limiter, so the "
             f"rules of those stages get only the walks through the VICON chain; their other cells read "
             f"\"{AS_SHIPPED}\".", "",
             *_table(head, rows), "",
             f"Measured rows: {', '.join(measured) or 'none'}."]
    if unmeasured:
        lines.append(f"Not measured yet (`accompany bench report --ablations --only NAMES`): {', '.join(unmeasured)}.")
    commits = ", ".join(dict.fromkeys(f"{x['commit']}{_dirty(x)}" for x in recs))
    marks = [x["machine"]["step_p50_us"] for x in recs if x["machine"].get("step_p50_us") is not None]
    walls = [sum(x["wall_s"].values()) for x in recs[1:]]
    dates = sorted(str(x["date"]) for x in recs)
    lines += ["", f"*{dates[0]} to {dates[-1]}, commit {commits}; {m['cores']} cores, {m['cpu']}, "
              f"`bench step` p50 {min(marks):.1f}-{max(marks):.1f} µs before each row"
              + (f"; a rule's row took {min(walls):.0f}-{max(walls):.0f} s wall.*" if walls else ".*")]
    return "\n".join(lines)


def load_ablation(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ReportError(f"{path}: missing (run `accompany bench report --ablations --only {path.stem}`)")
    try:
        rec = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ReportError(f"{path}: not a saved ablation ({err})") from err
    if not isinstance(rec, dict) or not any(k in rec for k in ("table3", "walks_vicon")):
        raise ReportError(f"{path}: not a saved ablation (no table3, no walks_vicon)")
    return rec


def splice(doc: str, section: str, where: str) -> str:
    """``doc`` with the text between its ablation markers replaced by ``section``."""
    start, end = doc.find(BEGIN_MARK), doc.find(END_MARK)
    if start < 0 or end < start:
        raise ReportError(f"{where}: no ablation markers ({BEGIN_MARK} ... {END_MARK})")
    return doc[: start + len(BEGIN_MARK)] + "\n" + section + "\n" + doc[end:]


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, with the mode a plain ``open`` would give."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# --- the command ---------------------------------------------------------------------


def _names(only: str | None, known: Sequence[str], what: str) -> list[str]:
    if not only:
        return list(known)
    names = [n.strip() for n in only.split(",") if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise UsageError(f"--only: unknown {what} {unknown[0]!r} (one of {', '.join(known)})")
    return names


def cmd_report(args: argparse.Namespace) -> int:
    if args.workers < 1:
        raise UsageError("--workers must be at least 1")
    out = Path(args.out)
    docs = Path(args.docs)
    data = Path(args.data)
    folder = Path(args.from_dir) if args.from_dir else out
    t0 = time.perf_counter()
    if args.ablations:
        rule_rows = rules()
        names = _names(args.only, ["shipped", *(r["name"] for r in rule_rows)], "rule")
        if not args.from_dir:
            if "shipped" not in names and not (out / ABLATIONS / "shipped.json").is_file():
                names.insert(0, "shipped")
            run_ablations(names, out, data, args.workers)
        section = render_ablations(folder / ABLATIONS, rule_rows)
        if args.write:
            design = docs / "design.md"
            if not design.is_file():
                raise ReportError(f"{design}: missing")
            write_text(design, splice(design.read_text(), section, str(design)))
            _log(f"wrote {design}")
        else:
            print(section)
    else:
        names = _names(args.only, BENCH_NAMES, "bench")
        if not args.from_dir:
            run_benches(names, out, data, args.workers)
        if args.write or args.from_dir:
            text = render_results(load_all(folder))
            if args.write:
                write_text(docs / "results.md", text)
                _log(f"wrote {docs / 'results.md'}")
            else:
                print(text, end="")
    if not args.from_dir:
        _log(f"done in {time.perf_counter() - t0:.0f} s")
    return 0


def add_report_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--write", action="store_true",
                   help="render docs/results.md (with --ablations: the ablation section of docs/design.md)")
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"folder for the benches' JSON (default {DEFAULT_OUT})")
    p.add_argument("--from", dest="from_dir", metavar="DIR",
                   help="render from the JSON saved in DIR without running anything")
    p.add_argument("--only", metavar="NAMES",
                   help=f"comma-separated benches to run ({', '.join(BENCH_NAMES)}); with --ablations, rules "
                        "(accompany rules) and 'shipped'")
    p.add_argument("--ablations", action="store_true",
                   help="each rule off: Table 3, Table 4 (50 trials) and the real walks (admittance)")
    p.add_argument("--data", default=str(DEFAULT_DATA),
                   help="the pedestrian files' folder (default ../shared/data/pedestrians beside the checkout); "
                        "where it is missing the benches that need it are skipped and the doc says so")
    p.add_argument("--workers", type=int, default=2, help="processes per bench (default 2)")
    p.add_argument("--docs", default=str(REPO / "docs"), help="the docs folder --write writes to")
    p.set_defaults(func=cmd_report)

