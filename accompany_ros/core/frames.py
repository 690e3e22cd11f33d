"""Fixed frames without tf2: the AmfiTrack receiver on the base and VICON's world in odom.

Two rigid transforms, each a pose (x, y, yaw) of a child frame in its parent, as tf2's
static transforms would give them (``parent -> child`` = the child's pose in the parent):

* ``base_link -> receiver``: where the AmfiTrack receiver (the source of the field, on the
  robot) is mounted. A beacon position measured in the receiver frame is moved into the
  base frame with it before it is placed in odom with the robot pose at its stamp.
* ``world -> odom``: where the odometry frame's origin lies in the motion-capture world.
  A VICON position (person or robot) is moved from the world into odom with its inverse.

Identity for both is the default: the receiver at the base's origin, odom started where
the world's origin is (what the sim does). On a laptop with tf2 the node may read both
from the tf tree instead; the maths here stay the same.
"""

from __future__ import annotations

import dataclasses
import math

from accompany_ros.core.geometry import to_body, to_world, wrap
from accompany_ros.core.params import param
from accompany_ros.core.types import Pose

#: bound of the position parameters (m): a lab, not a map
FRAME_RANGE = 1e4


@dataclasses.dataclass(frozen=True)
class FrameParams:
    """Fixed transforms standing in for tf2 (``frames.*`` parameters of the controller)."""

    receiver_x: float = param(0.0, "AmfiTrack receiver mounting on the base, forward of base_link", "m", -5.0, 5.0)
    receiver_y: float = param(0.0, "AmfiTrack receiver mounting on the base, left of base_link", "m", -5.0, 5.0)
    receiver_yaw: float = param(0.0, "AmfiTrack receiver mounting yaw on the base", "rad", -math.pi, math.pi)
    odom_x: float = param(0.0, "odom frame origin in the VICON world frame, x", "m", -FRAME_RANGE, FRAME_RANGE)
    odom_y: float = param(0.0, "odom frame origin in the VICON world frame, y", "m", -FRAME_RANGE, FRAME_RANGE)
    odom_yaw: float = param(0.0, "odom frame yaw in the VICON world frame", "rad", -math.pi, math.pi)


class Frames:
    """The two fixed transforms of :class:`FrameParams` applied to positions and poses."""

    def __init__(self, params: FrameParams | None = None) -> None:
        self.p = params or FrameParams()

    def receiver_to_base(self, x: float, y: float) -> tuple[float, float]:
        """A position in the receiver frame -> the base frame."""
        p = self.p
        dx, dy = to_world(x, y, p.receiver_yaw)
        return p.receiver_x + dx, p.receiver_y + dy

    def base_to_receiver(self, x: float, y: float) -> tuple[float, float]:
        """Inverse of :meth:`receiver_to_base` (what a receiver mounted so would measure)."""
        p = self.p
        return to_body(x - p.receiver_x, y - p.receiver_y, p.receiver_yaw)

    def world_to_odom(self, x: float, y: float) -> tuple[float, float]:
        """A position in the VICON world frame -> odom."""
        p = self.p
        return to_body(x - p.odom_x, y - p.odom_y, p.odom_yaw)

    def world_pose_to_odom(self, pose: Pose) -> Pose:
        x, y = self.world_to_odom(pose.x, pose.y)
        return Pose(x, y, wrap(pose.th - self.p.odom_yaw))
