"""Table 4's named extra rows: the tuned gains (``--tuned``) and the paper-literal avoidance
(``--literal``, ``--paper``), as controller configurations beside the shipped rows.

The tuned gains come from ``config/tuned_avoidance.yaml``, which ``accompany bench
tune-avoidance --write`` (bench/tune.py) writes.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from accompany_ros.core.errors import UsageError
from accompany_ros.core.params import (
    APFParams,
    BDParams,
    ControllerConfig,
    VSMAvoidParams,
    config_dir,
    load_params_file,
)

#: the config field holding each method's gains
FIELD = {"bd": "bd", "apf": "apf", "vsm": "vsm_avoid"}
PARAM_TYPES: dict[str, type[Any]] = {"bd": BDParams, "apf": APFParams, "vsm": VSMAvoidParams}


def tuned_path() -> Path:
    """Where ``bench tune-avoidance --write`` puts the tuned gains."""
    return config_dir() / "tuned_avoidance.yaml"


def tuned_rows(cfg: ControllerConfig, path: Path | None = None) -> dict[str, ControllerConfig]:
    """``<method>_tuned`` configurations from the tuned gains file."""
    path = path or tuned_path()
    if not path.is_file():
        raise UsageError(f"{path} does not exist: run `accompany bench tune-avoidance --write` first")
    out = {}
    for m in ("bd", "apf", "vsm"):
        p: Any = load_params_file(PARAM_TYPES[m], path, "controller", f"{FIELD[m]}.")
        out[f"{m}_tuned"] = dataclasses.replace(cfg, method="admittance", avoidance=m, **{FIELD[m]: p})
    return out


#: the paper's avoidance as printed: influence distance 0.6 m (Table 2's d_s, for APF's d0
#: and VSM's rest length too), no target shaping, no formation change
LITERAL_INFLUENCE = 0.6


def literal_rows(cfg: ControllerConfig) -> dict[str, ControllerConfig]:
    """``<method>_literal`` configurations: the avoidance without the generic help (see
    LITERAL_INFLUENCE); following stays the shipped admittance controller."""
    base = dataclasses.replace(cfg, method="admittance", target_margin=0.0,
                               formation=dataclasses.replace(cfg.formation, enabled=False))
    return {
        "bd_literal": dataclasses.replace(base, avoidance="bd", bd=dataclasses.replace(cfg.bd, d_s=LITERAL_INFLUENCE)),
        "apf_literal": dataclasses.replace(base, avoidance="apf", apf=dataclasses.replace(cfg.apf, d0=LITERAL_INFLUENCE)),
        "vsm_literal": dataclasses.replace(base, avoidance="vsm",
                                           vsm_avoid=dataclasses.replace(cfg.vsm_avoid, d_s=LITERAL_INFLUENCE)),
    }
