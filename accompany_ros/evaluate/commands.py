"""Arguments and entry points of ``accompany eval``, ``accompany bench eval`` and ``accompany bag``.

The top-level ``accompany`` parser wires these in. Exit codes: 0 all bags evaluated
cleanly, 1 bad data (each problem printed as one line ``accompany eval: <bag>: <problem>``),
2 bad arguments.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from accompany_ros.evaluate.errors import EvalArgumentError, EvalError
from accompany_ros.evaluate.evaluator import DEFAULT_OBSTACLE_TOPIC, EvalOptions, aggregate, evaluate_many
from accompany_ros.evaluate.parallel import SchedulerError
from accompany_ros.evaluate.source import expand

PROG = "accompany eval"


def _obstacle(text: str) -> tuple[float, float, float | None]:
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected X,Y or X,Y,R in metres, got {text!r}")
    return parts[0], parts[1], parts[2] if len(parts) == 3 else None


def add_eval_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``accompany eval PATH...``."""
    d = EvalOptions()
    parser.add_argument("paths", nargs="+", type=Path, metavar="PATH",
                        help="rosbag2 folders, .mcap/.db3 files, or folders of bags")
    out = parser.add_argument_group("output")
    out.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    out.add_argument("--csv", type=Path, metavar="FILE", help="also write one CSV row per bag")
    out.add_argument("--plots", type=Path, metavar="DIR", help="write PNG figures per bag into DIR")
    out.add_argument("--report", type=Path, metavar="FILE", help="write a self-contained HTML report")
    run = parser.add_argument_group("parallel")
    run.add_argument("--jobs", "-j", type=int, default=1, metavar="N",
                     help="evaluate N bags at once in local processes (default %(default)s)")
    run.add_argument("--scheduler", metavar="ADDRESS", default=None,
                     help="evaluate on an existing Dask cluster, e.g. tcp://host:8786 (default: $DASK_SCHEDULER_ADDRESS "
                          "if set); each worker opens the bag paths itself, so they must be visible to it")
    run.add_argument("--progress", action="store_true", help="show a progress bar")
    top = parser.add_argument_group("topics and frames")
    top.add_argument("--person-topic", default=d.person_topic,
                     help="person pose: PoseStamped, PoseWithCovarianceStamped or Odometry (default %(default)s)")
    top.add_argument("--robot-topic", default=d.robot_topic,
                     help="robot pose: Odometry, PoseStamped or PoseWithCovarianceStamped (default %(default)s)")
    top.add_argument("--cmd-topic", default=d.cmd_topic, help="command: Twist or TwistStamped (default %(default)s)")
    top.add_argument("--obstacle-topic", default=None,
                     help=f"obstacle centres, PoseArray (default {DEFAULT_OBSTACLE_TOPIC} if the bag has it)")
    top.add_argument("--formation-topic", default=d.formation_topic,
                     help="the controller's formation state (t_forced; absent: t_forced is null)")
    top.add_argument("--behaviour-topic", default=d.behaviour_topic,
                     help="the controller's mode (time_per_mode; absent: not reported)")
    top.add_argument("--person-frame", choices=("auto", "world", "robot"), default=d.person_frame,
                     help="frame of the person pose; auto decides from its frame_id (default %(default)s)")
    top.add_argument("--person-heading", choices=("motion", "pose"), default=d.person_heading,
                     help="walking direction: estimated from the motion, or the pose's orientation "
                          "(only if it is the walking direction, e.g. simulation truth) (default %(default)s)")
    top.add_argument("--time", choices=("auto", "header", "log"), default=d.time,
                     help="clock: header stamps where present (auto), or force one (default %(default)s)")
    mod = parser.add_argument_group("metrics")
    mod.add_argument("--side", choices=("left", "right", "auto"), default=d.side,
                     help="accompanying side; auto infers it from the data (default %(default)s)")
    mod.add_argument("--rho-d", type=float, default=d.rho_d, help="desired distance, m (default %(default)s)")
    mod.add_argument("--robot-radius", type=float, default=d.robot_radius, help="m (default %(default)s)")
    mod.add_argument("--obstacle-radius", type=float, default=d.obstacle_radius,
                     help="radius of PoseArray obstacles, m (default %(default)s)")
    mod.add_argument("--obstacle", action="append", type=_obstacle, default=[], metavar="X,Y[,R]",
                     help="an obstacle in the odom frame (repeatable)")
    mod.add_argument("--commands-only", action="store_true",
                     help="evaluate the command stream alone (V_RMS, peak acceleration): no poses needed")
    mod.add_argument("--start-at-rest", action="store_true",
                     help="charge V_RMS for the jump from rest to the first command")


def options_from_args(args: argparse.Namespace) -> EvalOptions:
    for name in ("rho_d", "robot_radius", "obstacle_radius"):
        v = getattr(args, name)
        if not (v >= 0.0) or v == float("inf"):
            raise EvalArgumentError(f"--{name.replace('_', '-')} must be a finite non-negative number, got {v}")
    obstacles = tuple((x, y, args.obstacle_radius if r is None else r) for x, y, r in args.obstacle)
    return EvalOptions(
        person_topic=args.person_topic, robot_topic=args.robot_topic, cmd_topic=args.cmd_topic,
        obstacle_topic=args.obstacle_topic, formation_topic=args.formation_topic, behaviour_topic=args.behaviour_topic, side=args.side, rho_d=args.rho_d, robot_radius=args.robot_radius,
        obstacle_radius=args.obstacle_radius, obstacles=obstacles, person_frame=args.person_frame,
        person_heading=args.person_heading, commands_only=args.commands_only,
        start_at_rest=args.start_at_rest, time=args.time,
    )


def _one_line(prog: str, fn: Callable[[], int]) -> int:
    """Run ``fn``; a bad argument is one line and exit 2, bad data one line and exit 1."""
    try:
        return fn()
    except (EvalArgumentError, SchedulerError) as err:
        print(f"{prog}: {err}", file=sys.stderr)
        return 2
    except EvalError as err:
        print(f"{prog}: {err}", file=sys.stderr)
        return 1
    except OSError as err:  # an output file that cannot be written
        print(f"{prog}: {err.filename or ''}: {err.strerror or err}", file=sys.stderr)
        return 2


def run_eval(args: argparse.Namespace) -> int:
    """``accompany eval``: 0 clean, 1 bad data, 2 bad arguments; problems as one line each."""
    return _one_line(PROG, lambda: _run_eval(args))


def _run_eval(args: argparse.Namespace) -> int:
    from accompany_ros.evaluate import output, parallel

    opts = options_from_args(args)
    if args.jobs < 1:
        raise EvalArgumentError(f"--jobs must be at least 1, got {args.jobs}")
    paths = expand(list(args.paths))
    scheduler = parallel.scheduler_address(args.scheduler)
    if scheduler:  # workers see the same paths only if they are absolute
        paths = [p.resolve() for p in paths]
    results = evaluate_many(paths, opts, jobs=args.jobs, scheduler=scheduler,
                            keep_series=bool(args.plots or args.report), progress=args.progress)
    agg = aggregate(results)
    if args.json:
        print(output.to_json(results, agg))
    elif any(r.metrics is not None for r in results):
        print(output.text_table(results, agg))
    if args.csv:
        args.csv.write_text(output.to_csv(results))
    if args.plots or args.report:
        from accompany_ros.evaluate import report

        figures = report.make_figures(results)
        if args.plots:
            for p in report.write_pngs(figures, args.plots):
                print(f"wrote {p}", file=sys.stderr)
        if args.report:
            args.report.write_text(report.html(results, agg, figures))
            print(f"wrote {args.report}", file=sys.stderr)
    bad = 0
    for r in results:
        for problem in r.problems:
            print(f"{PROG}: {r.path}: {problem}", file=sys.stderr)
        bad += bool(r.problems)
    return 1 if bad else 0


# -- accompany bench eval ------------------------------------------------------------------


def add_bench_eval_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=3600.0,
                        help="length of the generated bag, s (default %(default)s: one hour)")
    parser.add_argument("--keep", type=Path, metavar="DIR", help="write the bag here and keep it")
    parser.add_argument("--zero-tail", type=float, default=0.0, metavar="MB",
                        help="also evaluate a killed copy followed by MB of zeros (e.g. 200)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def run_bench_eval(args: argparse.Namespace) -> int:
    from accompany_ros.evaluate import speed

    if not (args.duration > 1.0):
        print(f"accompany bench eval: --duration must exceed 1 s, got {args.duration}", file=sys.stderr)
        return 2
    if not (0.0 <= args.zero_tail < 1e6):
        print(f"accompany bench eval: --zero-tail must be 0 to 1e6 MB, got {args.zero_tail}", file=sys.stderr)
        return 2
    res = speed.run(args.duration, args.keep, args.zero_tail)
    print(speed.to_json(res) if args.json else speed.to_text(res))
    return 0


# -- accompany bag repair --------------------------------------------------------------------


def add_bag_arguments(subparsers: Any) -> None:
    """``accompany bag repair PATH``: under a ``bag`` sub-command group."""
    rep = subparsers.add_parser("repair", help="rewrite metadata.yaml and the MCAP index of a killed recording")
    rep.add_argument("path", type=Path, metavar="PATH", help="rosbag2 folder (or .mcap file)")
    rep.set_defaults(func=run_bag_repair)


def run_bag_repair(args: argparse.Namespace) -> int:
    from accompany_ros.evaluate import repair

    def go() -> int:
        for line in repair.repair(args.path):
            print(line)
        return 0

    return _one_line("accompany bag repair", go)
