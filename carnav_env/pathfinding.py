"""Shortest paths on occupancy lattices (docs/ALGORITHMS.md §6.1): the global layer's maths.

Pure functions on arrays indexed ``[row, col]`` = ``[iy, ix]`` (row = +y, north; col = +x,
east), so they serve both the planner on the sensor-built map (``controllers.planning``)
and the checks on a layout's ground truth (:mod:`carnav_env.layout_routes`: solvability,
shortest paths for SPL):

* :func:`obstacle_distance` (Euclidean distance transform, ``scipy.ndimage``) and
  :func:`step_costs` inflate an occupancy mask: cells nearer than a lethal radius to an
  obstacle cell are forbidden (``inf``); within a soft radius the cost per metre grows
  quadratically, so routes keep their distance where the space allows.
* :func:`navigation_function` is Dijkstra's algorithm from the goal over the 8-connected
  lattice (compiled, binary heap), diagonal moves only between two passable orthogonal
  neighbours. Its value is the cost-to-go; every reachable cell but a source has a
  neighbour of strictly smaller value (its parent), so descending it never ends in a
  local minimum.
* :func:`astar` finds one such path from the car, with the straight-line distance as
  its (consistent) heuristic: the same optimum, found by expanding far fewer cells.
* :func:`extract_path` follows the parents to a source, :func:`shortcut` pulls the cell
  chain taut with line-of-sight checks (:func:`line_of_sight`), :func:`path_length`
  measures a polyline and :func:`first_contact` finds where one comes too close to an
  occupied cell (a route that a new obstacle blocks).
Hot loops are numba kernels (``cache=True``, no fastmath).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

SQRT2 = math.sqrt(2.0)

# 8-neighbourhood: (drow, dcol, step length in cells); orthogonal moves first.
_D_ROW = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_D_COL = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)
_D_LEN = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2])


class Lattice(NamedTuple):
    """A regular lattice of square cells.

    Cell ``[iy, ix]`` is centred at ``(x_min + (ix + ½)·cell, y_min + (iy + ½)·cell)``.
    """

    x_min: float
    """x of the lower-left corner [m]."""
    y_min: float
    """y of the lower-left corner [m]."""
    cell: float
    """Cell side [m]."""
    nx: int
    """Columns (along +x)."""
    ny: int
    """Rows (along +y)."""

    @classmethod
    def covering(
        cls, bounds: tuple[float, float, float, float], cell: float, margin: float = 0.0
    ) -> Lattice:
        """The lattice over ``bounds`` (x_min, y_min, x_max, y_max) grown by ``margin``."""
        x0, y0, x1, y1 = (float(v) for v in bounds)
        if not (cell > 0 and x1 > x0 and y1 > y0 and math.isfinite(x1 - x0 + y1 - y0)):
            raise ValueError(f"Lattice.covering: bad bounds={bounds!r} or cell={cell!r}")
        nx = max(1, math.ceil((x1 - x0 + 2 * margin) / cell - 1e-9))
        ny = max(1, math.ceil((y1 - y0 + 2 * margin) / cell - 1e-9))
        return cls(x0 - margin, y0 - margin, float(cell), nx, ny)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """``(row, col)`` of the cell containing the point (may lie outside the lattice)."""
        return (
            int(math.floor((y - self.y_min) / self.cell)),
            int(math.floor((x - self.x_min) / self.cell)),
        )

    def centres(self, cells: ArrayLike) -> NDArray[np.float64]:
        """World centres ``(n, 2)`` (x, y) of ``(n, 2)`` ``(row, col)`` cells [m]."""
        rc = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        return np.column_stack(
            (self.x_min + (rc[:, 1] + 0.5) * self.cell, self.y_min + (rc[:, 0] + 0.5) * self.cell)
        )

    def contains(self, row: int, col: int) -> bool:
        """Whether ``(row, col)`` is a cell of the lattice."""
        return 0 <= row < self.ny and 0 <= col < self.nx


# ------------------------------------------------------------------------- inflation
def obstacle_distance(occupied: NDArray[np.bool_], cell: float) -> NDArray[np.float64]:
    """Euclidean distance [m] from each cell centre to the nearest occupied cell centre.

    ``inf`` everywhere when nothing is occupied; 0 on occupied cells.
    """
    occ = np.asarray(occupied, dtype=bool)
    if not occ.any():
        return np.full(occ.shape, np.inf)
    return ndimage.distance_transform_edt(~occ, sampling=cell)


def step_costs(
    distance: NDArray[np.float64], lethal_radius: float, soft_radius: float, soft_weight: float
) -> NDArray[np.float64]:
    """Cost per metre of crossing each cell, from the distance to obstacles.

    ``inf`` where ``distance ≤ lethal_radius`` (the inflated footprint), 1 beyond
    ``soft_radius``, and ``1 + w·((r_s − d)/(r_s − r_l))²`` in between.

    Args:
        distance: Distance to the nearest obstacle [m] (:func:`obstacle_distance` or a
            :func:`clearance_field`).
        lethal_radius: r_l [m].
        soft_radius: r_s ≥ r_l [m].
        soft_weight: w ≥ 0.
    """
    if not (0.0 <= lethal_radius <= soft_radius and soft_weight >= 0.0):
        raise ValueError(
            f"step_costs: need 0 <= lethal_radius={lethal_radius!r} <= "
            f"soft_radius={soft_radius!r} and soft_weight={soft_weight!r} >= 0"
        )
    d = np.asarray(distance, dtype=np.float64)
    cost = np.ones(d.shape)
    if soft_radius > lethal_radius and soft_weight > 0.0:
        u = np.clip((soft_radius - d) / (soft_radius - lethal_radius), 0.0, 1.0)
        cost += soft_weight * u * u
    cost[d <= lethal_radius] = np.inf
    return cost


# ------------------------------------------------------------------ navigation function
@numba.njit(cache=True)
def _heap_push(keys, nodes, size, key, node):
    i = size
    keys[i], nodes[i] = key, node
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= keys[i]:
            break
        keys[p], keys[i] = keys[i], keys[p]
        nodes[p], nodes[i] = nodes[i], nodes[p]
        i = p
    return size + 1


@numba.njit(cache=True)
def _heap_pop(keys, nodes, size):
    key, node = keys[0], nodes[0]
    size -= 1
    keys[0], nodes[0] = keys[size], nodes[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        c = left
        if left + 1 < size and keys[left + 1] < keys[left]:
            c = left + 1
        if keys[i] <= keys[c]:
            break
        keys[c], keys[i] = keys[i], keys[c]
        nodes[c], nodes[i] = nodes[i], nodes[c]
        i = c
    return key, node, size


@numba.njit(cache=True)
def _dijkstra_kernel(cost, src_rows, src_cols, src_values, cell, d_row, d_col, d_len, dist, parent):  # noqa: D103,E501
    ny, nx = cost.shape
    n = ny * nx
    for i in range(n):
        dist.flat[i] = math.inf
        parent.flat[i] = -1
    cap = 8 * n + src_rows.shape[0] + 1
    keys = np.empty(cap)
    nodes = np.empty(cap, dtype=np.int64)
    size = 0
    for k in range(src_rows.shape[0]):
        r, c = src_rows[k], src_cols[k]
        if 0 <= r < ny and 0 <= c < nx and math.isfinite(cost[r, c]):
            v = src_values[k]
            if v < dist[r, c]:
                dist[r, c] = v
                size = _heap_push(keys, nodes, size, v, r * nx + c)
    done = np.zeros(n, dtype=np.bool_)
    while size > 0:
        key, node, size = _heap_pop(keys, nodes, size)
        if done[node]:
            continue
        done[node] = True
        r, c = node // nx, node % nx
        cc = cost[r, c]
        for k in range(8):
            rr, cn = r + d_row[k], c + d_col[k]
            if rr < 0 or rr >= ny or cn < 0 or cn >= nx:
                continue
            cn_cost = cost[rr, cn]
            if not math.isfinite(cn_cost):
                continue
            if k >= 4 and not (math.isfinite(cost[rr, c]) and math.isfinite(cost[r, cn])):
                continue  # no corner cutting
            nd = key + 0.5 * (cc + cn_cost) * d_len[k] * cell
            if nd < dist[rr, cn]:
                dist[rr, cn] = nd
                parent[rr, cn] = node
                size = _heap_push(keys, nodes, size, nd, rr * nx + cn)


class NavigationFunction(NamedTuple):
    """Cost-to-go over a lattice and the parent of each cell on its way to a source."""

    distance: NDArray[np.float64]
    """``(ny, nx)`` cost-to-go [m weighted by the step costs]; ``inf`` where unreachable."""
    parent: NDArray[np.int64]
    """``(ny, nx)`` flat index ``row·nx + col`` of the next cell; −1 at sources and
    unreachable cells."""


def navigation_function(
    cost: NDArray[np.float64], sources: ArrayLike, cell: float
) -> NavigationFunction:
    """Dijkstra's cost-to-go from the sources over the 8-connected lattice.

    A move between neighbours ``a → b`` costs ``½(cost_a + cost_b)·|ab|`` with |ab| one
    cell or √2 cells; a diagonal move needs both orthogonal cells passable (no corner
    cutting); cells with infinite cost are never entered.

    Args:
        cost: ``(ny, nx)`` cost per metre (:func:`step_costs`), ``inf`` = impassable.
        sources: ``(k, 3)`` rows ``(row, col, initial value)``: the goal cell with 0, or
            cells on the lattice's border with their remaining distance to a goal beyond
            it. Sources outside the lattice or on impassable cells are skipped.
        cell: Cell side [m].

    Returns:
        :class:`NavigationFunction`.
    """
    c = np.ascontiguousarray(cost, dtype=np.float64)
    src = np.asarray(sources, dtype=np.float64).reshape(-1, 3)
    dist = np.empty(c.shape)
    parent = np.empty(c.shape, dtype=np.int64)
    _dijkstra_kernel(
        c,
        src[:, 0].astype(np.int64),
        src[:, 1].astype(np.int64),
        np.ascontiguousarray(src[:, 2]),
        float(cell),
        _D_ROW,
        _D_COL,
        _D_LEN,
        dist,
        parent,
    )
    return NavigationFunction(dist, parent)


@numba.njit(cache=True)
def _astar_kernel(
    cost,
    src_rows,
    src_cols,
    src_g,
    term_rows,
    term_cols,
    term_cost,
    gx,
    gy,
    x0,
    y0,
    cell,
    d_row,
    d_col,
    d_len,
    g,
    parent,
):  # noqa: D103,E501
    ny, nx = cost.shape
    n = ny * nx
    for i in range(n):
        g.flat[i] = math.inf
        parent.flat[i] = -1
    tau = np.full(n, math.inf)
    for k in range(term_rows.shape[0]):
        tau[term_rows[k] * nx + term_cols[k]] = term_cost[k]
    cap = 8 * n + src_rows.shape[0] + term_rows.shape[0] + 2
    keys = np.empty(cap)
    nodes = np.empty(cap, dtype=np.int64)
    size = 0
    for k in range(src_rows.shape[0]):
        r, c = src_rows[k], src_cols[k]
        if 0 <= r < ny and 0 <= c < nx and math.isfinite(cost[r, c]) and src_g[k] < g[r, c]:
            g[r, c] = src_g[k]
            h = math.hypot(x0 + (c + 0.5) * cell - gx, y0 + (r + 0.5) * cell - gy)
            size = _heap_push(keys, nodes, size, src_g[k] + h, r * nx + c)
    done = np.zeros(n, dtype=np.bool_)
    best, end = math.inf, -1
    while size > 0:
        key, node, size = _heap_pop(keys, nodes, size)
        if node == n:  # the virtual goal behind every terminal cell
            return best, end
        if done[node]:
            continue
        done[node] = True
        r, c = node // nx, node % nx
        gn = g[r, c]
        if math.isfinite(tau[node]) and gn + tau[node] < best:
            best, end = gn + tau[node], node
            size = _heap_push(keys, nodes, size, best, n)
        cc = cost[r, c]
        for k in range(8):
            rr, cn = r + d_row[k], c + d_col[k]
            if rr < 0 or rr >= ny or cn < 0 or cn >= nx:
                continue
            cn_cost = cost[rr, cn]
            if not math.isfinite(cn_cost) or done[rr * nx + cn]:
                continue
            if k >= 4 and not (math.isfinite(cost[rr, c]) and math.isfinite(cost[r, cn])):
                continue  # no corner cutting
            nd = gn + 0.5 * (cc + cn_cost) * d_len[k] * cell
            if nd < g[rr, cn]:
                g[rr, cn] = nd
                parent[rr, cn] = node
                h = math.hypot(x0 + (cn + 0.5) * cell - gx, y0 + (rr + 0.5) * cell - gy)
                size = _heap_push(keys, nodes, size, nd + h, rr * nx + cn)
    return best, end


class SearchResult(NamedTuple):
    """A shortest path found by :func:`astar`."""

    cells: NDArray[np.int64]
    """``(n, 2)`` ``(row, col)`` from a start cell to a terminal cell; empty if none."""
    cost: float
    """Start value + path cost + the terminal cell's cost; ``inf`` when unreachable."""


def astar(
    cost: NDArray[np.float64],
    lattice: Lattice,
    starts: ArrayLike,
    terminals: ArrayLike,
    goal: tuple[float, float],
) -> SearchResult:
    """A* from start cells to terminal cells, over the moves of :func:`navigation_function`.

    Each terminal cell carries the cost of going on from it to ``goal`` (its straight-line
    distance for the goal's own cell, for cells near it and for border cells towards a goal
    beyond the lattice), so the search minimises start value + path cost + terminal cost.
    The heuristic, the straight-line distance from a cell centre to ``goal``, is
    consistent when every step cost is ≥ 1 per metre and every terminal cost is at least
    that distance, so the result is optimal (the same total as Dijkstra's algorithm).

    Args:
        cost: ``(ny, nx)`` cost per metre (≥ 1), ``inf`` = impassable.
        lattice: The lattice of ``cost`` (for the heuristic).
        starts: ``(k, 3)`` rows ``(row, col, initial value)``.
        terminals: ``(m, 3)`` rows ``(row, col, cost onwards to the goal)``.
        goal: Goal point (x, y) in the lattice's frame [m].

    Returns:
        :class:`SearchResult`.
    """
    c = np.ascontiguousarray(cost, dtype=np.float64)
    st = np.asarray(starts, dtype=np.float64).reshape(-1, 3)
    te = np.asarray(terminals, dtype=np.float64).reshape(-1, 3)
    ok = (te[:, 0] >= 0) & (te[:, 0] < c.shape[0]) & (te[:, 1] >= 0) & (te[:, 1] < c.shape[1])
    te = te[ok]
    g = np.empty(c.shape)
    parent = np.empty(c.shape, dtype=np.int64)
    total, end = _astar_kernel(
        c,
        st[:, 0].astype(np.int64),
        st[:, 1].astype(np.int64),
        np.ascontiguousarray(st[:, 2]),
        te[:, 0].astype(np.int64),
        te[:, 1].astype(np.int64),
        np.ascontiguousarray(te[:, 2]),
        float(goal[0]),
        float(goal[1]),
        float(lattice.x_min),
        float(lattice.y_min),
        float(lattice.cell),
        _D_ROW,
        _D_COL,
        _D_LEN,
        g,
        parent,
    )
    if end < 0:
        return SearchResult(np.zeros((0, 2), dtype=np.int64), math.inf)
    cells = extract_path(NavigationFunction(g, parent), divmod(int(end), c.shape[1]))
    return SearchResult(cells[::-1].copy(), float(total))


def border_sources(
    lattice: Lattice, goal: tuple[float, float], passable: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """Sources for :func:`navigation_function` that lead to ``goal``.

    Inside the lattice: the goal's cell with value 0. Outside: every border cell with its
    straight-line distance to the goal (the space beyond the border is taken as free).

    Args:
        lattice: The lattice planned on.
        goal: Goal (x, y) in the lattice's frame [m].
        passable: Optional ``(ny, nx)`` mask; border cells not passable are left out.

    Returns:
        ``(k, 3)`` rows ``(row, col, value)``.
    """
    r, c = lattice.cell_of(*goal)
    if lattice.contains(r, c):
        return np.array([[r, c, 0.0]])
    ny, nx = lattice.ny, lattice.nx
    rows = np.concatenate([np.zeros(nx), np.full(nx, ny - 1), np.arange(ny), np.arange(ny)])
    cols = np.concatenate([np.arange(nx), np.arange(nx), np.zeros(ny), np.full(ny, nx - 1)])
    rows, cols = rows.astype(np.int64), cols.astype(np.int64)
    if passable is not None:
        keep = np.asarray(passable, dtype=bool)[rows, cols]
        rows, cols = rows[keep], cols[keep]
    xy = lattice.centres(np.column_stack((rows, cols)))
    d = np.hypot(xy[:, 0] - goal[0], xy[:, 1] - goal[1])
    return np.column_stack((rows, cols, d))


# ------------------------------------------------------------------------ paths
@numba.njit(cache=True)
def _chain_kernel(parent, start, out):  # noqa: D103
    n = 0
    node = start
    while node >= 0 and n < out.shape[0]:
        out[n] = node
        n += 1
        node = parent.flat[node]
    return n


def extract_path(nav: NavigationFunction, start: tuple[int, int]) -> NDArray[np.int64]:
    """Cells ``(n, 2)`` ``(row, col)`` from ``start`` along the parents to a source.

    Empty when ``start`` is off the lattice or cannot reach a source.
    """
    ny, nx = nav.distance.shape
    r, c = start
    if not (0 <= r < ny and 0 <= c < nx) or not math.isfinite(nav.distance[r, c]):
        return np.zeros((0, 2), dtype=np.int64)
    out = np.empty(ny * nx, dtype=np.int64)
    n = _chain_kernel(nav.parent, r * nx + c, out)
    flat = out[:n]
    return np.column_stack((flat // nx, flat % nx))


@numba.njit(cache=True)
def _los_kernel(blocked, r0, c0, r1, c1):  # noqa: D103
    # Supercover walk (Amanatides–Woo over cell centres): every cell the segment touches.
    ny, nx = blocked.shape
    dr, dc = r1 - r0, c1 - c0
    steps_r, steps_c = abs(dr), abs(dc)
    sr = 1 if dr > 0 else -1
    sc = 1 if dc > 0 else -1
    r, c = r0, c0
    if r < 0 or r >= ny or c < 0 or c >= nx or blocked[r, c]:
        return False
    ir, ic = 0, 0
    while ir < steps_r or ic < steps_c:
        # Compare the crossing times of the next row and column boundaries.
        lhs = (2 * ir + 1) * steps_c
        rhs = (2 * ic + 1) * steps_r
        if lhs == rhs:  # through a corner: both neighbours must be free
            if blocked[r + sr, c] or blocked[r, c + sc]:
                return False
            r += sr
            c += sc
            ir += 1
            ic += 1
        elif lhs < rhs:
            r += sr
            ir += 1
        else:
            c += sc
            ic += 1
        if blocked[r, c]:
            return False
    return True


def line_of_sight(blocked: NDArray[np.bool_], a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether the segment between the centres of cells ``a`` and ``b`` meets no blocked cell.

    Every cell the segment passes through counts (a supercover walk); through a lattice
    corner both side cells must be free. Cells off the lattice count as blocked.
    """
    blk = np.ascontiguousarray(blocked, dtype=np.bool_)
    ny, nx = blk.shape
    if not (0 <= b[0] < ny and 0 <= b[1] < nx):
        return False
    return bool(_los_kernel(blk, int(a[0]), int(a[1]), int(b[0]), int(b[1])))


@numba.njit(cache=True)
def _shortcut_kernel(blocked, rows, cols, keep):  # noqa: D103
    n = rows.shape[0]
    keep[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        j = i + 1
        while j + 1 < n and _los_kernel(blocked, rows[i], cols[i], rows[j + 1], cols[j + 1]):
            j += 1
        keep[m] = j
        m += 1
        i = j
    return m


def shortcut(blocked: NDArray[np.bool_], cells: NDArray[np.int64]) -> NDArray[np.int64]:
    """Pull a cell chain taut: keep the vertices whose straight links see no blocked cell.

    From each kept vertex the chain is followed while its vertices stay in line of sight
    (:func:`line_of_sight`); the last such vertex is kept next. Every link of the result
    is collision-free on ``blocked`` (links between chain neighbours are moves of the
    chain) and, by the triangle inequality, the result is never longer than the chain.

    Args:
        blocked: ``(ny, nx)`` impassable cells.
        cells: ``(n, 2)`` ``(row, col)`` chain (e.g. :func:`extract_path`).

    Returns:
        ``(m, 2)`` ``(row, col)`` vertices, a subsequence of ``cells`` with both ends.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(cells) <= 2:
        return cells.copy()
    keep = np.empty(len(cells), dtype=np.int64)
    m = _shortcut_kernel(
        np.ascontiguousarray(blocked, dtype=np.bool_),
        np.ascontiguousarray(cells[:, 0]),
        np.ascontiguousarray(cells[:, 1]),
        keep,
    )
    return cells[keep[:m]]


def path_length(points: ArrayLike) -> float:
    """Length of a polyline ``(n, 2)`` [its units]."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0


@numba.njit(cache=True)
def _near_kernel(occupied, x0, y0, cell, points, radius, step, skip):  # noqa: D103
    ny, nx = occupied.shape
    k = int(math.ceil(radius / cell))
    r2 = radius * radius
    along = 0.0
    for i in range(points.shape[0] - 1):
        ax, ay = points[i, 0], points[i, 1]
        dx, dy = points[i + 1, 0] - ax, points[i + 1, 1] - ay
        length = math.hypot(dx, dy)
        n = max(1, int(math.ceil(length / step)))
        for j in range(n + 1):
            t = j / n
            s = along + t * length
            if s < skip:
                continue
            px, py = ax + t * dx, ay + t * dy
            c0 = int(math.floor((px - x0) / cell))
            r0 = int(math.floor((py - y0) / cell))
            for r in range(max(r0 - k, 0), min(r0 + k + 1, ny)):
                cy = y0 + (r + 0.5) * cell - py
                for c in range(max(c0 - k, 0), min(c0 + k + 1, nx)):
                    if occupied[r, c]:
                        cx = x0 + (c + 0.5) * cell - px
                        if cx * cx + cy * cy <= r2:
                            return s
        along += length
    return -1.0


def first_contact(
    occupied: NDArray[np.bool_],
    lattice: Lattice,
    points: ArrayLike,
    radius: float,
    skip: float = 0.0,
) -> float:
    """Arc length [m] of the first point of a polyline within ``radius`` of an occupied cell.

    The polyline is sampled every quarter cell; a sample is in contact when an occupied
    cell's centre lies within ``radius`` of it. Samples closer than ``skip`` to the
    polyline's start (along it) are not checked.

    Args:
        occupied: ``(ny, nx)`` occupied cells of ``lattice``.
        lattice: Where the cells lie.
        points: ``(n, 2)`` polyline vertices in the lattice's frame [m].
        radius: Contact radius [m].
        skip: Length of the unchecked head of the polyline [m].

    Returns:
        The arc length, or −1 when no sample is in contact.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return -1.0
    return float(
        _near_kernel(
            np.ascontiguousarray(occupied, dtype=np.bool_),
            float(lattice.x_min),
            float(lattice.y_min),
            float(lattice.cell),
            pts,
            float(radius),
            0.25 * float(lattice.cell),
            float(skip),
        )
    )


__all__ = [
    "Lattice",
    "obstacle_distance",
    "step_costs",
    "NavigationFunction",
    "navigation_function",
    "SearchResult",
    "astar",
    "border_sources",
    "extract_path",
    "line_of_sight",
    "shortcut",
    "path_length",
    "first_contact",
]
