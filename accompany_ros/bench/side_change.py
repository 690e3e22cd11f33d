"""A run-time ``side`` change, measured in-process: how long until the robot is beside the
person on the new side, and how close it comes to them meanwhile.

The change reaches the pipeline as a peer's set_parameters reaches the node
(:meth:`~accompany_ros.runtime.pipeline.Pipeline.reconfigure` with the new side), through
the robot's whole chain (:func:`~accompany_ros.harness.runner.run_sensed`, VICON sensing).
"Beside" is Table 4's return test: rho within RETURN_TOL[0] of rho_d and alpha within
RETURN_TOL[1] of the new side's +-pi/2, held for RETURN_HOLD.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from accompany_ros.core.accompany import zeta_arrays
from accompany_ros.core.metrics import RETURN_HOLD, RETURN_TOL
from accompany_ros.core.params import ControllerConfig
from accompany_ros.harness.runner import run_sensed
from accompany_ros.runtime.estimator import EstimatorParams
from accompany_ros.runtime.pipeline import Pipeline
from accompany_ros.runtime.supervisor import SupervisorParams
from accompany_ros.sim.scenario import Scenario
from accompany_ros.sim.world import SensorParams


def side_change(sc: Scenario, cfg: ControllerConfig, at: float, seed: int = 0) -> dict[str, Any]:
    """Switch to the other side at ``at`` s; returns the time to be beside on it (s, None if
    never within the run) and the closest robot-person distance from ``at`` on (m)."""
    new = "right" if sc.side == "left" else "left"
    changed = False

    def change(t: float, pipe: Pipeline) -> None:
        nonlocal changed
        if not changed and t >= at:
            pipe.reconfigure(dataclasses.replace(pipe.cfg, side=new), pipe.sup.p, pipe.estimator.p)
            changed = True

    log = run_sensed(sc, cfg, SensorParams(source="vicon"), seed, EstimatorParams(), supervisor=SupervisorParams(),
                     on_step=change)
    after = log.t >= at
    z = zeta_arrays(log.robot[after], log.person[after])
    target = math.pi / 2.0 if new == "left" else -math.pi / 2.0
    ok = (np.abs(z[:, 0] - cfg.rho_d) <= RETURN_TOL[0]) & (np.abs(z[:, 1] - target) <= RETURN_TOL[1])
    t = log.t[after]
    done = None
    start = None
    for k in range(len(t)):  # the first time it is beside and stays for RETURN_HOLD
        if not ok[k]:
            start = None
            continue
        start = t[k] if start is None else start
        if t[k] - start >= RETURN_HOLD:
            done = float(start - at)
            break
    return {"scenario": sc.name, "seed": seed, "at": at, "to": new, "t_complete": done,
            "min_person_distance": float(z[:, 0].min())}
