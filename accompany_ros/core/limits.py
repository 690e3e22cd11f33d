"""Command limiting: the one home of the rate, acceleration and speed-cap arithmetic.

The functions hold the arithmetic every limiter uses, the same operations in the same
order wherever they run: the box (:func:`clamp`), a slew limit about the last command
(:func:`slew`), a step toward a target (:func:`step_toward`), the speed from which a
brake stops in time (:func:`stopping_speed`), the speed that keeps an arc at the turn
limit (:func:`arc_speed`) and a cap grown from a start value (:func:`ramp`). Their users:
:class:`Limiter` here, the controller's caps (closing_cap, arc_cap), giving way to the
companion (core/give_way_companion.py) and the safety limiter (runtime/safety.py).

:class:`Limiter` is kept apart from every control law (as diff_drive_controller's
speed_limiter): the controller output always passes through it, and the node's safety
layer uses the same object. NaN in an acceleration limit switches that limit off.
"""

from __future__ import annotations

import math

from accompany_ros.core.native import mypyc_attr
from accompany_ros.core.params import LimitParams


def clamp(x: float, lo: float, hi: float) -> float:
    """``x`` within [lo, hi] (``lo <= hi``)."""
    return lo if x < lo else hi if x > hi else x


def slew(x: float, prev: float, step: float) -> float:
    """``x`` within ``step`` of ``prev``: a rate limit about the last command."""
    return clamp(x, prev - step, prev + step)


def step_toward(current: float, target: float, step: float) -> float:
    """From ``current`` toward ``target`` by at most ``step``."""
    return current + min(max(target - current, -step), step)


def stopping_speed(gap: float, decel: float, reaction_time: float) -> float:
    """Largest speed from which ``v t_r + v^2/(2 a) <= gap`` (0 when there is no gap)."""
    if gap <= 0.0:
        return 0.0
    at = decel * reaction_time
    return -at + math.sqrt(at * at + 2.0 * decel * gap)


def arc_speed(v: float, w: float, w_max: float) -> float:
    """The speed that keeps the arc of (v, w) when its turn rate is cut to ``w_max``."""
    return v * (w_max / abs(w))


def ramp(start: float, full: float, s: float) -> float:
    """A cap ``s`` (0 to 1) of the way from ``start`` to ``full``."""
    return start + s * (full - start)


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
                v = slew(v, pv, p.a_max * dt)
            if math.isfinite(p.dw_max):
                w = slew(w, pw, p.dw_max * dt)
        self.prev = (v, w)
        return v, w
