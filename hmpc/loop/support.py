"""Support polygons: sole rectangles on the ground, their convex hull, and whether a point lies in it
(`hmpc.loop.log_schema.support_polygon` applies them to a run log)."""

from __future__ import annotations

import numpy as np


def sole_corners(pos: np.ndarray, rot: np.ndarray, sole: tuple[float, float, float, float]) -> np.ndarray:
    """The 4 corners (4, 2) [m] on the ground of a sole rectangle (x_min, x_max, y_min, y_max) in
    the sole frame at position pos (3,) and rotation rot (3, 3)."""
    x0, x1, y0, y1 = sole
    local = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
    return (pos + local @ rot.T)[:, :2]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of 2-D points (n, 2)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def inside(point: np.ndarray, hull: np.ndarray, margin: float = 1e-9) -> bool:
    """Whether a 2-D point lies in a counter-clockwise convex polygon (on the edge counts)."""
    if len(hull) < 3 or not np.all(np.isfinite(point)):
        return False
    edges = np.roll(hull, -1, axis=0) - hull
    rel = point - hull
    return bool(np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= -margin))

