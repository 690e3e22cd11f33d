"""Obstacle-avoidance terms added to the following command (eq 16).

Obstacles are circles, rows (x, y, radius) in the odom frame. Distances are measured
edge to edge: d = |p_o - p_r| - r_o - r_robot, so d = 0 is contact and an influence
distance such as BD's d_s = 0.6 m is free space between the two footprints. Every term
returns (dv, dw), summed over obstacles.
"""

from accompany_ros.core.avoidance.obstacles import (
    COURSE_MARGIN,
    MIN_DISTANCE,
    POINT_RADIUS,
    clear_target,
    clearance,
    condense_points,
    relative,
    rows,
)

__all__ = ["COURSE_MARGIN", "MIN_DISTANCE", "POINT_RADIUS", "clear_target", "clearance", "condense_points",
           "relative", "rows"]
