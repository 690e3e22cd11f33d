"""Line segments (walls) as rows (x1, y1, x2, y2) in the odom/world frame, vectorised.

The one home of point-to-segment distance, used by the sim (social force, laser), the
scan perception and the metrics (walls count as obstacles there).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
NO_WALLS: Array = np.zeros((0, 4))


def closest_points(points: Array, walls: Array) -> tuple[Array, Array]:
    """Distance (N, M) from every point (N, 2) to every segment (M, 4) and the closest
    segment points (N, M, 2)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    w = np.asarray(walls, dtype=float).reshape(-1, 4)
    a, b = w[None, :, 0:2], w[None, :, 2:4]
    ab = b - a
    ap = p[:, None, :] - a
    den = np.maximum(np.sum(ab * ab, axis=2), 1e-12)
    u = np.clip(np.sum(ap * ab, axis=2) / den, 0.0, 1.0)
    c = a + u[:, :, None] * ab
    d = np.hypot(p[:, None, 0] - c[:, :, 0], p[:, None, 1] - c[:, :, 1])
    return d, c


def distance(points: Array, walls: Array) -> Array:
    """Distance of every point (N, 2) to the nearest segment (inf without segments)."""
    if len(walls) == 0:
        return np.full(len(np.asarray(points).reshape(-1, 2)), np.inf)
    return np.min(closest_points(points, walls)[0], axis=1)


def sample(walls: Array, spacing: float) -> Array:
    """Points along every segment, at most ``spacing`` apart, end points included (K, 2)."""
    out = [np.zeros((0, 2))]
    for x1, y1, x2, y2 in np.asarray(walls, dtype=float).reshape(-1, 4):
        n = max(int(np.ceil(np.hypot(x2 - x1, y2 - y1) / spacing)), 1)
        u = np.linspace(0.0, 1.0, n + 1)
        out.append(np.column_stack([x1 + u * (x2 - x1), y1 + u * (y2 - y1)]))
    return np.vstack(out)
