import os
import runpy
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_ext import build_ext

PACKAGE = "accompany_ros"
ROOT = Path(__file__).resolve().parent
# ACCOMPANY_COMPILE=1: the control step's modules built with mypyc (accompany_ros/core/_compiled.py);
# otherwise (pip, colcon) the package is plain Python
COMPILED = runpy.run_path(str(ROOT / PACKAGE / "core" / "_compiled.py"))
EXT_MODULES = []
if os.environ.get("ACCOMPANY_COMPILE") == "1":
    from mypyc.build import mypycify

    EXT_MODULES = mypycify([str(COMPILED["source"](m, ROOT).relative_to(ROOT)) for m in COMPILED["MODULES"]],
                           group_name=COMPILED["GROUP"], opt_level="3")


class BuildExt(build_ext):
    """build_ext that records the sources it compiled (the stale-build check reads it)."""

    def run(self) -> None:
        super().run()
        if EXT_MODULES and self.inplace:
            COMPILED["write_manifest"](ROOT)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
        (f"share/{PACKAGE}/config/scenarios/suite", glob("config/scenarios/suite/*.yaml")),
        (f"share/{PACKAGE}/config/scenarios/data", glob("config/scenarios/data/*.txt")),
        (f"share/{PACKAGE}/config/foxglove", glob("config/foxglove/*.json")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools", "numpy", "pyyaml", "rosbags", "mcap", "matplotlib", "tqdm"],
    ext_modules=EXT_MODULES,
    cmdclass={"build_ext": BuildExt},
    zip_safe=True,
    maintainer="accompany_ros developers",
    maintainer_email="dev@accompany-ros.invalid",
    description="Admittance-control human accompanying for a differential-drive robot (ROS 2 Jazzy)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "accompany = accompany_ros.cli:main",
            "controller = accompany_ros.nodes.entry:controller",
            "sim = accompany_ros.nodes.entry:sim",
            "record = accompany_ros.nodes.entry:record",
            "replay = accompany_ros.nodes.entry:replay",
        ],
    },
)
