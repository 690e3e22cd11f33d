"""Supervisor: state machine, stamp validation, odom interpolation, stop ramp (no ROS)."""

from __future__ import annotations

import math

from accompany_ros.core.params import LimitParams
from accompany_ros.core.types import Pose
from accompany_ros.runtime.supervisor import OdomHistory, StampGate, State, Supervisor, SupervisorParams


def test_states_and_reset_on_reacquire() -> None:
    s = Supervisor(SupervisorParams(person_timeout=0.5, odom_timeout=0.3), LimitParams())
    assert s.tick(0.0, None, None).state is State.WAITING
    assert s.tick(0.1, None, 0.1).state is State.WAITING
    d = s.tick(0.2, 0.2, 0.2)
    assert d.run and d.state is State.ACCOMPANYING and d.changed and not d.reset
    d = s.tick(1.0, 0.2, 1.0)
    assert d.state is State.PERSON_LOST and not d.run
    d = s.tick(1.1, 1.1, 1.1)
    assert d.run and d.reset
    assert not s.tick(1.2, 1.2, 1.2).reset
    d = s.tick(2.0, 2.0, 1.2)
    assert d.state is State.ODOM_LOST and not d.run



def test_avoiding_is_one_state_change_per_pass() -> None:
    """The obstacle term flickers on and off while the heading grazes an obstacle's edge;
    the state (and its log line) changes once on entry and once avoid_hold after it."""
    s = Supervisor(SupervisorParams(avoid_hold=0.5), LimitParams())
    changes = []
    for k in range(300):  # 3 s at 100 Hz: the term flickers from 1.0 to 1.5 s, then is off
        t = k * 0.01
        d = s.tick(t, t, t)
        changed = d.changed | s.set_avoiding(1.0 <= t < 1.5 and k % 2 == 0, t)
        if changed:
            changes.append((round(t, 2), s.state))
    assert changes == [(0.0, State.ACCOMPANYING), (1.0, State.AVOIDING), (1.98, State.ACCOMPANYING)], changes

def test_stop_ramp_within_limits() -> None:
    lim = LimitParams(a_max=1.5, dw_max=4.0)
    s = Supervisor(SupervisorParams(stop_a=1.0, stop_dw=3.0), lim)
    s.published(1.2, -0.8)
    dt = 0.01
    prev = s.cmd
    for _ in range(200):
        v, w = s.stop_command(dt)
        assert abs(v - prev[0]) <= 1.0 * dt + 1e-12 and abs(w - prev[1]) <= 3.0 * dt + 1e-12
        prev = (v, w)
    assert s.cmd == (0.0, 0.0)


def test_stamp_gate() -> None:
    g = StampGate(max_future=0.05)
    assert g.check(1.0, 1.0) is None
    assert g.check(1.0, 1.0) == "duplicate"
    assert g.check(0.9, 1.0) == "out_of_order"
    assert g.check(2.0, 1.0) == "future"
    assert g.check(1.1, 1.1, [math.nan]) == "non_finite"
    assert g.check(1.1, 1.1) is None
    assert sum(g.rejects.values()) == 4


def test_odom_history_interpolates() -> None:
    h = OdomHistory(horizon=1.0, max_extrapolate=0.1)
    for k in range(11):
        h.add(k * 0.1, Pose(k * 0.1, 0.0, 0.0), 1.0, 0.0)
    p = h.at(0.55)
    assert p is not None and abs(p.x - 0.55) < 1e-9
    q = h.at(1.05)
    assert q is not None and abs(q.x - 1.05) < 1e-9
    assert h.at(1.5) is None and h.at(-0.1) is None


def test_health_warns_on_a_slow_loop_and_a_stale_person() -> None:
    from accompany_ros.runtime.supervisor import STALE_PERSON, State, health

    assert health(State.ACCOMPANYING, 100.0, 99.0, 0.02) == (True, "accompanying")
    ok, msg = health(State.ACCOMPANYING, 100.0, 74.0, 0.02)  # 8 CPU hogs: 73-76 Hz
    assert not ok and msg == "accompanying; loop at 74.0 Hz, below 90% of 100 Hz"
    assert health(State.ACCOMPANYING, 100.0, 90.0, 0.02)[0]
    ok, msg = health(State.ACCOMPANYING, 100.0, None, 13.0)  # person_timeout 60 s keeps the state
    assert not ok and msg == f"accompanying; person pose 13.0 s old (stale beyond {STALE_PERSON:g} s)"
    assert health(State.WAITING, 100.0, 100.0, None) == (False, "waiting")
    assert not health(State.AVOIDING, 100.0, 100.0, None)[0]
