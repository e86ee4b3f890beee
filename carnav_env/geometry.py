"""Planar geometry helpers: angle wrapping, distances and SE(2) transforms (pure, no state).

World frame: x east, y north, heading counter-clockwise from +x (REP-103).
Body frame: x forward, y left (FLU, planar).

:func:`wrap_angle` and :func:`point_segment_distance` are compiled (numba, inlined
into the kernels that call them) and callable from Python alike, so every module
uses the same arithmetic and gets the same bits.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray


@numba.njit(cache=True, nogil=True, inline="always")
def wrap_angle(angle: float) -> float:
    """Wrap an angle to [-π, π) [rad] (Python's float ``%``, also when compiled).

    Rounding gives π itself for angles within an ulp below −π (an odd multiple).
    """
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True, nogil=True, inline="always")
def point_segment_distance(
    px: float, py: float, ax: float, ay: float, ex: float, ey: float
) -> float:
    """Distance from point p to the segment ``a + s·e``, s ∈ [0, 1] [m].

    The nearest point is at ``s = clip((p − a)·e / |e|², 0, 1)`` (``s = 0`` for a
    zero-length segment); the distance is ``sqrt(dx² + dy²)`` of ``p − (a + s·e)``.
    """
    ee = ex * ex + ey * ey
    s = 0.0
    if ee > 0.0:
        s = min(max(((px - ax) * ex + (py - ay) * ey) / ee, 0.0), 1.0)
    dx = px - (ax + s * ex)
    dy = py - (ay + s * ey)
    return math.sqrt(dx * dx + dy * dy)


def rotation(theta: float) -> NDArray[np.float64]:
    """2×2 rotation matrix R(θ) taking body vectors to world vectors."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def body_to_world(pose: ArrayLike, points_body: ArrayLike) -> NDArray[np.float64]:
    """Map (N, 2) body-frame points to the world frame for pose (x, y, θ)."""
    x, y, theta = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    p = np.asarray(points_body, dtype=np.float64).reshape(-1, 2)
    return p @ rotation(theta).T + np.array([x, y])


def world_to_body(pose: ArrayLike, points_world: ArrayLike) -> NDArray[np.float64]:
    """Map (N, 2) world-frame points to the body frame of pose (x, y, θ)."""
    x, y, theta = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    p = np.asarray(points_world, dtype=np.float64).reshape(-1, 2) - np.array([x, y])
    return p @ rotation(theta)


def rectangle_corners(pose: ArrayLike, length: float, width: float) -> NDArray[np.float64]:
    """Corners (4, 2) of a length × width rectangle centred at pose, counter-clockwise."""
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return body_to_world(pose, local)


def point_rectangle_distance(
    point: ArrayLike, pose: ArrayLike, length: float, width: float
) -> float:
    """Euclidean distance from a point to a (filled) oriented rectangle [m]; 0 inside."""
    q = world_to_body(pose, point)[0]
    dx = max(abs(q[0]) - 0.5 * length, 0.0)
    dy = max(abs(q[1]) - 0.5 * width, 0.0)
    return math.hypot(dx, dy)
