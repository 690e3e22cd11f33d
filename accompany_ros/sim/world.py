"""The simulated world behind the ``sim`` node, without ROS: base, person, pose sensor.

One :meth:`SimWorld.step` advances the base with the current command by ``dt`` and the
person by their scenario model. :meth:`SimWorld.sense` returns the person-pose messages
due at the current time, as the chosen source would produce them:

* ``amfitrack``: electromagnetic tracker, source on the robot, beacon on the person; the
  pose is in the robot's base frame, at ~60 Hz, with noise that grows with range.
* ``vicon``: motion capture, pose in the odom/world frame, sub-centimetre noise, ~100 Hz.

Faults: random dropouts, bursts of dropouts, a scheduled blackout, latency and
jitter, extra noise, a range limit, a one-sample glitch, wheel slip and bias, a delayed
base (commands reach the wheels late) and odometry that dies.
The beacon's yaw is deliberately NOT the walking direction (it sits in a pocket).

The scenario's posts, walls and bystanders live in :attr:`SimWorld.places`
(:class:`~accompany_ros.sim.places.Places`), stepped with the person and the base;
:meth:`SimWorld.scan` gives the LaserScan ranges due now (at the scenario's scan rate)
and :meth:`SimWorld.obstacle_centres` what a perfect detector would publish.
"""

from __future__ import annotations

import collections
import dataclasses
import heapq
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.frames import FrameParams, Frames
from accompany_ros.core.geometry import to_body, wrap
from accompany_ros.core.params import BaseParams, param
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.sim.base import DiffDriveBase
from accompany_ros.sim.places import Places
from accompany_ros.sim.scenario import Scenario

SOURCES = ("amfitrack", "vicon")
#: yaw of the beacon in the pocket relative to the walking direction (rad)
BEACON_YAW_OFFSET = 1.2


@dataclasses.dataclass(frozen=True)
class SensorParams:
    """Person pose source and its faults."""

    source: str = param("amfitrack", "person pose source", choices=SOURCES)
    amfitrack_rate: float = param(60.0, "AmfiTrack update rate", "Hz", 1.0, 1000.0)
    amfitrack_noise: float = param(0.005, "AmfiTrack position noise at 0 m", "m", 0.0, 1.0)
    amfitrack_noise_per_m: float = param(0.01, "AmfiTrack noise growth with range", "m/m", 0.0, 1.0)
    vicon_rate: float = param(100.0, "VICON update rate", "Hz", 1.0, 1000.0)
    vicon_noise: float = param(0.002, "VICON position noise", "m", 0.0, 1.0)
    noise: float = param(0.0, "extra Gaussian position noise", "m", 0.0, 5.0)
    dropout: float = param(0.0, "probability that a pose sample is lost", "", 0.0, 1.0)
    burst_rate: float = param(0.0, "dropout bursts per second", "1/s", 0.0, 10.0)
    burst_duration: float = param(3.0, "length of a dropout burst", "s", 0.0, 60.0)
    blackout_start: float = param(-1.0, "start of a scheduled blackout (negative = none)", "s", -1.0, 1e6)
    blackout_duration: float = param(0.0, "length of the scheduled blackout", "s", 0.0, 1e6)
    latency: float = param(0.0, "delay between measurement and publication", "s", 0.0, 5.0)
    jitter: float = param(0.0, "standard deviation of the delay", "s", 0.0, 5.0)
    range_limit: float = param(0.0, "beacon range (0 = unlimited)", "m", 0.0, 100.0)
    glitch_at: float = param(-1.0, "time of a one-sample pose glitch (negative = none)", "s", -1.0, 1e6)
    glitch_size: float = param(2.0, "size of the glitch", "m", 0.0, 100.0)
    receiver_x: float = param(0.0, "AmfiTrack receiver mounting on the base, forward", "m", -5.0, 5.0)
    receiver_y: float = param(0.0, "AmfiTrack receiver mounting on the base, left", "m", -5.0, 5.0)
    receiver_yaw: float = param(0.0, "AmfiTrack receiver mounting yaw on the base", "rad", -math.pi, math.pi)


@dataclasses.dataclass(frozen=True)
class WorldParams:
    """Base faults and the simulation step."""

    step_hz: float = param(100.0, "simulation step rate (the control rate in lockstep)", "Hz", 1.0, 1000.0)
    slip: float = param(0.0, "fraction of wheel speed lost to slip", "", 0.0, 0.9)
    wheel_bias_right: float = param(0.0, "relative speed error of the right wheel", "", -0.5, 0.5)
    wheel_bias_left: float = param(0.0, "relative speed error of the left wheel", "", -0.5, 0.5)
    odom_dead_after: float = param(-1.0, "odometry stops at this time (negative = never)", "s", -1.0, 1e6)
    base_delay: float = param(0.0, "commands reach the wheels this late (a delayed base)", "s", 0.0, 5.0)
    seed: int = param(0, "random seed of noise and faults")
    loop: bool = param(False, "restart the person's walk at its end (else they stand still there)")


@dataclasses.dataclass(frozen=True, order=True)
class PoseSample:
    """A person pose as published: ``publish_at`` >= ``stamp`` when latency is on."""

    publish_at: float
    stamp: float
    in_robot_frame: bool
    x: float
    y: float
    yaw: float


class SimWorld:
    """Base and person stepped together; call :meth:`sense` after each :meth:`step`."""

    def __init__(self, scenario: Scenario, sensor: SensorParams, world: WorldParams,
                 base: BaseParams | None = None) -> None:
        self.scenario = scenario
        self.sensor = sensor
        self.world = world
        self.dt = 1.0 / world.step_hz
        self.person_model = scenario.person_model()
        self.duration = min(scenario.duration, self.person_model.duration + 5.0)
        self.k = 0
        self.rng = np.random.default_rng(int(world.seed))  # params.check_value returns ints as float
        self.base = DiffDriveBase(base or BaseParams(), scenario.robot_pose(self.person_model.state(0.0)),
                                  world.slip, (world.wheel_bias_right, world.wheel_bias_left))
        self.person: PersonState = self.person_model.state(0.0)
        self.person_k = 0  # steps of the walk's own clock: it stands still while ``hold_person``
        self.hold_person = False
        self.receiver = Frames(FrameParams(sensor.receiver_x, sensor.receiver_y, sensor.receiver_yaw))
        self.places = Places(scenario)
        self.places.step(0.0, 0.0, self.person, self.base.pose)
        self._next_scan = 0.0
        self._scan_rng = np.random.default_rng([int(world.seed), 1])  # the pose noise keeps its own stream
        self._next_sample = 0.0
        self._burst_until = -1.0
        self._queue: list[PoseSample] = []
        # a delayed base: commands wait here for base_delay (whole steps), the base starts still
        self._cmds: collections.deque[tuple[float, float]] = collections.deque(
            [(0.0, 0.0)] * int(round(world.base_delay * world.step_hz)))

    @property
    def t(self) -> float:
        return self.k * self.dt

    @property
    def person_t(self) -> float:
        return self.person_k * self.dt

    @property
    def robot(self) -> Pose:
        return self.base.pose

    @property
    def finished(self) -> bool:
        return self.t >= self.duration - 1e-9

    def odom_alive(self) -> bool:
        dead = self.world.odom_dead_after
        return dead < 0.0 or self.t < dead

    def step(self, v: float, w: float) -> None:
        if self._cmds:
            self._cmds.append((v, w))
            v, w = self._cmds.popleft()
        self.base.step(v, w, self.dt)
        self.k += 1
        if not self.hold_person:
            self.person_k += 1
            if self.world.loop and self.person_t > self.person_model.duration:
                self.person_k = 0  # a figure-8 ends where it starts; a straight walk jumps back
        self.person = self.person_model.state(self.person_t)
        self.places.step(self.t, self.dt, self.person, self.base.pose)

    def obstacle_centres(self) -> NDArray[np.float64]:
        """Obstacle discs (x, y, r) in odom as a detector in range would report them now."""
        return self.places.centres(self.robot)

    def scan(self) -> NDArray[np.float64] | None:
        """The ranges of a scan due now (robot frame, from -pi, the scenario's increment), or None."""
        t = self.t
        spec = self.scenario.sensing.scan
        if t + 1e-9 < self._next_scan:
            return None
        self._next_scan += 1.0 / spec.rate
        return self.places.scan(self.robot, self.person, spec, self._scan_rng)

    def _period(self) -> float:
        s = self.sensor
        return 1.0 / (s.amfitrack_rate if s.source == "amfitrack" else s.vicon_rate)

    def _lost(self, t: float, rng_range: float) -> bool:
        s = self.sensor
        if s.blackout_start >= 0.0 and s.blackout_start <= t < s.blackout_start + s.blackout_duration:
            return True
        if s.burst_rate > 0.0 and t >= self._burst_until and self.rng.random() < s.burst_rate * self._period():
            self._burst_until = t + s.burst_duration
        if t < self._burst_until:
            return True
        if s.range_limit > 0.0 and rng_range > s.range_limit:
            return True
        return s.dropout > 0.0 and self.rng.random() < s.dropout

    def sense(self) -> list[PoseSample]:
        """Person pose samples due for publication at the current time, oldest first."""
        t = self.t
        if t + 1e-9 >= self._next_sample:
            self._next_sample += self._period()
            self._measure(t)
        due: list[PoseSample] = []
        while self._queue and self._queue[0].publish_at <= t + 1e-9:
            due.append(heapq.heappop(self._queue))
        return due

    def _measure(self, t: float) -> None:
        s = self.sensor
        p, r = self.person, self.robot
        dx, dy = p.x - r.x, p.y - r.y
        rng_range = math.hypot(dx, dy)
        if self._lost(t, rng_range):
            return
        amfi = s.source == "amfitrack"
        sigma = (s.amfitrack_noise + s.amfitrack_noise_per_m * rng_range) if amfi else s.vicon_noise
        sigma = math.hypot(sigma, s.noise)
        ex, ey = self.rng.normal(0.0, sigma, 2) if sigma > 0.0 else (0.0, 0.0)
        x, y = p.x + ex, p.y + ey
        if s.glitch_at >= 0.0 and s.glitch_at <= t < s.glitch_at + self._period():
            y += s.glitch_size
        yaw = wrap(p.th + BEACON_YAW_OFFSET)
        if amfi:  # in the receiver's frame, wherever it is mounted on the base
            x, y = self.receiver.base_to_receiver(*to_body(x - r.x, y - r.y, r.th))
            yaw = wrap(yaw - r.th - self.receiver.p.receiver_yaw)
        delay = s.latency + (abs(float(self.rng.normal(0.0, s.jitter))) if s.jitter > 0.0 else 0.0)
        heapq.heappush(self._queue, PoseSample(t + delay, t, amfi, x, y, yaw))
