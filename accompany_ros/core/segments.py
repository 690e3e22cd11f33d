"""Point-to-segment distance, and line segments (walls) as rows (x1, y1, x2, y2).

The one home of point-to-segment distance: the formation's slot check, giving way
(core/give_way_bystander.py, core/give_way_companion.py), the sim (social force, laser),
the scan perception and the metrics (walls count as obstacles there) all measure with
it. One arithmetic everywhere: the foot of the perpendicular ``u`` (clipped to the
segment, a segment shorter than 1e-6 m taken as that long) and the distance to
``a + u (b - a)``; :func:`point_segment` on plain floats for the per-step checks,
:func:`point_segment_distance` on numpy arrays that broadcast.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
#: a coordinate: one number, or an array of them that broadcasts with the others
Coord = Array | float
NO_WALLS: Array = np.zeros((0, 4))
#: the squared length (m^2) a segment is taken as at least (a point-like one has its foot at u = 0)
MIN_LENGTH2 = 1e-12


def point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance of the point p to the segment a -> b (plain floats)."""
    abx, aby = bx - ax, by - ay
    den = abx * abx + aby * aby
    den = den if den > MIN_LENGTH2 else MIN_LENGTH2
    u = ((px - ax) * abx + (py - ay) * aby) / den
    u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
    return math.hypot(px - (ax + u * abx), py - (ay + u * aby))


def foot(px: Coord, py: Coord, ax: Coord, ay: Coord, abx: Coord, aby: Coord) -> Array:
    """Where along segments a -> a + ab the points p are nearest (0 at a, 1 at the end)."""
    den = np.maximum(abx * abx + aby * aby, MIN_LENGTH2)
    # minimum/maximum for clip: the same values, less call overhead
    return np.asarray(np.minimum(np.maximum(((px - ax) * abx + (py - ay) * aby) / den, 0.0), 1.0))


def point_segment_distance(px: Coord, py: Coord, ax: Coord, ay: Coord, bx: Coord, by: Coord) -> Array:
    """Distance of points p to segments a -> b, element by element as numpy broadcasts
    them: (N, 1) points against (1, M) segments give (N, M)."""
    abx, aby = bx - ax, by - ay
    u = foot(px, py, ax, ay, abx, aby)
    return np.asarray(np.hypot(px - (ax + u * abx), py - (ay + u * aby)))


def closest_points(points: Array, walls: Array) -> tuple[Array, Array]:
    """Distance (N, M) from every point (N, 2) to every segment (M, 4) and the closest
    segment points (N, M, 2)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    w = np.asarray(walls, dtype=float).reshape(-1, 4)
    px, py = p[:, None, 0], p[:, None, 1]
    ax, ay = w[None, :, 0], w[None, :, 1]
    abx, aby = w[None, :, 2] - ax, w[None, :, 3] - ay
    u = foot(px, py, ax, ay, abx, aby)
    cx, cy = ax + u * abx, ay + u * aby
    return np.hypot(px - cx, py - cy), np.stack([cx, cy], axis=2)


def distance(points: Array, walls: Array) -> Array:
    """Distance of every point (N, 2) to the nearest segment (inf without segments)."""
    if len(walls) == 0:
        return np.full(len(np.asarray(points).reshape(-1, 2)), np.inf)
    out: NDArray[np.float64] = np.min(closest_points(points, walls)[0], axis=1)
    return out


def sample(walls: Array, spacing: float) -> Array:
    """Points along every segment, at most ``spacing`` apart, end points included (K, 2)."""
    out = [np.zeros((0, 2))]
    for x1, y1, x2, y2 in np.asarray(walls, dtype=float).reshape(-1, 4):
        n = max(int(np.ceil(np.hypot(x2 - x1, y2 - y1) / spacing)), 1)
        u = np.linspace(0.0, 1.0, n + 1)
        out.append(np.column_stack([x1 + u * (x2 - x1), y1 + u * (y2 - y1)]))
    return np.vstack(out)
