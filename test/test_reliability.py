"""No lock-out, no poisoning, bounded work, braking that cannot be configured away:
the runtime chain driven in-process (the node only converts messages into these calls)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from accompany_ros.core.avoidance.bd import MAX_ACTIVE, BDAvoider
from accompany_ros.core.metrics import COMFORT_BAND
from accompany_ros.core.params import BDParams, ControllerConfig, ParameterError, build
from accompany_ros.core.types import PersonState, Pose
from accompany_ros.nodes.pose_array import CdrError, pose_array_xy
from accompany_ros.runtime.pipeline import Pipeline
from accompany_ros.runtime.safety import SafetyParams
from accompany_ros.runtime.supervisor import RUNNING, ClockWatchdog, StampGate, State, SupervisorParams, yaw_of

CFG = ControllerConfig()
DT = 1.0 / CFG.rate_hz


class Loop:
    """The pipeline closed over an ideal unicycle base; the person walks +x at ``speed``
    along y = 0, the robot starts beside them on the left."""

    def __init__(self, pipe: Pipeline | None = None, speed: float = 1.0) -> None:
        self.pipe = pipe or Pipeline(CFG, safety=SafetyParams())
        self.t = 0.0
        self.speed = speed
        self.robot = Pose(0.0, CFG.rho_d, 0.0)
        self.v = self.w = 0.0
        self.cmds: list[tuple[float, float, float, State]] = []

    def person(self) -> tuple[float, float]:
        return self.speed * self.t, 0.0

    def step(self, odom: bool = True, person: tuple[float, float] | None = None, odom_offset: float = 0.0,
             odom_stamp: float | None = None) -> None:
        t = self.t
        if odom:
            r = self.robot
            self.pipe.on_odom(t if odom_stamp is None else odom_stamp, Pose(r.x + odom_offset, r.y, r.th),
                              self.v, self.w, t)
        px, py = self.person() if person is None else person
        self.pipe.on_person(t, px, py, False, t)
        c = self.pipe.tick(t)
        self.cmds.append((t, c.v, c.w, c.state))
        self.v, self.w = c.v, c.w
        r = self.robot
        self.robot = Pose(r.x + c.v * DT * math.cos(r.th), r.y + c.v * DT * math.sin(r.th), r.th + c.w * DT)
        self.t += DT

    def run(self, seconds: float, **kw: object) -> None:
        for _ in range(int(round(seconds / DT))):
            self.step(**kw)  # type: ignore[arg-type]

    def rho(self) -> float:
        px, py = self.person()
        return math.hypot(self.robot.x - px, self.robot.y - py)

    def time_to_band(self, limit: float) -> float:
        """Seconds until the robot is inside the comfort band and running, stepping on."""
        t0 = self.t
        while self.t - t0 < limit:
            self.step()
            if COMFORT_BAND[0] <= self.rho() <= COMFORT_BAND[1] and self.pipe.sup.state in RUNNING:
                return self.t - t0
        return math.inf


def test_odometry_back_after_a_gap_and_further_is_taken_again() -> None:
    """Odometry silent 1.5 s while the base rolls on, then 1.5 m further: before, the jump
    gate refused every later sample (odom_lost for good)."""
    loop = Loop()
    loop.run(5.0)
    assert loop.pipe.sup.state in RUNNING
    loop.run(1.5, odom=False)
    assert loop.pipe.sup.state is State.ODOM_LOST
    back = loop.t
    loop.run(2.0, odom_offset=1.5)  # odometry now says 1.5 m further than where the robot stopped
    resumed = [t for t, _, _, s in loop.cmds if t >= back and s in RUNNING]
    assert resumed and resumed[0] - back < 2.0, loop.pipe.rejects
    assert loop.pipe.reseeds["odom_gap"] == 1 and loop.pipe.rejects["odom_jump"] == 0


def test_an_odometry_reset_without_a_gap_is_taken_after_a_consistent_stream() -> None:
    loop = Loop()
    loop.run(5.0)
    n = SupervisorParams().reseed_after
    loop.run(1.0, odom_offset=-5.0)  # the base driver restarted its odometry at 5 m behind
    assert loop.pipe.rejects["odom_jump"] == n - 1 and loop.pipe.reseeds["odom_consistent"] == 1
    assert loop.pipe.sup.state in RUNNING


def test_isolated_odometry_jumps_stay_refused() -> None:
    """Jumps that do not agree with each other are glitches, not a new stream."""
    loop = Loop()
    loop.run(3.0)
    for k in range(40):
        loop.step(odom_offset=3.0 if k % 2 else 0.0)
    assert loop.pipe.reseeds["odom_consistent"] == 0 and loop.pipe.rejects["odom_jump"] == 20


def test_a_source_that_restarted_its_clock_is_taken_after_n_samples() -> None:
    g = StampGate(max_future=0.05, reseed_after=5)
    assert g.check(100.0, 100.0) is None
    reasons, seeded = [], []
    for k in range(6):
        reasons.append(g.check(1.0 + 0.01 * k, 100.0))
        seeded.append(g.reseeded)
    assert reasons[:4] == ["out_of_order"] * 4 and reasons[4:] == [None, None]
    assert seeded == [False] * 4 + [True, False] and g.reseeds == 1
    # stamps that go back but not as one stream (a replayed old sample now and then) stay refused
    g2 = StampGate(max_future=0.05, reseed_after=3)
    g2.check(10.0, 10.0)
    assert [g2.check(s, 10.0) for s in (5.0, 4.0, 6.0, 3.0, 2.0)] == ["out_of_order"] * 5


@pytest.mark.parametrize("bad", [1e300, 5000.0])
def test_an_absurd_person_position_does_not_poison_the_chain(bad: float) -> None:
    """x = 1e300 for 0.3 s: before, the track restarted there, the controller integrated
    toward it into NaN and sat at v = 0 reporting "accompanying". 1e300 is refused as
    absurd; 5 km (admissible) restarts the track twice and the controller with it."""
    loop = Loop()
    loop.run(5.0)
    loop.run(0.3, person=(bad, 0.0))
    assert loop.time_to_band(5.0) < 5.0, (loop.rho(), loop.pipe.rejects, loop.pipe.reseeds)
    if bad > SupervisorParams().max_coord:
        assert loop.pipe.rejects["person_absurd"] == 30
    else:
        assert loop.pipe.reseeds["person_track"] >= 1
    loop.run(3.0)
    assert COMFORT_BAND[0] <= loop.rho() <= COMFORT_BAND[1]


def test_absurd_odometry_and_obstacles_are_refused() -> None:
    loop = Loop()
    loop.run(2.0)
    pipe = loop.pipe
    assert pipe.on_odom(loop.t, Pose(1e300, 0.0, 0.0), 0.0, 0.0, loop.t) == "absurd"
    assert pipe.on_odom(loop.t, Pose(0.0, 1.0, 0.0), 1e6, 0.0, loop.t) == "absurd"
    pipe.set_obstacles(np.array([[1e300, 0.0, 0.3], [3.0, 3.0, -1.0], [3.0, 3.0, 0.3], [np.nan, 0.0, 0.3]]))
    assert pipe.obstacles.tolist() == [[3.0, 3.0, 0.3]] and pipe.rejects["obstacles_absurd"] == 3
    loop.run(2.0)
    assert pipe.sup.state in RUNNING


def test_a_non_finite_control_step_is_reported_and_the_controller_restarts(monkeypatch: pytest.MonkeyPatch) -> None:
    """A zero command for lack of a usable one is never reported as "accompanying"."""
    loop = Loop()
    loop.run(3.0)
    out = loop.pipe.ctrl.step(loop.t, loop.robot, (loop.v, loop.w), PersonState(loop.t, 0.0, 0.0, 1.0, 0.0, 0.0))
    real = loop.pipe.ctrl

    class NonFinite:  # the controller with a failing step (a compiled class's method cannot be patched)
        def __getattr__(self, name: str) -> object:
            return getattr(real, name)

        def step(self, *a: object, **k: object) -> object:
            return dataclasses.replace(out, v=math.nan)

    monkeypatch.setattr(loop.pipe, "ctrl", NonFinite())
    changes = []
    for _ in range(5):  # it stays "recovering" (one state change) while the steps fail
        loop.step()
        changes.append(loop.pipe.sup.state)
    t, v, w, state = loop.cmds[-1]
    assert changes == [State.RECOVERING] * 5 and math.isfinite(v) and loop.pipe.rejects["controller_non_finite"] == 5
    monkeypatch.undo()
    loop.step()
    assert loop.cmds[-1][3] in RUNNING and abs(loop.cmds[-1][1] - v) <= CFG.limits.a_max * DT + 1e-9


def test_the_stop_path_brakes_at_the_emergency_deceleration_whatever_a_max() -> None:
    """limits.a_max = 0 let a 1.15 m/s command stand for good after the odometry died;
    a_max must now be > 0, and however small, the stop ramp brakes at emergency_decel."""
    with pytest.raises(ParameterError, match="a_max"):
        build(ControllerConfig, {"limits.a_max": 0.0})
    with pytest.raises(ParameterError, match="dw_max"):
        build(ControllerConfig, {"limits.dw_max": 0.0})
    cfg = build(ControllerConfig, {"limits.a_max": 0.1, "limits.dw_max": 0.1})
    safety = SafetyParams()
    loop = Loop(Pipeline(cfg, safety=safety), speed=1.15)
    loop.pipe.safety.reset(1.15, 0.0)
    loop.pipe.sup.published(1.15, 0.0)
    loop.run(1.0)
    v0 = loop.cmds[-1][1]
    assert v0 > 1.0
    lost = loop.t
    loop.run(0.3 + v0 / safety.emergency_decel + 0.1, odom=False)
    assert loop.cmds[-1][1] == 0.0
    ramp = [v for t, v, _, _ in loop.cmds if t > lost + SupervisorParams().odom_timeout]
    assert max(a - b for a, b in zip(ramp, ramp[1:], strict=False)) <= safety.emergency_decel * DT + 1e-9


def test_rate_hz_has_the_admittance_stability_floor() -> None:
    floor = CFG.min_rate_hz()
    assert 1.0 < floor < 5.0
    with pytest.raises(ParameterError, match="unstable"):
        build(ControllerConfig, {"rate_hz": 1.0})
    build(ControllerConfig, {"rate_hz": math.ceil(floor * 1.01)})
    # the floor follows the gains: a stiffer filter needs a faster loop
    stiff = build(ControllerConfig, {"admittance.k_xy": 100.0})
    assert stiff.min_rate_hz() > 3.0 * floor


def test_many_obstacles_are_capped_nearest_first() -> None:
    pipe = Pipeline(CFG)
    pipe.on_odom(0.0, Pose(0.0, 0.0, 0.0), 0.0, 0.0, 0.0)
    rng = np.random.default_rng(0)
    far = np.column_stack([rng.uniform(5, 50, 100_000), rng.uniform(-50, 50, 100_000), np.full(100_000, 0.3)])
    near = np.array([[1.0 + 0.1 * k, 0.5, 0.3] for k in range(10)])
    pipe.set_obstacles(np.vstack([far[:50_000], near, far[50_000:]]))
    cap = SupervisorParams().max_obstacles
    assert len(pipe.obstacles) == cap
    kept = {tuple(r) for r in pipe.obstacles.tolist()}
    assert {tuple(r) for r in near.tolist()} <= kept
    edge = np.hypot(pipe.obstacles[:, 0], pipe.obstacles[:, 1]) - 0.3
    all_edge = np.sort(np.hypot(far[:, 0], far[:, 1]) - 0.3)
    assert edge.max() <= all_edge[cap - 10] + 1e-9
    assert math.isfinite(pipe.tick(0.0).v)


def test_bd_considers_only_its_nearest_obstacles_and_is_unchanged_for_few() -> None:
    robot = Pose(0.0, 0.0, 0.0)
    few = np.array([[1.5, 0.1, 0.3], [2.0, -0.4, 0.3], [8.0, 0.0, 0.3]])
    a, b = BDAvoider(BDParams()), BDAvoider(BDParams())
    assert a(robot, few, 0.3) == b(robot, few[:2], 0.3)
    # a crowd: 2,000 near centres steer exactly as their MAX_ACTIVE nearest
    rng = np.random.default_rng(1)
    crowd = np.column_stack([rng.uniform(0.8, 2.0, 2000), rng.uniform(-1.0, 1.0, 2000), np.full(2000, 0.1)])
    d = np.hypot(crowd[:, 0], crowd[:, 1]) - 0.1 - 0.3
    nearest = crowd[np.sort(np.argsort(d)[:MAX_ACTIVE])]
    assert BDAvoider(BDParams())(robot, crowd, 0.3) == BDAvoider(BDParams())(robot, nearest, 0.3)


def test_quaternions_are_checked() -> None:
    assert yaw_of(0.0, 0.0, 0.0, 0.0) is None
    assert yaw_of(0.0, 0.0, 0.0, 2.0) is None
    assert yaw_of(math.nan, 0.0, 0.0, 1.0) is None
    s, c = math.sin(0.4), math.cos(0.4)
    assert yaw_of(0.0, 0.0, 0.98 * s, 0.98 * c) == pytest.approx(0.8)
    assert yaw_of(0.0, 0.0, 1.0, 0.0) == pytest.approx(math.pi)


def test_the_clock_watchdog_fires_once_per_stall() -> None:
    wd = ClockWatchdog(0.5)
    assert not wd.check(0.0)  # nothing ran yet: nothing to miss
    wd.tick(0.0)
    assert not wd.check(0.4)
    assert wd.check(0.6) and not wd.check(5.0) and wd.stalled
    assert wd.tick(6.0) and not wd.stalled and wd.stalls == 1
    assert wd.check(6.6) and wd.stalls == 2


def test_pose_array_bytes_decode_and_garbage_is_refused() -> None:
    from geometry_msgs.msg import Pose as PoseMsg
    from geometry_msgs.msg import PoseArray
    from rclpy.serialization import serialize_message

    m = PoseArray()
    m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec = "odom", 7, 500_000_000
    m.poses = [PoseMsg() for _ in range(3)]
    for i, p in enumerate(m.poses):
        p.position.x, p.position.y = float(i), -2.0 * i
    raw = serialize_message(m)
    got = pose_array_xy(raw)
    assert got.frame_id == "odom" and got.stamp == 7.5 and got.xy.tolist() == [[0, 0], [1, -2], [2, -4]]
    assert pose_array_xy(raw, max_poses=2).xy.shape == (2, 2)
    with pytest.raises(CdrError):
        pose_array_xy(raw[:-30])  # the count promises more poses than there are bytes
    with pytest.raises(CdrError):
        pose_array_xy(b"\x07\x07" + raw[2:])
    with pytest.raises(CdrError):
        pose_array_xy(raw[:4] + b"\0" * 8 + b"\xff\xff\xff\x7f" + raw[16:])  # frame id length past the end




def test_a_person_pose_flood_costs_a_gate_check_per_sample() -> None:
    """Samples faster than person_max_rate are dropped before the filter: a flood at
    2 kHz updates the track at most at that rate."""
    loop = Loop()
    loop.run(2.0)
    pipe, t = loop.pipe, loop.t
    updates = pipe.estimator.rejected
    taken = sum(pipe.on_person(t + k * 0.0005, t + k * 0.0005, 0.0, False, t + 1.0) is None for k in range(2000))
    assert taken == int(1.0 * SupervisorParams().person_max_rate) and pipe.estimator.rejected == updates
    assert pipe.rejects["person_too_soon"] == 2000 - taken
