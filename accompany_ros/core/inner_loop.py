"""Inner pose loop (eq 11-13): PD in the robot frame with gated heading compensation.

Signs that converge (the printed eq 11 and 13 do not): the error is target minus robot,
rotated into the robot frame, so e_x > 0 means "target ahead" and e_y > 0 "target to the
left":

    [e_x, e_y] = R(th_r)^T [x_u - x_r, y_u - y_r]
    v = K_pv e_x + K_dv de_x/dt (+ v_ff)
    w = K_pw e_y + K_dw de_y/dt + sigma (+ w_ff)
    sigma = K_pth wrap(th_u - th_r)  if |e_x| <= psi and |e_y| <= psi, else 0

The derivatives are finite differences passed through a first-order low-pass with time
constant ``deriv_tau`` (Table 2's D gains chatter on raw differences at 50-100 Hz).
A target less than HOLD_RADIUS behind the robot while the reference stands still (a
person who has stopped, the robot or the estimate overshooting the stop) is held rather
than steered to: with no reverse allowed (v_min = 0) the PD would turn the robot round
and drive a loop; it only aligns its heading (sigma, when enabled). A standing
reference further behind is reached by turning on the spot to face it (v is 0 while
e_x < 0) and driving straight to it, then turning on the spot to the person's heading.

The optional feed-forward adds the reference's own velocity (its projection on the
robot heading, and its heading rate), which removes the steady lag K_pv e_x = v that a
pure PD needs to keep walking pace; it is part of the shared inner loop, so the
admittance and PID methods both get it.
"""

from __future__ import annotations

import dataclasses
import math

from accompany_ros.core.accompany import Pose
from accompany_ros.core.geometry import to_body, wrap
from accompany_ros.core.params import InnerLoopParams

#: below this reference speed a target just behind the robot is held, not driven to, m/s
HOLD_SPEED = 0.2
#: "just behind": within this distance, m. Held, a robot that overshot a stop beside the
#: person stays in the comfort band (rho <= sqrt(1 + 0.5^2) = 1.12 m at rho_d = 1 m);
#: further behind, it turns on the spot toward the target and drives straight to it (a
#: PD arc drove a loop round the person; at 0.15 m the robot turned round after every
#: short stop and had to turn back when the person walked on)
HOLD_RADIUS = 0.5
#: a standing target further than HOLD_RADIUS is driven to once it is within this of
#: the robot's heading, rad; until then the robot turns on the spot
FACE_TOL = 0.5


@dataclasses.dataclass(frozen=True)
class InnerOutput:
    v: float
    w: float
    e_x: float
    e_y: float
    sigma_active: bool


class InnerLoop:
    """Stateful PD tracker of a reference pose."""

    def __init__(self, params: InnerLoopParams, heading_compensation: bool = True) -> None:
        self.p = params
        self.heading_compensation = heading_compensation
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[float, float] | None = None
        self._de = (0.0, 0.0)

    def step(self, dt: float, robot: Pose, ref: Pose, ref_vel: tuple[float, float, float]) -> InnerOutput:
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
        standing = math.hypot(ref_vel[0], ref_vel[1]) < HOLD_SPEED
        dist, bearing = math.hypot(e_x, e_y), math.atan2(e_y, e_x)
        if standing and e_x < 0.0 and dist < HOLD_RADIUS:
            # a target a little behind a standing reference: a robot that may not
            # reverse would turn round and drive a loop to reach it; hold and turn on
            # the spot to the reference's heading (the person's way)
            w = p.kpth * wrap(ref.th - robot.th) if self.heading_compensation else 0.0
        elif standing and dist >= HOLD_RADIUS and abs(bearing) > FACE_TOL:
            # further away and not ahead (the robot overshot a person who stopped, or
            # the person turned): turn on the spot to face it, then drive straight to
            # it. Holding parked the robot up to 1 m past its place; the PD's arc
            # drove a loop and parked it facing backwards
            v, w = 0.0, p.kpw * bearing
            return InnerOutput(v, w, e_x, e_y, sigma_on)
        if p.feedforward:
            v += ref_vel[0] * math.cos(robot.th) + ref_vel[1] * math.sin(robot.th)
            w += ref_vel[2]
        return InnerOutput(v, w, e_x, e_y, sigma_on)
