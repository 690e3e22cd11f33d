"""Scenarios as data (``config/scenarios/*.yaml``): the schema and its loading.

A scenario file (every key but ``duration``, ``person`` and one robot start is optional;
an unknown key anywhere is an error)::

    name: figure8            # free text
    duration: 40.0           # s
    side: left               # left | right
    seed: 0
    person:
      model: figure8         # straight | figure8 | track | path | script
      steps: [[walk, 6.0, 1.0], [stand, 20.0], [turn, 3.14], [back, 1.0, 0.5]]  # script
      speed: 1.0             # m/s (straight, figure8, path)
      start: [1.0, 0.0, 0.0] # x, y, heading (straight)
      laps: 1                # figure8
      points: [[0, 0], [8, 0], [8, 6]]   # path: waypoints (m), corners rounded
      file: ../shared/data/pedestrians/crowds_zara01.txt   # track: 'frame id x y' file,
      track_id: 5            #   relative paths are taken from the scenario file's folder
      origin: [0.0, 0.0]     # track: where its first sample is placed (none = unshifted)
      stop: {at: 12.0, hold: 4.0}   # optional: stand still from t = at for hold seconds
    robot:
      start: [0.0, 2.0, 0.0]           # absolute x, y, heading, or
      start_relative: [0.0, 2.0, 0.0]  # in the person's frame at t = 0
    obstacles: [[4.0, -1.0, 0.3]]      # posts: x, y, radius (m)
    walls: [[0.0, 1.2, 20.0, 1.2]]     # line segments x1, y1, x2, y2 (m)
    pedestrians:                       # bystanders, a list of groups:
      - {file: F, ids: [3, 7] | all, origin: [x, y]}   # ETH/UCY neighbours replayed; with a
        #   track person from the same file they keep their place and time relative to the
        #   person (origin ignored, the person's own id left out); otherwise time 0 is the
        #   first frame of the chosen ids and origin is added to the file's coordinates
      - {model: social_force, n: 6, seed: 3, region: [xmin, ymin, xmax, ymax]}
    sensing:
      obstacles: centres               # centres: the controller gets posts, wall points and
        #   bystanders as discs (what a perfect detector would publish); scan: only a
        #   LaserScan ray-cast against posts, walls, bystanders and the person
      scan: {range_max: 8.0, angle_increment: 0.0087, noise: 0.01, rate: 10.0}
        #     m,              rad,                      m (1 sigma), Hz

"""

from __future__ import annotations

import dataclasses
import math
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
from accompany_ros.sim.pedestrians import Crowd, ReplayCrowd, SocialForceCrowd
from accompany_ros.sim.person import (
    PathWalk,
    PersonModel,
    ScriptedWalk,
    StraightWalk,
    TrackWalk,
    figure8_points,
    read_tracks,
)
from accompany_ros.sim.walks import PausedWalk, waypoint_path


class ScenarioError(AccompanyError):
    """A scenario file is missing, malformed or inconsistent."""


TOP_KEYS = ("name", "duration", "side", "seed", "person", "robot", "obstacles", "walls", "pedestrians", "sensing")
PERSON_KEYS = {
    "straight": ("model", "speed", "start", "stop"),
    "figure8": ("model", "speed", "laps", "stop"),
    "path": ("model", "speed", "points", "stop"),
    "track": ("model", "file", "track_id", "origin"),
    "script": ("model", "start", "steps", "stop"),
}
ROBOT_KEYS = ("start", "start_relative")
STOP_KEYS = ("at", "hold")
REPLAY_KEYS = ("file", "ids", "origin")
SOCIAL_KEYS = ("model", "n", "seed", "region")
SENSING_KEYS = ("obstacles", "scan")
SCAN_KEYS = ("range_max", "angle_increment", "noise", "rate")
OBSTACLE_SENSING = ("centres", "scan")


def _keys(d: Any, allowed: tuple[str, ...], where: str) -> Mapping[str, Any]:
    """``d`` as a mapping with only ``allowed`` keys, else one clear error."""
    if d is None:
        return {}
    if not isinstance(d, Mapping):
        raise ScenarioError(f"{where}: expected a mapping, got {d!r}")
    for k in d:
        if k not in allowed:
            raise ScenarioError(f"{where}: unknown key {k!r} (known: {', '.join(allowed)})")
    return d


@dataclasses.dataclass(frozen=True)
class ScanSpec:
    """The simulated laser: a full turn from -pi, ``angle_increment`` apart."""

    range_max: float = 8.0  # m
    angle_increment: float = math.radians(0.5)  # rad
    noise: float = 0.01  # m, 1 sigma on each range
    rate: float = 10.0  # Hz

    @property
    def beams(self) -> int:
        return int(round(2.0 * math.pi / self.angle_increment))


@dataclasses.dataclass(frozen=True)
class Sensing:
    obstacles: str = "centres"  # centres | scan
    scan: ScanSpec = dataclasses.field(default_factory=ScanSpec)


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
    walls: NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.zeros((0, 4)))
    pedestrians: tuple[dict[str, Any], ...] = ()
    sensing: Sensing = dataclasses.field(default_factory=Sensing)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], folder: Path = Path(".")) -> Scenario:
        try:
            d = _keys(d, TOP_KEYS, "scenario")
            robot = _keys(d.get("robot"), ROBOT_KEYS, "robot")
            person = d["person"]
            model = person.get("model") if isinstance(person, Mapping) else None
            if model not in PERSON_KEYS:
                raise ScenarioError(f"unknown person model {model!r} ({', '.join(PERSON_KEYS)})")
            _keys(person, PERSON_KEYS[model], f"person ({model})")
            _keys(person.get("stop"), STOP_KEYS, "person.stop")
            obs = np.asarray(d.get("obstacles", []) or [], dtype=float).reshape(-1, 3)
            walls = np.asarray(d.get("walls", []) or [], dtype=float)
            if walls.size and (walls.ndim != 2 or walls.shape[1] != 4):
                raise ScenarioError("walls: expected a list of [x1, y1, x2, y2]")
            walls = walls.reshape(-1, 4)
            if not (np.isfinite(obs).all() and np.isfinite(walls).all()):
                raise ScenarioError("obstacles and walls must be finite numbers")
            side = str(d.get("side", "left"))
            if side not in ("left", "right"):
                raise ScenarioError(f"side must be left or right, got {side!r}")
            sc = cls(
                name=str(d.get("name", "scenario")),
                duration=float(d["duration"]),
                side=side,
                person=dict(person),
                robot_start=_triple(robot.get("start")),
                robot_start_relative=_triple(robot.get("start_relative")),
                obstacles=obs,
                seed=int(d.get("seed", 0)),
                folder=folder,
                walls=walls,
                pedestrians=_pedestrian_groups(d.get("pedestrians")),
                sensing=_sensing(d.get("sensing")),
            )
        except KeyError as err:
            raise ScenarioError(f"scenario is missing {err.args[0]!r}") from err
        except (TypeError, ValueError, AttributeError) as err:
            raise ScenarioError(f"malformed scenario: {err}") from err
        if sc.duration <= 0:
            raise ScenarioError("duration must be positive")
        if (sc.robot_start is None) == (sc.robot_start_relative is None):
            raise ScenarioError("give exactly one of robot.start and robot.start_relative")
        sc.person_model()  # validate now, not mid-run
        sc.crowds()
        return sc

    @classmethod
    def load(cls, path: Path) -> Scenario:
        try:
            d = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as err:
            raise ScenarioError(f"cannot read scenario {path}: {err}") from err
        if not isinstance(d, Mapping):
            raise ScenarioError(f"{path}: not a scenario mapping")
        try:
            return cls.from_dict(d, Path(path).parent)
        except ScenarioError as err:
            raise ScenarioError(f"{path}: {err}") from err

    @classmethod
    def load_named(cls, name: str) -> Scenario:
        """A scenario file, or the name of a shipped one (``figure8`` -> config/scenarios/figure8.yaml)."""
        return cls.load(resolve(name))

    def _path(self, name: Any) -> Path:
        path = Path(str(name))
        return path if path.is_absolute() else self.folder / path

    def person_model(self) -> PersonModel:
        p = self.person
        model = p.get("model")
        speed = float(p.get("speed", 1.0))
        if speed <= 0.0:
            raise ScenarioError("person.speed must be positive")
        walk: PersonModel
        if model == "straight":
            start = _triple(p.get("start", [0.0, 0.0, 0.0]))
            assert start is not None
            walk = StraightWalk(start, speed, self.duration)
        elif model == "figure8":
            walk = PathWalk(figure8_points(laps=int(p.get("laps", 1))), speed)
        elif model == "path":
            pts = np.asarray(p["points"], dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
                raise ScenarioError("person.points: expected at least two [x, y] waypoints")
            walk = PathWalk(waypoint_path(pts), speed)
        elif model == "track":
            origin = p.get("origin")
            return TrackWalk.from_file(self._path(p["file"]), int(p["track_id"]),
                                       None if origin is None else (float(origin[0]), float(origin[1])))
        elif model == "script":
            start = _triple(p.get("start", [0.0, 0.0, 0.0]))
            assert start is not None
            walk = ScriptedWalk(start, [tuple(step) for step in p["steps"]])
        else:
            raise ScenarioError(f"unknown person model {model!r} ({', '.join(PERSON_KEYS)})")
        stop = p.get("stop")
        if stop:
            at, hold = float(stop["at"]), float(stop["hold"])
            if at < 0.0 or hold <= 0.0:
                raise ScenarioError("person.stop: at must be >= 0 and hold > 0")
            walk = PausedWalk(walk, at, hold)
        return walk

    def crowds(self) -> list[Crowd]:
        """Fresh bystander groups (each run steps its own)."""
        out: list[Crowd] = []
        for g in self.pedestrians:
            if g.get("model") == "social_force":
                region = [float(v) for v in g["region"]]
                if len(region) != 4:
                    raise ScenarioError("pedestrians.region: expected [xmin, ymin, xmax, ymax]")
                out.append(SocialForceCrowd(int(g["n"]), int(g.get("seed", self.seed)), (region[0], region[1], region[2], region[3])))
                continue
            path = self._path(g["file"])
            ids = g.get("ids", "all")
            id_list = None if ids == "all" else [int(i) for i in ids]
            shift, frame0, exclude = self._replay_frame(path, g)
            out.append(ReplayCrowd(path, id_list, shift, frame0, exclude))
        return out

    def _replay_frame(self, path: Path, g: Mapping[str, Any]) -> tuple[tuple[float, float], float | None, int | None]:
        """(shift added to the file's coordinates, file time (s) at t = 0, id to leave out)."""
        p = self.person
        if p.get("model") == "track" and self._path(p["file"]).resolve() == path.resolve():
            tid = int(p["track_id"])
            if (track := read_tracks(path).get(tid)) is None:
                raise ScenarioError(f"{path}: no track with id {tid}")
            ts, xy = track
            origin = p.get("origin")
            shift = (0.0, 0.0) if origin is None else (float(origin[0]) - xy[0, 0], float(origin[1]) - xy[0, 1])
            return shift, float(ts[0]), tid
        origin = g.get("origin", [0.0, 0.0])
        return (float(origin[0]), float(origin[1])), None, None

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


def _pedestrian_groups(v: Any) -> tuple[dict[str, Any], ...]:
    if v is None:
        return ()
    groups = [v] if isinstance(v, Mapping) else list(v)
    out = []
    for i, g in enumerate(groups):
        where = f"pedestrians[{i}]"
        if not isinstance(g, Mapping):
            raise ScenarioError(f"{where}: expected a mapping")
        if "model" in g:
            if g["model"] != "social_force":
                raise ScenarioError(f"{where}: unknown model {g['model']!r} (social_force)")
            _keys(g, SOCIAL_KEYS, where)
            for k in ("n", "region"):
                if k not in g:
                    raise ScenarioError(f"{where}: social_force needs {k!r}")
        else:
            _keys(g, REPLAY_KEYS, where)
            if "file" not in g:
                raise ScenarioError(f"{where}: give a file (replay) or model: social_force")
            ids = g.get("ids", "all")
            if ids != "all" and not isinstance(ids, list):
                raise ScenarioError(f"{where}: ids must be a list or 'all'")
        out.append(dict(g))
    return tuple(out)


def _sensing(v: Any) -> Sensing:
    d = _keys(v, SENSING_KEYS, "sensing")
    kind = str(d.get("obstacles", "centres"))
    if kind not in OBSTACLE_SENSING:
        raise ScenarioError(f"sensing.obstacles must be one of {', '.join(OBSTACLE_SENSING)}, got {kind!r}")
    sd = _keys(d.get("scan"), SCAN_KEYS, "sensing.scan")
    scan = ScanSpec(**{k: float(x) for k, x in sd.items()})
    if not (scan.range_max > 0.0 and 0.0 < scan.angle_increment <= math.pi / 4 and scan.noise >= 0.0 and scan.rate > 0.0):
        raise ScenarioError("sensing.scan: range_max, rate > 0, 0 < angle_increment <= pi/4, noise >= 0")
    return Sensing(kind, scan)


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
