"""The control step's modules compiled with mypyc, and the check that keeps a stale build
from running.

``make`` builds them in place (``ACCOMPANY_COMPILE=1 python setup.py build_ext
--inplace``); ``pip install`` and colcon leave them out unless ACCOMPANY_COMPILE=1 is
set, and the package runs the same sources as plain Python. An in-place build writes
MANIFEST: the SHA-256 of each source it compiled (a wheel built with ACCOMPANY_COMPILE=1
carries none, so it runs its sources). At import, if any of those sources has changed since
(or the manifest is missing beside a build), every module is imported from its source
instead: compiled modules call each other directly, so one stale module would run with
the others' old code. An extension of a module not on the list (left from an older
build) never runs. ACCOMPANY_PURE_PYTHON=1 runs the sources anyway (for comparing the
two, and for debugging with pdb).

Only the standard library here: ``setup.py`` reads this file before anything is installed.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

#: the modules the 100 Hz step runs through, in-process runner and controller node alike
MODULES = (
    "accompany_ros.core.geometry",
    "accompany_ros.core.motion",
    "accompany_ros.core.behaviour",
    "accompany_ros.core.types",
    "accompany_ros.core.accompany",
    "accompany_ros.core.force",
    "accompany_ros.core.limits",
    "accompany_ros.core.admittance",
    "accompany_ros.core.inner_loop",
    "accompany_ros.core.avoidance.obstacles",
    "accompany_ros.core.avoidance.bd",
    "accompany_ros.core.avoidance.apf",
    "accompany_ros.core.avoidance.vsm",
    "accompany_ros.core.segments",
    "accompany_ros.core.formation",
    "accompany_ros.core.give_way_bystander",
    "accompany_ros.core.give_way_companion",
    "accompany_ros.core.controller",
    "accompany_ros.sim.base",
    "accompany_ros.sim.person",
    "accompany_ros.sim.places",
    "accompany_ros.harness.runner",
)
#: the mypyc group: one shared library for all of them
GROUP = "accompany_ros._native"
MANIFEST = "_compiled.json"
#: the package folder (accompany_ros/), where the build puts its extension modules
PACKAGE_DIR = Path(__file__).resolve().parents[1]


def source(module: str, root: Path = PACKAGE_DIR.parent) -> Path:
    """The source file of ``module`` under ``root`` (the folder holding the package)."""
    path = root.joinpath(*module.split("."))
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def hashes(root: Path = PACKAGE_DIR.parent) -> dict[str, str]:
    return {m: hashlib.sha256(source(m, root).read_bytes()).hexdigest() for m in MODULES}


def write_manifest(root: Path) -> None:
    """Record what a build compiled (``setup.py`` calls this after building)."""
    data = {"cache_tag": sys.implementation.cache_tag, "sources": hashes(root)}
    (root / "accompany_ros" / "core" / MANIFEST).write_text(json.dumps(data, indent=1) + "\n")


def _built() -> bool:
    """Whether any extension module lies in the package (a build, or what is left of one)."""
    return any(next(PACKAGE_DIR.rglob(f"*{s}"), None) is not None for s in set(importlib.machinery.EXTENSION_SUFFIXES))


def fresh() -> bool:
    """Whether the manifest matches this interpreter and every source of the list."""
    try:
        data = json.loads((PACKAGE_DIR / "core" / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("cache_tag") == sys.implementation.cache_tag \
        and data.get("sources") == hashes()


class _Sources(importlib.abc.MetaPathFinder):
    """Imports the package's modules from their sources, ahead of any extension, except
    those of ``compiled`` (a fresh build of the list)."""

    def __init__(self, compiled: tuple[str, ...]) -> None:
        self.compiled = compiled

    def find_spec(self, fullname: str, path: Sequence[str] | None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        if not fullname.startswith(PACKAGE_DIR.name + ".") or fullname in self.compiled:
            return None
        src = source(fullname)
        if not src.exists():
            return None
        if src.name == "__init__.py":
            return importlib.util.spec_from_file_location(fullname, src, submodule_search_locations=[str(src.parent)])
        return importlib.util.spec_from_file_location(fullname, src)


def activate() -> bool:
    """Run the compiled modules where a fresh build exists, the sources for everything
    else (a stale build, a module left from an older build). Returns whether the
    compiled modules are in use."""
    if not _built():
        return False
    use = fresh() and os.environ.get("ACCOMPANY_PURE_PYTHON", "") in ("", "0")
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _Sources)]
    sys.meta_path.insert(0, _Sources(MODULES if use else ()))
    return use
