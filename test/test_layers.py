"""The package's layers and the direction of their imports.

core <- runtime <- sim <- nodes <- bench <- cli; evaluate depends on core only. Only
nodes/ and bench/ may import rclpy (bench/ for the latency probe and the load publisher).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "accompany_ros"
#: each layer and the layers it may import (besides itself)
ALLOWED = {
    "core": set(),
    "runtime": {"core"},
    "sim": {"core", "runtime"},
    "evaluate": {"core"},
    "nodes": {"core", "runtime", "sim"},
    "bench": {"core", "runtime", "sim", "nodes", "evaluate"},
    "cli": {"core", "runtime", "sim", "nodes", "evaluate", "bench"},
    "__init__": {"core"},  # core/_compiled.py: which modules run compiled
}
ROS_LAYERS = {"nodes", "bench"}
TOP_LEVEL = {"__init__.py", "cli.py", "__main__.py"}


def _layer(path: Path) -> str:
    rel = path.relative_to(PKG)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imports(path: Path) -> list[str]:
    """Every module this file imports, absolute and dotted (relative imports resolved)."""
    tree = ast.parse(path.read_text())
    pkg = ["accompany_ros", *path.relative_to(PKG).parent.parts]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = pkg[: len(pkg) - node.level + 1] if node.level else []
            mod = ".".join([*base, *([node.module] if node.module else [])])
            out += [mod] if node.module else [f"{mod}.{a.name}" for a in node.names]
    return out


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def test_top_level_holds_only_the_entry_points() -> None:
    loose = {p.name for p in PKG.glob("*.py")} - TOP_LEVEL
    assert not loose, f"modules outside a layer folder: {sorted(loose)}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PKG)))
def test_imports_point_down_the_layers(path: Path) -> None:
    layer = _layer(path)
    assert layer in ALLOWED, f"{path} is in no known layer"
    for mod in _imports(path):
        if mod.split(".")[0] in ("rclpy", "rosidl_runtime_py", "rcl_interfaces"):
            assert layer in ROS_LAYERS, f"{path.relative_to(PKG)} imports {mod}: only nodes/ and bench/ may use ROS"
        if mod.startswith("accompany_ros."):
            target = mod.split(".")[1]
            assert target == layer or target in ALLOWED[layer], \
                f"{path.relative_to(PKG)} ({layer}) imports {mod} ({target}): against the layer direction"


def test_direction_check_catches_an_upward_import(tmp_path: Path) -> None:
    """The check above can fail: a core module importing the runtime is caught."""
    bad = PKG / "core" / "_probe_upward.py"
    bad.write_text("from accompany_ros.runtime.supervisor import Supervisor\n")
    try:
        with pytest.raises(AssertionError, match="against the layer direction"):
            test_imports_point_down_the_layers(bad)
    finally:
        bad.unlink()


def test_ros_free_layers_import_without_rclpy() -> None:
    """Importing every module of core, runtime, sim and evaluate (and the CLI) loads no rclpy."""
    mods = [".".join(("accompany_ros", *p.relative_to(PKG).with_suffix("").parts)).removesuffix(".__init__")
            for p in _modules() if _layer(p) not in ROS_LAYERS and p.name != "__main__.py"]
    code = "import sys\n" + "".join(f"import {m}\n" for m in mods) + "print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_user_error_is_one_line_and_a_bug_is_a_traceback(tmp_path: Path) -> None:
    """``accompany`` turns an AccompanyError into one line and exit 2; anything else is a bug."""
    exe = Path(sys.executable).parent / "accompany"
    r = subprocess.run([str(exe), "demo", "--params-file", str(tmp_path / "missing.yaml")], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    code = ("import sys\nfrom accompany_ros import cli\nfrom accompany_ros.bench import tables\n"
            "def boom(args): raise RuntimeError('internal bug')\n"
            "tables.cmd_table3 = boom\nsys.exit(cli.main(['bench', 'table3']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 1 and "Traceback" in r.stderr and "RuntimeError: internal bug" in r.stderr
