"""Command limiter: velocity saturation and, optionally, acceleration (slew) limits.

Kept apart from every control law (as diff_drive_controller's speed_limiter): the
controller output always passes through it, and the node's safety layer uses the same
object. NaN in an acceleration limit switches that limit off.
"""

from __future__ import annotations

import math

from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import LimitParams


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class Limiter:
    """Clamp (v, w) to the velocity box and, if enabled, the acceleration limits."""

    def __init__(self, params: LimitParams, accel_limit: bool | None = None) -> None:
        self.p = params
        self.accel = params.accel_limit if accel_limit is None else accel_limit
        self.prev: tuple[float, float] | None = None

    def reset(self, v: float = 0.0, w: float = 0.0) -> None:
        self.prev = (v, w)

    def __call__(self, v: float, w: float, dt: float, v_min: float | None = None) -> tuple[float, float]:
        """``v_min`` replaces ``limits.v_min`` for this command (giving way may reverse)."""
        p = self.p
        if not (math.isfinite(v) and math.isfinite(w)):
            v, w = 0.0, 0.0
        v = clamp(v, p.v_min if v_min is None else v_min, p.v_max)
        w = clamp(w, -p.w_max, p.w_max)
        if self.accel and self.prev is not None and dt > 0.0:
            pv, pw = self.prev
            if math.isfinite(p.a_max):
                v = clamp(v, pv - p.a_max * dt, pv + p.a_max * dt)
            if math.isfinite(p.dw_max):
                w = clamp(w, pw - p.dw_max * dt, pw + p.dw_max * dt)
        self.prev = (v, w)
        return v, w
