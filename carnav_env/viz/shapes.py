"""Small drawing geometry of the recordings: outlines, rotations and the cosmetic wheels.

Pure numpy (no rerun): closed outlines as ``(n, 2)`` float32 strips, quaternions of planar
headings and the wheel rectangles of the Ackermann car, all in the frames of the entity
tree (see :mod:`carnav_env.viz`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.config import CarNavConfig, GridConfig

__all__ = ["WheelModel", "circle", "closed", "quat_z", "rect", "window_corners", "window_offset"]


def closed(points: ArrayLike) -> NDArray[np.float32]:
    """The outline through ``points`` (``(n, 2)``), closed by repeating its first point."""
    p = np.asarray(points, dtype=np.float32).reshape(-1, 2)
    return np.vstack([p, p[:1]])


def rect(cx: float, cy: float, length: float, width: float) -> NDArray[np.float32]:
    """Closed outline of an axis-aligned rectangle centred at ``(cx, cy)``, ``(5, 2)``.

    Corners in the order (+l/2, +w/2), (−l/2, +w/2), (−l/2, −w/2), (+l/2, −w/2).
    """
    hl, hw = 0.5 * length, 0.5 * width
    return closed([[cx + hl, cy + hw], [cx - hl, cy + hw], [cx - hl, cy - hw], [cx + hl, cy - hw]])


def circle(cx: float, cy: float, r: float, n: int = 48) -> NDArray[np.float32]:
    """Closed outline of a circle as a regular ``n``-gon, ``(n + 1, 2)``."""
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1).astype(np.float32)


def quat_z(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternions (x, y, z, w) of rotations by ``theta`` about +z, ``(n, 4)``."""
    q = np.zeros((theta.shape[0], 4))
    q[:, 2] = np.sin(0.5 * theta)
    q[:, 3] = np.cos(0.5 * theta)
    return q


def window_offset(grid: GridConfig) -> float:
    """Body-frame x of the local window's centre (ALGORITHMS §2.2: o_x = 0 or L_x/2) [m]."""
    return 0.0 if grid.placement == "centred" else 0.5 * grid.local_length


def window_corners(config: CarNavConfig) -> NDArray[np.float32]:
    """Closed outline of the local grid window in the body frame (ALGORITHMS §2.2)."""
    g = config.grid
    return rect(window_offset(g), 0.0, g.local_length, g.local_width)


class WheelModel:
    """Cosmetic wheel rectangles of the Ackermann car (ALGORITHMS §4.1: front at +ℓ/2).

    Args:
        config: The env's config (``vehicle.length``, ``width`` and ``wheelbase``).
    """

    def __init__(self, config: CarNavConfig) -> None:
        v = config.vehicle
        self.wheel_length = 0.25 * v.length
        self.wheel_width = 0.12 * v.width
        self.front_x = 0.5 * v.wheelbase
        self.rear_x = -0.5 * v.wheelbase
        self.y = 0.5 * v.width - 0.5 * self.wheel_width
        self.base = rect(0.0, 0.0, self.wheel_length, self.wheel_width).astype(np.float64)

    def rear(self) -> list[NDArray[np.float32]]:
        """Left and right rear wheel outlines in the car frame."""
        return [(self.base + [self.rear_x, s * self.y]).astype(np.float32) for s in (1.0, -1.0)]

    def front(self, steer: NDArray[np.float64]) -> NDArray[np.float32]:
        """``(2n, 5, 2)`` strips: left and right front wheel of each row, turned by φ."""
        c, s = np.cos(steer)[:, None], np.sin(steer)[:, None]
        bx, by = self.base[:, 0][None, :], self.base[:, 1][None, :]
        rx, ry = c * bx - s * by, s * bx + c * by  # (n, 5)
        out = np.empty((steer.shape[0], 2, self.base.shape[0], 2), dtype=np.float32)
        for k, side in enumerate((1.0, -1.0)):
            out[:, k, :, 0] = rx + self.front_x
            out[:, k, :, 1] = ry + side * self.y
        return out.reshape(-1, self.base.shape[0], 2)
