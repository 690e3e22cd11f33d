"""Scenarios as data (``config/scenarios/*.yaml``): the schema and its loading.

A scenario gives a duration, a side, the person's walk (``straight``, ``figure8``,
``track`` from an ETH/UCY file, ``path`` through waypoints, or a ``script`` of steps),
the robot's start (absolute or relative to the person) and optionally posts, walls,
bystanders (replayed ETH/UCY neighbours or a social-force crowd) and how the controller
senses obstacles (the perfect detector's ``centres`` or a ray-cast ``scan``).
docs/modules.md (scenario files) has the full schema; an unknown key anywhere is an error.

Every value is checked finite and within its range before anything is built (the ranges
are the constants below and are named in each error): files a peer or a careless user
hands over must end in one line, not in a hang, a MemoryError or NaN metrics. The file
itself is read by :func:`accompany_ros.core.files.load_yaml` (size cap, no aliases).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.files import InputFileError, coords, integer, key_name, load_yaml, number, rows, shown
from accompany_ros.core.geometry import to_world, wrap
from accompany_ros.core.params import config_dir
from accompany_ros.core.types import PersonState, Pose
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
from accompany_ros.sim.waypoints import PausedWalk, waypoint_path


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

# The ranges every value is checked against (an hour's walk on a 20 km square is far
# beyond any scenario here, and bounds the memory and time a run may take).
MAX_DURATION = 3600.0  # s, a scenario's duration, a stop's hold, a script's total time
MAX_SPEED = 3.0  # m/s, a person's walking speed (a run is 2.5 m/s)
MIN_SPEED = 0.05  # m/s (slower is standing: give a stop, or a script's stand)
MAX_COORD = 1.0e4  # m, any position (the controller refuses poses beyond it too)
MAX_HEADING = 2.0 * math.pi  # rad
MAX_TURN = 100.0  # rad, one script turn
MAX_RADIUS = 10.0  # m, a post
MAX_OBSTACLES = 1000  # posts; and as many wall segments
MAX_POINTS = 10_000  # path waypoints, script steps, replayed ids
MAX_LAPS = 20
MAX_SEED = 2**32 - 1
MAX_WALKERS = 200  # social-force bystanders in all groups (pairwise forces: n^2 per step)
MAX_GROUPS = 16
#: control steps one run may take (duration x rate_hz): an hour at 100 Hz
MAX_STEPS = 360_001


def check_steps(n: int, duration: float, rate_hz: float) -> int:
    """``n``, the control steps of a run of ``duration`` s at ``rate_hz``, refused beyond
    MAX_STEPS (before anything of that size is allocated)."""
    if n > MAX_STEPS:
        raise ScenarioError(f"duration x rate: {duration:g} s at {rate_hz:g} Hz is more than the "
                            f"{MAX_STEPS} steps allowed")
    return n


def _keys(d: Any, allowed: tuple[str, ...], where: str) -> Mapping[str, Any]:
    """``d`` as a mapping with only ``allowed`` keys, else one clear error."""
    if d is None:
        return {}
    if not isinstance(d, Mapping):
        raise ScenarioError(f"{where}: expected a mapping, got {shown(d)}")
    for k in d:
        if k not in allowed:
            raise ScenarioError(f"{where}: unknown key {key_name(k)} (known: {', '.join(allowed)})")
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
        """A scenario from its parsed file; every value checked (see the module docstring)."""
        try:
            d = _keys(d, TOP_KEYS, "scenario")
            for k in ("duration", "person"):
                if k not in d:
                    raise ScenarioError(f"scenario is missing {k!r}")
            duration = number(d["duration"], "duration", 0.0, MAX_DURATION, "s", lo_open=True, error=ScenarioError)
            robot = _keys(d.get("robot"), ROBOT_KEYS, "robot")
            person = _person(d["person"], duration)
            obs = np.array(rows(d.get("obstacles"), "obstacles", 3, MAX_OBSTACLES, MAX_COORD, ScenarioError,
                                ("x", "y", "radius")), dtype=float).reshape(-1, 3)
            for i, r in enumerate(obs[:, 2]):
                number(float(r), f"obstacles[{i}][2] (radius)", 0.0, MAX_RADIUS, "m", lo_open=True, error=ScenarioError)
            walls = np.array(rows(d.get("walls"), "walls", 4, MAX_OBSTACLES, MAX_COORD, ScenarioError,
                                  ("x1", "y1", "x2", "y2")), dtype=float).reshape(-1, 4)
            side = d.get("side", "left")
            if side not in ("left", "right"):
                raise ScenarioError(f"side: expected left or right, got {shown(side, choice=True)}")
            name = d.get("name", "scenario")
            if isinstance(name, bool) or not isinstance(name, (str, int, float)) or len(str(name)) > 200:
                raise ScenarioError("name: expected a text of at most 200 characters")
            seed = integer(d.get("seed", 0), "seed", 0, MAX_SEED, ScenarioError)
            sc = cls(
                name=str(name),
                duration=duration,
                side=side,
                person=person,
                robot_start=_pose(robot.get("start"), "robot.start"),
                robot_start_relative=_pose(robot.get("start_relative"), "robot.start_relative"),
                obstacles=obs,
                seed=seed,
                folder=folder,
                walls=walls,
                pedestrians=_pedestrian_groups(d.get("pedestrians"), seed),
                sensing=_sensing(d.get("sensing")),
            )
        except (TypeError, ValueError, AttributeError, KeyError) as err:  # a shape no check above foresaw
            raise ScenarioError(f"malformed scenario ({type(err).__name__})") from None
        if (sc.robot_start is None) == (sc.robot_start_relative is None):
            raise ScenarioError("give exactly one of robot.start and robot.start_relative")
        sc.person_model()  # validate now, not mid-run
        sc.crowds()
        return sc

    @classmethod
    def load(cls, path: Path) -> Scenario:
        try:
            d = load_yaml(path, "scenario")
        except InputFileError as err:
            raise ScenarioError(str(err)) from None
        if not isinstance(d, Mapping):
            raise ScenarioError(f"scenario {path}: not a scenario mapping (got {shown(d)})")
        try:
            return cls.from_dict(d, Path(path).parent)
        except AccompanyError as err:  # the person model's and the crowd's errors too
            raise ScenarioError(f"scenario {path}: {err}") from None

    @classmethod
    def load_named(cls, name: str) -> Scenario:
        """A scenario file, or the name of a shipped one (``figure8`` -> config/scenarios/figure8.yaml)."""
        return cls.load(resolve(name))

    def _path(self, name: Any) -> Path:
        path = Path(str(name))
        return path if path.is_absolute() else self.folder / path

    def person_model(self) -> PersonModel:
        """The person's walk (the values were checked by :func:`_person`)."""
        p = self.person
        model = p["model"]
        speed = float(p.get("speed", 1.0))
        walk: PersonModel
        if model == "straight":
            walk = StraightWalk(p.get("start", (0.0, 0.0, 0.0)), speed, self.duration)
        elif model == "figure8":
            walk = PathWalk(figure8_points(laps=int(p.get("laps", 1))), speed)
        elif model == "path":
            walk = PathWalk(waypoint_path(np.asarray(p["points"], dtype=float)), speed)
        elif model == "track":
            return TrackWalk.from_file(self._path(p["file"]), int(p["track_id"]), p.get("origin"))
        else:  # script
            walk = ScriptedWalk(p.get("start", (0.0, 0.0, 0.0)), list(p["steps"]))
        stop = p.get("stop")
        if stop:
            walk = PausedWalk(walk, float(stop["at"]), float(stop["hold"]))
        return walk

    def crowds(self) -> list[Crowd]:
        """Fresh bystander groups (each run steps its own; the values were checked by
        :func:`_pedestrian_groups`)."""
        out: list[Crowd] = []
        for g in self.pedestrians:
            if g.get("model") == "social_force":
                out.append(SocialForceCrowd(int(g["n"]), int(g["seed"]), g["region"]))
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


def _pose(v: Any, key: str) -> tuple[float, float, float] | None:
    """x, y, heading, or None when not given."""
    if v is None:
        return None
    if not isinstance(v, list) or len(v) != 3:
        raise ScenarioError(f"{key}: expected [x, y, heading], got {shown(v)}")
    x, y = coords(v[:2], key, 2, MAX_COORD, ScenarioError, ("x", "y"))
    return x, y, number(v[2], f"{key}[2] (heading)", -MAX_HEADING, MAX_HEADING, "rad", error=ScenarioError)


def _speed(v: Any, key: str) -> float:
    return number(v, key, MIN_SPEED, MAX_SPEED, "m/s", error=ScenarioError)


def _script(v: Any) -> list[tuple[Any, ...]]:
    """The script's steps, each checked; their total time is at most MAX_DURATION."""
    if not isinstance(v, list) or not v or len(v) > MAX_POINTS:
        raise ScenarioError(f"person.steps: expected a list of 1 to {MAX_POINTS} steps")
    out: list[tuple[Any, ...]] = []
    total = 0.0
    arity = {"walk": 3, "stand": 2, "turn": 2, "back": 3}
    for i, step in enumerate(v):
        key = f"person.steps[{i}]"
        if not isinstance(step, list) or not step or step[0] not in arity or len(step) != arity[step[0]]:
            raise ScenarioError(f"{key}: expected [walk, s, m/s], [stand, s], [turn, rad] or [back, m, m/s]")
        kind = step[0]
        if kind == "walk":
            t, speed = number(step[1], f"{key}[1] (time)", 0.0, MAX_DURATION, "s", error=ScenarioError), \
                _speed(step[2], f"{key}[2] (speed)")
            out.append((kind, t, speed))
            total += t
        elif kind == "stand":
            t = number(step[1], f"{key}[1] (time)", 0.0, MAX_DURATION, "s", error=ScenarioError)
            out.append((kind, t))
            total += t
        elif kind == "turn":
            a = number(step[1], f"{key}[1] (angle)", -MAX_TURN, MAX_TURN, "rad", error=ScenarioError)
            out.append((kind, a))
            total += abs(a) / math.pi + 1.0
        else:
            dist = number(step[1], f"{key}[1] (distance)", 0.0, 100.0, "m", error=ScenarioError)
            speed = _speed(step[2], f"{key}[2] (speed)")
            out.append((kind, dist, speed))
            total += dist / speed + 1.0
        if total > MAX_DURATION:
            raise ScenarioError(f"person.steps: more than {MAX_DURATION:g} s in all")
    return out


def _person(v: Any, duration: float) -> dict[str, Any]:
    """The person's mapping with every value checked and converted."""
    model = v.get("model") if isinstance(v, Mapping) else None
    if model not in PERSON_KEYS:
        raise ScenarioError(f"person.model: expected one of {', '.join(PERSON_KEYS)}, got {shown(model, choice=True)}")
    p = _keys(v, PERSON_KEYS[model], f"person ({model})")
    out: dict[str, Any] = {"model": model}
    if "speed" in p:
        out["speed"] = _speed(p["speed"], "person.speed")
    if "start" in p:
        out["start"] = _pose(p["start"], "person.start")
    if "laps" in p:
        out["laps"] = integer(p["laps"], "person.laps", 1, MAX_LAPS, ScenarioError)
    if model == "path":
        pts = rows(p.get("points"), "person.points", 2, MAX_POINTS, MAX_COORD, ScenarioError, ("x", "y"))
        if len(pts) < 2:
            raise ScenarioError("person.points: expected at least two [x, y] waypoints")
        if any(math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-3 for a, b in zip(pts, pts[1:], strict=False)):
            raise ScenarioError("person.points: two consecutive waypoints are the same point")
        out["points"] = pts
    elif model == "track":
        if not isinstance(p.get("file"), str) or not p["file"]:
            raise ScenarioError("person.file: expected the path of a 'frame id x y' file")
        out["file"] = p["file"]
        out["track_id"] = integer(p.get("track_id"), "person.track_id", 0, 10**9, ScenarioError)
        if p.get("origin") is not None:
            out["origin"] = coords(p["origin"], "person.origin", 2, MAX_COORD, ScenarioError, ("x", "y"))
    elif model == "script":
        out["steps"] = _script(p.get("steps"))
    stop = _keys(p.get("stop"), STOP_KEYS, "person.stop")
    if stop:
        if "at" not in stop or "hold" not in stop:
            raise ScenarioError("person.stop: give at and hold")
        out["stop"] = {"at": number(stop["at"], "person.stop.at", 0.0, MAX_DURATION, "s", error=ScenarioError),
                       "hold": number(stop["hold"], "person.stop.hold", 0.0, MAX_DURATION, "s", lo_open=True,
                                      error=ScenarioError)}
    return out


def _pedestrian_groups(v: Any, seed: int) -> tuple[dict[str, Any], ...]:
    """The bystander groups with every value checked; a social-force group without a seed
    takes the scenario's."""
    if v is None:
        return ()
    groups = [v] if isinstance(v, Mapping) else v
    if not isinstance(groups, list) or len(groups) > MAX_GROUPS:
        raise ScenarioError(f"pedestrians: expected a mapping or a list of at most {MAX_GROUPS}")
    out = []
    walkers = 0
    for i, g in enumerate(groups):
        where = f"pedestrians[{i}]"
        if not isinstance(g, Mapping):
            raise ScenarioError(f"{where}: expected a mapping, got {shown(g)}")
        if "model" in g:
            if g["model"] != "social_force":
                raise ScenarioError(f"{where}.model: expected social_force, got {shown(g['model'], choice=True)}")
            _keys(g, SOCIAL_KEYS, where)
            for k in ("n", "region"):
                if k not in g:
                    raise ScenarioError(f"{where}: social_force needs {k!r}")
            n = integer(g["n"], f"{where}.n", 1, MAX_WALKERS, ScenarioError)
            walkers += n
            if walkers > MAX_WALKERS:
                raise ScenarioError(f"pedestrians: more than {MAX_WALKERS} social-force walkers in all")
            region = coords(g["region"], f"{where}.region", 4, MAX_COORD, ScenarioError,
                            ("xmin", "ymin", "xmax", "ymax"))
            if not (region[0] < region[2] and region[1] < region[3]):
                raise ScenarioError(f"{where}.region: expected xmin < xmax and ymin < ymax")
            out.append({"model": "social_force", "n": n, "region": region,
                        "seed": integer(g.get("seed", seed), f"{where}.seed", 0, MAX_SEED, ScenarioError)})
        else:
            _keys(g, REPLAY_KEYS, where)
            if not isinstance(g.get("file"), str) or not g["file"]:
                raise ScenarioError(f"{where}: give a file (replay) or model: social_force")
            ids = g.get("ids", "all")
            if ids != "all":
                if not isinstance(ids, list) or len(ids) > MAX_POINTS:
                    raise ScenarioError(f"{where}.ids: expected 'all' or a list of at most {MAX_POINTS} ids")
                ids = [integer(x, f"{where}.ids[{j}]", 0, 10**9, ScenarioError) for j, x in enumerate(ids)]
            origin = coords(g.get("origin", [0.0, 0.0]), f"{where}.origin", 2, MAX_COORD, ScenarioError, ("x", "y"))
            out.append({"file": g["file"], "ids": ids, "origin": origin})
    return tuple(out)


def _sensing(v: Any) -> Sensing:
    d = _keys(v, SENSING_KEYS, "sensing")
    kind = d.get("obstacles", "centres")
    if kind not in OBSTACLE_SENSING:
        raise ScenarioError(f"sensing.obstacles: expected one of {', '.join(OBSTACLE_SENSING)}, got {shown(kind, choice=True)}")
    sd = _keys(d.get("scan"), SCAN_KEYS, "sensing.scan")
    ranges = {"range_max": (0.0, 100.0, "m", True), "angle_increment": (1e-3, math.pi / 4, "rad", False),
              "noise": (0.0, 1.0, "m", False), "rate": (0.0, 1000.0, "Hz", True)}
    scan = ScanSpec(**{k: number(x, f"sensing.scan.{k}", ranges[k][0], ranges[k][1], ranges[k][2],
                                 lo_open=ranges[k][3], error=ScenarioError) for k, x in sd.items()})
    return Sensing(kind, scan)


def resolve(name: str) -> Path:
    """A scenario path (a .yaml name, an absolute path, anything that exists: /dev/zero is
    a path, refused by the loader, not the name of a shipped scenario), or the path of the
    shipped scenario of that name (``figure8``, ``suite/doorway_0_9``)."""
    p = Path(name)
    if p.suffix in (".yaml", ".yml") or p.is_absolute() or p.exists():
        return p
    return config_dir() / "scenarios" / f"{name}.yaml"
