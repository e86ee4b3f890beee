"""Polyline geometry for following a route (docs/ALGORITHMS.md §6.7).

Pure functions on ``(n, 2)`` polylines and body-frame points, used by
:mod:`controllers.global_policy` once or more per decision, so the polyline ones are
compiled (numba): a route has a handful of vertices, where numpy's per-call overhead
dominates.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray


@numba.njit(cache=True)
def _project(points, px, py, lo, hi):  # type: ignore[no-untyped-def]
    best, arc_best, begin = np.inf, 0.0, 0.0
    found = False
    for i in range(points.shape[0] - 1):
        ax, ay = points[i, 0], points[i, 1]
        sx, sy = points[i + 1, 0] - ax, points[i + 1, 1] - ay
        length = np.hypot(sx, sy)
        end = begin + length
        t = ((px - ax) * sx + (py - ay) * sy) / max(length * length, 1e-18)
        arc = min(max(begin + t * length, max(begin, lo)), min(end, hi))
        if begin <= hi and end >= lo:
            f = (arc - begin) / max(length, 1e-18)
            d = np.hypot(ax + f * sx - px, ay + f * sy - py)
        else:
            d = np.inf
        if not found or d < best:
            best, arc_best, found = d, arc, True
        begin += length
    return arc_best, best


def project(
    points: NDArray[np.float64], p: tuple[float, float], lo: float, hi: float
) -> tuple[float, float]:
    """Nearest point to ``p`` of the polyline's stretch between arc lengths lo and hi.

    Returns ``(arc length, distance)`` of that point (``(0, inf)`` when no segment of the
    polyline reaches into the stretch).
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    arc, d = _project(pts, float(p[0]), float(p[1]), float(lo), float(hi))
    return float(arc), float(d)


def within_bearing(
    point: tuple[float, float], max_bearing: float, reverse: bool
) -> tuple[float, float]:
    """The body-frame point turned about the car to within ``max_bearing`` of +x (−x)."""
    r = math.hypot(point[0], point[1])
    axis = math.pi if reverse else 0.0
    b = math.remainder(math.atan2(point[1], point[0]) - axis, 2.0 * math.pi)
    if abs(b) <= max_bearing:
        return point
    b = math.copysign(max_bearing, b) + axis
    return (r * math.cos(b), r * math.sin(b))


@numba.njit(cache=True)
def _point_at(points, s):  # type: ignore[no-untyped-def]
    """(k, x, y): the point at arc length s and the index of its segment (n − 1 past the end)."""
    n = points.shape[0]
    end = 0.0
    for k in range(n - 1):
        sx, sy = points[k + 1, 0] - points[k, 0], points[k + 1, 1] - points[k, 1]
        length = np.hypot(sx, sy)
        end += length
        if end > s:
            begin = end - length
            t = (s - begin) / length if length > 0 else 0.0
            return k, points[k, 0] + t * sx, points[k, 1] + t * sy
    return n - 1, points[n - 1, 0], points[n - 1, 1]


def point_at(points: NDArray[np.float64], s: float) -> tuple[float, float]:
    """The point at arc length ``s`` along the polyline (clamped to its ends)."""
    _, x, y = _point_at(np.ascontiguousarray(points, dtype=np.float64), float(s))
    return float(x), float(y)


def tail_from(points: NDArray[np.float64], s: float) -> NDArray[np.float64]:
    """The polyline from arc length ``s`` on."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    k, x, y = _point_at(pts, float(s))
    tail = np.empty((len(pts) - k, 2))
    tail[0] = x, y
    tail[1:] = pts[k + 1 :]
    return tail


__all__ = ["point_at", "project", "tail_from", "within_bearing"]
