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
    """``--set NAME=VALUE`` (repeatable): a controller or estimator parameter on top of
    config/controller.yaml."""
    parser.add_argument("--set", action="append", metavar="NAME=VALUE",
                        help="a controller parameter on top of config/controller.yaml, e.g. rules.anticipate=true "
                             "(repeatable)")


#: ``--set`` names under this prefix are the person estimator's (EstimatorParams, which the
#: runtime layer owns), not the control law's
ESTIMATOR = "estimator."


def configured(args: argparse.Namespace, *, estimator: bool = False) -> ControllerConfig:
    """The shipped defaults with the command's ``--set`` overrides. A bench that runs the
    person estimator (``estimator``) takes ``estimator.*`` names too (:func:`estimator_sets`);
    one that sees the true person refuses them rather than ignore them."""
    sets = parse_sets(getattr(args, "set", None))
    if not estimator and (names := [k for k in sets if k.startswith(ESTIMATOR)]):
        raise UsageError(f"--set {names[0]}: this bench runs no person estimator (it gives the controller the "
                         "true person); use a sensed run, e.g. --sensing vicon")
    return default_config({k: v for k, v in sets.items() if not k.startswith(ESTIMATOR)})


def estimator_sets(args: argparse.Namespace) -> dict[str, Any]:
    """The ``--set estimator.NAME=VALUE`` overrides, ``estimator.`` stripped (checked where
    the estimator is built: ``harness.runner.estimator_params``)."""
    return {k[len(ESTIMATOR):]: v for k, v in parse_sets(getattr(args, "set", None)).items()
            if k.startswith(ESTIMATOR)}


def _number_or_text(raw: str) -> Any:
    try:
        return int(raw)
    except ValueError:
        try:
            return float(raw)
        except ValueError:
            return raw
