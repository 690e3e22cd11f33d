"""The ``accompany`` command line (bench, run, eval, demo, rules, bag)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from accompany_ros.core.errors import AccompanyError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"accompany: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    from accompany_ros.bench import (
        demo,
        doc_figures,
        faults,
        flood,
        person_fit,
        real_walks,
        record_load,
        soak,
        step,
        suite,
        sweep,
        tables,
        tune,
    )
    from accompany_ros.evaluate import commands as eval_commands

    p = _Parser(prog="accompany", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    bsub = sub.add_parser("bench", help="benchmarks and the paper's tables").add_subparsers(
        dest="bench", required=True, parser_class=_Parser)
    tables.add_parsers(bsub)
    be = bsub.add_parser("eval", help="bag evaluation speed against rosbags' raw iteration")
    eval_commands.add_bench_eval_arguments(be)
    be.set_defaults(func=eval_commands.run_bench_eval)
    bl = bsub.add_parser("latency", help="person pose -> cmd_vel latency through the controller over DDS")
    bl.add_argument("--rate", type=float, default=100.0, help="person pose input rate (Hz)")
    bl.add_argument("--duration", type=float, default=10.0, help="measured seconds")
    bl.add_argument("--json", action="store_true", help="print one JSON object")
    bl.set_defaults(func=_latency)
    flood.add_flood_arguments(bsub.add_parser("flood", help="the control loop's rate while its inputs are flooded"))
    record_load.add_record_arguments(bsub.add_parser("record", help="what the recorder keeps at multiples of the demo's rates"))
    faults.add_faults_arguments(bsub.add_parser("faults", help="fault sweep: dropout, latency and noise vs clean"))
    real_walks.add_walks_arguments(bsub.add_parser("walks", help="real pedestrian walks: admittance vs PID vs VSM"))
    person_fit.add_person_model_arguments(bsub.add_parser(
        "person-model", help="a person's speeds, accelerations, walk-offs and reach from ETH/UCY files"))
    soak.add_soak_arguments(bsub.add_parser("soak", help="long full-graph run: memory growth, dropped cycles"))
    step.add_step_arguments(bsub.add_parser("step", help="in-process runner cost per control step (us)"))
    suite.add_suite_arguments(bsub.add_parser("suite", help="every method in corridors, doorways, crowds (config/scenarios/suite)"))
    tune.add_tune_arguments(bsub.add_parser(
        "tune-avoidance", help="the same random search of BD, APF and VSM gains on Table 4 training placements"))
    doc_figures.add_report_arguments(bsub.add_parser(
        "report", help="run the benches the docs quote and render docs/results.md (--ablations: docs/design.md)"))

    tables.add_run_arguments(sub.add_parser("run", help="run one scenario in-process and print its metrics"))
    sweep.add_sweep_arguments(sub.add_parser(
        "sweep", help="controller parameters x scenarios x seeds in-process: metrics, Parquet, trade-off plot"))
    ev = sub.add_parser("eval", help="the paper's metrics, plots and a report from rosbag2 bags")
    eval_commands.add_eval_arguments(ev)
    ev.set_defaults(func=eval_commands.run_eval)
    dm = sub.add_parser("demo", help="the full ROS graph on the figure-8 with posts, recorded and evaluated")
    demo.add_demo_arguments(dm)
    dm.set_defaults(func=demo.run_demo)
    rl = sub.add_parser("rules", help="every rule beyond the paper: its order, stage, switch and default")
    rl.add_argument("--json", action="store_true", help="print one JSON list")
    rl.add_argument("--markdown", action="store_true", help="print the table of docs/behaviour.md")
    rl.set_defaults(func=_rules)
    bag = sub.add_parser("bag", help="bag maintenance")
    eval_commands.add_bag_arguments(bag.add_subparsers(dest="bag", required=True, parser_class=_Parser))
    return p


def _latency(args: argparse.Namespace) -> int:
    from accompany_ros.bench import latency as bench_latency  # imports rclpy: only when asked for

    return int(bench_latency.run_latency(args))


def rule_rows() -> list[dict[str, Any]]:
    """Every rule of core/behaviour.py with its switch's shipped default (the controller's,
    the estimator's and the safety limiter's parameters)."""
    from accompany_ros.core import behaviour
    from accompany_ros.core.params import ControllerConfig, specs
    from accompany_ros.runtime.estimator import EstimatorParams
    from accompany_ros.runtime.safety import SafetyParams

    defaults = {s.name: s.default for s in specs(ControllerConfig)}
    defaults.update({s.name: s.default for s in specs(EstimatorParams, "estimator.")})
    defaults.update({s.name: s.default for s in specs(SafetyParams, "safety.")})
    return behaviour.describe(defaults)


def _rules(args: argparse.Namespace) -> int:
    import json

    from accompany_ros.core import behaviour

    rows = rule_rows()
    print(json.dumps(rows, indent=1) if args.json else
          behaviour.markdown_rules(rows) if args.markdown else behaviour.format_rules(rows))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except AccompanyError as err:  # a user mistake or bad input; anything else is a bug
        print(f"accompany: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into head & co.
        return 0


if __name__ == "__main__":
    sys.exit(main())
