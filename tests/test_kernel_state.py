"""The public kernel states and packed layouts of the grid, the tracker and the pipeline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from carnav_env.config import CarNavConfig, GridConfig, LidarConfig, VehicleParams
from carnav_env.detection import DETECTION_PARAMS
from carnav_env.grid import GridSpec, OccupancyGrid
from carnav_env.grid_kernels import (
    GRID_PARAMS,
    TILE_CELLS,
    GridState,
    integrate_scan,
    read_crop,
)
from carnav_env.perception import PIPELINE_CONSTANTS, PerceptionPipeline, scan_to_world
from carnav_env.raycast import WorldGeometry
from carnav_env.sensors import lidar_scan
from carnav_env.tracking import TRACKER_PARAMS, ObstacleTracker, TrackerConfig, track_scan
from carnav_env.types import PackedLayout

WORLD = WorldGeometry(
    circles=np.array([[6.0, 1.0, 0.8], [3.0, -4.0, 0.5], [-5.0, 2.0, 1.0]]),
    segments=np.array([[-8.0, 7.0, 9.0, 7.0], [9.0, -7.0, 9.0, 7.0]]),
)


def test_packed_layout_offsets_come_from_the_table_and_blocks_are_checked():
    lay = PackedLayout(("a", 3), ("b", 1), ("c", 2), tail="t")
    assert (lay.start("a"), lay.start("b"), lay.start("c"), lay.start("t")) == (0, 3, 4, 6)
    assert lay.stop("c") == 6 and lay.size == 6 and lay.names == ("a", "b", "c")
    k = lay.pack(a=[1, 2, 3], b=4, c=(5, 6), t=np.arange(3))
    assert np.array_equal(k, [1, 2, 3, 4, 5, 6, 0, 1, 2]) and k.dtype == np.float64
    with pytest.raises(ValueError, match="block 'c' has 3 values, the layout says 2"):
        lay.pack(a=[1, 2, 3], b=4, c=(5, 6, 7), t=[])
    with pytest.raises(ValueError, match="block 'a' has 2 values, the layout says 3"):
        lay.pack(a=[1, 2], b=4, c=(5, 6), t=[])
    with pytest.raises(ValueError, match="blocks"):
        lay.pack(a=[1, 2, 3], b=4, t=[])
    with pytest.raises(ValueError, match="invalid"):
        PackedLayout(("a", 2), ("a", 1))


def test_grid_state_params_hold_the_config_in_the_named_blocks():
    cfg = GridConfig(placement="forward", min_seen=2, min_returns=3, normalisation="scans")
    spec = GridSpec(-3.0, -4.5, 0.5, 30, 20)
    st = OccupancyGrid(spec, cfg).state
    assert isinstance(st, GridState) and st.params.shape == (GRID_PARAMS.size,)

    def block(name):
        return st.params[GRID_PARAMS.start(name) : GRID_PARAMS.stop(name)].tolist()

    assert block("lattice") == [-3.0, -4.5, 0.5]
    assert block("window") == [15.0, 15.0, 15.0]  # forward: the window starts at the car
    assert block("logodds") == [cfg.logodds_occ, cfg.logodds_free, cfg.logodds_clip]
    assert block("counting") == [2, 3] and block("mode") == [1]
    assert block("extent") == [30, 20] and st.tile_index.shape == (1, 1)
    assert st.counts.shape == (TILE_CELLS * 4,) and st.seen_bytes.shape == (TILE_CELLS,)


def _scans(cfg: CarNavConfig, n: int):
    for k in range(n):
        pose = np.array([-2.0 + 0.3 * k, 0.5 - 0.1 * k, 0.2 + 0.05 * k])
        ranges = lidar_scan(pose, WORLD, cfg.lidar)
        yield pose, ranges, scan_to_world(ranges, pose, cfg.lidar, cfg.vehicle)


@pytest.mark.parametrize("as_tuple", [False, True])
def test_grid_entry_points_equal_the_methods(as_tuple):
    """integrate_scan and read_crop on the public state (NamedTuple or plain tuple)
    change and read the grid exactly as OccupancyGrid.update and .crop do."""
    cfg = CarNavConfig(lidar=LidarConfig(n_beams=181, max_range=20.0))
    spec = GridSpec.covering((-10.0, -8.0, 10.0, 8.0), cfg.grid)
    by_method, by_entry = OccupancyGrid(spec, cfg.grid), OccupancyGrid(spec, cfg.grid)
    state = tuple(by_entry.state) if as_tuple else by_entry.state
    for pose, _, scan in _scans(cfg, 12):
        by_method.update(scan, pose)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ox, oy = scan.origin
        integrate_scan(state, pose[0], pose[1], c, s, ox, oy, scan.points, scan.free_ends)
        crop = np.zeros((1, 64, 64), dtype=np.uint8)
        read_crop(state, pose[0], pose[1], c, s, crop)
        assert np.array_equal(crop, by_method.crop(pose))
    for name in ("hits", "seen", "returns", "logodds", "seen_bytes"):
        assert np.array_equal(getattr(by_entry, name), getattr(by_method, name)), name
    assert by_entry.scans == by_method.scans == 12 and by_method.hits.sum() > 100


def test_tracker_entry_point_equals_update_and_observation():
    cfg = CarNavConfig()
    spec = GridSpec.covering((-10.0, -8.0, 10.0, 8.0), cfg.grid)
    a = ObstacleTracker(TrackerConfig(), spec, cfg.lidar)
    b = ObstacleTracker(TrackerConfig(), spec, cfg.lidar)
    p = b.state.params
    assert p.shape == (TRACKER_PARAMS.size,)
    det = p[TRACKER_PARAMS.start("detection") : TRACKER_PARAMS.stop("detection")]
    assert det[DETECTION_PARAMS.start("max_range")] == TrackerConfig().max_range
    for pose, ranges, scan in _scans(cfg, 10):
        a.update(scan.points, scan.origin, pose[2], ranges, cfg.dt)
        out = np.empty(a.observation(pose).shape, dtype=np.float32)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ox, oy = scan.origin
        args = (scan.points, ranges, ox, oy, pose[2], cfg.dt, True, pose[0], pose[1], c, s, out)
        track_scan(b.kernel_args, *args)
        assert np.array_equal(out, a.observation(pose))
    assert len(a.tracks(confirmed_only=True)) >= 2  # the discs in range
    assert np.array_equal(a.state.tracks, b.state.tracks)
    assert int(b.state.next_id[0]) == int(a.state.next_id[0]) >= 2


def test_pipeline_constants_follow_their_table():
    cfg = CarNavConfig()
    pp = PerceptionPipeline(cfg, GridSpec(-20.0, -20.0, 0.5, 80, 80))
    k = pp._consts  # the pipeline's own packed array, read back through its layout
    n = cfg.lidar.n_beams
    assert k.shape == (PIPELINE_CONSTANTS.size + 2 * n,)
    plane = k[PIPELINE_CONSTANTS.start("plane") : PIPELINE_CONSTANTS.stop("plane")]
    assert np.array_equal(plane, pp.plane.params)
    lever = k[PIPELINE_CONSTANTS.start("lever") : PIPELINE_CONSTANTS.stop("lever")]
    assert lever.tolist() == [cfg.lidar.mount_x, -cfg.lidar.mount_y, 0.0]
    beams = k[PIPELINE_CONSTANTS.start("beams") :]
    a = np.linspace(-0.5 * cfg.lidar.fov, 0.5 * cfg.lidar.fov, n)
    assert np.array_equal(beams, np.concatenate([np.cos(a), np.sin(a)]))
    assert VehicleParams().length * 0.5 == k[PIPELINE_CONSTANTS.start("limits") + 1]
