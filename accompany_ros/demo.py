"""``accompany demo``: the full graph as processes, recorded, evaluated, plotted.

Starts ``record``, ``controller`` and ``sim`` (the console scripts next to the running
interpreter) on a private ROS domain restricted to localhost, runs a scenario in sim time
in lockstep, stops, reads the bag back with rosbags, computes the core metrics and writes
the plots into ``runs/<timestamp>/``. No rclpy here: the processes are the ROS part.

The same helpers serve the process-graph tests (:func:`run_graph`, :func:`read_bag`).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .geometry import yaw_from_quaternion
from .metrics import Metrics, compute
from .params import ControllerConfig, ParameterError, config_dir, load_params_file
from .scenario import Scenario

#: wall-time bound for one graph run beyond the scenario's own length (s)
RUN_MARGIN = 60.0
STOP_TIMEOUT = 10.0  # s to wait for a process after SIGINT
DEFAULT_SCENARIO = "figure8_obstacles"


class DemoError(RuntimeError):
    """A process of the graph failed or the bag is unusable."""


def bin_dir() -> Path:
    """Where the console scripts of this environment live."""
    return Path(sys.executable).parent


def graph_env(domain_id: int | None = None) -> dict[str, str]:
    """Environment for a private graph: own domain id, discovery on localhost only."""
    env = dict(os.environ)
    if domain_id is None:
        domain_id = int(env["ROS_DOMAIN_ID"]) if env.get("ROS_DOMAIN_ID") else random.randint(1, 200)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def ros_params(params: dict[str, Any]) -> list[str]:
    out: list[str] = []
    for k, v in params.items():
        val = ("true" if v else "false") if isinstance(v, bool) else str(v)
        out += ["-p", f"{k}:={val}"]
    return out


@dataclasses.dataclass
class GraphRun:
    bag: Path
    wall_s: float
    logs: dict[str, str]
    returncodes: dict[str, int]


def start(name: str, args: Sequence[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    fh = log.open("wb")
    return subprocess.Popen([str(bin_dir() / name), *args], env=env, stdout=fh, stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen[bytes]) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return int(proc.returncode)


def run_graph(scenario: str, out: Path, *, source: str = "amfitrack", rate_factor: float = 0.0,
              controller: dict[str, Any] | None = None, sim: dict[str, Any] | None = None,
              params_file: Path | None = None, domain_id: int | None = None, stamped: bool = True) -> GraphRun:
    """Run record + controller + sim until the sim finishes; return the bag."""
    from .nodes.sim_node import resolve_scenario  # no rclpy at import time of this module

    sc = Scenario.load(resolve_scenario(scenario))
    out.mkdir(parents=True, exist_ok=True)
    env = graph_env(domain_id)
    bag = out / "bag"
    pfile = params_file or config_dir() / "controller.yaml"
    common = {"use_sim_time": True, "cmd_vel_stamped": stamped}
    ctrl_p = {**common, "side": sc.side, **(controller or {})}
    sim_p = {"scenario": str(resolve_scenario(scenario)), "source": source, "rate_factor": float(rate_factor),
             "cmd_vel_stamped": stamped, "wait_subscribers": 2, **(sim or {})}
    rec_args = ["--output", str(bag)] + (["--cmd-vel-stamped"] if stamped else [])
    procs: dict[str, subprocess.Popen[bytes]] = {}
    t0 = time.monotonic()
    try:
        procs["record"] = start("record", [*rec_args, "--ros-args", *ros_params({"use_sim_time": True})], env,
                                out / "record.log")
        procs["controller"] = start("controller", ["--ros-args", "--params-file", str(pfile), *ros_params(ctrl_p)],
                                    env, out / "controller.log")
        procs["sim"] = start("sim", ["--ros-args", *ros_params(sim_p)], env, out / "sim.log")
        try:
            procs["sim"].wait(sc.duration / max(rate_factor, 1.0) + RUN_MARGIN if rate_factor else RUN_MARGIN * 3)
        except subprocess.TimeoutExpired as err:
            raise DemoError(f"sim did not finish; see {out / 'sim.log'}") from err
    finally:
        codes = {name: stop(p) for name, p in reversed(list(procs.items()))}
    logs = {name: (out / f"{name}.log").read_text(errors="replace") for name in procs}
    return GraphRun(bag, time.monotonic() - t0, logs, codes)


@dataclasses.dataclass
class BagData:
    """Time-aligned samples of one run (one row per control step)."""

    t: NDArray[np.float64]
    robot: NDArray[np.float64]
    person: NDArray[np.float64]
    cmd: NDArray[np.float64]
    obstacles: NDArray[np.float64]
    counts: dict[str, int]
    states: list[tuple[float, str]]


def read_bag(path: Path, obstacle_radius: float = 0.3) -> BagData:
    """Robot from /odom, person from /human/pose_truth, command from /cmd_vel, joined on
    the sim-time stamp of each step (log time for an unstamped Twist)."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    odom: dict[int, tuple[float, float, float]] = {}
    truth: dict[int, tuple[float, float, float]] = {}
    cmd: dict[int, tuple[float, float]] = {}
    obstacles = np.zeros((0, 3))
    counts: dict[str, int] = {}
    states: list[tuple[float, str]] = []
    try:
        with AnyReader([Path(path)]) as reader:
            for conn, logtime, raw in reader.messages():
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
                msg: Any = reader.deserialize(raw, conn.msgtype)
                if conn.topic == "/odom":
                    p, q = msg.pose.pose.position, msg.pose.pose.orientation
                    odom[_ns(msg.header.stamp)] = (p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
                elif conn.topic == "/human/pose_truth":
                    p, q = msg.pose.position, msg.pose.orientation
                    truth[_ns(msg.header.stamp)] = (p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
                elif conn.topic == "/cmd_vel":
                    tw = msg.twist if hasattr(msg, "header") else msg
                    # first per step: the zero sent on shutdown repeats the last stamp
                    cmd.setdefault(_ns(msg.header.stamp) if hasattr(msg, "header") else logtime, (tw.linear.x, tw.angular.z))
                elif conn.topic == "/obstacles" and len(obstacles) == 0:
                    obstacles = np.array([(p.position.x, p.position.y, obstacle_radius) for p in msg.poses]).reshape(-1, 3)
                elif conn.topic == "/diagnostics":
                    for st in msg.status:
                        if st.name == "accompany_ros/controller":
                            states.append((logtime * 1e-9, st.message))
    except (AnyReaderError, OSError) as err:
        raise DemoError(f"cannot read bag {path}: {err}") from err
    keys = sorted(k for k in odom if k in truth and k in cmd)
    if len(keys) < 2:
        raise DemoError(f"bag {path} has no aligned odom/truth/cmd samples ({counts})")
    return BagData(
        t=np.array(keys, dtype=float) * 1e-9, robot=np.array([odom[k] for k in keys]),
        person=np.array([truth[k] for k in keys]), cmd=np.array([cmd[k] for k in keys]),
        obstacles=obstacles, counts=counts, states=states,
    )


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def bag_metrics(data: BagData, side: str, cfg: ControllerConfig) -> Metrics:
    return compute(data.t, data.robot, data.person, data.cmd, side, cfg.rho_d, data.obstacles,
                   cfg.robot_radius, u_prev=(0.0, 0.0))


def add_demo_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")
    parser.add_argument("--out", type=Path, default=None, help="run folder (default runs/<timestamp>)")
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO, help="scenario name or file")
    parser.add_argument("--source", choices=("amfitrack", "vicon"), default="vicon", help="person pose source")
    parser.add_argument("--rate-factor", type=float, default=0.0, help="sim speed cap (0 = lockstep as fast as possible)")
    parser.add_argument("--params-file", type=Path, default=None, help="controller params (default config/controller.yaml)")
    parser.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    out = args.out or Path("runs") / datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    pfile = args.params_file or config_dir() / "controller.yaml"
    try:
        cfg = load_params_file(ControllerConfig, pfile, "controller")
    except ParameterError as err:
        raise DemoError(str(err)) from err
    from .nodes.sim_node import resolve_scenario

    sc = Scenario.load(resolve_scenario(args.scenario))
    if not args.json:
        print(f"demo: {sc.name} with {args.source}, run folder {out}", file=sys.stderr)
    run = run_graph(args.scenario, out, source=args.source, rate_factor=args.rate_factor, params_file=pfile)
    bad = {k: c for k, c in run.returncodes.items() if c not in (0, -signal.SIGINT)}
    if bad:
        raise DemoError(f"process(es) failed: {bad}; logs in {out}")
    # the bag goes through the same evaluator a user would run on it (`accompany eval`),
    # with the sim's ground-truth person pose, so the figures are the person's real walk
    from .evaluate import report
    from .evaluate.evaluator import EvalOptions, aggregate, evaluate_bag

    opts = EvalOptions(person_topic="/human/pose_truth", person_heading="pose", side=sc.side, rho_d=cfg.rho_d,
                       robot_radius=cfg.robot_radius, obstacle_radius=cfg.obstacle_radius, start_at_rest=True)
    res = evaluate_bag(run.bag, opts)
    if res.metrics is None or res.problems:
        raise DemoError(f"cannot evaluate {run.bag}: {'; '.join(res.problems) or 'no metrics'}")
    figs = report.make_figures([res])
    plots = report.write_pngs(figs, out)
    (out / "report.html").write_text(report.html([res], aggregate([res]), figs))
    result = {"scenario": sc.name, "source": args.source, "method": cfg.method, "avoidance": cfg.avoidance,
              **res.metrics, "wall_s": round(run.wall_s, 2), "bag": str(run.bag), "plots": [str(p) for p in plots],
              "report": str(out / "report.html")}
    (out / "metrics.json").write_text(json.dumps(result, indent=2, default=float))
    if args.json:
        print(json.dumps(result, indent=2, default=float))
    else:
        print(format_table(result))
    return 0


def format_table(d: dict[str, Any]) -> str:
    lines = []
    for k, v in d.items():
        if isinstance(v, dict):
            v = "  ".join(f"{kk}={_fmt(vv)}" for kk, vv in v.items())
        lines.append(f"{k:24s} {_fmt(v)}")
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="accompany-demo", description=__doc__)
    add_demo_arguments(p)
    args = p.parse_args(argv)
    try:
        return run_demo(args)
    except (DemoError, ValueError) as err:
        print(f"demo: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
