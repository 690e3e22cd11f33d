"""colcon (from PyPI) builds the package and its executables run from the install space."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from accompany_ros.bench.graph import pick_domain

# starts processes or a DDS graph; one worker runs the module (its fixture is the colcon build)
pytestmark = [pytest.mark.graph, pytest.mark.xdist_group("colcon")]

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
EXECUTABLES = ("controller", "sim", "record", "replay")


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not (BIN / "colcon").exists():
        pytest.fail("colcon is not installed: pip install -r requirements.txt")
    tmp = tmp_path_factory.mktemp("colcon")
    src = tmp / "src" / "accompany_ros"
    # a copy, so the build leaves the working tree clean
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "tmp", "runs", "bags", "build",
                                                             "install", "log", "*.egg-info", "__pycache__", "test"))
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    r = subprocess.run([str(BIN / "colcon"), "--log-base", str(tmp / "log"), "build", "--base-paths", str(src.parent),
                        "--build-base", str(tmp / "build"), "--install-base", str(tmp / "install")],
                       cwd=tmp, env=env, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    return tmp / "install"


def test_executables_installed(install: Path) -> None:
    lib = install / "accompany_ros" / "lib" / "accompany_ros"
    for name in EXECUTABLES:
        assert (lib / name).is_file() and os.access(lib / name, os.X_OK), name
    assert (install / "accompany_ros" / "share" / "accompany_ros" / "config" / "controller.yaml").is_file()


def test_launch_layout_and_track_installed(install: Path) -> None:
    share = install / "accompany_ros" / "share" / "accompany_ros"
    for rel in ("launch/robot.launch.py", "launch/sim.launch.py", "config/foxglove/accompany.json",
                "config/sim_lockstep.yaml", "config/controller_sim_time.yaml", "config/record_sim_time.yaml",
                "config/scenarios/data/zara01_track90.txt"):
        assert (share / rel).is_file(), rel


def test_installed_controller_refuses_bad_value(install: Path) -> None:
    pkg = install / "accompany_ros"
    site = next((pkg / "lib").glob("python3*/site-packages"))
    env = {**os.environ, "PYTHONPATH": str(site), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "ROS_DOMAIN_ID": str(pick_domain())}
    params = pkg / "share" / "accompany_ros" / "config" / "controller.yaml"
    r = subprocess.run([sys.executable, str(pkg / "lib" / "accompany_ros" / "controller"), "--ros-args",
                        "--params-file", str(params), "-p", "rho_d:=99.0"],
                       env=env, capture_output=True, text=True, timeout=30, cwd=install)
    assert r.returncode == 2, r.stderr
    assert "rho_d: 99.0 m is outside" in r.stderr and "Traceback" not in r.stderr
    # and it is the installed copy that ran, not the source tree
    r = subprocess.run([sys.executable, "-c", "import accompany_ros; print(accompany_ros.__file__)"],
                       env=env, capture_output=True, text=True, timeout=30, cwd=install)
    assert str(site) in r.stdout
