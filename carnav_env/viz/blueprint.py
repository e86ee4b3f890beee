"""The default rerun layout of a recording: the top-down map, the local grid and the plots."""

from __future__ import annotations

import rerun.blueprint as rrb

from carnav_env.config import GridConfig
from carnav_env.viz.shapes import window_offset

__all__ = ["framed_blueprint", "make_blueprint"]


def make_blueprint(
    bounds: tuple[float, float, float, float] | None = None,
    local_extent: float | None = None,
) -> rrb.Blueprint:
    """The default layout: a top-down map, the local grid and the time-series plots.

    Args:
        bounds: World ``(x_min, y_min, x_max, y_max)`` the map opens on [m]; ``None`` lets
            the viewer fit the data.
        local_extent: Half-size of the local view around the car [m]; ``None`` fits the data.

    Returns:
        A blueprint with the map (top left) beside the local grid (top right), above four
        plots: speed & steering, virtual force magnitudes, planner command, reward terms.
    """
    history = rrb.VisibleTimeRanges(
        [
            rrb.VisibleTimeRange(
                tl,
                start=rrb.TimeRangeBoundary.infinite(),
                end=rrb.TimeRangeBoundary.cursor_relative(),
            )
            for tl in ("step", "sim_time")
        ]
    )
    map_bounds = None
    if bounds is not None:
        x0, y0, x1, y1 = (float(b) for b in bounds)
        # visual bounds live in the view-origin frame, where y is flipped
        map_bounds = rrb.VisualBounds2D(x_range=[x0, x1], y_range=[-y1, -y0])
    local_bounds = None
    if local_extent is not None:
        e = float(local_extent)
        local_bounds = rrb.VisualBounds2D(x_range=[-e, e], y_range=[-e, e])
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial2DView(
                    name="top-down map",
                    origin="/",
                    contents="/world/**",
                    visual_bounds=map_bounds,
                    overrides={"world/trajectory": history},
                ),
                rrb.Spatial2DView(
                    name="local grid (estimated body frame)",
                    origin="/",
                    contents="/local/**",
                    visual_bounds=local_bounds,
                ),
                column_shares=[3, 2],
            ),
            rrb.Horizontal(
                rrb.TimeSeriesView(
                    name="speed [m/s] & steering [rad]",
                    contents=["/plots/speed", "/plots/steer"],
                ),
                rrb.TimeSeriesView(name="virtual forces", contents=["/plots/forces"]),
                rrb.TimeSeriesView(name="planner command", contents=["/plots/command"]),
                rrb.TimeSeriesView(name="reward terms", contents=["/plots/reward"]),
            ),
            row_shares=[5, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="step", play_state="following"),
    )


def framed_blueprint(arena: tuple[float, float, float, float], grid: GridConfig) -> rrb.Blueprint:
    """:func:`make_blueprint` opening on ``arena`` and on the local window around the car.

    Args:
        arena: World ``(x_min, y_min, x_max, y_max)`` of the first episode [m]; the map
            shows it with a margin of 5 % of its larger side.
        grid: The env's grid config: the local view spans the local window (its placement
            included) and the observation crop, plus 1 m.

    Returns:
        The blueprint a recorder sends with its first episode.
    """
    x0, y0, x1, y1 = arena
    pad = 0.05 * max(x1 - x0, y1 - y0)
    extent = max(window_offset(grid) + 0.5 * grid.local_length, 0.5 * grid.local_width)
    extent = max(extent, 0.5 * grid.crop_size * grid.cell) + 1.0
    return make_blueprint((x0 - pad, y0 - pad, x1 + pad, y1 + pad), local_extent=extent)
