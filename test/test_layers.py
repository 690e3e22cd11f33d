"""The package's layers, the direction of their imports, and no import cycles.

core <- sim (the world: base, person, pedestrians, places, scenarios) and runtime
(estimator, supervisor, safety, the pipeline), neither importing the other <- harness
(the closed loop: the world through the runtime or the bare controller) <- nodes <-
bench <- cli; evaluate depends on core only. Only nodes/ and bench/ may import rclpy
(bench/ for the latency probe and the load publisher). No file imports, directly or
round a loop of other files, a file that imports it back.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "accompany_ros"
#: each layer and the layers it may import (besides itself)
ALLOWED = {
    "core": set(),
    "sim": {"core"},
    "runtime": {"core"},
    "harness": {"core", "sim", "runtime"},
    "evaluate": {"core"},
    "nodes": {"core", "runtime", "sim"},
    "bench": {"core", "sim", "runtime", "harness", "nodes", "evaluate"},
    "cli": {"core", "sim", "runtime", "harness", "nodes", "evaluate", "bench"},
    "__init__": {"core"},  # core/_compiled.py: which modules run compiled
}
ROS_LAYERS = {"nodes", "bench"}
TOP_LEVEL = {"__init__.py", "cli.py", "__main__.py"}
#: module names that may repeat: the same role in different rooms (following/vsm.py and
#: avoidance/vsm.py, each layer's errors)
ROLE_TWINS = {"__init__", "vsm", "errors"}


def _layer(path: Path) -> str:
    rel = path.relative_to(PKG)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _module(path: Path, root: Path = PKG) -> str:
    """The dotted name of the module in ``path`` (a package: its ``__init__``'s name)."""
    parts = (root.name, *path.relative_to(root).with_suffix("").parts)
    return ".".join(parts).removesuffix(".__init__")


def _imports(path: Path, root: Path = PKG) -> list[str]:
    """Every module or name this file imports, absolute and dotted (relative imports
    resolved): ``from a import b`` gives ``a.b``, module ``a.b`` or name ``b`` of module ``a``."""
    tree = ast.parse(path.read_text())
    pkg = [root.name, *path.relative_to(root).parent.parts]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = pkg[: len(pkg) - node.level + 1] if node.level else []
            mod = ".".join([*base, *([node.module] if node.module else [])])
            out += [f"{mod}.{a.name}" for a in node.names]
    return out


def _modules(root: Path = PKG) -> list[Path]:
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def import_graph(root: Path = PKG) -> dict[str, set[str]]:
    """Module -> the package's modules its file imports, anywhere in the file (a function's
    local import too): ``from a import b`` imports module ``a.b`` where that is a module
    (a package's submodule, not the package's ``__init__``), else module ``a``."""
    files = {_module(p, root): p for p in _modules(root)}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        deps = set()
        for mod in _imports(path, root):
            if mod in files:
                deps.add(mod)
            elif mod.rpartition(".")[0] in files:
                deps.add(mod.rpartition(".")[0])
        graph[name] = deps - {name}
    return graph


def find_cycle(graph: Mapping[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (its modules, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return path[path.index(dep):] + [dep]
            if dep not in state and (found := visit(dep)) is not None:
                return found
        state[node] = 2
        path.pop()
        return None

    for start in sorted(graph):
        if start not in state and (found := visit(start)) is not None:
            return found
    return None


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


def test_no_file_level_import_cycle() -> None:
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_cycle_check_catches_a_cycle_through_a_local_import(tmp_path: Path) -> None:
    """The check above can fail: a function's own import closing a loop of three files is caught."""
    root = tmp_path / "accompany_ros"
    (root / "core").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "core" / "__init__.py").write_text("")
    (root / "core" / "a.py").write_text("from accompany_ros.core import b\n")
    (root / "core" / "b.py").write_text("from .c import f\n")
    (root / "core" / "c.py").write_text("def f() -> None:\n    from accompany_ros.core.a import g\n")
    assert find_cycle(import_graph(root)) == ["accompany_ros.core.a", "accompany_ros.core.b", "accompany_ros.core.c",
                                              "accompany_ros.core.a"]
    (root / "core" / "c.py").write_text("def f() -> None:\n    pass\n")
    assert find_cycle(import_graph(root)) is None


def test_compile_list_needs_only_the_standard_library() -> None:
    """setup.py reads core/_compiled.py before anything is installed."""
    for mod in _imports(PKG / "core" / "_compiled.py"):
        assert mod.split(".")[0] in sys.stdlib_module_names, f"core/_compiled.py imports {mod}"


def test_no_two_modules_share_a_name() -> None:
    """A module name says what it holds: none repeats (but role twins), none is named like a room."""
    seen: dict[str, list[str]] = {}
    for p in _modules():
        seen.setdefault(p.stem, []).append(str(p.relative_to(PKG)))
    repeated = {k: v for k, v in seen.items() if len(v) > 1 and k not in ROLE_TWINS}
    assert not repeated, f"modules sharing a name: {repeated}"
    rooms = {p.parent.name for p in _modules() if p.name == "__init__.py"}
    like_a_room = [str(p.relative_to(PKG)) for p in _modules() if p.stem in rooms]
    assert not like_a_room, f"modules named like a package: {like_a_room}"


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
    """Importing every module of core, sim, runtime, harness and evaluate (and the CLI) loads no rclpy."""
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
