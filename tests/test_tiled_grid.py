"""The tiled global grid: storage follows the laser, values do not depend on the extent,
and the world-aligned window reads the seen byte map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from carnav_env.config import CarNavConfig, GridConfig, LidarConfig
from carnav_env.grid import BYTES_PER_CELL, BYTES_PER_TILE, DENSE_TILES, GridSpec, OccupancyGrid
from carnav_env.grid_kernels import (
    GRID_PARAMS,
    TILE,
    integrate_scan,
    integrate_scan_as,
    read_crop,
    read_seen_crop_as,
    read_window,
    tile_shifts,
    window_origin,
)
from carnav_env.perception import PerceptionPipeline, scan_to_world
from carnav_env.raycast import WorldGeometry
from carnav_env.sensors import gnss_fix, imu_attitude, lidar_scan


def _route(n: int, rng: np.random.Generator) -> tuple[np.ndarray, WorldGeometry]:
    """Poses along a wiggly 440 m path from (0, 0) to the north-east, discs beside it."""
    s = np.linspace(0.0, 1.0, n)
    x = 330.0 * s + 12.0 * np.sin(9.0 * s)
    y = 290.0 * s - 16.0 * np.sin(5.0 * s)
    th = np.arctan2(np.gradient(y), np.gradient(x))
    along = rng.uniform(0.0, 1.0, 250)
    side = rng.choice([-1.0, 1.0], 250) * rng.uniform(2.5, 14.0, 250)
    cx = 330.0 * along + 12.0 * np.sin(9.0 * along) - side * 0.65
    cy = 290.0 * along - 16.0 * np.sin(5.0 * along) + side * 0.75
    circles = np.stack([cx, cy, rng.uniform(0.3, 1.2, 250)], axis=1)
    return np.stack([x, y, th], axis=1), WorldGeometry(circles=circles)


def _specs(cell: float) -> tuple[GridSpec, GridSpec, int, int]:
    """A bounded extent holding the route with 40 m to spare, and a much larger one on
    the same lattice; (dx, dy) = cell offset of the small one inside the large one."""
    small = GridSpec(-40.0, -60.0, cell, round(430 / cell), round(410 / cell))
    dx, dy = 1400, 1000
    large = GridSpec(small.x_min - dx * cell, small.y_min - dy * cell, cell, 3300, 2900)
    return small, large, dx, dy


def test_tiles_follow_the_laser_and_values_do_not_depend_on_the_extent():
    """Far from its edges, a grid over a much larger extent (storage grown tile by tile)
    holds exactly the counts of a small dense one; cells beyond are never written."""
    cfg = CarNavConfig(lidar=LidarConfig(n_beams=181, max_range=25.0))
    poses, world = _route(600, np.random.default_rng(0))
    small, large, dx, dy = _specs(cfg.grid.cell)
    a, b = OccupancyGrid(small, cfg.grid), OccupancyGrid(large, cfg.grid)
    total = math.ceil(large.nx / TILE) * math.ceil(large.ny / TILE)
    assert total > DENSE_TILES and b.capacity < 200 < total  # starts small
    capacities = set()
    for pose in poses:
        scan = scan_to_world(lidar_scan(pose, world, cfg.lidar), pose, cfg.lidar, cfg.vehicle)
        a.update(scan, pose)
        b.update(scan, pose)
        capacities.add(b.capacity)
    assert len(capacities) >= 2  # the pool grew
    assert b.state.tiles[1] == 0  # no write was ever dropped
    sub = np.s_[dy : dy + small.ny, dx : dx + small.nx]
    for name in ("hits", "seen", "returns", "logodds", "seen_bytes"):
        big = getattr(b, name)
        assert np.array_equal(big[sub], getattr(a, name)), name
        big[sub] = 0
        assert not big.any(), name  # nothing written outside the small extent
    assert b.scans == a.scans == 600 and a.hits.sum() > 5000
    # Storage: only tiles meeting the swept windows, about a tenth of the extent here.
    used = b.tiles_in_use
    assert 60 < used < 0.02 * total
    touched = np.argwhere(b.state.tile_index >= 0)
    seen = b.seen > 0
    for ty, tx in touched:  # every allocated tile holds at least one written cell
        assert seen[ty * TILE : (ty + 1) * TILE, tx * TILE : (tx + 1) * TILE].any()
    assert b.nbytes == b.capacity * BYTES_PER_TILE + b.state.tile_index.nbytes
    assert b.capacity < 2 * used + 64
    # Reset releases the tiles; the same scans then give the same bits again.
    b.reset()
    assert b.tiles_in_use == 0 and b.scans == 0 and b.capacity < 200 and b.seen.sum() == 0


def test_pipeline_on_a_large_extent_equals_the_bounded_one():
    """The one-call pipeline (pool growth inside its step) gives the same crops, poses,
    points and obstacles on a large extent as on the bounded one."""
    cfg = CarNavConfig()
    poses, world = _route(500, np.random.default_rng(1))
    small, large, _, _ = _specs(cfg.grid.cell)
    pa, pb = PerceptionPipeline(cfg, small), PerceptionPipeline(cfg, large)
    rng = np.random.default_rng(2)
    state = None
    for k, pose in enumerate(poses):
        ranges = lidar_scan(pose, world, cfg.lidar)
        fix, state = gnss_fix(pose, cfg.gnss, state, 0.05 * k, rng)
        att = imu_attitude(pose, cfg.imu, rng)
        ra, rb = pa.step(ranges, fix, att), pb.step(ranges, fix, att)
        for field in ("pose", "crop", "points", "obstacles"):
            assert np.array_equal(getattr(ra, field), getattr(rb, field)), (k, field)
    assert pb.grid.capacity > 64 and pb.grid.tiles_in_use > 64  # grew in the step
    assert int(pa.tracker.state.next_id[0]) > 3  # the clutter was tracked on both


def _independent_window(grid: OccupancyGrid, ix0: int, iy0: int, m: int) -> np.ndarray:
    # round(255·P) of the probability map (from the counts, not the cached bytes),
    # padded with zeros beyond the extent.
    p8 = np.rint(255.0 * grid.probability("seen").astype(np.float64)).astype(np.uint8)
    ny, nx = p8.shape
    out = np.zeros((m, m), dtype=np.uint8)
    r0, r1 = max(iy0, 0), min(iy0 + m, ny)
    c0, c1 = max(ix0, 0), min(ix0 + m, nx)
    if r0 < r1 and c0 < c1:
        out[r0 - iy0 : r1 - iy0, c0 - ix0 : c1 - ix0] = p8[r0:r1, c0:c1]
    return out


@pytest.mark.parametrize("placement", ["centred", "forward"])
def test_window_reads_the_seen_bytes_at_any_centre(placement):
    cfg = CarNavConfig(grid=GridConfig(min_seen=2, placement=placement))
    poses, world = _route(120, np.random.default_rng(3))
    # An extent the route leaves (beams clipped at its east edge), odd sizes.
    spec = GridSpec(-20.5, -15.0, 0.5, 203, 171)
    grid = OccupancyGrid(spec, cfg.grid)
    for pose in poses[:90]:
        scan = scan_to_world(lidar_scan(pose, world, cfg.lidar), pose, cfg.lidar, cfg.vehicle)
        grid.update(scan, pose)
    assert grid.seen_bytes.max() == 255
    rng = np.random.default_rng(4)
    centres = np.concatenate(
        [
            rng.uniform([-40, -35], [100, 100], (150, 2)),  # inside, edges, outside
            [[-20.5, -15.0], [81.0, 70.5], [-20.51, -15.01], [1e4, -1e4], [30.2, 25.2]],
        ]
    )
    for (x, y), m in zip(centres, rng.choice([1, 2, 7, 64, 128, 129], len(centres)), strict=True):
        win = grid.window((x, y), int(m))
        half = int(m) // 2
        ix0 = math.floor((x - spec.x_min) / spec.cell) - half
        iy0 = math.floor((y - spec.y_min) / spec.cell) - half
        assert (win.ix0, win.iy0) == (ix0, iy0)
        assert win.x0 == spec.x_min + ix0 * spec.cell and win.y0 == spec.y_min + iy0 * spec.cell
        # The centre lies in window cell (half, half).
        assert win.x0 + half * spec.cell <= x < win.x0 + (half + 1) * spec.cell
        assert np.array_equal(win.data, _independent_window(grid, ix0, iy0, int(m))), (x, y, m)
    # The compiled entry points, as a planner kernel calls them, and a reused buffer.
    buf = np.full((128, 128), 7, dtype=np.uint8)
    ix0, iy0, x0, y0 = window_origin(grid.kernel_args, 10.0, 12.0, 128)
    read_window(grid.kernel_args, ix0, iy0, buf)
    assert np.array_equal(buf, grid.window((10.0, 12.0), 128).data) and buf.max() == 255
    assert grid.window((10.0, 12.0), 128, out=buf).data is buf
    with pytest.raises(ValueError, match="out must be"):
        grid.window((0.0, 0.0), 64, out=np.zeros((64, 32), dtype=np.uint8))
    with pytest.raises(ValueError, match="size"):
        grid.window((0.0, 0.0), 0)
    for bad in ((np.nan, 0.0), (0.0, np.inf), (1e300, 0.0)):
        with pytest.raises(ValueError, match="centre"):
            grid.window(bad, 8)


def test_a_small_extent_is_one_row_major_tile_with_the_tiled_values():
    """A small extent is stored as one row-major tile (power-of-two stride, no tile
    lookups); a large extent on the same lattice in 32 × 32-cell tiles. The same scans
    give the same counts, bytes, crops (every normalisation), local views and windows."""
    cfg = CarNavConfig(grid=GridConfig(min_seen=2))
    rng = np.random.default_rng(5)
    s = np.linspace(0.0, 2.0 * np.pi, 160)
    poses = np.stack([8.0 * np.cos(s), 4.0 * np.sin(s), s + 0.5 * np.pi], axis=1)
    circles = np.column_stack([rng.uniform(-35, 35, (80, 2)), rng.uniform(0.3, 1.5, 80)])
    world = WorldGeometry(circles=circles)
    small = GridSpec(-60.0, -30.0, 0.5, 240, 120)  # padded to 256 × 128 cells: one tile
    dx, dy = 1000, 700
    large = GridSpec(small.x_min - dx * 0.5, small.y_min - dy * 0.5, 0.5, 3000, 2500)
    assert tile_shifts(small.nx, small.ny) == (8, 7) and tile_shifts(3000, 2500) == (5, 5)
    a, b = OccupancyGrid(small, cfg.grid), OccupancyGrid(large, cfg.grid)
    assert a.state.tile_index.shape == (1, 1) and a.capacity == 1 and a.tiles_in_use == 0
    assert not a.crop(poses[0]).any()  # no storage before the first scan: unknown
    assert a.state.seen_bytes.shape == (256 * 128,)
    for k, pose in enumerate(poses):
        scan = scan_to_world(lidar_scan(pose, world, cfg.lidar), pose, cfg.lidar, cfg.vehicle)
        a.update(scan, pose)
        b.update(scan, pose)
        if k % 7 == 0:
            for norm in ("seen", "scans", "logodds"):
                assert np.array_equal(
                    a.crop(pose, normalisation=norm), b.crop(pose, normalisation=norm)
                )
            assert np.array_equal(a.local_view(pose), b.local_view(pose))
            win_a, win_b = a.window(pose, 129), b.window(pose, 129)
            assert np.array_equal(win_a.data, win_b.data) and win_a.x0 == win_b.x0
    assert a.tiles_in_use == 1 and a.state.tiles[1] == 0
    sub = np.s_[dy : dy + small.ny, dx : dx + small.nx]
    for name in ("hits", "seen", "returns", "logodds", "seen_bytes"):
        big = getattr(b, name)
        assert np.array_equal(big[sub], getattr(a, name)), name
        big[sub] = 0
        assert not big.any(), name  # the windows stayed inside the small extent
    assert a.hits.sum() > 1000 and a.seen_bytes.max() == 255
    # Windows reaching past the small extent read 0 there, as the tiled one's unwritten cells.
    for centre in ((-58.0, -28.0), (59.0, 29.0), (-200.0, 0.0)):
        assert np.array_equal(a.window(centre, 64).data, b.window(centre, 64).data)
    assert a.nbytes == 256 * 128 * BYTES_PER_CELL + a.state.tile_index.nbytes
    a.reset()
    assert a.tiles_in_use == 0 and a.capacity == 1 and a.scans == 0 and not a.seen.any()


def test_integrate_scan_refuses_a_state_whose_storage_does_not_fit_its_tiles():
    """A hand-built state without storage for its single tile, or with several tiles of
    another shape than TILE square, is refused instead of written out of bounds."""
    cfg = CarNavConfig()
    grid = OccupancyGrid(GridSpec(-20.0, -20.0, 0.5, 80, 80), cfg.grid)
    st = grid.state
    pose = np.array([0.0, 0.0, 0.3])
    scan = scan_to_world(lidar_scan(pose, WorldGeometry(), cfg.lidar), pose, cfg.lidar, cfg.vehicle)
    args = (*pose[:2], math.cos(0.3), math.sin(0.3), *scan.origin, scan.points, scan.free_ends)
    starved = st._replace(
        counts=st.counts[:0], logodds=st.logodds[:0], seen_bytes=st.seen_bytes[:0]
    )
    with pytest.raises(ValueError, match="no storage for its tile"):
        integrate_scan(starved, *args)
    params = st.params.copy()
    params[GRID_PARAMS.start("tile")] = 6
    odd = st._replace(tile_index=np.full((2, 2), -1, dtype=np.int32), params=params)
    with pytest.raises(ValueError, match="TILE square"):
        integrate_scan(odd, *args)
    with pytest.raises(ValueError, match="TILE square"):
        read_crop(odd, 0.0, 0.0, 1.0, 0.0, np.zeros((1, 64, 64), dtype=np.uint8))
    # The per-kind entry points (tiled as a compile-time constant) refuse the other kind.
    tiles = OccupancyGrid(GridSpec(0.0, 0.0, 0.5, 2000, 2000), cfg.grid).state
    assert tiles.tile_index.size > 1
    crop = np.zeros((1, 64, 64), dtype=np.uint8)
    with pytest.raises(ValueError, match="tiled=False needs a single-tile state"):
        integrate_scan_as(tiles, *args, False)
    with pytest.raises(ValueError, match="tiled=False needs a single-tile state"):
        read_seen_crop_as(tiles, 0.0, 0.0, 1.0, 0.0, crop, False)
    with pytest.raises(ValueError, match="TILE square"):
        integrate_scan_as(st, *args, True)
    with pytest.raises(ValueError, match="TILE square"):
        read_seen_crop_as(st, 0.0, 0.0, 1.0, 0.0, crop, True)
    assert grid.scans == 0 and not grid.seen.any()  # the grid itself is untouched
    integrate_scan(st, *args)
    assert grid.scans == 1 and grid.tiles_in_use == 1 and grid.seen.any()
