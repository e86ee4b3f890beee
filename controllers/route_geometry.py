"""Polyline geometry for following a route (docs/ALGORITHMS.md §6.7).

Pure functions on ``(n, 2)`` polylines and body-frame points, used by
:mod:`controllers.global_policy`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def project(
    points: NDArray[np.float64], p: tuple[float, float], lo: float, hi: float
) -> tuple[float, float]:
    """Nearest point to ``p`` of the polyline's stretch between arc lengths lo and hi.

    Returns ``(arc length, distance)`` of that point.
    """
    a, seg = points[:-1], np.diff(points, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    begin = np.concatenate(([0.0], np.cumsum(length)[:-1]))
    t = ((p[0] - a[:, 0]) * seg[:, 0] + (p[1] - a[:, 1]) * seg[:, 1]) / np.maximum(
        length * length, 1e-18
    )
    arc = np.clip(begin + t * length, np.maximum(begin, lo), np.minimum(begin + length, hi))
    q = a + ((arc - begin) / np.maximum(length, 1e-18))[:, None] * seg
    d = np.where(
        (begin <= hi) & (begin + length >= lo), np.hypot(q[:, 0] - p[0], q[:, 1] - p[1]), np.inf
    )
    k = int(np.argmin(d))
    return float(arc[k]), float(d[k])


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


def point_at(points: NDArray[np.float64], s: float) -> tuple[float, float]:
    """The point at arc length ``s`` along the polyline (clamped to its ends)."""
    seg = np.diff(points, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    ends = np.cumsum(length)
    if s >= ends[-1]:
        return float(points[-1, 0]), float(points[-1, 1])
    k = int(np.searchsorted(ends, s, side="right"))
    begin = ends[k] - length[k]
    t = (s - begin) / length[k] if length[k] > 0 else 0.0
    q = points[k] + t * seg[k]
    return float(q[0]), float(q[1])


def tail_from(points: NDArray[np.float64], s: float) -> NDArray[np.float64]:
    """The polyline from arc length ``s`` on."""
    seg = np.diff(points, axis=0)
    ends = np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))
    k = int(np.searchsorted(ends, s, side="right"))
    return np.vstack([point_at(points, s), points[k + 1 :]])


__all__ = ["point_at", "project", "tail_from", "within_bearing"]
