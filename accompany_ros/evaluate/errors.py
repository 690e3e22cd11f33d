"""Error classes of the offline evaluator."""

from __future__ import annotations

from accompany_ros.core.errors import AccompanyError


class EvalError(AccompanyError):
    """Bad input data (a bag that cannot be evaluated): one line, exit code 1."""

    exit_code = 1


class EvalArgumentError(EvalError):
    """Bad command-line arguments or options: one line, exit code 2."""
