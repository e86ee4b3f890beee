"""The occupancy grid's compiled entry points (docs/ALGORITHMS.md §2.1–2.3).

They work on a :class:`~carnav_env.grid_storage.GridState` (every array the compiled
code reads and writes, its storage described in :mod:`carnav_env.grid_storage`, whose
names are re-exported here); :data:`GRID_PARAMS` names the blocks of its packed
constants. The entry points :func:`integrate_scan`, :func:`read_crop` and
:func:`sample_map` take a state and are what :class:`carnav_env.grid.OccupancyGrid`
and the perception pipeline's one-call step both run, so neither needs to know how
the grid stores its cells.

Hot parts are numba kernels (``cache=True``, no fastmath).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from carnav_env.grid_storage import (
    GRID_PARAMS,
    NORMALISATION_CODE,
    SINGLE_TILE_CELLS,
    TILE,
    TILE_CELLS,
    TILE_SHIFT,
    GridState,
    cell_slot,
    tile_base,
    tile_shape,
    tile_shifts,
    tiles_for,
)

_LAT = GRID_PARAMS.start("lattice")
_EXT = GRID_PARAMS.start("extent")
_WIN = GRID_PARAMS.start("window")
_LOG = GRID_PARAMS.start("logodds")
_CNT = GRID_PARAMS.start("counting")
_MODE = GRID_PARAMS.start("mode")
_RES = GRID_PARAMS.start("reserve")


# --------------------------------------------------------------------------- helpers
# Plain calls, not numba IR inlining: LLVM inlines them all the same, and numba's
# inliner made the grid walk's cold compile about 2 s slower.
@numba.njit(cache=True, nogil=True)
def _in_window(ix, iy, x_min, y_min, cell, px, py, c, s, hx, hy, off):
    # docs/ALGORITHMS.md §2.2 membership of the centre of cell (ix, iy).
    cx = x_min + (ix + 0.5) * cell - px
    cy = y_min + (iy + 0.5) * cell - py
    return abs(c * cx + s * cy - off) <= hx and abs(-s * cx + c * cy) <= hy


@numba.njit(cache=True, nogil=True)
def _clip_box(a0, da, a_lo, a_hi, b0, db, b_lo, b_hi, t0, t1):
    # Liang–Barsky: the part [t0, t1] of a0 + t·da, b0 + t·db inside the box; empty
    # (t0 >= t1) when the box is empty or missed.
    if a_lo >= a_hi or b_lo >= b_hi:
        return 1.0, 0.0
    for j in range(4):
        if j == 0:
            p, q = -da, a0 - a_lo
        elif j == 1:
            p, q = da, a_hi - a0
        elif j == 2:
            p, q = -db, b0 - b_lo
        else:
            p, q = db, b_hi - b0
        if p == 0.0:
            if q < 0.0:
                return 1.0, 0.0
        else:
            r = q / p
            if p < 0.0:
                if r > t0:
                    t0 = r
            elif r < t1:
                t1 = r
    return t0, t1


@numba.njit(cache=True, nogil=True)
def _dda_axis(g0, dg, i0):
    # Amanatides–Woo along one axis, in cells: the step (±1 or 0), the parameter
    # span of one cell and the parameter of the first boundary crossed, from start
    # g0 (in cell i0) over the extent dg.
    if dg > 0.0:
        td = 1.0 / dg
        return 1, td, (i0 + 1 - g0) * td
    if dg < 0.0:
        td = -1.0 / dg
        return -1, td, (g0 - i0) * td
    return 0, np.inf, np.inf


@numba.njit(cache=True, nogil=True)
def _seen_byte(cf, b, min_seen, min_returns):
    # round(255·P) of the cell whose counts start at cf[b], P = hits/seen under the
    # ``seen`` normalisation (exactly as OccupancyGrid.probability, then as the crop).
    u = np.uint64(b)  # unsigned indices: no negative-index wrap test (see integrate_scan)
    n = cf[u + np.uint64(1)]
    if n >= min_seen and cf[u + np.uint64(2)] >= min_returns:
        return np.uint8(np.rint(255.0 * np.float64(np.float32(cf[u] / n))))
    return np.uint8(0)


# --------------------------------------------------------------------------- update
@numba.njit(cache=True, nogil=True)
def integrate_scan(state, x, y, c, s, ox, oy, pts, free):
    """Integrate one scan into ``state`` (§2.3 steps 2–4); K += 1.

    Only cells whose centre lies in the local window at (x, y, θ) change; their tiles
    get storage on the first write. The pool must have the ``reserve`` of
    :data:`GRID_PARAMS` free (see the return value). Compiles both walks (one row-major
    tile, TILE × TILE tiles); a caller that knows its storage runs
    :func:`integrate_scan_as`, which compiles one.

    Args:
        state: A :class:`GridState` (or the same arrays as a plain tuple).
        x: Car-centre x placing the local window [m].
        y: Car-centre y [m].
        c: cos θ of the car's heading.
        s: sin θ.
        ox: Scanner x, the start of every beam [m].
        oy: Scanner y [m].
        pts: ``(K, 2)`` world points of the returns [m].
        free: ``(F, 2)`` world endpoints of the no-echo beams [m].

    Returns:
        True when fewer than ``reserve`` tiles are left free: the caller must grow the
        pool (:meth:`carnav_env.grid.OccupancyGrid.ensure_capacity`) before the next scan.
    """
    if state[0].size == 1:
        return integrate_scan_as(state, x, y, c, s, ox, oy, pts, free, False)
    return integrate_scan_as(state, x, y, c, s, ox, oy, pts, free, True)


@numba.njit(cache=True, nogil=True)
def integrate_scan_as(state, x, y, c, s, ox, oy, pts, free, tiled):
    """:func:`integrate_scan` for one storage kind: ``tiled`` = the state has several tiles.

    Pass ``tiled`` as a constant from compiled code (``OccupancyGrid.tiled`` picks the
    caller): numba then compiles this once per value, each with only its walk — a
    single row-major tile with storage at slot 0 (cell slot ``(iy << sx) + ix``: no
    tile lookups, no crossings), or TILE × TILE-cell tiles (constant shifts and masks)
    that get storage on first write. A state of the other kind raises ValueError.
    """
    tile_index, cf, lf, pf, scans, tiles, params = state
    sx, sy, _, _, tile_cells = tile_shape(params)
    if tiled:
        if tile_index.size == 1 or sx != TILE_SHIFT or sy != TILE_SHIFT:
            raise ValueError("integrate_scan: tiles of a multi-tile extent must be TILE square")
    else:
        if tile_index.size != 1:
            raise ValueError("integrate_scan_as: tiled=False needs a single-tile state")
        if tile_index[0, 0] < 0:  # one row-major tile: storage at slot 0 from the first scan
            if lf.shape[0] < tile_cells:
                raise ValueError("integrate_scan: the state has no storage for its tile")
            tile_index[0, 0] = 0
            tiles[0] = 1
    # Slots are indexed as unsigned integers: numba then drops the negative-index
    # wrap test of every access, which pays for the tile bookkeeping.
    scans[0] += 1
    scan = scans[0]
    if tiled:
        sx_t = TILE_SHIFT
        sy_t = TILE_SHIFT
        mask_x = TILE - 1
        mask_y = TILE - 1
        tile_cells = TILE_CELLS
    else:
        sx_t, sy_t, mask_x, mask_y, tile_cells = tile_shape(params)
    capacity = lf.shape[0] // tile_cells
    # Scalars unpacked once and the arrays used flat: several times faster.
    x_min = params[_LAT]
    y_min = params[_LAT + 1]
    cell = params[_LAT + 2]
    nx = int(params[_EXT])
    ny = int(params[_EXT + 1])
    x_max = x_min + nx * cell
    y_max = y_min + ny * cell
    px = x
    py = y
    half_x = params[_WIN]
    half_y = params[_WIN + 1]
    off = params[_WIN + 2]
    whx = half_x + 1e-9
    why = half_y + 1e-9
    l_occ = params[_LOG]
    l_free = params[_LOG + 1]
    l_clip = params[_LOG + 2]
    min_seen = int(params[_CNT])
    min_returns = int(params[_CNT + 1])
    hit_mark = np.int32(2 * scan + 1)
    free_mark = np.int32(2 * scan)
    # Phase 1: the cells holding a return (hits and seen at most once per scan).
    for k in range(pts.shape[0]):
        ix = int(math.floor((pts[k, 0] - x_min) / cell))
        iy = int(math.floor((pts[k, 1] - y_min) / cell))
        if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
            continue
        if not _in_window(ix, iy, x_min, y_min, cell, px, py, c, s, whx, why, off):
            continue
        base = tile_base(tile_index, tiles, capacity, ix, iy, sx_t, sy_t) if tiled else 0
        if base < 0:
            continue
        j = np.uint64(base + ((iy & mask_y) << sx_t) + (ix & mask_x))
        b = np.uint64(4) * j
        cf[b + np.uint64(2)] += 1
        if cf[b + np.uint64(3)] != hit_mark:
            cf[b + np.uint64(3)] = hit_mark
            cf[b] += 1
            cf[b + np.uint64(1)] += 1
            v = lf[j] + l_occ
            lf[j] = v if v < l_clip else l_clip
        pf[j] = _seen_byte(cf, b, min_seen, min_returns)
    # Phase 2: free space along every beam (Amanatides–Woo), clipped (Liang–Barsky)
    # to the window inflated by 0.75 cell and to the grid; the membership test
    # then decides per cell.
    qx0 = c * (ox - px) + s * (oy - py) - off
    qy0 = -s * (ox - px) + c * (oy - py)
    hx = half_x + 0.75 * cell
    hy = half_y + 0.75 * cell
    shx = half_x - 0.7072 * cell
    shy = half_y - 0.7072 * cell
    # The fast path's margins (m): far above rounding, far below a cell.
    fx = shx - 1e-6
    fy = shy - 1e-6
    g_lo_x = x_min + 1e-6
    g_hi_x = x_max - 1e-6
    g_lo_y = y_min + 1e-6
    g_hi_y = y_max - 1e-6
    inner_start = abs(qx0) < fx and abs(qy0) < fy and g_lo_x < ox < g_hi_x and g_lo_y < oy < g_hi_y
    n_pts = pts.shape[0]
    start_base = -1
    for k in range(n_pts + free.shape[0]):
        is_hit = k < n_pts
        if is_hit:
            ex = pts[k, 0]
            ey = pts[k, 1]
        else:
            ex = free[k - n_pts, 0]
            ey = free[k - n_pts, 1]
        dx = ex - ox
        dy = ey - oy
        dqx = c * dx + s * dy
        dqy = -s * dx + c * dy
        if (
            inner_start
            and abs(qx0 + dqx) < fx
            and abs(qy0 + dqy) < fy
            and (g_lo_x < ex < g_hi_x and g_lo_y < ey < g_hi_y)
        ):
            # Both ends well inside the shrunk window and the grid: the clips below
            # would return exactly (0, 1) for all three boxes.
            t0 = 0.0
            t1 = 1.0
            ua = 0.0
            ub = 1.0
        else:
            t0, t1 = _clip_box(qx0, dqx, -hx, hx, qy0, dqy, -hy, hy, 0.0, 1.0)
            t0, t1 = _clip_box(ox, dx, x_min, x_max, oy, dy, y_min, y_max, t0, t1)
            if t0 >= t1:
                continue
            # Where the beam runs inside the window shrunk by a cell half-diagonal, every
            # cell it crosses has its centre inside the window: no membership test there.
            ua, ub = _clip_box(qx0, dqx, -shx, shx, qy0, dqy, -shy, shy, 0.0, 1.0)
            ua = (ua - t0) / (t1 - t0)
            ub = (ub - t0) / (t1 - t0)
        whole = t1 >= 1.0
        if t0 <= 0.0:
            gx0 = (ox - x_min) / cell
            gy0 = (oy - y_min) / cell
        else:
            gx0 = (ox + t0 * dx - x_min) / cell
            gy0 = (oy + t0 * dy - y_min) / cell
        if whole:
            gx1 = (ex - x_min) / cell
            gy1 = (ey - y_min) / cell
        else:
            gx1 = (ox + t1 * dx - x_min) / cell
            gy1 = (oy + t1 * dy - y_min) / cell
        ix = int(math.floor(gx0))
        iy = int(math.floor(gy0))
        ixe = int(math.floor(gx1))
        iye = int(math.floor(gy1))
        sx, tdx, tmx = _dda_axis(gx0, gx1 - gx0, ix)
        sy, tdy, tmy = _dda_axis(gy0, gy1 - gy0, iy)
        nsteps = abs(ixe - ix) + abs(iye - iy)
        if is_hit and whole:
            nsteps -= 1  # the end cell is the hit cell, already counted
        u_in = 0.0
        # The cell's place in its tile (lx, ly; slot offset lo) follows the steps; the
        # tile's first slot (base) is looked up at the first write after entering it.
        lx = ix & mask_x if tiled else ix
        ly = iy & mask_y if tiled else iy
        lo = (ly << sx_t) + lx
        row = sy << sx_t
        # A beam clipped nowhere near its start begins in the scanner's cell: that
        # tile's first slot is looked up once per scan (start_base), not per beam.
        from_scanner = t0 <= 0.0
        base = (start_base if from_scanner else -1) if tiled else 0
        for _ in range(nsteps + 1):
            u_out = tmx if tmx < tmy else tmy
            if (
                0 <= ix < nx
                and 0 <= iy < ny
                and (
                    (u_in >= ua and u_out <= ub)
                    or _in_window(ix, iy, x_min, y_min, cell, px, py, c, s, whx, why, off)
                )
            ):
                if base < 0:
                    base = tile_base(tile_index, tiles, capacity, ix, iy, sx_t, sy_t)
                    if from_scanner:
                        start_base = base
                if base >= 0:
                    j = np.uint64(base + lo)
                    b = np.uint64(4) * j
                    if cf[b + np.uint64(3)] < free_mark:  # not yet hit or traversed in this scan
                        cf[b + np.uint64(3)] = free_mark
                        cf[b + np.uint64(1)] += 1
                        v = lf[j] + l_free
                        lf[j] = v if v > -l_clip else -l_clip
                        if cf[b] > 0:
                            pf[j] = _seen_byte(cf, b, min_seen, min_returns)
            u_in = u_out
            if tmx < tmy:
                ix += sx
                lx += sx
                tmx += tdx
                if tiled and lx & ~mask_x:  # into the next tile along x
                    lx &= mask_x
                    lo = (ly << sx_t) + lx
                    base = -1
                    from_scanner = False
                else:
                    lo += sx
            else:
                iy += sy
                ly += sy
                tmy += tdy
                if tiled and ly & ~mask_y:  # into the next tile along y
                    ly &= mask_y
                    lo = (ly << sx_t) + lx
                    base = -1
                    from_scanner = False
                else:
                    lo += row
    total = tile_index.shape[0] * tile_index.shape[1]
    return capacity < total and capacity - tiles[0] < int(params[_RES])


# --------------------------------------------------------------------------- reads
@numba.njit(cache=True, nogil=True, inline="always")
def _probability(cf, lf, j, mode, min_seen, min_returns, scans):
    # P of the cell at slot j (j < 0: a tile without storage, all counts 0) exactly as
    # OccupancyGrid.probability: float64 maths, then float32.
    hits = 0
    seen = 0
    rets = 0
    lo = np.float32(0.0)
    if j >= 0:
        hits = cf[4 * j]
        seen = cf[4 * j + 1]
        rets = cf[4 * j + 2]
        lo = lf[j]
    p = np.float32(0.0)
    if mode == 0:
        if seen >= min_seen and rets >= min_returns:
            p = np.float32(hits / seen)
    elif mode == 1:
        if scans > 0 and rets >= min_returns:
            p = np.float32(min(hits / scans, 1.0))
    else:
        p = np.float32(1.0 - 1.0 / (1.0 + math.exp(np.float64(lo))))
    return p


@numba.njit(cache=True, nogil=True)
def sample_map(state, x, y, c, s, x0, y0, mode, out_u8, out_f):
    """Sample P on an egocentric lattice (nearest cell), as :meth:`OccupancyGrid.probability`.

    Sample ``(r, q)`` sits at body ``(x0 + (q + 0.5)·cell, y0 + (r + 0.5)·cell)`` of
    the pose (x, y, θ) with ``c = cos θ``, ``s = sin θ``. Writes uint8 round(255·P)
    into ``out_u8`` ``(1, R, C)`` when it has rows, else float32 P into ``out_f``
    ``(R, C)``; P per cell in float64 maths, then float32; outside the grid P is that
    of an unknown cell (0, or 0.5 under ``logodds``).

    Args:
        state: A :class:`GridState` (or the same arrays as a plain tuple).
        x: Pose x [m].
        y: Pose y [m].
        c: cos θ.
        s: sin θ.
        x0: Body x of the lattice's first sample edge [m].
        y0: Body y of the lattice's first sample edge [m].
        mode: Normalisation code (:data:`NORMALISATION_CODE`).
        out_u8: ``(1, R, C)`` uint8 output, or ``(1, 0, 0)`` for float output.
        out_f: ``(R, C)`` float32 output (used when ``out_u8`` has no rows).
    """
    tile_index, cf, lf, _, scans_arr, _, params = state
    x_min = params[_LAT]
    y_min = params[_LAT + 1]
    cell = params[_LAT + 2]
    nx = int(params[_EXT])
    ny = int(params[_EXT + 1])
    sx, sy, _, _, _ = tile_shape(params)
    min_seen = int(params[_CNT])
    min_returns = int(params[_CNT + 1])
    scans = scans_arr[0]
    inv = 1.0 / cell
    to_u8 = out_u8.shape[1] > 0
    rows = out_u8.shape[1] if to_u8 else out_f.shape[0]
    cols = out_u8.shape[2] if to_u8 else out_f.shape[1]
    xb0 = x0 + 0.5 * cell
    for r in range(rows):
        yb = y0 + (r + 0.5) * cell
        bx = x + c * xb0 - s * yb - x_min
        by = y + s * xb0 + c * yb - y_min
        for q in range(cols):
            ix = int(math.floor((bx + c * cell * q) * inv))
            iy = int(math.floor((by + s * cell * q) * inv))
            p = np.float32(0.0)
            if 0 <= ix < nx and 0 <= iy < ny:
                j = cell_slot(tile_index, ix, iy, sx, sy)
                p = _probability(cf, lf, j, mode, min_seen, min_returns, scans)
            elif mode == 2:
                p = np.float32(0.5)
            if to_u8:
                out_u8[0, r, q] = np.uint8(np.rint(255.0 * np.float64(p)))
            else:
                out_f[r, q] = p


@numba.njit(cache=True, nogil=True)
def read_crop(state, x, y, c, s, out):
    """The egocentric ``(1, S, S)`` uint8 crop at pose (x, y, θ), nearest cell.

    In the grid's own normalisation, as :meth:`carnav_env.grid.OccupancyGrid.crop`.

    Args:
        state: A :class:`GridState` (or the same arrays as a plain tuple).
        x: Pose x [m].
        y: Pose y [m].
        c: cos θ.
        s: sin θ.
        out: ``(1, S, S)`` uint8 output.
    """
    if state[0].size == 1:
        done = read_seen_crop_as(state, x, y, c, s, out, False)
    else:
        done = read_seen_crop_as(state, x, y, c, s, out, True)
    if done:
        return
    cell = state[6][_LAT + 2]
    h = -0.5 * out.shape[1] * cell
    no_f32 = np.empty((0, 0), dtype=np.float32)
    sample_map(state, x, y, c, s, h, h, int(state[6][_MODE]), out, no_f32)


@numba.njit(cache=True, nogil=True)
def read_seen_crop_as(state, x, y, c, s, out, tiled):
    """:func:`read_crop` of a grid under ``seen`` normalisation, for one storage kind.

    ``tiled`` as in :func:`integrate_scan_as` (a constant from compiled code: one
    gather compiled per kind). Under another normalisation nothing is written and
    False returned: the caller then runs :func:`read_crop`, so a caller that needs
    only ``seen`` never compiles :func:`sample_map`.

    Returns:
        True when ``out`` holds the crop.
    """
    # The crop of sample_map under ``seen``, read from the cached bytes p8: same
    # sample positions, same arithmetic. A row whose two ends lie inside the grid
    # (with a margin far above rounding) has every sample inside: no bounds tests.
    tile_index, _, _, p8, _, _, params = state
    if int(params[_MODE]) != 0:
        return False
    x_min = params[_LAT]
    y_min = params[_LAT + 1]
    cell = params[_LAT + 2]
    nx = int(params[_EXT])
    ny = int(params[_EXT + 1])
    sx, sy, _, _, _ = tile_shape(params)
    # A single tile (a small extent, docs/ALGORITHMS.md §2.1) is row-major: slot
    # (iy << sx) + ix, no tile lookup per sample; before the first scan it has no
    # storage and every sample is unknown. Several tiles are TILE × TILE cells.
    single = not tiled
    if single and tile_index.size != 1:
        raise ValueError("read_seen_crop_as: tiled=False needs a single-tile state")
    if single and tile_index[0, 0] < 0:
        out[:] = 0
        return True
    if tiled and (tile_index.size == 1 or sx != TILE_SHIFT or sy != TILE_SHIFT):
        raise ValueError("read_crop: tiles of a multi-tile extent must be TILE square")
    inv = 1.0 / cell
    rows = out.shape[1]
    cols = out.shape[2]
    of = out.reshape(rows * cols)
    x0 = -0.5 * out.shape[1] * cell
    y0 = x0
    xb0 = x0 + 0.5 * cell
    last = cols - 1
    for r in range(rows):
        yb = y0 + (r + 0.5) * cell
        bx = x + c * xb0 - s * yb - x_min
        by = y + s * xb0 + c * yb - y_min
        gx0 = bx * inv
        gy0 = by * inv
        gx1 = (bx + c * cell * last) * inv
        gy1 = (by + s * cell * last) * inv
        o = r * cols
        inside = (
            min(gx0, gx1) > 1e-6
            and max(gx0, gx1) < nx - 1e-6
            and min(gy0, gy1) > 1e-6
            and max(gy0, gy1) < ny - 1e-6
        )
        if inside and single:
            for q in range(cols):
                ix = int((bx + c * cell * q) * inv)
                iy = int((by + s * cell * q) * inv)
                of[o + q] = p8[np.uint64((iy << sx) + ix)]
        elif inside:
            for q in range(cols):
                ix = int((bx + c * cell * q) * inv)
                iy = int((by + s * cell * q) * inv)
                t = tile_index[np.uint64(iy >> TILE_SHIFT), np.uint64(ix >> TILE_SHIFT)]
                v = np.uint8(0)
                if t >= 0:
                    j = t * TILE_CELLS + ((iy & (TILE - 1)) << TILE_SHIFT) + (ix & (TILE - 1))
                    v = p8[np.uint64(j)]
                of[o + q] = v
        else:
            for q in range(cols):
                ix = int(math.floor((bx + c * cell * q) * inv))
                iy = int(math.floor((by + s * cell * q) * inv))
                v = np.uint8(0)
                if 0 <= ix < nx and 0 <= iy < ny:
                    j = cell_slot(tile_index, ix, iy, sx, sy)
                    if j >= 0:
                        v = p8[j]
                of[o + q] = v
    return True


@numba.njit(cache=True, nogil=True)
def window_origin(state, x, y, size):
    """The window of ``size`` × ``size`` cells around the cell holding world point (x, y).

    Returns:
        ``(ix0, iy0, x0, y0)``: the grid cell of the window's lower-left cell (may lie
        outside the extent) and the world position of its lower-left corner [m]; the
        cell holding (x, y) is window cell ``(size // 2, size // 2)``.
    """
    params = state[6]
    x_min = params[_LAT]
    y_min = params[_LAT + 1]
    cell = params[_LAT + 2]
    half = size // 2
    ix0 = int(math.floor((x - x_min) / cell)) - half
    iy0 = int(math.floor((y - y_min) / cell)) - half
    return ix0, iy0, x_min + ix0 * cell, y_min + iy0 * cell


@numba.njit(cache=True, nogil=True)
def read_window(state, ix0, iy0, out):
    """A world-aligned window of the ``seen`` byte map: ``out[r, q]`` = cell ``(ix0 + q, iy0 + r)``.

    Values are round(255·P) under ``seen`` normalisation (those of the crop); row r
    runs north (+y), column q east (+x). Cells never seen, and cells outside the
    grid's extent, read 0. Copies tile by tile: O(size²), a few µs for 128 × 128.

    Args:
        state: A :class:`GridState` (or the same arrays as a plain tuple).
        ix0: Grid column of ``out[:, 0]`` (any integer).
        iy0: Grid row of ``out[0, :]`` (any integer).
        out: ``(H, W)`` C-contiguous uint8 output.
    """
    tile_index, _, _, p8, _, _, params = state
    nx = int(params[_EXT])
    ny = int(params[_EXT + 1])
    sx, sy, _, mask_y, _ = tile_shape(params)
    rows = out.shape[0]
    cols = out.shape[1]
    of = out.reshape(rows * cols)
    # The window's rows and columns inside the extent: [r_lo, r_hi) × [q_lo, q_hi).
    q_lo = min(max(-ix0, 0), cols)
    q_hi = max(min(nx - ix0, cols), q_lo)
    r_lo = min(max(-iy0, 0), rows)
    r_hi = max(min(ny - iy0, rows), r_lo)
    if q_lo >= q_hi:
        r_hi = r_lo
    # Unsigned indices below: no negative-index wrap test, so the copies vectorise.
    for r in range(rows):
        o = r * cols
        if r < r_lo or r >= r_hi:
            for q in range(cols):
                of[np.uint64(o + q)] = 0
            continue
        for q in range(q_lo):
            of[np.uint64(o + q)] = 0
        for q in range(q_hi, cols):
            of[np.uint64(o + q)] = 0
        iy = iy0 + r
        ty = iy >> sy
        row_off = (iy & mask_y) << sx
        for tx in range((ix0 + q_lo) >> sx, ((ix0 + q_hi - 1) >> sx) + 1):
            t = tile_index[np.uint64(ty), np.uint64(tx)]
            qa = max(q_lo, (tx << sx) - ix0)
            qb = min(q_hi, ((tx + 1) << sx) - ix0)
            if t >= 0:  # copy this tile's part of the row
                src = (t << (sx + sy)) + row_off + ix0 - (tx << sx)
                for q in range(qa, qb):
                    of[np.uint64(o + q)] = p8[np.uint64(src + q)]
            else:  # a tile never written: unknown
                for q in range(qa, qb):
                    of[np.uint64(o + q)] = 0


@numba.njit(cache=True, nogil=True)
def read_window_at(state, x, y, out):
    """:func:`window_origin` then :func:`read_window` in one call, ``out`` ``(M, M)``.

    Returns:
        ``(ix0, iy0, x0, y0)`` of :func:`window_origin` for ``size = M``.
    """
    ix0, iy0, x0, y0 = window_origin(state, x, y, out.shape[0])
    read_window(state, ix0, iy0, out)
    return ix0, iy0, x0, y0


@numba.njit(cache=True, nogil=True)
def dense_field(state, field, out):
    """One per-cell field over the whole extent into ``out`` ``(ny, nx)`` (C-contiguous).

    ``field``: 0 hits, 1 seen, 2 returns (``out`` int32), 3 log-odds (float32), 4 the
    ``seen`` bytes (uint8); cells of tiles without storage read 0. Copies tile by tile.
    """
    tile_index, cf, lf, p8, _, _, params = state
    nx = int(params[_EXT])
    ny = int(params[_EXT + 1])
    sx, sy, _, _, _ = tile_shape(params)
    of = out.reshape(nx * ny)
    of[:] = 0
    for ty in range(tile_index.shape[0]):
        h = min(1 << sy, ny - (ty << sy))
        for tx in range(tile_index.shape[1]):
            t = tile_index[ty, tx]
            if t < 0:
                continue
            w = min(1 << sx, nx - (tx << sx))
            for ly in range(h):
                o = ((ty << sy) + ly) * nx + (tx << sx)
                j = (t << (sx + sy)) + (ly << sx)
                for lx in range(w):
                    # Unsigned indices: no negative-index wrap test (see read_window).
                    d = np.uint64(o + lx)
                    if field < 3:
                        of[d] = cf[np.uint64(4 * (j + lx) + field)]
                    elif field == 3:
                        of[d] = lf[np.uint64(j + lx)]
                    else:
                        of[d] = p8[np.uint64(j + lx)]


__all__ = [
    "NORMALISATION_CODE",
    "TILE_SHIFT",
    "TILE",
    "TILE_CELLS",
    "SINGLE_TILE_CELLS",
    "GRID_PARAMS",
    "GridState",
    "tile_shifts",
    "tiles_for",
    "integrate_scan",
    "integrate_scan_as",
    "sample_map",
    "read_crop",
    "read_seen_crop_as",
    "window_origin",
    "read_window",
    "read_window_at",
    "dense_field",
]
