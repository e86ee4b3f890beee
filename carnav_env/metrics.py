"""Episode metrics from ground truth (for evaluation only, never for observations)."""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env.config import VehicleParams
from carnav_env.geometry import (
    point_rectangle_distance,
    point_segment_distance,
    rectangle_corners,
)
from carnav_env.scenarios import Layout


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
        out.append(min(_edge_distance(a, b, c, d) for a, b in rect_edges for c, d in edges))
    if walls:
        for x0, y0, x1, y1 in layout.wall_segments():
            a, b = np.array([x0, y0]), np.array([x1, y1])
            out.append(min(_edge_distance(a, b, c, d) for c, d in rect_edges))
    return np.array(out)


def min_clearance(
    pose: NDArray[np.float64], layout: Layout, vehicle: VehicleParams, walls: bool = False
) -> float:
    """Smallest :func:`obstacle_clearances` entry (``inf`` with no obstacles), compiled.

    Moving obstacles are not included. For many poses of one layout, keep a
    :class:`StaticClearance` instead (it caches the layout's arrays).
    """
    return StaticClearance()(pose, layout, vehicle, walls)


# ------------------------------------------------- compiled clearance (static layouts)
@numba.njit(cache=True)
def segment_distance(
    p0x: float,
    p0y: float,
    p1x: float,
    p1y: float,
    q0x: float,
    q0y: float,
    q1x: float,
    q1y: float,
) -> float:
    """Distance between segments p0p1 and q0q1 [m], 0 where they cross."""
    rx, ry, sx, sy = p1x - p0x, p1y - p0y, q1x - q0x, q1y - q0y
    denom = rx * sy - ry * sx
    if denom != 0.0:
        qpx, qpy = q0x - p0x, q0y - p0y
        t = (qpx * sy - qpy * sx) / denom
        u = (qpx * ry - qpy * rx) / denom
        if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
            return 0.0
    return min(
        min(
            point_segment_distance(p0x, p0y, q0x, q0y, sx, sy),
            point_segment_distance(p1x, p1y, q0x, q0y, sx, sy),
        ),
        min(
            point_segment_distance(q0x, q0y, p0x, p0y, rx, ry),
            point_segment_distance(q1x, q1y, p0x, p0y, rx, ry),
        ),
    )


def _edge_distance(p0: NDArray, p1: NDArray, q0: NDArray, q1: NDArray) -> float:
    return float(segment_distance(*p0, *p1, *q0, *q1))


@numba.njit(cache=True)
def _inside_convex_nb(px: float, py: float, poly: NDArray) -> bool:
    k = poly.shape[0]
    for i in range(k):
        j = (i + 1) % k
        ex, ey = poly[j, 0] - poly[i, 0], poly[j, 1] - poly[i, 1]
        if ex * (py - poly[i, 1]) - ey * (px - poly[i, 0]) < 0.0:
            return False
    return True


@numba.njit(cache=True)
def _static_clearance(
    x: float,
    y: float,
    th: float,
    length: float,
    width: float,
    circles: NDArray,
    vertices: NDArray,
    starts: NDArray,
    walls: NDArray,
) -> float:
    c, s = math.cos(th), math.sin(th)
    hl, hw = 0.5 * length, 0.5 * width
    best = math.inf
    for i in range(circles.shape[0]):
        rx, ry = circles[i, 0] - x, circles[i, 1] - y
        dx = max(abs(rx * c + ry * s) - hl, 0.0)
        dy = max(abs(-rx * s + ry * c) - hw, 0.0)
        best = min(best, max(math.hypot(dx, dy) - circles[i, 2], 0.0))
    rect = np.empty((4, 2))
    lx = (hl, -hl, -hl, hl)
    ly = (hw, hw, -hw, -hw)
    for k in range(4):
        rect[k, 0] = x + c * lx[k] - s * ly[k]
        rect[k, 1] = y + s * lx[k] + c * ly[k]
    for p in range(starts.shape[0] - 1):
        poly = vertices[starts[p] : starts[p + 1]]
        if _inside_convex_nb(rect[0, 0], rect[0, 1], poly) or _inside_convex_nb(
            poly[0, 0], poly[0, 1], rect
        ):
            return 0.0
        n = poly.shape[0]
        for a in range(4):
            b = (a + 1) % 4
            for e in range(n):
                f = (e + 1) % n
                d = segment_distance(
                    rect[a, 0], rect[a, 1], rect[b, 0], rect[b, 1],
                    poly[e, 0], poly[e, 1], poly[f, 0], poly[f, 1],
                )  # fmt: skip
                best = min(best, d)
    for w in range(walls.shape[0]):
        for a in range(4):
            b = (a + 1) % 4
            d = segment_distance(
                rect[a, 0], rect[a, 1], rect[b, 0], rect[b, 1],
                walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3],
            )  # fmt: skip
            best = min(best, d)
    return best


class StaticClearance:
    """Smallest clearance of the car's rectangle to a layout's static obstacles, compiled.

    Same definition as :func:`obstacle_clearances` (discs: rectangle–point distance − r;
    convex polygons: 0 if a corner of one lies in the other, else the smallest edge–edge
    distance; walls: edge–edge), as a numba loop over the layout's arrays, which are
    cached per layout. Moving obstacles are not included.
    """

    def __init__(self) -> None:
        """Create an empty per-layout cache."""
        self._layout: Any = None
        self._walls = False
        self._arrays: tuple[NDArray, NDArray, NDArray, NDArray] = (
            np.zeros((0, 3)),
            np.zeros((0, 2)),
            np.zeros(1, dtype=np.int64),
            np.zeros((0, 4)),
        )

    def _prepare(self, layout: Any, walls: bool) -> None:
        polys = [np.ascontiguousarray(p, dtype=np.float64) for p in layout.polygons]
        vertices = np.vstack(polys) if polys else np.zeros((0, 2))
        starts = np.cumsum([0] + [len(p) for p in polys]).astype(np.int64)
        w = layout.wall_segments() if walls else np.zeros((0, 4))
        circles = np.ascontiguousarray(layout.circles, dtype=np.float64).reshape(-1, 3)
        self._arrays = (circles, vertices, starts, np.ascontiguousarray(w, dtype=np.float64))
        self._layout, self._walls = layout, walls

    def __call__(self, pose: NDArray, layout: Any, vehicle: Any, walls: bool = False) -> float:
        """Smallest clearance [m] of the car's rectangle at ``pose`` (``inf`` if no obstacle)."""
        if layout is not self._layout or walls != self._walls:
            self._prepare(layout, walls)
        circles, vertices, starts, w = self._arrays
        return float(
            _static_clearance(
                float(pose[0]),
                float(pose[1]),
                float(pose[2]),
                float(vehicle.length),
                float(vehicle.width),
                circles,
                vertices,
                starts,
                w,
            )
        )
