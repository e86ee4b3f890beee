"""The occupancy grid's storage: tiles, their shape and cell slots (docs/ALGORITHMS.md §2.1).

The logical extent (nx × ny cells) is cut into tiles of ``2**sy`` rows × ``2**sx``
columns: :data:`TILE` × :data:`TILE` cells for a large extent, one row-major tile for
a small one (:func:`tile_shifts`). :class:`GridState` holds the tile index, the pool
of per-cell arrays and the packed constants (:data:`GRID_PARAMS`); the compiled
helpers :func:`tile_shape`, :func:`tile_base` and :func:`cell_slot` are how the
kernels of :mod:`carnav_env.grid_kernels` find a cell's slot.

The helpers are inlined into their callers, and numba's cache keys on the caller's
file only: a change here must touch :mod:`carnav_env.grid_kernels` (and
:mod:`carnav_env.perception`, whose one-call step inlines the kernels) too.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env.types import PackedLayout

NORMALISATION_CODE = {"seen": 0, "scans": 1, "logodds": 2}
"""Compiled-kernel code of each probability normalisation."""

TILE_SHIFT = 5
"""Tiles of a large extent are 2**TILE_SHIFT cells square."""
TILE = 1 << TILE_SHIFT
"""Side of a large extent's tile [cells] (32: 16 m at 0.5 m cells)."""
TILE_CELLS = TILE * TILE
"""Cells per tile of a large extent."""

GRID_PARAMS = PackedLayout(
    ("lattice", 3),
    ("extent", 2),
    ("window", 3),
    ("logodds", 3),
    ("counting", 2),
    ("mode", 1),
    ("reserve", 1),
    ("tile", 2),
)
"""Blocks of :attr:`GridState.params`: ``lattice`` (x_min, y_min, cell) [m], the
logical ``extent`` (nx, ny) [cells], ``window`` (L_x/2, L_y/2, o_x) of the local window
[m], ``logodds`` (l_occ, l_free, l_clip), ``counting`` (min_seen, min_returns),
``mode`` (the :data:`NORMALISATION_CODE`) and ``reserve``: the most tiles one scan can
touch (the window's bounding box), which the pool must have free before a scan;
``tile`` (log2 of the tile's width, log2 of its height) [cells]."""

_TILE = GRID_PARAMS.start("tile")


class GridState(NamedTuple):
    """Everything the compiled grid code reads and writes (arrays shared with the grid).

    The grid is tiled (docs/ALGORITHMS.md §2.1): the logical extent (nx × ny cells) is
    cut into tiles of ``2**sy`` rows × ``2**sx`` columns (``params`` block ``tile``),
    and a tile gets storage from the pool the first time a scan writes one of its
    cells; a cell of a tile without storage reads as never seen (all counts 0). Cell
    ``(ix, iy)`` of tile ``t`` lives at slot
    ``(t << (sx + sy)) + ((iy mod 2**sy) << sx) + (ix mod 2**sx)`` of the pool arrays.
    An extent of several tiles has :data:`TILE` × :data:`TILE`-cell tiles; a small one
    is a single tile (:func:`tile_shifts`), row-major with a power-of-two stride, that
    gets its storage (slot 0) at the first scan.

    numba types a plain tuple about 1 µs faster than a NamedTuple, so hot callers
    pass ``tuple(state)`` (:attr:`carnav_env.grid.OccupancyGrid.kernel_args`); the
    entry points take either.
    """

    tile_index: NDArray[np.int32]
    """``(nty, ntx)`` pool tile of each tile of the extent, −1 before its first write."""
    counts: NDArray[np.int32]
    """``(capacity·tile cells·4,)`` per cell slot: hits (scans with a return), seen
    (scans that hit or traversed it), returns (every return), stamp = 2·scan + hit flag."""
    logodds: NDArray[np.float32]
    """``(capacity·tile cells,)`` clipped log-odds per cell slot."""
    seen_bytes: NDArray[np.uint8]
    """``(capacity·tile cells,)`` round(255·P) under ``seen`` per cell slot (what the
    crop shows)."""
    scans: NDArray[np.int64]
    """``(1,)`` the number K of scans integrated."""
    tiles: NDArray[np.int64]
    """``(2,)`` tiles in use, and cell writes dropped for want of a free tile (0 when the
    caller keeps :data:`GRID_PARAMS` ``reserve`` tiles free, as the grid does)."""
    params: NDArray[np.float64]
    """Packed constants, blocks :data:`GRID_PARAMS`."""


SINGLE_TILE_CELLS = 256 * TILE_CELLS
"""Largest single tile [cells] (about 5.4 MB): an extent whose power-of-two padding
fits is stored as one tile (row-major), a larger one in :data:`TILE`-cell tiles."""


def tile_shifts(nx: int, ny: int) -> tuple[int, int]:
    """The tile shape ``(sx, sy)`` (log2 of width and height [cells]) of an extent.

    One tile when the extent padded to powers of two (at least :data:`TILE`) has at
    most :data:`SINGLE_TILE_CELLS` cells: a cell's slot is then ``(iy << sx) + ix``,
    the crop and the update need no tile lookups (docs/ALGORITHMS.md §2.1). Otherwise
    :data:`TILE` × :data:`TILE`-cell tiles that get storage on first write.
    """
    sx = max(TILE_SHIFT, (int(nx) - 1).bit_length())
    sy = max(TILE_SHIFT, (int(ny) - 1).bit_length())
    if 1 << (sx + sy) <= SINGLE_TILE_CELLS:
        return sx, sy
    return TILE_SHIFT, TILE_SHIFT


def tiles_for(n: int, shift: int = TILE_SHIFT) -> int:
    """Tiles of ``2**shift`` cells covering ``n`` cells along one axis."""
    return (n + (1 << shift) - 1) >> shift


@numba.njit(cache=True, nogil=True, inline="always")
def tile_base(tile_index, tiles, capacity, ix, iy, sx, sy):
    """First slot of the tile holding cell ``(ix, iy)`` (inside the extent).

    Gives the tile storage from the pool on its first write; −1 when the pool is full.
    """
    tx = np.uint64(ix >> sx)
    ty = np.uint64(iy >> sy)
    t = tile_index[ty, tx]
    if t < 0:
        if tiles[0] >= capacity:
            tiles[1] += 1
            return -1
        t = tiles[0]
        tiles[0] = t + 1
        tile_index[ty, tx] = t
    return t << (sx + sy)


@numba.njit(cache=True, nogil=True, inline="always")
def cell_slot(tile_index, ix, iy, sx, sy):
    """Pool slot of cell ``(ix, iy)`` (inside the extent), −1 if its tile has no storage."""
    t = tile_index[iy >> sy, ix >> sx]
    if t < 0:
        return -1
    return (t << (sx + sy)) + ((iy & ((1 << sy) - 1)) << sx) + (ix & ((1 << sx) - 1))


@numba.njit(cache=True, nogil=True, inline="always")
def tile_shape(params):
    """``(sx, sy, x mask, y mask, cells per tile)`` of the packed ``tile`` block."""
    sx = int(params[_TILE])
    sy = int(params[_TILE + 1])
    return sx, sy, (1 << sx) - 1, (1 << sy) - 1, 1 << (sx + sy)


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
    "tile_shape",
    "tile_base",
    "cell_slot",
]
