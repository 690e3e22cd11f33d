"""The shipped configuration as the tools load it: config/controller.yaml, with overrides.

One home for what every in-process tool (the benches, ``accompany run``, the tests)
starts from, the same file and values the controller node reads; ``--set NAME=VALUE``
arguments become the overrides.
"""

from __future__ import annotations

import argparse
from typing import Any

from accompany_ros.core.errors import UsageError
from accompany_ros.core.params import ControllerConfig, config_dir, load_params_file


def default_config(overrides: dict[str, Any] | None = None) -> ControllerConfig:
    """The shipped defaults (config/controller.yaml), the same the node uses, with
    ``overrides`` (dotted names) on top."""
    return load_params_file(ControllerConfig, config_dir() / "controller.yaml", "controller", overrides=overrides)


def parse_sets(items: list[str] | None) -> dict[str, Any]:
    """``--set NAME=VALUE`` arguments as dotted names and values (VALUE read as a YAML scalar:
    true, 0.5, left)."""
    out: dict[str, Any] = {}
    for item in items or []:
        name, sep, raw = item.partition("=")
        if not sep or not name:
            raise UsageError(f"--set {item!r}: expected NAME=VALUE, e.g. rules.anticipate=true")
        low = raw.strip().lower()
        out[name] = True if low == "true" else False if low == "false" else _number_or_text(raw.strip())
    return out


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    """``--set NAME=VALUE`` (repeatable): a controller, estimator or safety limiter
    parameter on top of config/controller.yaml."""
    parser.add_argument("--set", action="append", metavar="NAME=VALUE",
                        help="a parameter on top of config/controller.yaml, e.g. rules.anticipate=true; "
                             "estimator.* and safety.* where the bench runs them (repeatable)")


#: ``--set`` groups that are not the control law's: the person estimator's (EstimatorParams)
#: and the safety limiter's (SafetyParams), both owned by the runtime layer
GROUPS = {"estimator": "person estimator", "safety": "safety limiter"}


def configured(args: argparse.Namespace, *, runs: tuple[str, ...] = ()) -> ControllerConfig:
    """The shipped defaults with the command's ``--set`` overrides. A bench takes the names
    of the :data:`GROUPS` it ``runs`` too (:func:`group_sets`), and refuses the others
    rather than ignore them (a bench that gives the controller the true person runs no
    estimator; the paper's tables run no safety limiter)."""
    sets = parse_sets(getattr(args, "set", None))
    for group, what in GROUPS.items():
        if group not in runs and (names := [k for k in sets if k.startswith(group + ".")]):
            raise UsageError(f"--set {names[0]}: this bench runs no {what}"
                             + ("; use a sensed run, e.g. --sensing vicon" if group == "estimator" else ""))
    return default_config({k: v for k, v in sets.items() if k.split(".", 1)[0] not in GROUPS})


def group_sets(args: argparse.Namespace, group: str) -> dict[str, Any]:
    """The ``--set GROUP.NAME=VALUE`` overrides of one of :data:`GROUPS`, the prefix
    stripped (checked where that part is built: ``harness.runner.estimator_params``,
    ``harness.runner.safety_params``)."""
    prefix = group + "."
    return {k[len(prefix):]: v for k, v in parse_sets(getattr(args, "set", None)).items() if k.startswith(prefix)}


def _number_or_text(raw: str) -> Any:
    try:
        return int(raw)
    except ValueError:
        try:
            return float(raw)
        except ValueError:
            return raw
