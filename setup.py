from glob import glob

from setuptools import find_packages, setup

PACKAGE = "accompany_ros"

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
