"""Inner pose loop (eq 11-13): PD in the robot frame with gated heading compensation.

Signs that converge (the printed eq 11 and 13 do not): the error is target minus robot,
rotated into the robot frame (e_x > 0: target ahead, e_y > 0: to the left):

    [e_x, e_y] = R(th_r)^T [x_u - x_r, y_u - y_r]
    v = K_pv e_x + K_dv de_x/dt (+ v_ff)
    w = K_pw e_y + K_dw de_y/dt + sigma (+ w_ff)
    sigma = K_pth wrap(th_u - th_r)  if |e_x| <= psi and |e_y| <= psi, else 0

The derivatives are low-passed finite differences (``deriv_tau``); the optional
feed-forward adds the reference's own velocity (no steady lag at walking pace); K_dw
damps the cross-track loop at 1/sqrt(2) at walking pace.

Two rules beyond the PD, for a robot that may not reverse: a standing reference is not
tracked by PD arcs but held (inside a box about it: turn to the person's way, creep
forward) or gone to (turn on the spot, drive straight, brake to arrive), rule
``hold_standing``; a walking reference behind the robot that walks up to it is waited
for, facing the person's way, rule ``wait_for_reference``.
docs/modules.md (inner loop) has the derivation and the reasons.
"""

from __future__ import annotations

import dataclasses
import math

from accompany_ros.core.behaviour import BIT
from accompany_ros.core.geometry import to_body, wrap
from accompany_ros.core.motion import STANDING
from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import InnerLoopParams
from accompany_ros.core.types import Pose

#: below this speed the person (by default: the reference) counts as standing, m/s
HOLD_SPEED = STANDING
#: a standing reference is held within this of it along its heading, m ...
HOLD_ALONG = 0.4
#: ... and this across it (the person's radial direction), m
HOLD_ACROSS = 0.12
#: going to a standing reference ends within this of it, m
ARRIVE = 0.05
#: a standing target is driven to once it is within this of the robot's heading, rad;
#: until then the robot turns on the spot
FACE_TOL = 0.5
#: fastest approach to a standing reference, m/s (a walking pace next to a standing person)
STAND_SPEED = 1.0
#: braking that the approach to a standing reference plans with, m/s^2 (half the
#: limiter's a_max: the base lags the command)
STAND_DECEL = 1.0
#: the inner loop's rules, as ControlOutput.acted reports them
BIT_HOLD, BIT_WAIT = BIT["hold_standing"], BIT["wait_for_reference"]


@dataclasses.dataclass(frozen=True)
class InnerOutput:
    v: float
    w: float
    e_x: float
    e_y: float
    sigma_active: bool
    acted: int = 0  # core/behaviour.py BIT of the inner loop's rules that acted (hold_standing, wait_for_reference)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class InnerLoop:
    """Stateful PD tracker of a reference pose."""

    def __init__(self, params: InnerLoopParams, heading_compensation: bool = True, hold: bool = True,
                 wait: bool = True) -> None:
        self.p = params
        self.heading_compensation = heading_compensation
        self.hold = hold  # rules.hold_standing
        self.wait = wait  # rules.wait_for_reference
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[float, float] | None = None
        self._de = (0.0, 0.0)
        self._going = False  # driving to a standing reference (see the module docstring)

    def step(self, dt: float, robot: Pose, ref: Pose, ref_vel: tuple[float, float, float],
             standing: bool | None = None, heading: float | None = None) -> InnerOutput:
        """One step toward ``ref`` moving at ``ref_vel``. ``standing`` says whether the
        person stands (default: the reference's own speed below HOLD_SPEED). The
        controller passes the person's own speed: a filtered reference (admittance)
        starts at the robot's velocity, and the slot on the inside of a turn nearly
        stands still while the person walks, so the target's speed says nothing about
        whether the person stands. ``heading`` is the person's way (the desired pose's
        heading; default: the reference's), which a robot ahead of a walking reference
        turns to while it waits for it (see the module docstring)."""
        p = self.p
        e_x, e_y = to_body(ref.x - robot.x, ref.y - robot.y, robot.th)
        if self._prev is None or dt <= 0.0:
            de_x, de_y = 0.0, 0.0
        else:
            raw_x = (e_x - self._prev[0]) / dt
            raw_y = (e_y - self._prev[1]) / dt
            a = dt / (p.deriv_tau + dt)
            de_x = self._de[0] + a * (raw_x - self._de[0])
            de_y = self._de[1] + a * (raw_y - self._de[1])
        self._prev = (e_x, e_y)
        self._de = (de_x, de_y)
        gated = abs(e_x) <= p.psi and abs(e_y) <= p.psi
        sigma_on = self.heading_compensation and gated
        sigma = p.kpth * wrap(ref.th - robot.th) if sigma_on else 0.0
        v = p.kpv * e_x + p.kdv * de_x
        w = p.kpw * e_y + p.kdw * de_y + sigma
        if standing is None:
            standing = math.hypot(ref_vel[0], ref_vel[1]) < HOLD_SPEED
        if standing and self.hold:
            return self._standing(robot, ref, e_x, e_y, sigma_on)
        self._going = False
        acted = 0
        turn = wrap((ref.th if heading is None else heading) - robot.th)
        if self.wait and e_x < -p.psi and abs(turn) > FACE_TOL and w * turn < 0.0 and self.heading_compensation \
                and ref_vel[0] * (robot.x - ref.x) + ref_vel[1] * (robot.y - ref.y) > 0.0:
            w = p.kpth * turn  # behind the robot and walking up to it: wait facing the person's way
            acted = BIT_WAIT
        if p.feedforward:
            v += ref_vel[0] * math.cos(robot.th) + ref_vel[1] * math.sin(robot.th)
            w += ref_vel[2]
        return InnerOutput(v, w, e_x, e_y, sigma_on, acted)

    def _standing(self, robot: Pose, ref: Pose, e_x: float, e_y: float, sigma_on: bool) -> InnerOutput:
        """Hold or go to a standing reference (see the module docstring)."""
        p = self.p
        dist = math.hypot(e_x, e_y)
        along, across = to_body(robot.x - ref.x, robot.y - ref.y, ref.th)
        if self._going and dist < ARRIVE:
            self._going = False
        elif not self._going and (abs(along) > HOLD_ALONG or abs(across) > HOLD_ACROSS):
            self._going = True
        cap = min(STAND_SPEED, math.sqrt(2.0 * STAND_DECEL * dist))
        if not self._going:
            # hold: face the person's way; creep forward to a target ahead, never back
            w = p.kpth * wrap(ref.th - robot.th) if self.heading_compensation else 0.0
            return InnerOutput(min(max(p.kpv * e_x, 0.0), cap), w, e_x, e_y, sigma_on, BIT_HOLD)
        bearing = math.atan2(e_y, e_x)
        if abs(bearing) > FACE_TOL:  # turn on the spot to face it
            return InnerOutput(0.0, p.kpw * bearing, e_x, e_y, sigma_on, BIT_HOLD)
        return InnerOutput(min(p.kpv * e_x, cap), p.kpw * bearing, e_x, e_y, sigma_on, BIT_HOLD)
