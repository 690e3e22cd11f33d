"""PID following baseline (Yao et al., IROS 2021, ref [10] of the paper).

The same inner loop (eq 11-13, same gains, derivative filter and feed-forward) tracking
the desired pose X_d directly: no admittance filter and no interaction force. This is
the paper's own description of its PID comparison, so the two methods differ only in
the outer loop.
"""

from __future__ import annotations

from accompany_ros.core.inner_loop import InnerLoop, InnerOutput
from accompany_ros.core.types import Pose


def pid_follow(inner: InnerLoop, dt: float, robot: Pose, xd: Pose, xd_vel: tuple[float, float, float],
               standing: bool | None = None) -> InnerOutput:
    """``standing``: the person stands (see :meth:`InnerLoop.step`)."""
    return inner.step(dt, robot, xd, xd_vel, standing)
