"""Episode metrics from ground truth (for evaluation only, never for observations)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from carnav_env.config import VehicleParams
from carnav_env.geometry import point_rectangle_distance, rectangle_corners
from carnav_env.scenarios import Layout


def _segment_distance(p0, p1, q0, q1) -> float:
    """Distance between segments p0p1 and q0q1 (0 when they cross)."""

    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]

    r, s = p1 - p0, q1 - q0
    denom = cross(r, s)
    if denom != 0.0:
        t = cross(q0 - p0, s) / denom
        u = cross(q0 - p0, r) / denom
        if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
            return 0.0

    def point_seg(p, a, b):
        ab = b - a
        ll = float(ab @ ab)
        t = 0.0 if ll == 0.0 else min(max(float((p - a) @ ab) / ll, 0.0), 1.0)
        return float(np.linalg.norm(p - (a + t * ab)))

    return min(
        point_seg(p0, q0, q1), point_seg(p1, q0, q1), point_seg(q0, p0, p1), point_seg(q1, p0, p1)
    )


def _inside_convex(point, poly) -> bool:
    edges = np.roll(poly, -1, axis=0) - poly
    rel = point - poly
    return bool(np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0))


def obstacle_clearances(
    pose: NDArray[np.float64], layout: Layout, vehicle: VehicleParams, walls: bool = False
) -> NDArray[np.float64]:
    """Distance [m] between the car's rectangle at ``pose`` and each obstacle (0 on contact).

    Order: the discs, then the polygons, then (if ``walls``) the four walls.
    """
    out: list[float] = []
    for cx, cy, r in layout.circles:
        d = point_rectangle_distance((cx, cy), pose, vehicle.length, vehicle.width) - r
        out.append(max(d, 0.0))
    rect = rectangle_corners(pose, vehicle.length, vehicle.width)
    rect_edges = list(zip(rect, np.roll(rect, -1, axis=0), strict=True))
    polys = list(layout.polygons)
    for poly in polys:
        if _inside_convex(rect[0], poly) or _inside_convex(poly[0], rect[::1]):
            out.append(0.0)
            continue
        edges = list(zip(poly, np.roll(poly, -1, axis=0), strict=True))
        out.append(min(_segment_distance(a, b, c, d) for a, b in rect_edges for c, d in edges))
    if walls:
        for x0, y0, x1, y1 in layout.wall_segments():
            a, b = np.array([x0, y0]), np.array([x1, y1])
            out.append(min(_segment_distance(a, b, c, d) for c, d in rect_edges))
    return np.array(out)


def min_clearance(
    pose: NDArray[np.float64], layout: Layout, vehicle: VehicleParams, walls: bool = False
) -> float:
    """Smallest :func:`obstacle_clearances` entry (``inf`` with no obstacles)."""
    c = obstacle_clearances(pose, layout, vehicle, walls)
    return float(c.min()) if c.size else float("inf")
