"""Shortest routes on a layout's ground truth (docs/ALGORITHMS.md §6.1).

For the scenarios' solvability checks and the shortest path of SPL
(:mod:`controllers.evaluation`):

* :func:`clearance_field` rasterises a scenario layout (discs, convex polygons, walls)
  onto a lattice as the exact signed distance from each cell centre to the nearest
  obstacle (negative inside one).
* :func:`shortest_path` inflates it for the footprint, runs the navigation function of
  :mod:`carnav_env.pathfinding` and pulls the route taut.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env import pathfinding as pf
from carnav_env.geometry import point_segment_distance

if TYPE_CHECKING:
    from carnav_env.layout import Layout


@numba.njit(cache=True)
def _clearance_kernel(x0, y0, cell, circles, vertices, starts, segments, out):  # noqa: D103
    ny, nx = out.shape
    for iy in range(ny):
        py = y0 + (iy + 0.5) * cell
        for ix in range(nx):
            px = x0 + (ix + 0.5) * cell
            best = math.inf
            for k in range(circles.shape[0]):
                d = math.hypot(px - circles[k, 0], py - circles[k, 1]) - circles[k, 2]
                best = min(best, d)
            for p in range(starts.shape[0] - 1):
                a, b = starts[p], starts[p + 1]
                inside = True
                edge = math.inf
                for i in range(a, b):
                    j = i + 1 if i + 1 < b else a
                    ex, ey = vertices[j, 0] - vertices[i, 0], vertices[j, 1] - vertices[i, 1]
                    if ex * (py - vertices[i, 1]) - ey * (px - vertices[i, 0]) < 0.0:
                        inside = False
                    d = point_segment_distance(px, py, vertices[i, 0], vertices[i, 1], ex, ey)
                    edge = min(edge, d)
                best = min(best, -edge if inside else edge)
            for k in range(segments.shape[0]):
                ax, ay = segments[k, 0], segments[k, 1]
                d = point_segment_distance(px, py, ax, ay, segments[k, 2] - ax, segments[k, 3] - ay)
                best = min(best, d)
            out[iy, ix] = best


def clearance_field(
    layout: Layout, lattice: pf.Lattice, walls: bool | None = None
) -> NDArray[np.float64]:
    """Signed distance [m] from each cell centre to the layout's nearest static obstacle.

    Discs count by their rim, convex polygons as filled (negative inside), the boundary
    walls (``layout.walls`` unless ``walls`` says otherwise) as segments. Movers are
    ignored. ``inf`` where there is no obstacle at all.

    Args:
        layout: A scenario layout (``circles``, ``polygons``, ``wall_segments()``).
        lattice: Where to sample.
        walls: Include the boundary walls; default ``layout.walls``.

    Returns:
        ``(ny, nx)`` float64.
    """
    walls = layout.walls if walls is None else walls
    polys = [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 2) for p in layout.polygons]
    vertices = np.vstack(polys) if polys else np.zeros((0, 2))
    starts = np.cumsum([0] + [len(p) for p in polys]).astype(np.int64)
    segs = layout.wall_segments() if walls else np.zeros((0, 4))
    out = np.empty((lattice.ny, lattice.nx))
    _clearance_kernel(
        float(lattice.x_min),
        float(lattice.y_min),
        float(lattice.cell),
        np.ascontiguousarray(layout.circles, dtype=np.float64).reshape(-1, 3),
        vertices,
        starts,
        np.ascontiguousarray(segs, dtype=np.float64).reshape(-1, 4),
        out,
    )
    return out


class GroundTruthRoute(NamedTuple):
    """A shortest collision-free route on a layout's ground truth."""

    length: float
    """Length of the taut route from start to goal [m]; ``inf`` when there is none."""
    points: NDArray[np.float64]
    """``(m, 2)`` world vertices (x, y) from the start to the goal; empty without a route."""


def shortest_path(
    layout: Layout,
    radius: float,
    cell: float = 0.25,
    start: tuple[float, float] | None = None,
    goal: tuple[float, float] | None = None,
    walls: bool | None = None,
) -> GroundTruthRoute:
    """Shortest route of a disc of ``radius`` on the layout's static obstacles.

    The layout is rasterised (:func:`clearance_field`) on a lattice of side ``cell``
    over its bounds; cells whose centre lies within ``radius`` of an obstacle are
    impassable; the 8-connected Dijkstra route (unit step costs) is pulled taut
    (:func:`carnav_env.pathfinding.shortcut`); the start and goal points take the place of
    their cells' centres (so the route is exact to within the cells' size).

    Args:
        layout: The scenario layout (ground truth).
        radius: Inflation radius, e.g. half the car's width plus a margin [m].
        cell: Lattice cell [m].
        start: Start point; default the layout's start.
        goal: Goal point; default the layout's target.
        walls: Include the boundary walls; default ``layout.walls``.

    Returns:
        :class:`GroundTruthRoute` (length ``inf`` when the goal is unreachable).
    """
    lat = pf.Lattice.covering(layout.bounds, cell, margin=2.0 * cell)
    start = tuple(layout.start[:2]) if start is None else start
    goal = tuple(layout.target) if goal is None else goal
    clear = clearance_field(layout, lat, walls)
    blocked = clear <= radius
    sr, sc = lat.cell_of(*start)
    gr, gc = lat.cell_of(*goal)
    none = GroundTruthRoute(math.inf, np.zeros((0, 2)))
    if not (lat.contains(sr, sc) and lat.contains(gr, gc)) or blocked[sr, sc] or blocked[gr, gc]:
        return none
    cost = np.where(blocked, np.inf, 1.0)
    nav = pf.navigation_function(cost, [[gr, gc, 0.0]], cell)
    cells = pf.extract_path(nav, (sr, sc))
    if len(cells) == 0:
        return none
    taut = pf.shortcut(blocked, cells)
    pts = np.vstack([start, lat.centres(taut[1:-1]), goal])
    return GroundTruthRoute(pf.path_length(pts), pts)


__all__ = ["clearance_field", "GroundTruthRoute", "shortest_path"]
