"""Occupancy grids (docs/ALGORITHMS.md §2.1–2.4): the global grid, its local window, the crop.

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

Storage is tiled (docs/ALGORITHMS.md §2.1): the extent is cut into 32 × 32-cell tiles
that get memory when a scan first writes one of their cells, so a kilometre-scale
extent costs what the laser has reached (about 21 kB per tile), not its bounding box;
a small extent is one tile, row-major (:func:`~carnav_env.grid_kernels.tile_shifts`).
Values never depend on the extent beyond where beams are clipped at its edges.
:meth:`OccupancyGrid.window` reads a world-aligned window of the ``seen`` byte map, for
planners.

The compiled update and reads live in :mod:`carnav_env.grid_kernels`; they work on
the grid's public kernel state (:attr:`OccupancyGrid.state`), which is also what the
perception pipeline (:mod:`carnav_env.perception`) hands them from its own compiled step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from carnav_env.config import GridConfig
from carnav_env.grid_kernels import (
    GRID_PARAMS,
    NORMALISATION_CODE,
    TILE,
    TILE_CELLS,
    GridState,
    dense_field,
    integrate_scan,
    read_crop,
    read_window_at,
    sample_map,
    tile_shifts,
    tiles_for,
)
from carnav_env.types import ScanPoints
from carnav_env.validate import check, finite, positive

MAX_GRID_CELLS = 1 << 32
"""Largest logical extent accepted [cells] (its tile index then takes 16 MB; storage
grows with the tiles the laser reaches, about 21 kB per 32 × 32-cell tile)."""

BYTES_PER_CELL = 4 * 4 + 4 + 1
"""Storage of one cell: four int32 counts, a float32 log-odds and a byte."""
BYTES_PER_TILE = TILE_CELLS * BYTES_PER_CELL
"""Storage of one 32 × 32-cell tile (a large extent's)."""

_FARTHEST_CELL = float(1 << 40)
# A window centre farther than this from the grid [cells] is an error (the cell index
# must stay an exact integer).

DENSE_TILES = 256
"""Extents of at most this many tiles (about 5.4 MB) get storage for every tile at once."""


# --------------------------------------------------------------------------- grid geometry
@dataclass(frozen=True)
class GridSpec:
    """Geometry of the fixed global grid (docs/ALGORITHMS.md §2.1).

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


def _pose_trig(pose: ArrayLike) -> tuple[float, float, float, float]:
    x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise ValueError(f"pose={pose!r} must be finite")
    return x, y, math.cos(th), math.sin(th)


_NO_FLOAT = np.zeros((0, 0), dtype=np.float32)
_NO_BYTES = np.zeros((1, 0, 0), dtype=np.uint8)


# --------------------------------------------------------------------------- occupancy grid
class Cluster(NamedTuple):
    """A connected group of obstacle cells (docs/ALGORITHMS.md §2.4 option B)."""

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


class MapWindow(NamedTuple):
    """A world-aligned window of the ``seen`` byte map (:meth:`OccupancyGrid.window`)."""

    data: NDArray[np.uint8]
    """``(M, M)`` round(255·P) under ``seen`` (the crop's values); row = +y (north),
    column = +x (east); 0 where never seen or outside the grid's extent."""
    x0: float
    """World x of the window's lower-left corner (a cell edge of the grid) [m]."""
    y0: float
    """World y of the window's lower-left corner [m]."""
    cell: float
    """Cell size c [m]: ``data[r, q]`` covers ``[x0 + q·c, x0 + (q+1)·c) × [y0 + r·c, …)``."""
    ix0: int
    """Grid column of ``data[:, 0]`` (may lie outside the extent)."""
    iy0: int
    """Grid row of ``data[0, :]``."""


class OccupancyGrid:
    """The global occupancy grid with its per-cell counts (docs/ALGORITHMS.md §2.1–2.4).

    Per-cell statistics, each returned as a fresh ``(ny, nx)`` array over the whole
    extent: ``hits`` (int32, scans with a return in the cell, §2.3 H_k), ``seen``
    (int32, scans that hit or traversed it, V_k ∪ H_k), ``returns`` (int32, every
    return: the paper's occurrence count), ``logodds`` (float32, one update per cell
    per scan: ``l_occ`` if hit, else ``l_free`` if traversed, clipped); ``scans`` is
    the number K of scans integrated. Every statistic is kept, so every normalisation
    is available.

    Storage is tiled (:mod:`carnav_env.grid_kernels`, docs/ALGORITHMS.md §2.1): a
    32 × 32-cell tile gets memory when a scan first writes one of its cells, so a
    kilometre-scale extent costs what the laser has reached, not its bounding box.
    Extents of at most :data:`DENSE_TILES` tiles get every tile at once; one whose
    power-of-two padding fits :data:`~carnav_env.grid_kernels.SINGLE_TILE_CELLS` is a
    single row-major tile (no tile lookups in the crop and the update). For a large
    extent read a :meth:`window`, not the full-extent arrays.

    Args:
        spec: Grid geometry: the logical extent (cells outside it are never written
            and read as unknown).
        cfg: Window, counting, normalisation and threshold settings.
    """

    def __init__(self, spec: GridSpec, cfg: GridConfig) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"spec must be a GridSpec, got {spec!r}")
        if not isinstance(cfg, GridConfig):
            raise ValueError(f"cfg must be a GridConfig, got {cfg!r}")
        self.spec = spec
        self.cfg = cfg
        forward = cfg.placement == "forward"
        sx, sy = tile_shifts(spec.nx, spec.ny)
        self._tile_cells = 1 << (sx + sy)
        self._params = GRID_PARAMS.pack(
            lattice=(spec.x_min, spec.y_min, spec.cell),
            extent=(spec.nx, spec.ny),
            window=(
                0.5 * cfg.local_length,
                0.5 * cfg.local_width,
                0.5 * cfg.local_length if forward else 0.0,
            ),
            logodds=(cfg.logodds_occ, cfg.logodds_free, cfg.logodds_clip),
            counting=(cfg.min_seen, cfg.min_returns),
            mode=NORMALISATION_CODE[cfg.normalisation],
            reserve=self._reserve(spec, cfg),
            tile=(sx, sy),
        )
        self._tiles_shape = (tiles_for(spec.ny, sy), tiles_for(spec.nx, sx))
        total = self._tiles_shape[0] * self._tiles_shape[1]
        reserve = int(self._params[GRID_PARAMS.start("reserve")])
        self._initial = total if total <= DENSE_TILES else min(total, max(4 * reserve, 64))
        self._allocate(self._initial)

    @staticmethod
    def _reserve(spec: GridSpec, cfg: GridConfig) -> int:
        # Tiles one scan can touch: those meeting the bounding box of the local window
        # (whatever its heading), one cell of margin each side.
        half = math.hypot(0.5 * cfg.local_length, 0.5 * cfg.local_width) / spec.cell + 1.0
        per_axis = math.ceil(2.0 * half / TILE) + 1
        return per_axis * per_axis

    def _allocate(self, capacity: int, old: GridState | None = None) -> None:
        state = GridState(
            tile_index=np.full(self._tiles_shape, -1, dtype=np.int32),
            counts=np.zeros(capacity * self._tile_cells * 4, dtype=np.int32),
            logodds=np.zeros(capacity * self._tile_cells, dtype=np.float32),
            seen_bytes=np.zeros(capacity * self._tile_cells, dtype=np.uint8),
            scans=np.zeros(1, dtype=np.int64),
            tiles=np.zeros(2, dtype=np.int64),
            params=self._params,
        )
        if old is not None:  # keep every tile, in place: the same slots
            used = int(old.tiles[0]) * self._tile_cells
            state.tile_index[:] = old.tile_index
            state.counts[: 4 * used] = old.counts[: 4 * used]
            state.logodds[:used] = old.logodds[:used]
            state.seen_bytes[:used] = old.seen_bytes[:used]
            state.scans[:] = old.scans
            state.tiles[:] = old.tiles
        self._state = state
        self._args = tuple(state)

    @property
    def state(self) -> GridState:
        """The arrays the compiled entry points of :mod:`carnav_env.grid_kernels` take.

        A new object after :meth:`ensure_capacity` grows the pool: read it per use.
        """
        return self._state

    @property
    def kernel_args(self) -> tuple:
        """:attr:`state` as a plain tuple (numba dispatches it about 1 µs faster)."""
        return self._args

    @property
    def tiled(self) -> bool:
        """True for several TILE × TILE tiles, False for one row-major tile (§2.1).

        Fixed by the extent; compiled callers pass it as the ``tiled`` constant of
        :func:`~carnav_env.grid_kernels.integrate_scan_as` and
        :func:`~carnav_env.grid_kernels.read_seen_crop_as`.
        """
        return self._tiles_shape != (1, 1)

    @property
    def scans(self) -> int:
        """The number K of scans integrated."""
        return int(self._state.scans[0])

    @property
    def tiles_in_use(self) -> int:
        """Tiles that have storage (a scan wrote one of their cells; a single tile: a scan ran)."""
        return int(self._state.tiles[0])

    @property
    def capacity(self) -> int:
        """Tiles the pool holds now (it grows by doubling as the laser reaches new tiles)."""
        return self._state.logodds.shape[0] // self._tile_cells

    @property
    def nbytes(self) -> int:
        """Bytes of per-cell storage and tile index held now."""
        st = self._state
        return st.counts.nbytes + st.logodds.nbytes + st.seen_bytes.nbytes + st.tile_index.nbytes

    def ensure_capacity(self) -> None:
        """Grow the tile pool (doubling) so that the next scan finds its ``reserve`` free.

        :meth:`update` and the perception pipeline call this when
        :func:`~carnav_env.grid_kernels.integrate_scan` asks; it keeps every value.
        """
        st = self._state
        total = st.tile_index.size
        reserve = int(self._params[GRID_PARAMS.start("reserve")])
        need = int(st.tiles[0]) + reserve
        if self.capacity >= min(need, total):
            return
        self._allocate(min(total, max(2 * self.capacity, need)), st)

    def _dense(self, field: int, dtype: type) -> NDArray:
        out = np.empty(self.spec.shape, dtype=dtype)
        dense_field(self._args, field, out)
        return out

    @property
    def hits(self) -> NDArray[np.int32]:
        """Occurrence counts ``(ny, nx)``: scans with at least one return in the cell."""
        return self._dense(0, np.int32)

    @property
    def seen(self) -> NDArray[np.int32]:
        """Observation counts ``(ny, nx)`` (scans that hit or traversed the cell)."""
        return self._dense(1, np.int32)

    @property
    def returns(self) -> NDArray[np.int32]:
        """Laser returns per cell ``(ny, nx)`` (the paper's occurrence value, Fig. 6)."""
        return self._dense(2, np.int32)

    @property
    def logodds(self) -> NDArray[np.float32]:
        """Clipped log-odds per cell ``(ny, nx)``."""
        return self._dense(3, np.float32)

    @property
    def seen_bytes(self) -> NDArray[np.uint8]:
        """round(255·P) under ``seen`` per cell ``(ny, nx)``, kept by the update for the crop."""
        return self._dense(4, np.uint8)

    def reset(self) -> None:
        """Zero every count (K = 0) and release the tiles (back to the first pool size)."""
        st = self._state
        if self.capacity == self._initial:
            used = int(st.tiles[0]) * self._tile_cells
            st.tile_index[:] = -1
            st.counts[: 4 * used] = 0
            st.logodds[:used] = 0.0
            st.seen_bytes[:used] = 0
            st.scans[0] = 0
            st.tiles[:] = 0
        else:
            self._allocate(self._initial)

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
        x, y, c, s = _pose_trig(pose)
        if integrate_scan(self._args, x, y, c, s, float(origin[0]), float(origin[1]), pts, free):
            self.ensure_capacity()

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
        n = self.cfg.crop_size if size is None else int(size)
        if n < 1:
            raise ValueError(f"size={size!r} must be >= 1")
        mode = self._mode(normalisation)
        x, y, c, s = _pose_trig(pose)
        out = np.zeros((1, n, n), dtype=np.uint8)
        if mode == NORMALISATION_CODE[self.cfg.normalisation]:
            read_crop(self._args, x, y, c, s, out)
        else:
            h = -0.5 * n * self.spec.cell
            sample_map(self._args, x, y, c, s, h, h, mode, out, _NO_FLOAT)
        return out

    def window(
        self, centre: ArrayLike, size: int = 128, out: NDArray[np.uint8] | None = None
    ) -> MapWindow:
        """The world-aligned ``(size, size)`` window of the ``seen`` byte map around a point.

        Row = +y (north), column = +x (east); the lower-left corner lies on the grid's
        cell lattice, and the cell holding ``centre`` is ``data[size // 2, size // 2]``.
        Values are round(255·P) under ``seen`` normalisation, the crop's; cells never
        seen and cells outside the grid's extent read 0. Compiled planners call
        :func:`~carnav_env.grid_kernels.window_origin` and
        :func:`~carnav_env.grid_kernels.read_window` on :attr:`kernel_args` directly.

        Args:
            centre: World point (x, y) [m] (further entries, e.g. a heading, are ignored).
            size: Side M [cells], >= 1.
            out: Optional ``(size, size)`` uint8 buffer to fill (else a fresh array).
        """
        x, y = float(centre[0]), float(centre[1])  # type: ignore[index]
        spec = self.spec
        far = max(abs(x - spec.x_min), abs(y - spec.y_min)) / spec.cell
        if not far < _FARTHEST_CELL:  # also NaN and inf
            raise ValueError(f"centre={centre!r} must be finite and within 2**40 cells of the grid")
        if not (isinstance(size, (int, np.integer)) and size >= 1):
            raise ValueError(f"size={size!r} must be an integer >= 1")
        if out is None:
            out = np.empty((size, size), dtype=np.uint8)
        elif out.shape != (size, size) or out.dtype != np.uint8 or not out.flags.c_contiguous:
            raise ValueError(f"out must be a C-contiguous ({size}, {size}) uint8 array")
        ix0, iy0, x0, y0 = read_window_at(self._args, x, y, out)
        return MapWindow(out, x0, y0, self.spec.cell, ix0, iy0)

    def local_view(self, pose: ArrayLike, normalisation: str | None = None) -> NDArray[np.float32]:
        """The local grid (§2.2) as P ``(rows, cols)``: rows to the left, columns forward.

        Sizes are ``round(local_width / cell)`` × ``round(local_length / cell)``;
        the window is centred on the car or ahead of it per ``placement``.
        """
        cfg, c = self.cfg, self.spec.cell
        rows = max(1, round(cfg.local_width / c))
        cols = max(1, round(cfg.local_length / c))
        x0 = 0.0 if cfg.placement == "forward" else -0.5 * cols * c
        mode = self._mode(normalisation)
        x, y, cos_t, sin_t = _pose_trig(pose)
        out = np.zeros((rows, cols), dtype=np.float32)
        sample_map(self._args, x, y, cos_t, sin_t, x0, -0.5 * rows * c, mode, _NO_BYTES, out)
        return out


__all__ = [
    "MAX_GRID_CELLS",
    "BYTES_PER_CELL",
    "BYTES_PER_TILE",
    "DENSE_TILES",
    "NORMALISATION_CODE",
    "GridSpec",
    "Cluster",
    "MapWindow",
    "OccupancyGrid",
]
