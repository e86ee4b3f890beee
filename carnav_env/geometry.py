"""Planar geometry helpers: angle wrapping and SE(2) transforms (pure, no state).

World frame: x east, y north, heading counter-clockwise from +x (REP-103).
Body frame: x forward, y left (FLU, planar).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def wrap_angle(angle: float) -> float:
    """Wrap an angle to [-π, π) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def wrap_angles(angles: ArrayLike) -> NDArray[np.float64]:
    """Vectorised :func:`wrap_angle`."""
    a = np.asarray(angles, dtype=np.float64)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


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
