"""What a recording logs once: its static entities, and the world of each episode.

Both functions return ``(entity path, archetype)`` pairs in logging order; the recorder
logs the first as ``static=True`` once per recording and the second at the first step of
each episode (see the entity tree in :mod:`carnav_env.viz`).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from carnav_env.config import CarNavConfig
from carnav_env.viz.diagnostics import FORCE_NAMES
from carnav_env.viz.shapes import WheelModel, circle, closed, rect, window_corners

__all__ = ["Entities", "GridSpecLike", "LayoutLike", "episode_entities", "static_entities"]

Entities = list[tuple[str, rr.AsComponents]]
"""``(entity path, archetype)`` pairs, in logging order."""

# colours (RGBA)
_C_OBST = (180, 180, 190, 255)
_C_WALL = (140, 140, 150, 255)
_C_TARGET = (40, 200, 80, 140)
_C_START = (200, 200, 200, 255)
_C_CAR = (60, 140, 230, 255)
_C_WHEEL = (235, 235, 235, 255)
_C_EST = (250, 200, 40, 255)
_C_HIT = (240, 60, 60, 255)
_C_TRAJ = (60, 140, 230, 255)
_C_EXTENT = (90, 90, 110, 255)
_C_FORCES = ((40, 200, 80, 255), (240, 120, 40, 255), (200, 60, 200, 255), (250, 250, 250, 255))


class GridSpecLike(Protocol):
    """What the recorder reads of ``carnav_env.perception.GridSpec``."""

    x_min: float
    y_min: float
    cell: float
    nx: int
    ny: int


class LayoutLike(Protocol):
    """What the recorder reads of ``carnav_env.scenarios.Layout``."""

    circles: NDArray[np.float64]
    polygons: tuple[NDArray[np.float64], ...]
    start: tuple[float, float, float]
    target: tuple[float, float]
    bounds: tuple[float, float, float, float]


def static_entities(config: CarNavConfig, wheels: WheelModel, *, hit_radius: float) -> Entities:
    """Layout-independent entities: frames, car footprint, styles, series names.

    Args:
        config: The env's config (car size, lidar mount, grid window and crop).
        wheels: The car's wheel model (its rear wheels are drawn in the footprint).
        hit_radius: Radius of a drawn lidar hit [m].
    """
    v = config.vehicle
    flip = rr.Transform3D(scale=[1.0, -1.0, 1.0])
    body = [rect(0.0, 0.0, v.length, v.width), *wheels.rear()]
    window = window_corners(config)
    arrow_style = rr.Arrows2D.from_fields(colors=list(_C_FORCES), radii=0.05)
    cell, s = config.grid.cell, config.grid.crop_size
    return [
        ("world", flip),
        ("local", flip),
        (
            "world/car/footprint",
            rr.LineStrips2D(body, colors=[_C_CAR, _C_WHEEL, _C_WHEEL], radii=0.03),
        ),
        (
            "world/car/heading",
            rr.Arrows2D(origins=[[0.0, 0.0]], vectors=[[0.5 * v.length, 0.0]], colors=[_C_CAR]),
        ),
        (
            "world/car/lidar_mount",
            rr.Points2D(
                [[config.lidar.mount_x, config.lidar.mount_y]], radii=0.06, colors=[_C_HIT]
            ),
        ),
        ("world/car/front_wheels", rr.LineStrips2D.from_fields(colors=[_C_WHEEL], radii=0.03)),
        ("world/estimate/local_window", rr.LineStrips2D([window], colors=[_C_EST], radii=0.04)),
        ("world/estimate/marker", rr.Points2D([[0.0, 0.0]], radii=0.12, colors=[_C_EST])),
        ("world/lidar/hits", rr.Points2D.from_fields(radii=hit_radius, colors=[_C_HIT])),
        ("world/trajectory", rr.LineStrips2D.from_fields(radii=0.05, colors=[_C_TRAJ])),
        ("world/estimate/forces", arrow_style),
        ("local/forces", arrow_style),
        ("local/car", rr.LineStrips2D(body, colors=[_C_EST, _C_WHEEL, _C_WHEEL], radii=0.03)),
        ("local/window", rr.LineStrips2D([window], colors=[_C_EST], radii=0.04)),
        ("local/lidar/hits", rr.Points2D.from_fields(radii=hit_radius, colors=[_C_HIT])),
        (
            "local/grid",
            rr.Transform3D(
                translation=[-0.5 * s * cell, -0.5 * s * cell, 0.0], scale=[cell, cell, 1]
            ),
        ),
        ("plots/speed", rr.SeriesLines(names=["speed u1 [m/s]"])),
        ("plots/steer", rr.SeriesLines(names=["steering φ [rad]"])),
        ("plots/distance_to_goal", rr.SeriesLines(names=["distance [m]"])),
        (
            "plots/forces",
            rr.SeriesLines(names=[f"|{n}|" for n in FORCE_NAMES], colors=list(_C_FORCES)),
        ),
        ("plots/command", rr.SeriesLines(names=["u1 [m/s]", "u2 [rad/s]", "emergency"])),
    ]


def episode_entities(
    episode: int,
    layout: LayoutLike,
    config: CarNavConfig,
    grid_spec: GridSpecLike | None = None,
    *,
    walls: bool,
    title: str = "",
) -> Entities:
    """The world of one episode: arena, obstacles, target, start, grid placement, info.

    Args:
        episode: The episode's index within the recording (shown in ``episode/info``).
        layout: The episode's :class:`carnav_env.scenarios.Layout`.
        config: The env's config (goal tolerance, decision rate, lidar beams).
        grid_spec: The global grid (``x_min, y_min, cell, nx, ny``), if any.
        walls: Whether the arena has boundary walls.
        title: Free text shown in ``episode/info``.

    Raises:
        ValueError: on a grid spec without cells.
    """
    circles = np.asarray(layout.circles, dtype=np.float64).reshape(-1, 3)
    x0, y0, x1, y1 = (float(b) for b in layout.bounds)
    grid: Entities = []
    if grid_spec is not None:
        gx0, gy0, c = float(grid_spec.x_min), float(grid_spec.y_min), float(grid_spec.cell)
        nx, ny = int(grid_spec.nx), int(grid_spec.ny)
        if not (c > 0 and nx >= 1 and ny >= 1):
            raise ValueError(f"grid_spec={grid_spec!r} needs cell > 0 and nx, ny >= 1")
        fx1, fy1 = gx0 + nx * c, gy0 + ny * c
        grid = [
            ("world/grid", rr.Transform3D(translation=[gx0, gy0, 0.0], scale=[c, c, 1.0])),
            (
                "world/grid_extent",
                rr.LineStrips2D(
                    [closed([[gx0, gy0], [fx1, gy0], [fx1, fy1], [gx0, fy1]])],
                    colors=[_C_EXTENT],
                    radii=0.05,
                    labels=[f"global grid {nx}×{ny} @ {c:g} m"],
                ),
            ),
        ]
    tx, ty = (float(t) for t in layout.target)
    sx, sy, sth = (float(s) for s in layout.start)
    text = (
        f"# episode {episode}\n\n{title}\n\n"
        f"* start (x, y, θ) = ({sx:.3f}, {sy:.3f}, {sth:.3f})\n"
        f"* target (x, y) = ({tx:.3f}, {ty:.3f})\n"
        f"* {len(circles)} discs, {len(layout.polygons)} polygons, walls: {walls}\n"
        f"* decision rate {config.decision_hz:g} Hz, lidar {config.lidar.n_beams} beams\n"
    )
    return [
        (
            "world/bounds",
            rr.LineStrips2D(
                [closed([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])],
                radii=0.15 if walls else 0.03,
                colors=[_C_WALL],
                labels=["walls" if walls else "arena"],
            ),
        ),
        (
            "world/obstacles/circles",
            rr.LineStrips2D(
                [circle(cx, cy, r) for cx, cy, r in circles], colors=[_C_OBST], radii=0.05
            ),
        ),
        (
            "world/obstacles/polygons",
            rr.LineStrips2D([closed(p) for p in layout.polygons], colors=[_C_OBST], radii=0.05),
        ),
        (
            "world/target",
            rr.Points2D(
                [[tx, ty]], radii=config.goal_tolerance, colors=[_C_TARGET], labels=["target"]
            ),
        ),
        ("world/start", rr.Points2D([[sx, sy]], radii=0.15, colors=[_C_START])),
        *grid,
        ("episode/info", rr.TextDocument(text, media_type="text/markdown")),
    ]
