"""Golden trajectories: the in-process runner reproduces logs recorded from earlier code.

Guards refactors meant to change no result (e.g. plain floats instead of small numpy
arrays in the core step): the full 13-column log of every run (t, robot x y th, person
x y th, v, w, desired x y, reference x y; see ``sim.runner._trajectory``) must equal the
recorded one bitwise (SHA-256 of its float64 bytes) or, failing that, within
``TOLERANCE`` on every stored row and on the per-column summaries of the whole log.

The runs (:func:`golden_runs`):

* the figure-8 (``bench.tables.figure8_scenario()``) with the shipped config, and with
  each following method and no avoidance, as Table 3 runs it;
* the figure-8 with posts (``config/scenarios/figure8_obstacles.yaml``, what
  ``accompany bench step`` times), shipped config;
* Table 4's first ``PLACEMENTS`` random placements (``tables.random_placements(cfg, 20, 1)``)
  for each of its four avoidance methods, built as ``tables._trial`` builds them
  (admittance following, acceleration limiter on).

``test/data/golden_runs.npz`` holds, per run, every ``STRIDE``-th row at full precision,
the last row, per-column sum / sum of squares / min / max and the SHA-256 of the whole
log. It was written from the code before the step was optimised by::

    .venv/bin/python test/test_golden.py --write

Rewrite it only for a change that is MEANT to change results, and say so in the commit.
The fast tier checks the figure-8 runs and the first FAST_PLACEMENTS placements; the
rest (20 placements x 4 methods, about a minute) carry the ``slow`` marker.
"""

from __future__ import annotations

import dataclasses
import hashlib
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from accompany_ros.bench import tables
from accompany_ros.core.params import METHODS, FormationParams
from accompany_ros.sim.runner import run
from accompany_ros.sim.scenario import Scenario

DATA = Path(__file__).parent / "data" / "golden_runs.npz"
STRIDE = 200  # rows kept per run (2 s at 100 Hz)
TOLERANCE = 1e-9
PLACEMENTS = 20
FAST_PLACEMENTS = 3
SEED = 1

Log = NDArray[np.float64]


def _log(sc: Scenario, cfg: tables.ControllerConfig, accel: bool | None = None) -> Log:
    tr = run(sc, cfg, accel_limit=accel)
    assert tr.desired is not None and tr.reference is not None
    return np.column_stack([tr.t, tr.robot, tr.person, tr.cmd, tr.desired[:, :2], tr.reference[:, :2]])


def golden_runs() -> dict[str, Callable[[], Log]]:
    """Run name -> a function producing its log (lazy, so a test runs only its own).

    The formation change (issue 14, core/formation.py) is off here: the logs were recorded
    from the paper's side-by-side controller, which is what it falls back to when off, so
    they still guard that every other code path reproduces them. (With it on, the Table 4
    runs, posts on the robot's path, drop behind the person by design.)"""
    cfg = dataclasses.replace(tables.default_config(), formation=FormationParams(enabled=False))
    runs: dict[str, Callable[[], Log]] = {"figure8": lambda: _log(tables.figure8_scenario(), cfg)}
    for method in METHODS:
        c = dataclasses.replace(cfg, method=method, avoidance="none")
        runs[f"figure8_{method}"] = lambda c=c: _log(tables.figure8_scenario(), c)  # type: ignore[misc]
    runs["figure8_obstacles"] = lambda: _log(Scenario.load_named("figure8_obstacles"), cfg)
    placements = tables.random_placements(cfg, PLACEMENTS, SEED)
    for m in tables.TABLE4_METHODS:
        c = dataclasses.replace(cfg, method="admittance", avoidance=m)
        for i, (x, y) in enumerate(placements):
            obs = np.array([[x, y, tables.OBSTACLE_RADIUS]])
            sc = tables.figure8_scenario((0.0, c.rho_d, 0.0)).with_obstacles(obs)
            runs[f"table4_{m}_{i:02d}"] = lambda sc=sc, c=c: _log(sc, c, True)  # type: ignore[misc]
    return runs


def _digest(log: Log) -> str:
    return hashlib.sha256(np.ascontiguousarray(log, dtype="<f8").tobytes()).hexdigest()


def _summary(log: Log) -> Log:
    return np.stack([log.sum(axis=0), (log * log).sum(axis=0), log.min(axis=0), log.max(axis=0)])


def _rows(log: Log) -> Log:
    return np.vstack([log[::STRIDE], log[-1:]])


def write() -> None:
    out: dict[str, NDArray[np.generic]] = {}
    for name, fn in golden_runs().items():
        log = fn()
        out[f"{name}/rows"] = _rows(log)
        out[f"{name}/summary"] = _summary(log)
        out[f"{name}/n"] = np.array(len(log))
        out[f"{name}/sha256"] = np.array(_digest(log))
        print(name, len(log), _digest(log)[:12], file=sys.stderr)
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **out)  # type: ignore[arg-type]


def _names() -> list[object]:
    out: list[object] = []
    for name in golden_runs():
        slow = name.startswith("table4_") and int(name[-2:]) >= FAST_PLACEMENTS
        out.append(pytest.param(name, marks=pytest.mark.slow) if slow else name)
    return out


@pytest.fixture(scope="module")
def golden() -> dict[str, NDArray[np.generic]]:
    with np.load(DATA) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("name", _names())
def test_run_reproduces_golden_log(name: str, golden: dict[str, NDArray[np.generic]]) -> None:
    log = golden_runs()[name]()
    assert len(log) == int(golden[f"{name}/n"])
    if _digest(log) == str(golden[f"{name}/sha256"]):
        return  # bitwise identical
    np.testing.assert_allclose(_rows(log), golden[f"{name}/rows"], rtol=0.0, atol=TOLERANCE)
    np.testing.assert_allclose(_summary(log), golden[f"{name}/summary"], rtol=TOLERANCE, atol=TOLERANCE)


def test_golden_data_covers_every_run(golden: dict[str, NDArray[np.generic]]) -> None:
    names = {k.split("/")[0] for k in golden}
    assert names == set(golden_runs())
    assert sum(1 for n in names if n.startswith("table4_")) == PLACEMENTS * len(tables.TABLE4_METHODS)


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: test/test_golden.py --write   (records the golden logs from the current code)")
    write()
