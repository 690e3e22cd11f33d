"""The ``accompany`` command line (bench, run, eval, demo, bag)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


class UsageError(Exception):
    """A user mistake: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"accompany: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="accompany", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    bench = sub.add_parser("bench", help="benchmarks and the paper's tables")
    bsub = bench.add_subparsers(dest="bench", required=True, parser_class=_Parser)
    from . import bench as bench_mod

    bench_mod.add_parsers(bsub)
    run = sub.add_parser("run", help="run one scenario in-process and print its metrics")
    bench_mod.add_run_arguments(run)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except UsageError as err:
        print(f"accompany: {err}", file=sys.stderr)
        return 2
    except ValueError as err:  # our error classes derive from ValueError
        print(f"accompany: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into head & co.
        return 0


if __name__ == "__main__":
    sys.exit(main())
