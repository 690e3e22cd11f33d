"""Offline evaluation of recorded bags (``accompany eval``): ROS-free, reads with rosbags.

``evaluate_bag(path, EvalOptions())`` returns a :class:`BagResult` with the core metrics
(``accompany_ros.metrics``) of one rosbag2 folder or MCAP/SQLite3 file; the CLI renders
results as a table, JSON, CSV, PNG figures and an HTML report.
"""

from __future__ import annotations

from accompany_ros.evaluate.errors import EvalArgumentError, EvalError
from accompany_ros.evaluate.evaluator import BagResult, EvalOptions, aggregate, evaluate_bag, evaluate_many

__all__ = ["BagResult", "EvalArgumentError", "EvalError", "EvalOptions", "aggregate", "evaluate_bag", "evaluate_many"]
