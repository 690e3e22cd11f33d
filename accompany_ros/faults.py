"""``accompany bench faults``: the controller under sensing faults, clean vs. faulty.

In-process, not the process graph (a graph run costs ~10 s of wall time per minute of
sim; the sweep needs ~50 runs): the same :class:`simworld.SimWorld` the ``sim`` node uses
produces the person-pose stream with its faults (dropout, latency and jitter, noise,
range limit...), and the same chain as the ``controller`` node consumes it: a robot-frame
pose is placed at its own stamp through :class:`supervisor.OdomHistory`, the
:class:`estimator.PersonEstimator` tracks the person, the :class:`supervisor.Supervisor`
stops the robot when the person is lost, and the controller runs on the estimate at
the control rate. The metrics use the true person. Only DDS transport is left out.

Reported, clean vs. faulty (default 30 % random dropout, 100 ms latency, 3 cm noise):

* T_uc after convergence of the admittance controller on the figure-8 and the straight
  walk (time out of the 0.6-1.2 m comfort band after the run's convergence time, s),
  per seed; must be 0.
* P_fail on Table 4-style random placements (``bench.random_placements``), BD avoidance;
  must be within 5 points of the clean run.

The person's final stop is part of the T_uc window: a tracker that overshoots the stop
must not turn the walking direction round (it did: the robot, which may not reverse,
drove round the person to the other side; see ``estimator.TurnTracker``).
``t_uc_walking`` reports the walk without that final stop.

Exit status 1 if a criterion fails, 2 for a bad argument.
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

from . import bench
from .controller import AccompanyController
from .estimator import EstimatorParams, PersonEstimator
from .geometry import to_world
from .metrics import COMFORT_BAND, compute, sample_dt, trial_verdict
from .params import ControllerConfig, config_dir, load_params_file
from .safety import SafetyLimiter, SafetyParams
from .scenario import RunLog, Scenario
from .simworld import SOURCES, SensorParams, SimWorld, WorldParams
from .supervisor import OdomHistory, Supervisor, SupervisorParams

#: P_fail may differ from the clean run by at most this much (fraction)
PFAIL_TOLERANCE = 0.05


@functools.cache
def amfitrack_estimator() -> EstimatorParams:
    """The person tracker for AmfiTrack's range-dependent noise: ``config/amfitrack.yaml``,
    the overlay the controller node loads on the robot."""
    return load_params_file(EstimatorParams, config_dir() / "amfitrack.yaml", "controller", "estimator.")


class FaultsError(ValueError):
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


def run_with_sensing(sc: Scenario, cfg: ControllerConfig, sensor: SensorParams, seed: int,
                     estimator: EstimatorParams | None = None, safety: SafetyParams | None = None) -> RunLog:
    """One scenario with the person seen through ``sensor`` and tracked as the node does."""
    cfg = dataclasses.replace(cfg, side=sc.side)
    world = SimWorld(sc, sensor, WorldParams(step_hz=cfg.rate_hz, seed=seed))
    ctrl = AccompanyController(cfg)
    sup = Supervisor(SupervisorParams(), cfg.limits)
    est = PersonEstimator(estimator or (amfitrack_estimator() if sensor.source == "amfitrack" else EstimatorParams()),
                          initial_heading=world.robot.th)
    lim = None if safety is None else SafetyLimiter(safety, cfg.limits, cfg.robot_radius)
    history = OdomHistory()
    t_person: float | None = None
    n = int(round(world.duration * world.world.step_hz)) + 1
    log = np.zeros((n, 9))
    dt = world.dt
    for i in range(n):
        t, robot = world.t, world.robot
        history.add(t, robot, world.base.v, world.base.w)
        for s in world.sense():
            x, y = s.x, s.y
            if s.in_robot_frame:
                r = history.at(s.stamp)
                if r is None:
                    continue
                dx, dy = to_world(x, y, r.th)
                x, y = r.x + dx, r.y + dy
            if est.update(s.stamp, x, y):
                t_person = s.stamp
        dec = sup.tick(t, t_person, t)
        if dec.run:
            if dec.reset:
                ctrl.reset()
            person = est.state(t)
            out = ctrl.step(t, robot, (world.base.v, world.base.w), person, sc.obstacles)
            v, w = out.v, out.w
            if lim is not None:
                v, w = lim(v, w, dt, robot, person, sc.obstacles)
            sup.published(v, w)
        else:
            v, w = sup.stop_command(dt)
        p = world.person
        log[i] = (t, robot.x, robot.y, robot.th, p.x, p.y, p.th, v, w)
        if i < n - 1:
            world.step(v, w)
    z = np.zeros((n, 3))
    return RunLog(t=log[:, 0], robot=log[:, 1:4], person=log[:, 4:7], cmd=log[:, 7:9], desired=z, reference=z,
                  obstacles=sc.obstacles, side=sc.side, rho_d=cfg.rho_d, robot_radius=cfg.robot_radius)


def t_uc_after_convergence(log: RunLog, t_end: float = math.inf) -> tuple[bool, float, float]:
    """(converged, T_converge, time out of the comfort band after it and before ``t_end``) in s."""
    m = compute(log.t, log.robot, log.person, log.cmd, log.side, log.rho_d, None, log.robot_radius)
    rho = np.hypot(*(log.robot[:, :2] - log.person[:, :2]).T)
    out = ((rho < COMFORT_BAND[0]) | (rho > COMFORT_BAND[1])) & (log.t >= log.t[0] + m.t_converge) & (log.t <= t_end)
    return m.converged, m.t_converge, float(np.sum(sample_dt(log.t)[out]))


def _follow_job(job: tuple[str, ControllerConfig, SensorParams, int]) -> dict[str, Any]:
    name, cfg, sensor, seed = job
    sc = bench.figure8_scenario() if name == "figure8" else bench.straight_scenario("left", (0.0, 2.0, 0.0))
    log = run_with_sensing(sc, cfg, sensor, seed)
    conv, t_conv, t_uc = t_uc_after_convergence(log)
    # the walk alone, without the person's final stop (see the module notes)
    t_uc_walk = t_uc_after_convergence(log, sc.person_model().duration)[2]
    return {"scenario": name, "seed": seed, "converged": conv, "t_converge": round(t_conv, 2), "t_uc_after": t_uc,
            "t_uc_walking": t_uc_walk}


def _trial_job(job: tuple[ControllerConfig, tuple[float, float], SensorParams, int]) -> bool:
    cfg, (x, y), sensor, seed = job
    obs = np.array([[x, y, bench.OBSTACLE_RADIUS]])
    sc = bench.figure8_scenario((0.0, cfg.rho_d, 0.0)).with_obstacles(obs)
    log = run_with_sensing(sc, cfg, sensor, seed)
    return trial_verdict(log.t, log.robot, log.person, log.side, log.rho_d, obs, log.robot_radius).failed


def sweep(cfg: ControllerConfig, faults: Faults, source: str, trials: int, seed: int, seeds: int,
          workers: int) -> dict[str, Any]:
    cfg = dataclasses.replace(cfg, method="admittance")
    placements = bench.random_placements(cfg, trials, seed)
    out: dict[str, Any] = {"source": source, "faults": dataclasses.asdict(faults), "trials": trials, "seed": seed,
                           "runner": "in-process (SimWorld sensing + estimator + supervisor + controller)"}
    for label, on in (("clean", False), ("faulty", True)):
        sensor = faults.sensor(source, on)
        follow = [(name, cfg, sensor, seed + k) for name in ("figure8", "straight") for k in range(seeds)]
        rows = bench._pool_map(_follow_job, follow, workers)
        fails = bench._pool_map(_trial_job, [(cfg, p, sensor, seed + i) for i, p in enumerate(placements)], workers)
        out[label] = {"follow": rows, "t_uc_after_max": max(r["t_uc_after"] for r in rows),
                      "t_uc_walking_max": max(r["t_uc_walking"] for r in rows),
                      "all_converged": all(r["converged"] for r in rows), "p_fail": sum(fails) / len(fails)}
    c, f = out["clean"], out["faulty"]
    out["pass"] = {"t_uc_after_zero": f["t_uc_after_max"] == 0.0 and c["t_uc_after_max"] == 0.0,
                   "p_fail_within_5_points": abs(f["p_fail"] - c["p_fail"]) <= PFAIL_TOLERANCE + 1e-12}
    return out


def format_sweep(res: dict[str, Any]) -> str:
    fl = res["faults"]
    lines = [f"Fault sweep ({res['runner']}, {res['source']}): faulty = {fl['dropout']:.0%} dropout, "
             f"{fl['latency'] * 1e3:.0f} ms latency (+{fl['jitter'] * 1e3:.0f} ms jitter), {fl['noise'] * 100:.0f} cm noise",
             f"{'':8} {'T_uc after conv. max [s]':>25} {'(walking only)':>15} {'converged':>10} {'P_fail':>7}"
             f"  ({res['trials']} placements)"]
    for label in ("clean", "faulty"):
        r = res[label]
        lines.append(f"{label:8} {r['t_uc_after_max']:25.2f} {r['t_uc_walking_max']:15.2f} {str(r['all_converged']):>10} "
                     f"{r['p_fail']:7.0%}")
    for label in ("clean", "faulty"):
        per = "  ".join(f"{r['scenario']}#{r['seed']} conv {r['t_converge']:.1f} s T_uc {r['t_uc_after']:.2f}"
                        for r in res[label]["follow"])
        lines.append(f"  {label}: {per}")
    lines.append("pass: " + ", ".join(f"{k}={v}" for k, v in res["pass"].items()))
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
    parser.set_defaults(func=run_faults)


def run_faults(args: argparse.Namespace) -> int:
    if args.trials < 1 or args.seeds < 1:
        raise FaultsError("--trials and --seeds must be at least 1")
    if not (0.0 <= args.dropout < 1.0) or args.latency < 0.0 or args.jitter < 0.0 or args.noise < 0.0:
        raise FaultsError("--dropout must be in [0, 1), --latency, --jitter and --noise >= 0")
    faults = Faults(args.dropout, args.latency, args.jitter, args.noise)
    workers = args.workers or (os.cpu_count() or 1)
    t0 = time.perf_counter()
    res = sweep(bench.default_config(), faults, args.source, args.trials, args.seed, args.seeds, workers)
    res["elapsed_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(res) if args.json else format_sweep(res) + f"\n({res['elapsed_s']} s on {workers} workers)")
    return 0 if all(res["pass"].values()) else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="accompany-bench-faults", description=__doc__)
    add_faults_arguments(p)
    try:
        return run_faults(p.parse_args(argv))
    except FaultsError as err:
        print(f"bench faults: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())


# --- soak: the full process graph for a long stretch of sim time ---------------------------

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

    from .demo import DemoError, graph_env, ros_params, start, stop

    lap = bench.figure8_scenario().person_model().duration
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
        procs["record"] = start("record", ["--output", str(out / "bag"), "--cmd-vel-stamped", "--ros-args",
                                           *ros_params({"use_sim_time": True})], env, out / "record.log")
        procs["controller"] = start("controller", ["--ros-args", "--params-file", str(config_dir() / "controller.yaml"),
                                                   *ros_params({"use_sim_time": True, "cmd_vel_stamped": True})],
                                    env, out / "controller.log")
        procs["sim"] = start("sim", ["--ros-args", *ros_params({"scenario": str(scenario), "source": "vicon",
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
        raise DemoError(f"soak: the sim did not finish cleanly (codes {codes}); see {out / 'sim.log'}")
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
        raise FaultsError("--sim-seconds must be positive and --rate-factor >= 0")
    out = args.out or Path("runs") / datetime.datetime.now().strftime("soak_%Y%m%d_%H%M%S")
    from .demo import DemoError

    try:
        res = soak(args.sim_seconds, out, args.rate_factor)
    except (DemoError, OSError) as err:  # one line from the CLI, not a traceback
        raise FaultsError(str(err)) from err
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
