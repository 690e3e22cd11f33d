"""The shipped YAML loads through --params-file; bad values are refused at start in one line."""

from __future__ import annotations

import dataclasses
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

from accompany_ros.bench.graph import graph_env, pick_domain
from accompany_ros.core.params import config_dir, load_params_file, read_ros_params
from accompany_ros.runtime.estimator import EstimatorParams

pytestmark = pytest.mark.graph  # starts processes or a DDS graph

BIN = Path(sys.executable).parent
#: wall time a process may take to come up on a loaded 2-core machine (s), and how long it then runs
START_TIMEOUT = 60.0
RUN_S = 0.5


def _env() -> dict[str, str]:
    return graph_env(pick_domain())


def _controller(*ros_args: str, timeout: float = 20.0) -> subprocess.CompletedProcess[str]:
    cmd = [str(BIN / "controller"), "--ros-args", "--params-file", str(config_dir() / "controller.yaml"), *ros_args]
    return subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=timeout)


def test_out_of_range_value_is_refused_in_one_line() -> None:
    r = _controller("-p", "rho_d:=99.0")
    assert r.returncode != 0
    assert "Traceback" not in r.stderr + r.stdout
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines == ["controller: parameter rho_d: 99.0 m is outside [0.5, 5.0]"], r.stderr


def test_inconsistent_and_wrong_type_values_are_refused() -> None:
    r = _controller("-p", "rho_d:=0.5", "-p", "intimate_radius:=0.6")
    assert r.returncode == 2 and "intimate zone" in r.stderr and "Traceback" not in r.stderr
    r = _controller("-p", "method:=teleport")
    assert r.returncode == 2 and "method" in r.stderr and "Traceback" not in r.stderr
    r = _controller("-p", "rho_d:=fast")
    assert r.returncode == 2 and "rho_d" in r.stderr and "Traceback" not in r.stderr


def _ready_then_terminated(cmd: list[str]) -> tuple[int, str]:
    """Start ``cmd``, wait until it says 'controller ready' (START_TIMEOUT at most: a loaded
    machine is slow to start it), let it run RUN_S, then SIGTERM it; (exit code, output)."""
    p = subprocess.Popen(cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert p.stdout is not None
    head, end = "", time.monotonic() + START_TIMEOUT
    while "controller ready" not in head and p.poll() is None and time.monotonic() < end:
        if select.select([p.stdout], [], [], 0.5)[0]:
            head += p.stdout.readline()
    time.sleep(RUN_S)
    p.terminate()  # SIGTERM: clean shutdown, zero command published
    out, _ = p.communicate(timeout=15)
    return p.returncode, head + out


def test_shipped_yaml_starts_and_stops_cleanly() -> None:
    code, out = _ready_then_terminated([str(BIN / "controller"), "--ros-args", "--params-file",
                                        str(config_dir() / "controller.yaml")])
    assert code == 0, out
    assert "controller ready" in out and "Traceback" not in out


def test_sim_refuses_a_missing_scenario() -> None:
    r = subprocess.run([str(BIN / "sim"), "--ros-args", "-p", "scenario:=nowhere"], env=_env(),
                       capture_output=True, text=True, timeout=20)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "nowhere" in r.stderr


def test_amfitrack_overlay_loads_over_the_shipped_yaml() -> None:
    """The beacon's tracker tuning is a second params file; it names only known estimator
    parameters, differs from the defaults, and the node starts with it."""
    overlay = config_dir() / "amfitrack.yaml"
    flat = read_ros_params(overlay, "controller")
    assert flat and all(k.startswith("estimator.") for k in flat)
    est = load_params_file(EstimatorParams, overlay, "controller", "estimator.")
    assert est != EstimatorParams() and {f"estimator.{k}" for k, v in dataclasses.asdict(est).items()
                                         if v != getattr(EstimatorParams(), k)} == set(flat)
    code, out = _ready_then_terminated([str(BIN / "controller"), "--ros-args", "--params-file",
                                        str(config_dir() / "controller.yaml"), "--params-file", str(overlay)])
    assert code == 0 and "controller ready" in out and "Traceback" not in out, out
