"""Top-down RGB rendering of an env state (reads state, never produces it)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw

from carnav_env.config import CarNavConfig
from carnav_env.geometry import rectangle_corners
from carnav_env.scenarios import Layout
from carnav_env.sensors import scanner_origin

_BG = (245, 245, 240)
_OBST = (90, 90, 100)
_CAR = (30, 110, 200)
_WHEEL = (20, 20, 20)
_BEAM = (240, 120, 120)
_HIT = (210, 30, 30)
_TARGET = (30, 170, 60)
_MOVER = (200, 140, 40)


def render_top_down(
    layout: Layout,
    pose: NDArray[np.float64],
    steer: float,
    scan_points: NDArray[np.float64],
    config: CarNavConfig,
    walls: bool,
    size: int = 480,
    t: float = 0.0,
) -> NDArray[np.uint8]:
    """Draw obstacles, target, lidar beams to their hits and the car footprint.

    Returns:
        ``(size, size, 3)`` uint8 image with x to the right and y up.
    """
    x0, y0, x1, y1 = layout.bounds
    span = max(x1 - x0, y1 - y0)
    scale = (size - 1) / span

    def px(points: NDArray) -> list[tuple[float, float]]:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return [((x - x0) * scale, (size - 1) - (y - y0) * scale) for x, y in p]

    img = Image.new("RGB", (size, size), _BG)
    draw = ImageDraw.Draw(img)
    if walls:
        draw.rectangle([0, 0, size - 1, size - 1], outline=_OBST, width=3)
    for cx, cy, r in layout.circles:
        (u, v), rr = px([[cx, cy]])[0], r * scale
        draw.ellipse([u - rr, v - rr, u + rr, v + rr], fill=_OBST)
    for poly in layout.polygons:
        draw.polygon(px(poly), fill=_OBST)
    for mover, centre in zip(layout.movers, layout.mover_centres(t), strict=True):
        if mover.is_disc:
            (u, v), rr = px([centre])[0], mover.radius * scale
            draw.ellipse([u - rr, v - rr, u + rr, v + rr], fill=_MOVER)
        else:
            draw.polygon(px(mover.polygon_at(centre)), fill=_MOVER)
    origin = px([scanner_origin(pose, config.lidar)])[0]
    for hit in px(scan_points):
        draw.line([origin, hit], fill=_BEAM, width=1)
    for u, v in px(scan_points):
        draw.ellipse([u - 1.5, v - 1.5, u + 1.5, v + 1.5], fill=_HIT)
    tu, tv = px([layout.target_at(t)])[0]
    tr = max(config.goal_tolerance * scale, 3.0)
    draw.ellipse([tu - tr, tv - tr, tu + tr, tv + tr], outline=_TARGET, width=2)
    veh = config.vehicle
    draw.polygon(px(rectangle_corners(pose, veh.length, veh.width)), fill=_CAR)
    x, y, th = (float(v) for v in pose[:3])
    front = np.array([x, y]) + 0.5 * veh.wheelbase * np.array([np.cos(th), np.sin(th)])
    wheel_dir = th + steer
    half = 0.2 * np.array([np.cos(wheel_dir), np.sin(wheel_dir)])
    draw.line(px([front - half, front + half]), fill=_WHEEL, width=3)
    return np.asarray(img, dtype=np.uint8)
