"""The mypyc-compiled control step (accompany_ros/core/_compiled.py): it gives the plain-Python
results, and a build whose sources have changed never runs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import accompany_ros
from accompany_ros.core import _compiled

PKG = Path(accompany_ros.__file__).resolve().parent
needs_build = pytest.mark.skipif(not _compiled._built(), reason="no compiled build (make builds one)")

RUN = """
import json, sys
import numpy as np
import accompany_ros
from accompany_ros.core.config import default_config
from accompany_ros.harness.runner import run
from accompany_ros.sim.scenario import Scenario
log = run(Scenario.load_named("figure8_obstacles"), default_config())
np.save(sys.argv[1], np.column_stack([log.t, log.robot, log.person, log.cmd]))
files = {m: sys.modules[m].__file__ for m in accompany_ros.core._compiled.MODULES}
print(json.dumps({"compiled": accompany_ros.COMPILED, "files": files}))
"""


def _run(tmp: Path, name: str, env: dict[str, str], pythonpath: Path | None = None) -> tuple[np.ndarray, dict]:
    env = {**os.environ, **env}
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    out = subprocess.run([sys.executable, "-c", RUN, str(tmp / f"{name}.npy")], env=env, cwd=tmp,
                         capture_output=True, text=True, check=True)
    return np.load(tmp / f"{name}.npy"), json.loads(out.stdout)


@needs_build
def test_compiled_step_gives_the_plain_python_run(tmp_path: Path) -> None:
    """The figure-8 with posts, compiled and from the sources: the same log (the golden
    tolerance), and each run really ran what it says."""
    compiled, info_c = _run(tmp_path, "compiled", {"ACCOMPANY_PURE_PYTHON": "0"})
    plain, info_p = _run(tmp_path, "plain", {"ACCOMPANY_PURE_PYTHON": "1"})
    assert info_c["compiled"] and not info_p["compiled"]
    assert all(not f.endswith(".py") for f in info_c["files"].values())
    assert all(f.endswith(".py") for f in info_p["files"].values())
    assert compiled.shape == plain.shape
    np.testing.assert_allclose(compiled, plain, rtol=0.0, atol=1e-9)


@needs_build
def test_a_stale_build_runs_the_sources(tmp_path: Path) -> None:
    """A copy of the package with one compiled module's source edited: every module of
    the list is imported from its source (the others would call the old compiled one)."""
    shutil.copytree(PKG, tmp_path / "accompany_ros", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(PKG.parent / "config", tmp_path / "config")
    _, fresh = _run(tmp_path, "fresh", {"ACCOMPANY_PURE_PYTHON": "0"}, tmp_path)
    assert fresh["compiled"] and all(f.startswith(str(tmp_path)) for f in fresh["files"].values())
    edited = _compiled.source("accompany_ros.core.limits", tmp_path)
    edited.write_text(edited.read_text() + "\n# edited after the build\n")
    _, stale = _run(tmp_path, "stale", {"ACCOMPANY_PURE_PYTHON": "0"}, tmp_path)
    assert not stale["compiled"]
    assert all(f.endswith(".py") and f.startswith(str(tmp_path)) for f in stale["files"].values())
