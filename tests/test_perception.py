"""Perception: Eqns 3-4, the occupancy grid update (§2), the crop, the pipeline."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from carnav_env.config import (
    CarNavConfig,
    GnssConfig,
    GridConfig,
    ImuConfig,
    LidarConfig,
    VehicleParams,
)
from carnav_env.perception import (
    GridSpec,
    OccupancyGrid,
    PerceptionPipeline,
    ScanPoints,
    body_to_tangent,
    estimate_pose,
    laser_to_body,
    rotation_body_to_ned,
    scan_to_world,
)
from carnav_env.raycast import WorldGeometry
from carnav_env.sensors import Attitude, gnss_fix, imu_attitude, lidar_scan, scanner_origin

DEG = math.pi / 180.0


def _box_segments(x0, y0, x1, y1):
    c = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    return [(*c[i], *c[(i + 1) % 4]) for i in range(4)]


WORLD = WorldGeometry(
    circles=np.array([[8.0, 3.0, 1.2], [2.0, -6.0, 0.7]]),
    segments=np.array(_box_segments(-7.3, 2.2, -5.1, 4.9)),
)
DISCS = WORLD.circles
BOX = (-7.3, 2.2, -5.1, 4.9)


# --------------------------------------------------------------------------- independent oracles
def window_mask(spec, pose, cfg):
    """§2.2 membership of every cell centre, written out independently."""
    cx = spec.x_min + (np.arange(spec.nx) + 0.5) * spec.cell
    cy = spec.y_min + (np.arange(spec.ny) + 0.5) * spec.cell
    gx, gy = np.meshgrid(cx, cy)
    th = pose[2]
    qx = math.cos(th) * (gx - pose[0]) + math.sin(th) * (gy - pose[1])
    qy = -math.sin(th) * (gx - pose[0]) + math.cos(th) * (gy - pose[1])
    ox = cfg.local_length / 2 if cfg.placement == "forward" else 0.0
    return (np.abs(qx - ox) <= cfg.local_length / 2) & (np.abs(qy) <= cfg.local_width / 2)


def segment_cells(spec, p0, p1):
    """Cells whose square the segment p0→p1 crosses with positive length (brute force)."""
    x0 = spec.x_min + np.arange(spec.nx) * spec.cell
    y0 = spec.y_min + np.arange(spec.ny) * spec.cell
    gx0, gy0 = np.meshgrid(x0, y0)
    d = np.subtract(p1, p0)
    t_lo = np.zeros(gx0.shape)
    t_hi = np.ones(gx0.shape)
    for k, lo in ((0, gx0), (1, gy0)):
        hi = lo + spec.cell
        if d[k] == 0.0:
            inside = (p0[k] > lo) & (p0[k] < hi)
            t_hi = np.where(inside, t_hi, -1.0)
            continue
        a, b = (lo - p0[k]) / d[k], (hi - p0[k]) / d[k]
        t_lo = np.maximum(t_lo, np.minimum(a, b))
        t_hi = np.minimum(t_hi, np.maximum(a, b))
    return (t_hi - t_lo) * np.hypot(*d) > 1e-9


def reference_single_scan(spec, cfg, scan, pose):
    """Expected hits/seen/returns after one scan on an empty grid (§2.3 steps 1-4)."""
    win = window_mask(spec, pose, cfg)
    hits = np.zeros(spec.shape, int)
    returns = np.zeros(spec.shape, int)
    free = np.zeros(spec.shape, bool)
    for p in scan.points:
        ix, iy = (
            int(math.floor((p[0] - spec.x_min) / spec.cell)),
            int(math.floor((p[1] - spec.y_min) / spec.cell)),
        )
        if 0 <= ix < spec.nx and 0 <= iy < spec.ny and win[iy, ix]:
            hits[iy, ix] = 1
            returns[iy, ix] += 1
        crossed = segment_cells(spec, scan.origin, p)
        if 0 <= ix < spec.nx and 0 <= iy < spec.ny:
            crossed[iy, ix] = False  # the end cell of a return is its hit cell
        free |= crossed
    for p in scan.free_ends:
        free |= segment_cells(spec, scan.origin, p)
    seen = ((free & win) | (hits > 0)).astype(int)
    return hits, seen, returns


def boundary_cells(spec, discs, boxes):
    """Cells whose closed square meets an obstacle's boundary curve."""
    x0 = spec.x_min + np.arange(spec.nx) * spec.cell
    y0 = spec.y_min + np.arange(spec.ny) * spec.cell
    gx0, gy0 = np.meshgrid(x0, y0)
    gx1, gy1 = gx0 + spec.cell, gy0 + spec.cell
    out = np.zeros(spec.shape, bool)
    for cx, cy, r in discs:
        near = np.hypot(np.clip(cx, gx0, gx1) - cx, np.clip(cy, gy0, gy1) - cy)
        far = np.hypot(
            np.maximum(abs(gx0 - cx), abs(gx1 - cx)), np.maximum(abs(gy0 - cy), abs(gy1 - cy))
        )
        out |= (near <= r + 1e-9) & (far >= r - 1e-9)
    for bx0, by0, bx1, by1 in boxes:
        overlap = (gx1 >= bx0) & (gx0 <= bx1) & (gy1 >= by0) & (gy0 <= by1)
        inside = (gx0 > bx0) & (gx1 < bx1) & (gy0 > by0) & (gy1 < by1)
        out |= overlap & ~inside
    return out


def _disc_gap(points):
    d = np.hypot(points[:, None, 0] - DISCS[:, 0], points[:, None, 1] - DISCS[:, 1])
    return np.min(np.abs(d - DISCS[:, 2]), axis=1)


def _on_box(points, box, tol):
    x0, y0, x1, y1 = box
    x, y = points[:, 0], points[:, 1]
    in_x = (x >= x0 - tol) & (x <= x1 + tol)
    in_y = (y >= y0 - tol) & (y <= y1 + tol)
    on_vertical = (np.abs(x - x0) < tol) | (np.abs(x - x1) < tol)
    on_horizontal = (np.abs(y - y0) < tol) | (np.abs(y - y1) < tol)
    return (on_vertical & in_y) | (on_horizontal & in_x)


# --------------------------------------------------------------------------- Eqns 3-4
def test_rotation_is_scipy_zyx():
    rng = np.random.default_rng(0)
    for roll, pitch, yaw in rng.uniform(-math.pi, math.pi, (50, 3)) * [0.5, 0.45, 1.0]:
        ref = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
        assert np.allclose(rotation_body_to_ned(roll, pitch, yaw), ref, atol=1e-15)


def test_algorithms_laser_test_vector_ned():
    # docs/ALGORITHMS.md §1.5: vehicle at A, roll −1°, pitch 2°, yaw 30°, r = 10 m at θ_l = 60°.
    pb = laser_to_body([10.0], [60 * DEG])
    assert np.allclose(pb, [[8.6603, 5.0000, 0.0]], atol=1e-4)
    t = (11.0640, 10.8017, -0.5000)
    p = body_to_tangent(pb, t, -1 * DEG, 2 * DEG, 30 * DEG)
    assert np.allclose(p, [[16.0572, 19.4571, -0.8894]], atol=1e-3)
    p0 = body_to_tangent(pb, t, 0.0, 0.0, 30 * DEG)
    assert np.allclose(p0, [[16.0640, 19.4620, -0.5000]], atol=1e-3)


def test_scan_to_world_reproduces_the_enu_test_vector():
    # Same vector in the project frame: car at (10.8017, 11.0640), θ = 60°; the beam
    # at θ_l = 60° is the body angle a = θ_l − 90° = −30° (beam 2 of 7 over 180°).
    lidar = LidarConfig(n_beams=7, mount_x=0.0, mount_y=0.0, max_range=80.0)
    veh = VehicleParams()
    ranges = np.full(7, 80.0)
    ranges[2] = 10.0
    pose = (10.8017, 11.0640, 60 * DEG)
    s = scan_to_world(ranges, pose, lidar, veh, roll=-1 * DEG, pitch=2 * DEG)
    assert np.allclose(s.points, [[19.4571, 16.0572]], atol=1e-3)
    assert s.heights == pytest.approx([0.8894 - 0.5], abs=1e-3)  # above the car's ground point
    assert s.free_ends.shape == (6, 2)
    flat = scan_to_world(ranges, pose, lidar, veh)
    assert np.allclose(flat.points, [[19.4620, 16.0640]], atol=1e-3)
    # The planar formula of §1.4: x = x_v + y_l cos θ + x_l sin θ, y = y_v + y_l sin θ − x_l cos θ.
    xl, yl = 10 * math.cos(60 * DEG), 10 * math.sin(60 * DEG)
    th = pose[2]
    assert flat.points[0] == pytest.approx(
        [
            pose[0] + yl * math.cos(th) + xl * math.sin(th),
            pose[1] + yl * math.sin(th) - xl * math.cos(th),
        ]
    )


def test_signs_facing_north_east_with_a_front_left_return():
    # docs/ALGORITHMS.md §1.3: a car at a known geodetic point facing NE (ψ = 45°) sees a
    # return to its front-left: the point lies north-east of the car and north-west
    # of the straight-ahead line.
    cfg = CarNavConfig(lidar=LidarConfig(n_beams=7, mount_x=0.4))
    true_pose = np.array([3.0, -4.0, 45 * DEG])
    fix, _ = gnss_fix(true_pose, cfg.gnss, None, 0.0)
    att = imu_attitude(true_pose, cfg.imu)
    assert att.yaw == pytest.approx(45 * DEG)
    pose = estimate_pose(fix, att, cfg.gnss)
    ranges = np.full(7, 80.0)
    ranges[4] = 6.0  # body angle +30°: front-left
    p = scan_to_world(ranges, pose, cfg.lidar, cfg.vehicle).points[0]
    rel = p - pose[:2]
    assert rel[0] > 0 and rel[1] > 0
    heading = np.array([math.cos(pose[2]), math.sin(pose[2])])
    assert heading[0] * rel[1] - heading[1] * rel[0] > 0  # left of the heading line


def test_scan_points_lie_on_the_obstacles_hit_by_the_lidar():
    # Cross-check of conventions with the lidar simulator: beam order, angles and mount.
    lidar = LidarConfig(n_beams=361, mount_x=0.4, mount_y=0.1)
    for pose in ([0.0, 0.0, 0.3], [4.0, -1.0, 2.0], [-3.0, 1.0, -2.5]):
        ranges = lidar_scan(np.array(pose), WORLD, lidar).astype(np.float64)
        s = scan_to_world(ranges, pose, lidar, VehicleParams())
        assert len(s.points) + len(s.free_ends) == 361
        assert np.allclose(s.origin, scanner_origin(np.array(pose), lidar))
        # lidar_scan reports float32 ranges: a relative error of ~1e-7.
        assert np.all((_disc_gap(s.points) < 1e-5) | _on_box(s.points, BOX, 1e-5))
        assert np.allclose(np.hypot(*(s.free_ends - s.origin).T), lidar.max_range)


def test_no_echo_self_hits_and_bad_ranges():
    lidar = LidarConfig(n_beams=5, mount_x=0.4, max_range=30.0)  # beams −90, −45, 0, 45, 90°
    veh = VehicleParams()  # 1.2 × 0.8 footprint: the front edge is 0.2 m ahead of the scanner
    pose = (0.0, 0.0, 0.0)
    s = scan_to_world([30.0, np.inf, 0.3, 0.1, 45.0], pose, lidar, veh)
    assert np.allclose(s.points, [[0.7, 0.0]])  # 0.1 m at 45° ends inside the footprint
    assert len(s.free_ends) == 3  # max range, +inf (ROS REP 117) and beyond max are no echo
    assert np.allclose(np.hypot(*(s.free_ends - [0.4, 0.0]).T), 30.0)
    s = scan_to_world([0.0, 0.25, 30.0, 30.0, 30.0], pose, lidar, veh)
    assert len(s.points) == 0  # zero range and a return inside the footprint are dropped
    for bad, idx in (
        ([1.0, np.nan, 2.0, 3.0, 4.0], 1),
        ([1.0, 2.0, 3.0, -0.5, 4.0], 3),
        ([-np.inf] + [1.0] * 4, 0),
    ):
        with pytest.raises(ValueError, match=rf"ranges\[{idx}\]"):
            scan_to_world(bad, pose, lidar, veh)
    with pytest.raises(ValueError, match="shape"):
        scan_to_world([1.0, 2.0], pose, lidar, veh)
    with pytest.raises(ValueError, match="finite"):
        scan_to_world([1.0] * 5, (np.nan, 0.0, 0.0), lidar, veh)


def test_height_band_rejects_ground_strikes_under_pitch():
    lidar = LidarConfig(n_beams=3, mount_x=0.0, max_range=80.0)  # beams −90, 0, +90°
    veh = VehicleParams()
    # Nose down by 5° with the scanner 0.5 m up: straight ahead meets the ground at 5.7 m.
    kw = dict(pitch=-5 * DEG, scanner_height=0.5, height_band=(0.1, 2.0))
    near = scan_to_world([80.0, 3.0, 80.0], (0, 0, 0), lidar, veh, **kw)
    # Eqn 4 tilts the whole body: height = 0.5 cos 5° − 3 sin 5°.
    assert near.heights == pytest.approx([0.5 * math.cos(5 * DEG) - 3 * math.sin(5 * DEG)])
    far = scan_to_world([80.0, 10.0, 80.0], (0, 0, 0), lidar, veh, **kw)
    assert len(far.points) == 0
    assert len(scan_to_world([80.0, 10.0, 80.0], (0, 0, 0), lidar, veh, pitch=-5 * DEG).points) == 1


# --------------------------------------------------------------------------- grid geometry
def test_gridspec_covering_and_indices():
    spec = GridSpec.covering((-5.0, -5.0, 35.0, 35.0), GridConfig(cell=0.5, margin=10.0))
    assert (spec.x_min, spec.y_min, spec.cell, spec.nx, spec.ny) == (-15.0, -15.0, 0.5, 120, 120)
    assert (spec.x_max, spec.y_max, spec.shape) == (45.0, 45.0, (120, 120))
    ix, iy = spec.index([-15.0, -14.51, 44.99, 45.0], [0.0, 0.0, 0.0, 0.0])
    assert list(ix) == [0, 0, 119, 120] and list(iy) == [30] * 4
    cx, cy = spec.centre(0, 119)
    assert (cx, cy) == (-14.75, 44.75)
    odd = GridSpec.covering((0.0, 0.0, 10.1, 3.0), GridConfig(cell=1.0, margin=0.0))
    assert (odd.nx, odd.ny) == (11, 3)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        (dict(x_min=0.0, y_min=0.0, cell=0.0, nx=10, ny=10), "cell"),
        (dict(x_min=np.nan, y_min=0.0, cell=1.0, nx=10, ny=10), "x_min"),
        (dict(x_min=0.0, y_min=0.0, cell=1.0, nx=0, ny=10), "nx"),
        (dict(x_min=0.0, y_min=0.0, cell=1.0, nx=100_000, ny=100_000), "nx"),
    ],
)
def test_gridspec_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=f"GridSpec.{field}"):
        GridSpec(**kwargs)


def test_window_membership_forward_and_rotated():
    spec = GridSpec(0.0, 0.0, 1.0, 100, 100)
    cfg = GridConfig(cell=1.0, local_length=10.0, local_width=5.0, placement="forward")
    grid = OccupancyGrid(spec, cfg)
    pose = (50.3, 50.2, math.pi / 2)  # facing north
    m = grid.in_window(pose)
    assert np.array_equal(m, window_mask(spec, pose, cfg))
    assert m[55, 50] and not m[45, 50]  # 5.3 m ahead is in, 4.7 m behind is out
    assert not m[52, 53]  # 3.2 m to the right of the heading line: outside the 5 m width
    assert m.sum() == 50  # 10 × 5 cell centres for this pose
    centred = OccupancyGrid(spec, dataclasses.replace(cfg, placement="centred"))
    assert centred.in_window(pose)[45, 50] and not centred.in_window(pose)[56, 50]


# --------------------------------------------------------------------------- grid update
@pytest.mark.parametrize("placement", ["centred", "forward"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_single_scan_update_matches_brute_force(placement, seed):
    rng = np.random.default_rng(seed)
    spec = GridSpec(-16.0, -14.0, 0.5, 60, 56)
    cfg = GridConfig(cell=0.5, local_length=18.0, local_width=12.0, placement=placement)
    lidar = LidarConfig(n_beams=181, max_range=25.0, mount_x=0.4)
    pose = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)])
    ranges = lidar_scan(pose, WORLD, lidar)
    scan = scan_to_world(ranges, pose, lidar, VehicleParams())
    grid = OccupancyGrid(spec, cfg)
    grid.update(scan, pose)
    hits, seen, returns = reference_single_scan(spec, cfg, scan, pose)
    assert grid.hits.sum() > 5 and grid.seen.sum() > 200
    assert np.array_equal(grid.hits, hits)
    assert np.array_equal(grid.returns, returns)
    assert np.array_equal(grid.seen, seen)
    expect_l = np.where(hits > 0, cfg.logodds_occ, np.where(seen > 0, cfg.logodds_free, 0.0))
    assert np.allclose(grid.logodds, expect_l, atol=1e-6)
    assert grid.scans == 1


def _line_scan(origin, ends, free=()):
    return ScanPoints(
        np.array(ends, float).reshape(-1, 2),
        np.zeros(len(ends)),
        np.array(free, float).reshape(-1, 2),
        np.array(origin, float),
    )


def test_counts_and_normalisations_by_hand():
    spec = GridSpec(0.0, 0.0, 1.0, 10, 10)
    cfg = GridConfig(cell=1.0, local_length=40.0, local_width=40.0, min_seen=3)
    grid = OccupancyGrid(spec, cfg)
    pose = (5.0, 5.0, 0.0)
    o = (0.5, 5.5)
    grid.update(_line_scan(o, [(5.5, 5.5)]), pose)  # scan 1: a return in cell (5, 5)
    grid.update(_line_scan(o, [(5.5, 5.5)]), pose)  # scan 2: again
    grid.update(_line_scan(o, [], free=[(9.5, 5.5)]), pose)  # scan 3: the beam passes through
    grid.update(_line_scan(o, [], free=[(9.5, 5.5)]), pose)  # scan 4: again
    assert (grid.hits[5, 5], grid.seen[5, 5], grid.returns[5, 5], grid.scans) == (2, 4, 2, 4)
    assert grid.probability("seen")[5, 5] == pytest.approx(0.5)
    assert grid.probability("scans")[5, 5] == pytest.approx(0.5)
    lo = 2 * 0.85 - 2 * 0.41
    assert grid.logodds[5, 5] == pytest.approx(lo, abs=1e-6)
    assert grid.probability("logodds")[5, 5] == pytest.approx(1 - 1 / (1 + math.exp(lo)), abs=1e-6)
    # Cells between the scanner and the return: seen in all four scans, never hit.
    assert list(grid.seen[5, 0:5]) == [4] * 5 and grid.hits[5, 0:5].sum() == 0
    assert grid.probability()[5, 0:5].tolist() == [0.0] * 5
    # Cells behind it: traversed only by the no-echo beams of scans 3 and 4 (end cell included).
    assert list(grid.seen[5, 6:10]) == [2] * 4
    # Scan 5: two returns in the same cell count once in hits, twice in returns.
    grid.update(_line_scan(o, [(5.2, 5.5), (5.8, 5.6)]), pose)
    assert (grid.hits[5, 5], grid.seen[5, 5], grid.returns[5, 5]) == (3, 5, 4)
    assert grid.probability()[5, 5] == pytest.approx(0.6)
    assert grid.obstacle_mask()[5, 5] and grid.obstacle_mask().sum() == 1
    assert grid.probability("scans")[5, 5] == pytest.approx(3 / 5)


def test_min_seen_and_min_returns_gate_the_probability():
    spec = GridSpec(0.0, 0.0, 1.0, 10, 10)
    cfg = GridConfig(cell=1.0, local_length=40.0, local_width=40.0, min_seen=3, min_returns=2)
    grid = OccupancyGrid(spec, cfg)
    pose, o = (5.0, 5.0, 0.0), (0.5, 5.5)
    grid.update(_line_scan(o, [(5.5, 5.5), (7.5, 7.5)]), pose)
    grid.update(_line_scan(o, [(5.5, 5.5), (7.5, 7.5)]), pose)
    assert grid.probability()[5, 5] == 0.0  # seen twice < min_seen
    grid.update(_line_scan(o, [(5.5, 5.5), (2.5, 8.5)]), pose)
    p = grid.probability()
    assert p[5, 5] == 1.0
    assert grid.seen[8, 2] == 1 and p[8, 2] == 0.0
    no_gate = OccupancyGrid(spec, dataclasses.replace(cfg, min_seen=1))
    for _ in range(3):
        no_gate.update(_line_scan(o, [], free=[(9.5, 5.5)]), pose)
    no_gate.update(_line_scan(o, [(3.5, 5.5)]), pose)  # one spurious return in a seen cell
    assert no_gate.seen[5, 3] == 4 and no_gate.probability()[5, 3] == 0.0  # min_returns = 2
    assert no_gate.probability("logodds")[5, 3] < 0.5


def test_logodds_are_clipped():
    spec = GridSpec(0.0, 0.0, 1.0, 10, 10)
    grid = OccupancyGrid(spec, GridConfig(cell=1.0, local_length=40.0, local_width=40.0))
    for _ in range(12):
        grid.update(_line_scan((0.5, 5.5), [(5.5, 5.5)]), (5, 5, 0))
    assert grid.logodds[5, 5] == pytest.approx(4.0)
    assert grid.logodds[5, 2] == pytest.approx(-4.0)
    assert grid.obstacle_mask(normalisation="logodds")[5, 5]
    # Unknown cells are P = 0.5 under log-odds, below its own threshold 0.65.
    assert grid.probability("logodds")[0, 9] == pytest.approx(0.5)
    assert not grid.obstacle_mask(normalisation="logodds")[0, 9]


def test_updates_stay_inside_the_window():
    spec = GridSpec(-20.0, -20.0, 0.5, 80, 80)
    cfg = GridConfig(cell=0.5, local_length=10.0, local_width=6.0, placement="forward")
    lidar = LidarConfig(n_beams=181, max_range=30.0)
    grid = OccupancyGrid(spec, cfg)
    union = np.zeros(spec.shape, bool)
    for k, th in enumerate(np.linspace(-3, 3, 7)):
        pose = np.array([0.5 * k - 2, 0.3 * k - 1, th])
        grid.update(
            scan_to_world(lidar_scan(pose, WORLD, lidar), pose, lidar, VehicleParams()), pose
        )
        union |= window_mask(spec, pose, cfg)
    touched = (grid.seen > 0) | (grid.logodds != 0)
    assert touched.sum() > 100
    assert not np.any(touched & ~union)


def test_update_rejects_non_finite_scans():
    grid = OccupancyGrid(GridSpec(0, 0, 1, 10, 10), GridConfig(cell=1.0))
    with pytest.raises(ValueError, match="non-finite"):
        grid.update(_line_scan((0.5, 0.5), [(np.nan, 1.0)]), (1, 1, 0))
    with pytest.raises(ValueError, match="pose"):
        grid.update(_line_scan((0.5, 0.5), [(1.0, 1.0)]), (1, np.inf, 0))
    with pytest.raises(ValueError, match="normalisation"):
        grid.probability("bayes")


# --------------------------------------------------------------------------- crop
def _grid_with_one_obstacle(cell=0.5):
    spec = GridSpec(-10.0, -10.0, cell, int(20 / cell), int(20 / cell))
    grid = OccupancyGrid(spec, GridConfig(cell=cell, local_length=60.0, local_width=60.0))
    target = spec.centre(26, 22)  # cell (ix 26, iy 22) centred at (3.25, 1.25)
    for _ in range(3):
        grid.update(_line_scan((-9.9, -9.9), [target]), (0.0, 0.0, 0.0))
    return grid, np.array(target)


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, 2.5, -1.0])
def test_crop_follows_the_observation_convention(heading):
    grid, target = _grid_with_one_obstacle()
    s, cell = 64, 0.5
    c, si = math.cos(heading), math.sin(heading)
    # Put the car so the obstacle cell centre lies at body (1.625, 0.125) + a quarter cell:
    # then exactly one crop sample centre falls inside the obstacle cell.
    xb, yb = 1.625, 2.125
    pose = np.array([target[0] - (c * xb - si * yb), target[1] - (si * xb + c * yb), heading])
    crop = grid.crop(pose)
    assert crop.shape == (1, s, s) and crop.dtype == np.uint8
    # observation.py: crop (r, c) is centred at body
    # x_b = (c + 0.5 − S/2)·cell, y_b = (r + 0.5 − S/2)·cell.
    r_exp, c_exp = int(math.floor(yb / cell + s / 2)), int(math.floor(xb / cell + s / 2))
    assert (r_exp, c_exp) == (36, 35)
    assert crop[0, r_exp, c_exp] == 255
    assert crop.sum() == 255  # the only obstacle; free and unknown cells are 0


def nearest_crop(spec, values, pose, unknown, size=64):
    """The egocentric crop of ``values`` (ny, nx) sampled independently: sample (r, c) at
    body ((c + 0.5 − S/2)·cell, (r + 0.5 − S/2)·cell), nearest cell, ``unknown`` outside."""
    k = (np.arange(size) + 0.5 - size / 2) * spec.cell
    xb, yb = np.meshgrid(k, k)  # columns forward, rows left
    wx = pose[0] + math.cos(pose[2]) * xb - math.sin(pose[2]) * yb
    wy = pose[1] + math.sin(pose[2]) * xb + math.cos(pose[2]) * yb
    ix = np.floor((wx - spec.x_min) / spec.cell).astype(int)
    iy = np.floor((wy - spec.y_min) / spec.cell).astype(int)
    inside = (ix >= 0) & (ix < spec.nx) & (iy >= 0) & (iy < spec.ny)
    return np.where(inside, values[iy.clip(0, spec.ny - 1), ix.clip(0, spec.nx - 1)], unknown)


def test_crop_equals_independent_nearest_sampling():
    rng = np.random.default_rng(4)
    spec = GridSpec(-16.0, -14.0, 0.5, 60, 56)
    cfg = GridConfig(cell=0.5, min_seen=1)
    lidar = LidarConfig(n_beams=181, max_range=25.0)
    grid = OccupancyGrid(spec, cfg)
    for _ in range(6):
        pose = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi)])
        grid.update(
            scan_to_world(lidar_scan(pose, WORLD, lidar), pose, lidar, VehicleParams()), pose
        )
    for norm in ("seen", "scans", "logodds"):
        p = grid.probability(norm)
        assert 0.0 < p.max() <= 1.0
        pose = np.array([1.3, -0.7, 0.8])
        sampled = nearest_crop(spec, p, pose, 0.5 if norm == "logodds" else 0.0)
        expected = np.rint(255.0 * sampled.astype(np.float64)).astype(np.uint8)
        assert np.array_equal(grid.crop(pose, normalisation=norm)[0], expected)
    view = grid.local_view(pose)
    assert view.shape == (60, 60) and view.dtype == np.float32


def test_seen_crop_gathers_the_cached_bytes_at_any_pose():
    """Under ``seen`` the crop reads the byte map the update keeps: it must equal the
    probability map sampled independently, wherever the car is (edges, outside)."""
    rng = np.random.default_rng(11)
    spec = GridSpec(-16.0, -14.0, 0.5, 60, 56)
    cfg = GridConfig(cell=0.5, min_seen=2, min_returns=2)
    lidar = LidarConfig(n_beams=181, max_range=25.0)
    grid = OccupancyGrid(spec, cfg)
    for _ in range(8):
        pose = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi)])
        grid.update(
            scan_to_world(lidar_scan(pose, WORLD, lidar), pose, lidar, VehicleParams()), pose
        )
    p = grid.probability("seen")
    expected_bytes = np.rint(255.0 * p.astype(np.float64)).astype(np.uint8)
    assert np.array_equal(grid.seen_bytes, expected_bytes) and expected_bytes.max() == 255
    for _ in range(60):
        pose = np.array([rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-4, 4)])
        sampled = nearest_crop(spec, expected_bytes, pose, 0)
        assert np.array_equal(grid.crop(pose)[0], sampled), pose


# --------------------------------------------------------------------------- clusters
def test_clusters_use_8_connectivity_and_split_by_extent():
    spec = GridSpec(0.0, 0.0, 1.0, 30, 30)
    grid = OccupancyGrid(spec, GridConfig(cell=1.0, local_length=80.0, local_width=80.0))
    blob_a = [(5, 5), (6, 5), (5, 6)]  # an L
    blob_b = [(12, 12), (13, 13)]  # diagonal neighbours: one cluster under 8-connectivity
    lone = [(25, 3)]
    wall = [(x, 20) for x in range(2, 10)]  # 8 cells in a row
    cells = blob_a + blob_b + lone + wall
    ends = [spec.centre(ix, iy) for ix, iy in cells]
    for _ in range(3):
        grid.update(_line_scan((15.5, 29.5), ends), (15, 15, 0))
    assert grid.obstacle_mask().sum() == len(cells)
    clusters = grid.clusters()
    assert len(clusters) == 4
    by_size = sorted(clusters, key=lambda c: len(c.cells))
    assert [len(c.cells) for c in by_size] == [1, 2, 3, 8]
    assert np.allclose(by_size[0].centroid, (25.5, 3.5))
    assert np.allclose(by_size[1].centroid, (13.0, 13.0))
    assert np.allclose(by_size[2].centroid, ((5.5 + 6.5 + 5.5) / 3, (5.5 + 5.5 + 6.5) / 3))
    centre, d = by_size[3].nearest((0.0, 20.5))
    assert np.allclose(centre, (2.5, 20.5)) and d == pytest.approx(2.5)
    split = grid.clusters(max_extent=3.0)
    assert sorted(len(c.cells) for c in split) == [1, 2, 2, 3, 3, 3]
    with pytest.raises(ValueError, match="max_extent"):
        grid.clusters(max_extent=0.0)


# --------------------------------------------------------------------------- pipeline
def _drive(cfg, n=80, seed=0):
    """Drive an arc past the obstacles, yielding (true pose, result) per step."""
    rng = np.random.default_rng(seed)
    spec = GridSpec.covering((-10.0, -10.0, 12.0, 10.0), cfg.grid)
    pp = PerceptionPipeline(cfg, spec)
    state, out = None, []
    for k in range(n):
        t = 0.05 * k
        pose = np.array([-4.0 + 0.1 * k, -2.5 + 0.02 * k, 0.4 - 0.008 * k])
        ranges = lidar_scan(pose, WORLD, cfg.lidar, rng)
        fix, state = gnss_fix(pose, cfg.gnss, state, t, rng)
        out.append((pose, pp.step(ranges, fix, imu_attitude(pose, cfg.imu, rng))))
    return pp, out


def test_noise_free_pipeline_pose_and_labels():
    cfg = CarNavConfig(gnss=GnssConfig(antenna_x=-0.3, antenna_y=0.15, antenna_h=1.2))
    pp, out = _drive(cfg)
    for pose, res in out:
        assert np.max(np.abs(res.pose - pose)) < 1e-3  # GNSS + IMU estimate = truth to 1 mm
        assert res.updated and res.crop.shape == (1, 64, 64) and res.crop.dtype == np.uint8
    assert out[0][1].crop is not out[1][1].crop
    grid = pp.grid
    lab = grid.obstacle_mask()
    bnd = boundary_cells(grid.spec, DISCS, [BOX])
    assert lab.sum() > 12
    assert not np.any(lab & ~bnd)  # every labelled cell is a true boundary cell
    # Cells holding a noise-free return within the window of three or more scans
    # (the default N_min): most are labelled. The rest are boundary cells that the
    # obstacle only partly covers, seen empty in more scans than hit (P < τ).
    counts = np.zeros(grid.spec.shape, int)
    for pose, res in out:
        win = window_mask(grid.spec, pose, cfg.grid)
        ix, iy = grid.spec.index(res.points[:, 0], res.points[:, 1])
        hit = np.zeros(grid.spec.shape, bool)
        hit[iy, ix] = True
        counts += hit & win
    often = counts >= 3
    assert often.sum() > 15
    assert (lab & often).sum() >= 0.75 * often.sum()


def test_invalid_fix_leaves_the_grid_unchanged():
    cfg = CarNavConfig()
    pp, out = _drive(cfg, n=10)
    before = (pp.grid.hits.copy(), pp.grid.seen.copy(), pp.grid.logodds.copy(), pp.grid.scans)
    pose = np.array([-3.0, -2.3, 0.3])
    fix, _ = gnss_fix(pose, cfg.gnss, None, 1.0)
    res = pp.step(
        lidar_scan(pose, WORLD, cfg.lidar), fix._replace(valid=False), imu_attitude(pose, cfg.imu)
    )
    assert not res.updated and len(res.points) > 0
    assert np.max(np.abs(res.pose - pose)) < 1e-3
    assert np.array_equal(pp.grid.hits, before[0]) and np.array_equal(pp.grid.seen, before[1])
    assert np.array_equal(pp.grid.logodds, before[2]) and pp.grid.scans == before[3]
    pp.reset()
    assert pp.grid.scans == 0 and pp.grid.seen.sum() == 0


def test_pipeline_is_deterministic_and_noise_degrades_gracefully():
    noisy = CarNavConfig(
        lidar=LidarConfig(range_noise_std=0.02),
        gnss=GnssConfig(noise_std=0.05),
        imu=ImuConfig(noise_std=0.005),
    )
    pa, oa = _drive(noisy, n=40, seed=9)
    pb, ob = _drive(noisy, n=40, seed=9)
    assert np.array_equal(pa.grid.seen, pb.grid.seen) and np.array_equal(
        pa.grid.logodds, pb.grid.logodds
    )
    assert all(np.array_equal(a[1].crop, b[1].crop) for a, b in zip(oa, ob, strict=True))
    err = np.array([np.hypot(*(res.pose[:2] - pose[:2])) for pose, res in oa])
    assert 0.01 < np.median(err) < 0.15  # 5 cm per axis → Rayleigh median ≈ 5.9 cm


@pytest.mark.parametrize(
    ("normalisation", "large"),
    [("seen", False), ("scans", False), ("logodds", False), ("seen", True), ("logodds", True)],
)
def test_one_call_pipeline_equals_its_public_parts(normalisation, large):
    """PerceptionPipeline.step (one compiled call) = estimate_pose, scan_to_world,
    OccupancyGrid.update, ObstacleTracker.update/observation and OccupancyGrid.crop,
    for a small extent (one row-major tile) and a large one (TILE × TILE tiles; the
    pipeline compiles a step per storage kind), in every normalisation."""
    from carnav_env.perception import ObstacleTracker, TrackerConfig

    cfg = CarNavConfig(
        lidar=LidarConfig(range_noise_std=0.02, mount_x=0.3),
        gnss=GnssConfig(noise_std=0.05, antenna_x=-0.2, antenna_h=1.1, fix_loss_prob=0.2),
        imu=ImuConfig(noise_std=0.005),
        grid=GridConfig(normalisation=normalisation, min_seen=2),
    )
    rng = np.random.default_rng(5)
    bounds = (-10.0, -10.0, 400.0, 400.0) if large else (-10.0, -10.0, 12.0, 10.0)
    spec = GridSpec.covering(bounds, cfg.grid)
    pp = PerceptionPipeline(cfg, spec)
    grid = OccupancyGrid(spec, cfg.grid)
    assert pp.grid.tiled == large
    tracker = ObstacleTracker(TrackerConfig(), spec, cfg.lidar)
    state, lost = None, 0
    for k in range(60):
        pose = np.array([-4.0 + 0.1 * k, -2.5 + 0.02 * k, 0.4 - 0.008 * k])
        ranges = lidar_scan(pose, WORLD, cfg.lidar, rng)
        fix, state = gnss_fix(pose, cfg.gnss, state, 0.05 * k, rng)
        att = imu_attitude(pose, cfg.imu, rng)
        res = pp.step(ranges, fix, att)
        est = estimate_pose(fix, att, cfg.gnss)
        scan = scan_to_world(ranges, est, cfg.lidar, cfg.vehicle, att.roll, att.pitch)
        if fix.valid:
            grid.update(scan, est)
            tracker.update(scan.points, scan.origin, est[2], ranges, cfg.dt)
        else:
            lost += 1
            tracker.coast(cfg.dt)
        assert np.array_equal(res.pose, est)
        assert np.array_equal(res.points, scan.points)
        assert res.updated == fix.valid
        assert np.array_equal(res.crop, grid.crop(est))
        assert np.array_equal(res.obstacles, tracker.observation(est))
    assert 3 < lost < 30
    for name in ("hits", "seen", "returns", "logodds"):
        assert np.array_equal(getattr(pp.grid, name), getattr(grid, name)), name
    assert pp.grid.scans == grid.scans and pp.grid.hits.sum() > 50


def test_pipeline_bad_inputs():
    cfg = CarNavConfig()
    pp = PerceptionPipeline(cfg, GridSpec(-20, -20, 0.5, 80, 80))
    pose = np.zeros(3)
    fix, _ = gnss_fix(pose, cfg.gnss, None, 0.0)
    att = imu_attitude(pose, cfg.imu)
    ranges = lidar_scan(pose, WORLD, cfg.lidar).astype(np.float64)
    bad = ranges.copy()
    bad[17] = np.nan
    with pytest.raises(ValueError, match=r"ranges\[17\]=nan"):
        pp.step(bad, fix, att)
    with pytest.raises(ValueError, match="shape"):
        pp.step(ranges[:-1], fix, att)
    with pytest.raises(ValueError, match="lat_deg"):
        pp.step(ranges, fix._replace(lat_deg=95.0), att)
    far, _ = gnss_fix(np.array([49_000.0, 0.0, 0.0]), cfg.gnss, None, 0.0)
    pp.step(ranges, far, att)  # 49 km: still accepted
    far = far._replace(lon_deg=far.lon_deg + 0.02)  # about 51 km east
    with pytest.raises(ValueError, match="max_distance"):
        pp.step(ranges, far, att)
    with pytest.raises(ValueError, match="attitude"):
        pp.step(ranges, fix, Attitude(0.0, np.nan, 0.0))
    assert pp.grid.scans == 1  # only the good step was integrated
