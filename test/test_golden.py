"""Golden trajectories: the in-process runner reproduces logs recorded from earlier code.

Guards refactors meant to change no result (e.g. plain floats instead of small numpy
arrays in the core step): the full 13-column log of every run (t, robot x y th, person
x y th, v, w, desired x y, reference x y; see ``harness.runner._trajectory``) must equal the
recorded one bitwise (SHA-256 of its float64 bytes) or, failing that, within
``TOLERANCE`` on every stored row and on the per-column summaries of the whole log.

The runs (:func:`golden_runs`, formation off, in ``golden_runs.npz``):

* the figure-8 (``bench.tables.figure8_scenario()``) with the shipped config, and with
  each following method and no avoidance, as Table 3 runs it;
* the figure-8 with posts (``config/scenarios/figure8_obstacles.yaml``, what
  ``accompany bench step`` times), shipped config;
* Table 4's first ``PLACEMENTS`` random placements (``tables.random_placements(cfg, 20, 1)``)
  for each of its four avoidance methods (``tables.trial_scenario``, as ``tables._trial`` runs them)
  (admittance following, acceleration limiter on).

And with the shipped config, formation on (:func:`default_runs`, in
``golden_default.npz``, recorded before the step was optimised a second time, after the
formation, scan perception, places and pedestrians had landed), the 15-column log
(the 13 above plus alpha_d of the side accompanied and the forced flag):

* the figure-8 and the figure-8 with posts;
* the scan-sensing corridor with a post (``corridor_post_scan``), the suite's crossing
  walkers (bystanders) and 0.9 m doorway (walls), through :func:`harness.runner.run`;
* the figure-8 with posts through the VICON sensing chain (``run_sensing(..., "vicon")``,
  the node's :class:`~accompany_ros.runtime.pipeline.Pipeline`);
* Table 4's first ``DEFAULT_PLACEMENTS`` placements for each of its four methods.

Each file holds, per run, every ``STRIDE``-th row at full precision,
the last row, per-column sum / sum of squares / min / max and the SHA-256 of the whole
log. It was written from the code before the step was optimised by::

    .venv/bin/python test/test_golden.py --write

Rewrite it only for a change that is MEANT to change results, and say so in the commit.
The fast tier checks the figure-8 runs and the first FAST_PLACEMENTS placements; the
rest (20 placements x 4 methods, about a minute) carry the ``slow`` marker; so do the
default-config Table 4 placements from DEFAULT_FAST_PLACEMENTS on.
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
from accompany_ros.core.config import default_config
from accompany_ros.core.params import METHODS, ControllerConfig, FormationParams
from accompany_ros.core.trajectory import Trajectory
from accompany_ros.harness.runner import run, run_sensing
from accompany_ros.sim.scenario import Scenario

DATA = Path(__file__).parent / "data" / "golden_runs.npz"
DATA_DEFAULT = Path(__file__).parent / "data" / "golden_default.npz"
STRIDE = 200  # rows kept per run (2 s at 100 Hz)
TOLERANCE = 1e-9
PLACEMENTS = 20
FAST_PLACEMENTS = 1
DEFAULT_PLACEMENTS = 5
DEFAULT_FAST_PLACEMENTS = 1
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
    cfg = dataclasses.replace(default_config(), formation=FormationParams(enabled=False))
    runs: dict[str, Callable[[], Log]] = {"figure8": lambda: _log(tables.figure8_scenario(), cfg)}
    for method in METHODS:
        c = dataclasses.replace(cfg, method=method, avoidance="none")
        runs[f"figure8_{method}"] = lambda c=c: _log(tables.figure8_scenario(), c)  # type: ignore[misc]
    runs["figure8_obstacles"] = lambda: _log(Scenario.load_named("figure8_obstacles"), cfg)
    placements = tables.random_placements(cfg, PLACEMENTS, SEED)
    for m, c, i, sc in _table4(cfg, placements):
        runs[f"table4_{m}_{i:02d}"] = lambda sc=sc, c=c: _log(sc, c, True)  # type: ignore[misc]
    return runs


def _table4(cfg: ControllerConfig, placements: list[tuple[float, float]]
            ) -> list[tuple[str, ControllerConfig, int, Scenario]]:
    """(method, config, index, scenario) of each Table 4 placement for each avoidance method."""
    out = []
    for m in tables.TABLE4_METHODS:
        c = dataclasses.replace(cfg, method="admittance", avoidance=m)
        out += [(m, c, i, tables.trial_scenario(c, xy)) for i, xy in enumerate(placements)]
    return out


def _full_log(tr: Trajectory) -> Log:
    assert tr.desired is not None and tr.reference is not None and tr.forced is not None
    alpha_d = np.full(len(tr.t), np.nan) if tr.alpha_d is None else tr.alpha_d
    return np.column_stack([tr.t, tr.robot, tr.person, tr.cmd, tr.desired[:, :2], tr.reference[:, :2],
                            alpha_d, tr.forced.astype(float)])


def default_runs() -> dict[str, Callable[[], Log]]:
    """Run name -> a function producing its 15-column log, shipped config (formation on)."""
    cfg = default_config()
    runs: dict[str, Callable[[], Log]] = {
        "figure8": lambda: _full_log(run(tables.figure8_scenario(), cfg)),
        "figure8_vicon": lambda: _full_log(run_sensing(Scenario.load_named("figure8_obstacles"), cfg, "vicon")),
    }
    for name in ("figure8_obstacles", "corridor_post_scan", "suite/crossing_walkers", "suite/doorway_0_9"):
        runs[name.replace("/", "_")] = lambda name=name: _full_log(run(Scenario.load_named(name), cfg))  # type: ignore[misc]
    placements = tables.random_placements(cfg, DEFAULT_PLACEMENTS, SEED)
    for m, c, i, sc in _table4(cfg, placements):
        runs[f"table4_{m}_{i:02d}"] = lambda sc=sc, c=c: _full_log(run(sc, c, accel_limit=True))  # type: ignore[misc]
    return runs


#: the golden sets: file -> its runs
SETS: dict[str, tuple[Path, Callable[[], dict[str, Callable[[], Log]]]]] = {
    "off": (DATA, golden_runs), "default": (DATA_DEFAULT, default_runs)}


def _digest(log: Log) -> str:
    return hashlib.sha256(np.ascontiguousarray(log, dtype="<f8").tobytes()).hexdigest()


def _summary(log: Log) -> Log:
    return np.stack([log.sum(axis=0), (log * log).sum(axis=0), log.min(axis=0), log.max(axis=0)])


def _rows(log: Log) -> Log:
    return np.vstack([log[::STRIDE], log[-1:]])


def write(which: str) -> None:
    path, runs = SETS[which]
    out: dict[str, NDArray[np.generic]] = {}
    for name, fn in runs().items():
        log = fn()
        out[f"{name}/rows"] = _rows(log)
        out[f"{name}/summary"] = _summary(log)
        out[f"{name}/n"] = np.array(len(log))
        out[f"{name}/sha256"] = np.array(_digest(log))
        print(name, len(log), _digest(log)[:12], file=sys.stderr)
    path.parent.mkdir(exist_ok=True)
    np.savez_compressed(path, **out)  # type: ignore[arg-type]


def _names() -> list[object]:
    out: list[object] = []
    for which, (_, runs) in SETS.items():
        for name in runs():
            fast = FAST_PLACEMENTS if which == "off" else DEFAULT_FAST_PLACEMENTS
            slow = name.startswith("table4_") and int(name[-2:]) >= fast
            out.append(pytest.param(which, name, marks=pytest.mark.slow, id=f"{which}-{name}") if slow
                       else pytest.param(which, name, id=f"{which}-{name}"))
    return out


def _load(path: Path) -> dict[str, NDArray[np.generic]]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def golden() -> dict[str, dict[str, NDArray[np.generic]]]:
    return {which: _load(path) for which, (path, _) in SETS.items()}


@pytest.mark.parametrize(("which", "name"), _names())
def test_run_reproduces_golden_log(which: str, name: str, golden: dict[str, dict[str, NDArray[np.generic]]]) -> None:
    log = SETS[which][1]()[name]()
    ref = golden[which]
    assert len(log) == int(ref[f"{name}/n"])
    if _digest(log) == str(ref[f"{name}/sha256"]):
        return  # bitwise identical
    np.testing.assert_allclose(_rows(log), ref[f"{name}/rows"], rtol=0.0, atol=TOLERANCE)
    np.testing.assert_allclose(_summary(log), ref[f"{name}/summary"], rtol=TOLERANCE, atol=TOLERANCE)


def test_golden_data_covers_every_run(golden: dict[str, dict[str, NDArray[np.generic]]]) -> None:
    names = {k.split("/")[0] for k in golden["off"]}
    assert names == set(golden_runs())
    assert sum(1 for n in names if n.startswith("table4_")) == PLACEMENTS * len(tables.TABLE4_METHODS)
    names = {k.split("/")[0] for k in golden["default"]}
    assert names == set(default_runs())
    assert sum(1 for n in names if n.startswith("table4_")) == DEFAULT_PLACEMENTS * len(tables.TABLE4_METHODS)


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "--write" or sys.argv[2] not in SETS:
        sys.exit(f"usage: test/test_golden.py --write {'|'.join(SETS)}   (records that set's logs from the current code)")
    write(sys.argv[2])
