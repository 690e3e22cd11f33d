"""Scenarios as data (``config/scenarios/*.yaml``): the schema and its loading.

A scenario file::

    name: figure8            # free text
    duration: 40.0           # s
    side: left               # left | right
    person:
      model: figure8         # straight | figure8 | track | script
      steps: [[walk, 6.0, 1.0], [stand, 20.0], [turn, 3.14], [back, 1.0, 0.5]]  # script
      speed: 1.0             # m/s (straight, figure8)
      start: [1.0, 0.0, 0.0] # x, y, heading (straight)
      laps: 1                # figure8
      file: ../shared/data/pedestrians/crowds_zara01.txt   # track: 'frame id x y' file,
      track_id: 5            #   relative paths are taken from the scenario file's folder
    robot:
      start: [0.0, 2.0, 0.0]           # absolute x, y, heading, or
      start_relative: [0.0, 2.0, 0.0]  # in the person's frame at t = 0
    obstacles: [[4.0, -1.0, 0.3]]      # x, y, radius (m)
    seed: 0

"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from accompany_ros.core.accompany import PersonState, Pose
from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.geometry import to_world, wrap
from accompany_ros.core.params import config_dir
from accompany_ros.sim.person import PathWalk, PersonModel, ScriptedWalk, StraightWalk, TrackWalk, figure8_points


class ScenarioError(AccompanyError):
    """A scenario file is missing, malformed or inconsistent."""


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    duration: float
    side: str
    person: dict[str, Any]
    robot_start: tuple[float, float, float] | None
    robot_start_relative: tuple[float, float, float] | None
    obstacles: NDArray[np.float64]
    seed: int = 0
    folder: Path = Path(".")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], folder: Path = Path(".")) -> Scenario:
        try:
            robot = d.get("robot", {}) or {}
            obs = np.asarray(d.get("obstacles", []) or [], dtype=float).reshape(-1, 3)
            side = str(d.get("side", "left"))
            if side not in ("left", "right"):
                raise ScenarioError(f"side must be left or right, got {side!r}")
            sc = cls(
                name=str(d.get("name", "scenario")),
                duration=float(d["duration"]),
                side=side,
                person=dict(d["person"]),
                robot_start=_triple(robot.get("start")),
                robot_start_relative=_triple(robot.get("start_relative")),
                obstacles=obs,
                seed=int(d.get("seed", 0)),
                folder=folder,
            )
        except KeyError as err:
            raise ScenarioError(f"scenario is missing {err.args[0]!r}") from err
        except (TypeError, ValueError) as err:
            if isinstance(err, ScenarioError):
                raise
            raise ScenarioError(f"malformed scenario: {err}") from err
        if sc.duration <= 0:
            raise ScenarioError("duration must be positive")
        if (sc.robot_start is None) == (sc.robot_start_relative is None):
            raise ScenarioError("give exactly one of robot.start and robot.start_relative")
        sc.person_model()  # validate now, not mid-run
        return sc

    @classmethod
    def load(cls, path: Path) -> Scenario:
        try:
            d = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as err:
            raise ScenarioError(f"cannot read scenario {path}: {err}") from err
        if not isinstance(d, Mapping):
            raise ScenarioError(f"{path}: not a scenario mapping")
        return cls.from_dict(d, Path(path).parent)

    @classmethod
    def load_named(cls, name: str) -> Scenario:
        """A scenario file, or the name of a shipped one (``figure8`` -> config/scenarios/figure8.yaml)."""
        return cls.load(resolve(name))

    def person_model(self) -> PersonModel:
        p = self.person
        model = p.get("model")
        speed = float(p.get("speed", 1.0))
        if model == "straight":
            start = _triple(p.get("start", [0.0, 0.0, 0.0]))
            assert start is not None
            return StraightWalk(start, speed, self.duration)
        if model == "figure8":
            return PathWalk(figure8_points(laps=int(p.get("laps", 1))), speed)
        if model == "track":
            path = Path(str(p["file"]))
            if not path.is_absolute():
                path = self.folder / path
            origin = p.get("origin")
            return TrackWalk.from_file(path, int(p["track_id"]), None if origin is None else (float(origin[0]), float(origin[1])))
        if model == "script":
            start = _triple(p.get("start", [0.0, 0.0, 0.0]))
            assert start is not None
            return ScriptedWalk(start, [tuple(step) for step in p["steps"]])
        raise ScenarioError(f"unknown person model {model!r} (straight, figure8, track, script)")

    def robot_pose(self, person: PersonState) -> Pose:
        if self.robot_start is not None:
            x, y, th = self.robot_start
            return Pose(x, y, wrap(th))
        assert self.robot_start_relative is not None
        bx, by, bth = self.robot_start_relative
        dx, dy = to_world(bx, by, person.th)
        return Pose(person.x + dx, person.y + dy, wrap(person.th + bth))

    def with_obstacles(self, obstacles: NDArray[np.float64]) -> Scenario:
        return dataclasses.replace(self, obstacles=np.asarray(obstacles, dtype=float).reshape(-1, 3))


def resolve(name: str) -> Path:
    """A scenario path, or the path of the shipped scenario of that name."""
    p = Path(name)
    if p.suffix in (".yaml", ".yml") or p.is_file():
        return p
    return config_dir() / "scenarios" / f"{name}.yaml"


def _triple(v: Any) -> tuple[float, float, float] | None:
    if v is None:
        return None
    if len(v) != 3:
        raise ScenarioError(f"expected [x, y, heading], got {v!r}")
    return float(v[0]), float(v[1]), float(v[2])
