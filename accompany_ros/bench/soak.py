"""``accompany bench soak``: the full process graph (sim, controller, recorder) for a long
stretch of sim time; resident-memory growth per process and dropped control cycles."""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

from accompany_ros.bench import tables
from accompany_ros.core.errors import UsageError
from accompany_ros.core.params import config_dir

#: resident-memory growth allowed per process between the first and the last sample (MiB)
SOAK_RSS_BOUND_MIB = 20.0
#: control cycles allowed to go missing (fraction of the sim steps)
SOAK_DROPPED_BOUND = 1e-4
SOAK_SAMPLE_S = 5.0  # wall seconds between memory samples


def _rss_mib(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


def _dropped_cycles(bag: Path) -> int:
    """Steps whose /odom stamp has no /cmd_vel with the same stamp (the first and the last
    step excepted: the controller's clock starts with the second, the sim ends after the last)."""
    import struct

    from rosbags.highlevel import AnyReader

    stamps: dict[str, set[int]] = {"/odom": set(), "/cmd_vel": set()}
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in stamps]
        for conn, _, raw in reader.messages(connections=conns):
            sec, nsec = struct.unpack_from("<iI", raw, 4)  # CDR: 4-byte encapsulation, then header.stamp
            stamps[conn.topic].add(sec * 1_000_000_000 + nsec)
    odom = sorted(stamps["/odom"])[1:-1]
    return sum(1 for t in odom if t not in stamps["/cmd_vel"])


def soak(sim_seconds: float, out: Path, rate_factor: float = 0.0) -> dict[str, Any]:
    """Figure-8 laps for ``sim_seconds`` through record + controller + sim in lockstep."""
    import re
    import signal

    import yaml

    from accompany_ros.bench.graph import LOCKSTEP, GraphError, graph_env, ros_params, start, stop

    lap = tables.figure8_scenario().person_model().duration
    laps = max(int(math.ceil(sim_seconds / lap)), 1) + 1  # a lap's duration includes its start and stop
    out.mkdir(parents=True, exist_ok=True)
    scenario = out / "soak.yaml"
    scenario.write_text(yaml.safe_dump({"name": "soak", "duration": float(sim_seconds), "side": "left",
                                        "person": {"model": "figure8", "speed": 1.0, "laps": laps},
                                        "robot": {"start_relative": [0.0, 2.0, 0.0]}}))
    env = graph_env()
    procs: dict[str, Any] = {}
    samples: dict[str, list[tuple[float, float]]] = {"record": [], "controller": [], "sim": []}
    t0 = time.monotonic()
    try:
        procs["record"] = start("record", ["--output", str(out / "bag"), "--ros-args", *LOCKSTEP["record"]],
                                env, out / "record.log")
        procs["controller"] = start("controller", ["--ros-args", "--params-file", str(config_dir() / "controller.yaml"),
                                                   *LOCKSTEP["controller"]], env, out / "controller.log")
        procs["sim"] = start("sim", ["--ros-args", *LOCKSTEP["sim"], *ros_params({"scenario": str(scenario), "source": "vicon",
                                                                 "rate_factor": rate_factor, "cmd_vel_stamped": True,
                                                                 "wait_subscribers": 2})], env, out / "sim.log")
        while procs["sim"].poll() is None:
            for name, p in procs.items():
                samples[name].append((time.monotonic() - t0, _rss_mib(p.pid)))
            time.sleep(SOAK_SAMPLE_S)
    finally:
        codes = {name: stop(p) for name, p in reversed(list(procs.items()))}
    wall = time.monotonic() - t0
    sim_log = (out / "sim.log").read_text(errors="replace")
    m = re.search(r"sim done: ([\d.]+) s sim in ([\d.]+) s wall .*lockstep timeouts (\d+)", sim_log)
    if m is None or codes.get("sim") != 0:
        raise GraphError(f"soak: the sim did not finish cleanly (codes {codes}); see {out / 'sim.log'}")
    meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())
    counts = {t["topic_metadata"]["name"]: int(t["message_count"])
              for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]}
    steps = counts.get("/odom", 0)
    dropped = _dropped_cycles(out / "bag")
    rss = {}
    for name, s in samples.items():
        vals = [v for _, v in s if math.isfinite(v)]
        warm = vals[max(len(vals) // 10, 1):] or vals  # after start-up allocations settle
        rss[name] = {"first_mib": round(warm[0], 1), "last_mib": round(warm[-1], 1), "max_mib": round(max(vals), 1),
                     "growth_mib": round(warm[-1] - warm[0], 1)} if warm else {}
    res = {"sim_s": float(m.group(1)), "wall_s": round(wall, 1), "rtf": round(float(m.group(1)) / wall, 2),
           "laps": laps, "steps": steps, "lockstep_timeouts": int(m.group(3)), "dropped_cycles": dropped,
           "bag_counts": counts, "rss": rss, "returncodes": {k: v for k, v in codes.items()},
           "bounds": {"rss_growth_mib": SOAK_RSS_BOUND_MIB, "dropped_fraction": SOAK_DROPPED_BOUND}}
    res["pass"] = {
        "rss": all(r and r["growth_mib"] <= SOAK_RSS_BOUND_MIB for r in rss.values()),
        "dropped": dropped + int(m.group(3)) <= SOAK_DROPPED_BOUND * max(steps, 1),
        "clean_exit": all(c in (0, -signal.SIGINT) for c in codes.values()),
    }
    return res


def add_soak_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sim-seconds", type=float, default=3600.0, help="sim time to run (s)")
    parser.add_argument("--rate-factor", type=float, default=0.0, help="speed cap vs real time (0 = lockstep as fast as it goes)")
    parser.add_argument("--out", type=Path, default=None, help="run folder (default runs/soak_<time>)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_soak)


def run_soak(args: argparse.Namespace) -> int:
    import datetime

    if args.sim_seconds <= 0.0 or args.rate_factor < 0.0:
        raise UsageError("--sim-seconds must be positive and --rate-factor >= 0")
    out = args.out or Path("runs") / datetime.datetime.now().strftime("soak_%Y%m%d_%H%M%S")
    try:
        res = soak(args.sim_seconds, out, args.rate_factor)
    except OSError as err:  # one line from the CLI, not a traceback
        raise UsageError(str(err)) from err
    if args.json:
        print(json.dumps(res))
    else:
        print(f"soak: {res['sim_s']:.0f} s sim in {res['wall_s']:.0f} s wall (RTF {res['rtf']}), {res['steps']} steps, "
              f"dropped cycles {res['dropped_cycles']}, lockstep timeouts {res['lockstep_timeouts']}")
        for name, r in res["rss"].items():
            print(f"  {name:10} RSS {r.get('first_mib')} -> {r.get('last_mib')} MiB (growth {r.get('growth_mib')}, "
                  f"bound {SOAK_RSS_BOUND_MIB})")
        print("pass: " + ", ".join(f"{k}={v}" for k, v in res["pass"].items()) + f"; bag in {out / 'bag'}")
    return 0 if all(res["pass"].values()) else 1
