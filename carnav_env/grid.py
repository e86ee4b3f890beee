"""Occupancy grids (ALGORITHMS §2.1–2.4): the global grid, its local window, the crop.

A fixed global grid (:class:`GridSpec`, origin at the lower-left corner) and a local
window that moves and rotates with the vehicle (``centred`` or ``forward``, §2.2).
Each scan updates, for the cells whose centre is inside the window (§2.2 membership
test): ``hits`` (cells with a return), ``seen`` (hit cells plus cells traversed by a
beam, Amanatides–Woo) and clipped log-odds, each at most once per cell per scan
(§2.3 steps 2–4), plus the paper's per-return occurrence count ``returns``.
:meth:`OccupancyGrid.probability` gives the "probability of occurrence" as
``hits/seen`` (``seen ≥ N_min``), ``hits/K`` (paper-literal ``scans``) or
``1 − 1/(1 + e^ℓ)`` (``logodds``); thresholding labels obstacle cells and
:meth:`OccupancyGrid.clusters` groups them (8-connectivity, §2.4 option B).

Hot parts are numba kernels (``cache=True``, no fastmath); the perception pipeline
(:mod:`carnav_env.perception`) calls them from its own compiled step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from carnav_env.config import GridConfig
from carnav_env.validate import check, finite, positive

if TYPE_CHECKING:
    from carnav_env.perception import ScanPoints

MAX_GRID_CELLS = 16_000_000
"""Largest global grid accepted (about 320 MB of per-cell state) [cells]."""

NORMALISATION_CODE = {"seen": 0, "scans": 1, "logodds": 2}
"""Compiled-kernel code of each probability normalisation."""


# --------------------------------------------------------------------------- grid geometry
@dataclass(frozen=True)
class GridSpec:
    """Geometry of the fixed global grid (ALGORITHMS §2.1).

    Cell ``(ix, iy)`` covers ``[x_min + ix·c, x_min + (ix+1)·c) × [y_min + iy·c, …)``;
    arrays are indexed ``[iy, ix]`` (row = iy, y up).
    """

    x_min: float
    """x of the lower-left (south-west) corner [m]."""
    y_min: float
    """y of the lower-left corner [m]."""
    cell: float
    """Cell size c [m]."""
    nx: int
    """Number of columns (along x)."""
    ny: int
    """Number of rows (along y)."""

    def __post_init__(self) -> None:
        finite("GridSpec", x_min=self.x_min, y_min=self.y_min)
        positive("GridSpec", cell=self.cell)
        for name in ("nx", "ny"):
            v = getattr(self, name)
            ok = isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1
            check(ok, "GridSpec", name, v, "must be an integer >= 1")
        if self.nx * self.ny > MAX_GRID_CELLS:
            raise ValueError(
                f"GridSpec.nx={self.nx!r} × ny={self.ny!r} is invalid: more than "
                f"{MAX_GRID_CELLS} cells; use a larger cell or smaller bounds"
            )

    @classmethod
    def covering(cls, bounds: tuple[float, float, float, float], grid_cfg: GridConfig) -> GridSpec:
        """The grid covering ``bounds`` (x_min, y_min, x_max, y_max) plus ``grid_cfg.margin``."""
        x0, y0, x1, y1 = (float(v) for v in bounds)
        if not (all(math.isfinite(v) for v in (x0, y0, x1, y1)) and x1 > x0 and y1 > y0):
            raise ValueError(f"bounds={bounds!r} must be finite (x_min, y_min, x_max, y_max)")
        m, c = grid_cfg.margin, grid_cfg.cell
        nx = max(1, math.ceil((x1 - x0 + 2 * m) / c - 1e-9))
        ny = max(1, math.ceil((y1 - y0 + 2 * m) / c - 1e-9))
        return cls(x0 - m, y0 - m, c, nx, ny)

    @property
    def x_max(self) -> float:
        """Right edge x_max = x_min + nx·c [m]."""
        return self.x_min + self.nx * self.cell

    @property
    def y_max(self) -> float:
        """Top edge y_max = y_min + ny·c [m]."""
        return self.y_min + self.ny * self.cell

    @property
    def shape(self) -> tuple[int, int]:
        """Array shape ``(ny, nx)``."""
        return (self.ny, self.nx)

    def index(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Cell indices ``(ix, iy)`` = floor((p − p_min)/c) of world points (may be outside)."""
        ix = np.floor((np.asarray(x, dtype=np.float64) - self.x_min) / self.cell)
        iy = np.floor((np.asarray(y, dtype=np.float64) - self.y_min) / self.cell)
        return ix.astype(np.int64), iy.astype(np.int64)

    def centre(
        self, ix: ArrayLike, iy: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World centres of cells ``(ix, iy)`` [m]."""
        cx = self.x_min + (np.asarray(ix, dtype=np.float64) + 0.5) * self.cell
        cy = self.y_min + (np.asarray(iy, dtype=np.float64) + 0.5) * self.cell
        return cx, cy


def _window_params(pose: ArrayLike, cfg: GridConfig) -> tuple[float, ...]:
    x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise ValueError(f"pose={pose!r} must be finite")
    off = 0.5 * cfg.local_length if cfg.placement == "forward" else 0.0
    return x, y, math.cos(th), math.sin(th), 0.5 * cfg.local_length, 0.5 * cfg.local_width, off


# --------------------------------------------------------------------------- grid kernels
@numba.njit(cache=True, nogil=True, inline="always")
def _in_window(ix, iy, x_min, y_min, cell, px, py, c, s, hx, hy, off):
    # ALGORITHMS §2.2 membership of the centre of cell (ix, iy).
    cx = x_min + (ix + 0.5) * cell - px
    cy = y_min + (iy + 0.5) * cell - py
    return abs(c * cx + s * cy - off) <= hx and abs(-s * cx + c * cy) <= hy


@numba.njit(cache=True, nogil=True, inline="always")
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


@numba.njit(cache=True, nogil=True, inline="always")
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


@numba.njit(cache=True, nogil=True, inline="always")
def _seen_byte(cf, b, min_seen, min_returns):
    # round(255·P) of the cell whose counts start at cf[b], P = hits/seen under the
    # ``seen`` normalisation (exactly as OccupancyGrid.probability, then as the crop).
    n = cf[b + 1]
    if n >= min_seen and cf[b + 2] >= min_returns:
        return np.uint8(np.rint(255.0 * np.float64(np.float32(cf[b] / n))))
    return np.uint8(0)


@numba.njit(cache=True, nogil=True)
def _update_kernel(counts, logodds, p8, gp, wp, lp, min_seen, min_returns, origin, pts, free, scan):  # noqa: D103,E501
    # counts (ny, nx, 4) int32: [..., 0] hits (scans with a return), 1 seen (scans that
    # hit or traversed the cell), 2 returns (every return), 3 stamp = 2·scan + hit flag.
    # p8 (ny, nx) uint8 caches round(255·P) under ``seen`` for the crop; it changes only
    # where a cell with hits changes. gp = (x_min, y_min, cell); wp = window (px, py,
    # cos θ, sin θ, L_x/2, L_y/2, o_x); lp = (l_occ, l_free, l_clip). The arrays are
    # used flat (cell j = iy·nx + ix) and scalars unpacked once: several times faster.
    ny = counts.shape[0]
    nx = counts.shape[1]
    cf = counts.reshape(ny * nx * 4)
    lf = logodds.reshape(ny * nx)
    pf = p8.reshape(ny * nx)
    x_min = gp[0]
    y_min = gp[1]
    cell = gp[2]
    x_max = x_min + nx * cell
    y_max = y_min + ny * cell
    px = wp[0]
    py = wp[1]
    c = wp[2]
    s = wp[3]
    whx = wp[4] + 1e-9
    why = wp[5] + 1e-9
    off = wp[6]
    l_occ = lp[0]
    l_free = lp[1]
    l_clip = lp[2]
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
        j = iy * nx + ix
        b = 4 * j
        cf[b + 2] += 1
        if cf[b + 3] != hit_mark:
            cf[b + 3] = hit_mark
            cf[b] += 1
            cf[b + 1] += 1
            v = lf[j] + l_occ
            lf[j] = v if v < l_clip else l_clip
        pf[j] = _seen_byte(cf, b, min_seen, min_returns)
    # Phase 2: free space along every beam (Amanatides–Woo), clipped (Liang–Barsky)
    # to the window inflated by 0.75 cell and to the grid; the membership test
    # then decides per cell.
    ox = origin[0]
    oy = origin[1]
    qx0 = c * (ox - px) + s * (oy - py) - off
    qy0 = -s * (ox - px) + c * (oy - py)
    hx = wp[4] + 0.75 * cell
    hy = wp[5] + 0.75 * cell
    shx = wp[4] - 0.7072 * cell
    shy = wp[5] - 0.7072 * cell
    # The fast path's margins (m): far above rounding, far below a cell.
    fx = shx - 1e-6
    fy = shy - 1e-6
    g_lo_x = x_min + 1e-6
    g_hi_x = x_max - 1e-6
    g_lo_y = y_min + 1e-6
    g_hi_y = y_max - 1e-6
    inner_start = abs(qx0) < fx and abs(qy0) < fy and g_lo_x < ox < g_hi_x and g_lo_y < oy < g_hi_y
    n_pts = pts.shape[0]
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
        j = iy * nx + ix
        row = sy * nx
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
                b = 4 * j
                if cf[b + 3] < free_mark:  # not yet hit or traversed in this scan
                    cf[b + 3] = free_mark
                    cf[b + 1] += 1
                    v = lf[j] + l_free
                    lf[j] = v if v > -l_clip else -l_clip
                    if cf[b] > 0:
                        pf[j] = _seen_byte(cf, b, min_seen, min_returns)
            u_in = u_out
            if tmx < tmy:
                ix += sx
                j += sx
                tmx += tdx
            else:
                iy += sy
                j += row
                tmy += tdy


@numba.njit(cache=True, nogil=True)
def _sample_kernel(counts, logodds, gp, sp, mode, min_seen, min_returns, scans, out_u8, out_f):  # noqa: D103,E501
    # sp = (px, py, cos θ, sin θ, x0_body, y0_body): sample (r, q) sits at body
    # (x0 + (q + 0.5)·cell, y0 + (r + 0.5)·cell), nearest global cell. Writes uint8
    # round(255·P) into out_u8 (1, R, C) when it has rows, else float32 P into out_f.
    # P per cell exactly as OccupancyGrid.probability (float64 maths, then float32).
    ny = counts.shape[0]
    nx = counts.shape[1]
    x_min = gp[0]
    y_min = gp[1]
    cell = gp[2]
    inv = 1.0 / cell
    to_u8 = out_u8.shape[1] > 0
    rows = out_u8.shape[1] if to_u8 else out_f.shape[0]
    cols = out_u8.shape[2] if to_u8 else out_f.shape[1]
    c = sp[2]
    s = sp[3]
    xb0 = sp[4] + 0.5 * cell
    for r in range(rows):
        yb = sp[5] + (r + 0.5) * cell
        bx = sp[0] + c * xb0 - s * yb - x_min
        by = sp[1] + s * xb0 + c * yb - y_min
        for q in range(cols):
            ix = int(math.floor((bx + c * cell * q) * inv))
            iy = int(math.floor((by + s * cell * q) * inv))
            p = np.float32(0.0)
            if 0 <= ix < nx and 0 <= iy < ny:
                if mode == 0:
                    n = counts[iy, ix, 1]
                    if n >= min_seen and counts[iy, ix, 2] >= min_returns:
                        p = np.float32(counts[iy, ix, 0] / n)
                elif mode == 1:
                    if scans > 0 and counts[iy, ix, 2] >= min_returns:
                        p = np.float32(min(counts[iy, ix, 0] / scans, 1.0))
                else:
                    p = np.float32(1.0 - 1.0 / (1.0 + math.exp(np.float64(logodds[iy, ix]))))
            elif mode == 2:
                p = np.float32(0.5)
            if to_u8:
                out_u8[0, r, q] = np.uint8(np.rint(255.0 * np.float64(p)))
            else:
                out_f[r, q] = p


@numba.njit(cache=True, nogil=True)
def _gather_kernel(p8, gp, sp, out):  # noqa: D103
    # The crop of _sample_kernel under ``seen``, read from the cached bytes p8: same
    # sample positions, same arithmetic. A row whose two ends lie inside the grid
    # (with a margin far above rounding) has every sample inside: no bounds tests.
    ny = p8.shape[0]
    nx = p8.shape[1]
    pf = p8.reshape(ny * nx)
    x_min = gp[0]
    y_min = gp[1]
    cell = gp[2]
    inv = 1.0 / cell
    rows = out.shape[1]
    cols = out.shape[2]
    of = out.reshape(rows * cols)
    c = sp[2]
    s = sp[3]
    xb0 = sp[4] + 0.5 * cell
    last = cols - 1
    for r in range(rows):
        yb = sp[5] + (r + 0.5) * cell
        bx = sp[0] + c * xb0 - s * yb - x_min
        by = sp[1] + s * xb0 + c * yb - y_min
        gx0 = bx * inv
        gy0 = by * inv
        gx1 = (bx + c * cell * last) * inv
        gy1 = (by + s * cell * last) * inv
        o = r * cols
        if (
            min(gx0, gx1) > 1e-6
            and max(gx0, gx1) < nx - 1e-6
            and min(gy0, gy1) > 1e-6
            and max(gy0, gy1) < ny - 1e-6
        ):
            for q in range(cols):
                ix = int((bx + c * cell * q) * inv)
                iy = int((by + s * cell * q) * inv)
                of[o + q] = pf[iy * nx + ix]
        else:
            for q in range(cols):
                ix = int(math.floor((bx + c * cell * q) * inv))
                iy = int(math.floor((by + s * cell * q) * inv))
                v = np.uint8(0)
                if 0 <= ix < nx and 0 <= iy < ny:
                    v = pf[iy * nx + ix]
                of[o + q] = v


# --------------------------------------------------------------------------- occupancy grid
class Cluster(NamedTuple):
    """A connected group of obstacle cells (ALGORITHMS §2.4 option B)."""

    cells: NDArray[np.int64]
    """``(n, 2)`` cell indices ``[ix, iy]``."""
    centres: NDArray[np.float64]
    """``(n, 2)`` world cell centres [m]."""
    centroid: NDArray[np.float64]
    """``(2,)`` mean of the cell centres [m]."""

    def nearest(self, point: ArrayLike) -> tuple[NDArray[np.float64], float]:
        """The cell centre nearest to ``point`` and its distance d_RO [m] (§2.4)."""
        d = np.hypot(*(self.centres - np.asarray(point, dtype=np.float64)[:2]).T)
        i = int(np.argmin(d))
        return self.centres[i].copy(), float(d[i])


class OccupancyGrid:
    """The global occupancy grid with its per-cell counts (ALGORITHMS §2.1–2.4).

    Attributes (views, do not write), all ``(ny, nx)``: ``hits`` (int32, scans with a
    return in the cell, §2.3 H_k), ``seen`` (int32, scans that hit or traversed it,
    V_k ∪ H_k), ``returns`` (int32, every return: the paper's occurrence count),
    ``logodds`` (float32, one update per cell per scan: ``l_occ`` if hit, else
    ``l_free`` if traversed, clipped); ``scans`` is the number K of scans
    integrated. Every statistic is kept, so every normalisation is available.

    Args:
        spec: Grid geometry.
        cfg: Window, counting, normalisation and threshold settings.
    """

    def __init__(self, spec: GridSpec, cfg: GridConfig) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"spec must be a GridSpec, got {spec!r}")
        if not isinstance(cfg, GridConfig):
            raise ValueError(f"cfg must be a GridConfig, got {cfg!r}")
        self.spec = spec
        self.cfg = cfg
        self._counts = np.zeros((spec.ny, spec.nx, 4), dtype=np.int32)
        self.logodds = np.zeros(spec.shape, dtype=np.float32)
        # round(255·P) under ``seen`` per cell, kept by the update for a fast crop.
        self._p8 = np.zeros(spec.shape, dtype=np.uint8)
        self.scans = 0
        self._gp = np.array([spec.x_min, spec.y_min, spec.cell])
        self._lp = np.array([cfg.logodds_occ, cfg.logodds_free, cfg.logodds_clip])

    @property
    def hits(self) -> NDArray[np.int32]:
        """Occurrence counts ``(ny, nx)``: scans with at least one return in the cell."""
        return self._counts[:, :, 0]

    @property
    def seen(self) -> NDArray[np.int32]:
        """Observation counts ``(ny, nx)`` (scans that hit or traversed the cell)."""
        return self._counts[:, :, 1]

    @property
    def returns(self) -> NDArray[np.int32]:
        """Laser returns per cell ``(ny, nx)`` (the paper's occurrence value, Fig. 6)."""
        return self._counts[:, :, 2]

    def reset(self) -> None:
        """Zero every count (K = 0)."""
        self._counts[:] = 0
        self.logodds[:] = 0.0
        self._p8[:] = 0
        self.scans = 0

    def update(self, scan: ScanPoints, pose: ArrayLike) -> None:
        """Integrate one scan (§2.3): hits, free-space traversal, log-odds; K += 1.

        Only cells whose centre lies in the local window at ``pose`` change.

        Args:
            scan: The scan in world coordinates (:func:`scan_to_world`).
            pose: Car-centre pose (x, y, θ) that places the local window.
        """
        pts = np.ascontiguousarray(scan.points, dtype=np.float64).reshape(-1, 2)
        free = np.ascontiguousarray(scan.free_ends, dtype=np.float64).reshape(-1, 2)
        origin = np.ascontiguousarray(scan.origin, dtype=np.float64).reshape(2)
        if not (np.isfinite(pts).all() and np.isfinite(free).all() and np.isfinite(origin).all()):
            raise ValueError("OccupancyGrid.update: scan contains non-finite coordinates")
        self._update(pts, free, origin, np.array(_window_params(pose, self.cfg)))

    def _update(self, pts, free, origin, wp) -> None:
        self.scans += 1
        _update_kernel(
            self._counts,
            self.logodds,
            self._p8,
            self._gp,
            wp,
            self._lp,
            self.cfg.min_seen,
            self.cfg.min_returns,
            origin,
            pts,
            free,
            self.scans,
        )

    def _mode(self, normalisation: str | None) -> int:
        norm = self.cfg.normalisation if normalisation is None else normalisation
        if norm not in NORMALISATION_CODE:
            raise ValueError(f"normalisation={norm!r} must be 'seen', 'scans' or 'logodds'")
        return NORMALISATION_CODE[norm]

    def probability(self, normalisation: str | None = None) -> NDArray[np.float32]:
        """Probability of occurrence P ``(ny, nx)`` float32 (§2.3), a fresh array.

        Cost O(nx·ny): about 20–60 µs for 160 × 160 cells.

        Args:
            normalisation: ``seen`` (hits/seen where seen ≥ ``min_seen``, else 0),
                ``scans`` (hits/K) or ``logodds`` (1 − 1/(1 + e^ℓ)); default from the
                config. Under ``seen`` and ``scans`` a cell with fewer than
                ``min_returns`` returns has P = 0.
        """
        mode = self._mode(normalisation)
        hits = self.hits.astype(np.float64)
        enough = self.returns >= self.cfg.min_returns
        if mode == 0:
            seen = self.seen
            out = np.zeros(self.spec.shape)
            ok = (seen >= self.cfg.min_seen) & enough
            out[ok] = hits[ok] / seen[ok]
            return out.astype(np.float32)
        if mode == 1:
            if self.scans == 0:
                return np.zeros(self.spec.shape, dtype=np.float32)
            return np.where(enough, np.minimum(hits / self.scans, 1.0), 0.0).astype(np.float32)
        return (1.0 - 1.0 / (1.0 + np.exp(self.logodds.astype(np.float64)))).astype(np.float32)

    def threshold(self, normalisation: str | None = None) -> float:
        """The obstacle threshold in force: ``logodds_threshold`` for log-odds, else τ."""
        mode = self._mode(normalisation)
        return self.cfg.logodds_threshold if mode == 2 else self.cfg.threshold

    def obstacle_mask(
        self, threshold: float | None = None, normalisation: str | None = None
    ) -> NDArray[np.bool_]:
        """Cells labelled as obstacles, ``P ≥ threshold`` ``(ny, nx)`` (§2.3)."""
        tau = self.threshold(normalisation) if threshold is None else float(threshold)
        if not 0.0 < tau <= 1.0:
            raise ValueError(f"threshold={threshold!r} must be in (0, 1]")
        return self.probability(normalisation) >= np.float32(tau)

    def clusters(
        self,
        threshold: float | None = None,
        normalisation: str | None = None,
        max_extent: float | None = None,
    ) -> list[Cluster]:
        """Connected components (8-connectivity) of the obstacle mask (§2.4 option B).

        Args:
            threshold: Obstacle threshold; default from the config.
            normalisation: Probability normalisation; default from the config.
            max_extent: Split clusters into square tiles of this side [m] so that
                large non-convex clusters stay close to the convexity assumption
                of the potential field; ``None`` keeps them whole.

        Returns:
            Clusters in scan order of their first cell (row-major from the bottom).
        """
        if max_extent is not None and not (math.isfinite(max_extent) and max_extent > 0):
            raise ValueError(f"max_extent={max_extent!r} must be > 0")
        labels, n = ndimage.label(self.obstacle_mask(threshold, normalisation), np.ones((3, 3)))
        out: list[Cluster] = []
        if n == 0:
            return out
        iy, ix = np.nonzero(labels)
        lab = labels[iy, ix]
        order = np.argsort(lab, kind="stable")
        iy, ix, lab = iy[order], ix[order], lab[order]
        splits = np.flatnonzero(np.diff(lab)) + 1
        for gx, gy in zip(np.split(ix, splits), np.split(iy, splits), strict=True):
            groups = [(gx, gy)]
            if max_extent is not None:
                tile = max(1, int(max_extent // self.spec.cell))
                key = ((gx - gx.min()) // tile) * (gy.max() + 1) + (gy - gy.min()) // tile
                groups = [(gx[key == k], gy[key == k]) for k in np.unique(key)]
            for cx_i, cy_i in groups:
                cells = np.stack([cx_i, cy_i], axis=1).astype(np.int64)
                centres = np.stack(self.spec.centre(cx_i, cy_i), axis=1)
                out.append(Cluster(cells, centres, centres.mean(axis=0)))
        return out

    def in_window(self, pose: ArrayLike) -> NDArray[np.bool_]:
        """Cells whose centre lies in the local window at ``pose`` ``(ny, nx)`` (§2.2)."""
        px, py, c, s, hx, hy, off = _window_params(pose, self.cfg)
        cx, cy = self.spec.centre(np.arange(self.spec.nx), np.arange(self.spec.ny))
        dx, dy = cx[None, :] - px, cy[:, None] - py
        qx, qy = c * dx + s * dy - off, -s * dx + c * dy
        return (np.abs(qx) <= hx + 1e-9) & (np.abs(qy) <= hy + 1e-9)

    def _sample(self, pose, rows, cols, x0, y0, normalisation, to_u8):
        x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            raise ValueError(f"pose={pose!r} must be finite")
        sp = np.array([x, y, math.cos(th), math.sin(th), x0, y0])
        mode = self._mode(normalisation)
        u8 = np.zeros((1, rows, cols) if to_u8 else (1, 0, 0), dtype=np.uint8)
        if to_u8 and mode == 0:
            _gather_kernel(self._p8, self._gp, sp, u8)
            return u8
        f = np.zeros((0, 0) if to_u8 else (rows, cols), dtype=np.float32)
        _sample_kernel(
            self._counts,
            self.logodds,
            self._gp,
            sp,
            mode,
            self.cfg.min_seen,
            self.cfg.min_returns,
            self.scans,
            u8,
            f,
        )
        return u8 if to_u8 else f

    def crop(
        self, pose: ArrayLike, size: int | None = None, normalisation: str | None = None
    ) -> NDArray[np.uint8]:
        """Egocentric ``(1, S, S)`` uint8 crop, value round(255·P), nearest cell.

        Crop cell ``(r, c)`` is centred at body ``x_b = (c + 0.5 − S/2)·cell``
        (forward), ``y_b = (r + 0.5 − S/2)·cell`` (left) of ``pose`` (the convention
        of :mod:`carnav_env.observation`); outside the global grid P is that of an
        unknown cell (0, or 0.5 under ``logodds``).

        Args:
            pose: Car-centre pose (x, y, θ), normally the estimated one.
            size: Side S [cells]; default ``cfg.crop_size``.
            normalisation: Default from the config.

        Returns:
            A fresh uint8 array.
        """
        s = self.cfg.crop_size if size is None else int(size)
        if s < 1:
            raise ValueError(f"size={size!r} must be >= 1")
        h = -0.5 * s * self.spec.cell
        return self._sample(pose, s, s, h, h, normalisation, True)

    def local_view(self, pose: ArrayLike, normalisation: str | None = None) -> NDArray[np.float32]:
        """The local grid (§2.2) as P ``(rows, cols)``: rows to the left, columns forward.

        Sizes are ``round(local_width / cell)`` × ``round(local_length / cell)``;
        the window is centred on the car or ahead of it per ``placement``.
        """
        cfg, c = self.cfg, self.spec.cell
        rows = max(1, round(cfg.local_width / c))
        cols = max(1, round(cfg.local_length / c))
        x0 = 0.0 if cfg.placement == "forward" else -0.5 * cols * c
        return self._sample(pose, rows, cols, x0, -0.5 * rows * c, normalisation, False)


__all__ = ["MAX_GRID_CELLS", "NORMALISATION_CODE", "GridSpec", "Cluster", "OccupancyGrid"]
