"""Perception speed figures for ``carnav bench`` (ALGORITHMS §1–2 hot path).

Targets (issue 3): one 361-beam scan updates the grid (free-space traversal in the
local window included) in ≤ 100 µs median; the env's whole per-step perception
(simulate GNSS + IMU, estimate the pose, scan to world, grid update, obstacle
tracking, crop) costs ≤ ~50 µs median at 181 beams. Issue 8 adds the obstacle
tracker alone (detection clusters, association, Kalman filters) on a ``dynamic``
layout with movers, through its public ``update``. Scans are precomputed so only
perception is timed; the car drives a curve through a seeded ``random`` layout with walls (default
config: 0.5 m cells, 30 m × 30 m window, 64 × 64 crop). Figures are medians of
wall time per call on one core, numba compile excluded.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np

from carnav_env.config import CarNavConfig, LidarConfig
from carnav_env.grid_kernels import read_window, window_origin
from carnav_env.perception import (
    GridSpec,
    ObstacleTracker,
    OccupancyGrid,
    PerceptionPipeline,
    TrackerConfig,
    scan_to_world,
)
from carnav_env.raycast import WorldGeometry
from carnav_env.scenarios import make_scenario
from carnav_env.sensors import gnss_fix, imu_attitude, lidar_scan, tangent_plane


def _median_us(fn: Callable[[int], object], n: int) -> float:
    fn(0)  # warm-up (compile, caches)
    times = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        fn(k)
        times[k] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)


def _scene(n_beams: int, n_poses: int):
    cfg = CarNavConfig(lidar=LidarConfig(n_beams=n_beams))
    layout = make_scenario("random", difficulty=0.7).sample(np.random.default_rng(0))
    geometry = layout.geometry()
    spec = GridSpec.covering(layout.bounds, cfg.grid)
    x0, y0, th0 = layout.start
    s = np.linspace(0.0, 1.0, n_poses)
    tx, ty = layout.target
    poses = np.stack([x0 + s * (tx - x0), y0 + s * (ty - y0), th0 + 0.5 * np.sin(6.0 * s)], axis=1)
    ranges = [lidar_scan(p, geometry, cfg.lidar) for p in poses]
    return cfg, spec, poses, ranges


def _tracker_row(n: int) -> tuple[str, float, str]:
    """Obstacle tracker per scan on a ``dynamic`` layout (6 movers), 181 beams."""
    cfg = CarNavConfig()
    layout = make_scenario("dynamic", difficulty=1.0).sample(np.random.default_rng(0))
    static = layout.geometry()
    spec = GridSpec.covering(layout.bounds, cfg.grid)
    x0, y0, th0 = layout.start
    tx, ty = layout.target
    m = 200
    s = np.linspace(0.0, 1.0, m)
    poses = np.stack([x0 + s * (tx - x0), y0 + s * (ty - y0), th0 + 0.5 * np.sin(6.0 * s)], 1)
    scans = []
    for k, pose in enumerate(poses):
        ranges = lidar_scan(pose, layout.geometry_at(0.05 * k, static), cfg.lidar)
        scans.append((scan_to_world(ranges, pose, cfg.lidar, cfg.vehicle), pose[2], ranges))
    tracker = ObstacleTracker(TrackerConfig(), spec, cfg.lidar)

    def update(k: int) -> None:
        if k % m == 0:
            tracker.reset()
        scan, heading, ranges = scans[k % m]
        tracker.update(scan.points, scan.origin, heading, ranges, 0.05)

    return ("obstacle tracker update, 181 beams, dynamic layout", _median_us(update, n), "us")


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Median latencies of the perception hot path.

    Args:
        quick: Fewer repetitions (a smoke run).

    Returns:
        Rows ``(name, value, unit)``.
    """
    n = 300 if quick else 3000
    rows: list[tuple[str, float, str]] = []

    cfg, spec, poses, ranges = _scene(361, 200)
    scans = [
        scan_to_world(r, p, cfg.lidar, cfg.vehicle) for r, p in zip(ranges, poses, strict=True)
    ]
    grid = OccupancyGrid(spec, cfg.grid)
    m = len(poses)
    rows.append(
        (
            "grid update, 361 beams (traversal in 30 m window)",
            _median_us(lambda k: grid.update(scans[k % m], poses[k % m]), n),
            "us",
        )
    )

    cfg, spec, poses, ranges = _scene(181, 200)
    pipe = PerceptionPipeline(cfg, spec)
    rng = np.random.default_rng(1)
    state = {"gnss": None}

    def step(k: int) -> None:
        pose = poses[k % m]
        fix, state["gnss"] = gnss_fix(pose, cfg.gnss, state["gnss"], 0.05 * k, rng)
        pipe.step(ranges[k % m], fix, imu_attitude(pose, cfg.imu, rng))

    rows.append(
        (
            "perception step, 181 beams (GNSS+IMU+pose+scan+grid+tracks+crop)",
            _median_us(step, n),
            "us",
        )
    )
    noisy = dataclasses.replace(
        cfg,
        gnss=dataclasses.replace(cfg.gnss, noise_std=0.05),
        imu=dataclasses.replace(cfg.imu, noise_std=0.002),
    )
    pipe_noisy = PerceptionPipeline(noisy, spec)
    state_noisy = {"gnss": None}

    def step_noisy(k: int) -> None:
        pose = poses[k % m]
        fix, state_noisy["gnss"] = gnss_fix(pose, noisy.gnss, state_noisy["gnss"], 0.05 * k, rng)
        pipe_noisy.step(ranges[k % m], fix, imu_attitude(pose, noisy.imu, rng))

    rows.append(("perception step, 181 beams, GNSS/IMU noise on", _median_us(step_noisy, n), "us"))
    g = pipe.grid
    rows.append(
        ("crop 64x64 (uint8, nearest cell)", _median_us(lambda k: g.crop(poses[k % m]), n), "us")
    )
    rows.append(
        (
            f"global probability map {spec.nx}x{spec.ny} (grid.probability)",
            _median_us(lambda k: g.probability(), max(50, n // 10)),
            "us",
        )
    )
    rows.append(
        (
            "scan_to_world, 181 beams (public API)",
            _median_us(
                lambda k: scan_to_world(ranges[k % m], poses[k % m], cfg.lidar, cfg.vehicle), n
            ),
            "us",
        )
    )
    rows.append(_tracker_row(n))
    rows.extend(tiled_map_rows(quick))
    plane = tangent_plane(cfg.gnss)
    rows.append(
        (
            "TangentPlane.to_enu (scalar)",
            _median_us(lambda k: plane.to_enu(14.0361, 100.7281, 2.5), n),
            "us",
        )
    )
    rows.append(
        (
            "TangentPlane.from_enu (scalar)",
            _median_us(lambda k: plane.from_enu(10.0, 11.0, 0.5), n),
            "us",
        )
    )
    return rows


# ------------------------------------------------------------ kilometre routes (issue 15)
def _mission_route(spacing: float, seed: int = 0) -> tuple[np.ndarray, WorldGeometry]:
    """Car poses every ``spacing`` m along a 1 km route of 8 waypoints, with clutter.

    7 legs of ~143 m with turns of up to ±75°; a disc or a box every ~4 m of route,
    3–15 m to either side.
    """
    rng = np.random.default_rng(seed)
    heading, p = 0.0, np.zeros(2)
    waypoints = [p.copy()]
    for _ in range(7):
        heading += rng.uniform(-1.3, 1.3)
        p = p + (1000.0 / 7.0) * np.array([math.cos(heading), math.sin(heading)])
        waypoints.append(p.copy())
    w = np.array(waypoints)
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, arc[-1], spacing)
    xy = np.stack([np.interp(s, arc, w[:, 0]), np.interp(s, arc, w[:, 1])], axis=1)
    leg = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1)
    d = np.diff(w, axis=0)[leg]
    th = np.arctan2(d[:, 1], d[:, 0])
    # Clutter: a disc or a box every ~4 m of route, on either side.
    n_obs = int(arc[-1] / 4.0)
    at = rng.uniform(0.0, arc[-1], n_obs)
    k = np.clip(np.searchsorted(arc, at, side="right") - 1, 0, len(seg) - 1)
    u = np.diff(w, axis=0)[k] / seg[k, None]
    base = w[k] + u * (at - arc[k])[:, None]
    off = rng.choice([-1.0, 1.0], n_obs) * rng.uniform(3.0, 15.0, n_obs)
    centres = base + off[:, None] * np.stack([-u[:, 1], u[:, 0]], axis=1)
    r = rng.uniform(0.3, 1.0, n_obs)
    is_box = rng.random(n_obs) < 0.4
    circles = np.column_stack([centres[~is_box], r[~is_box]])
    segs = []
    for (cx, cy), h in zip(centres[is_box], r[is_box], strict=True):
        c = [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)]
        segs += [(*c[i], *c[(i + 1) % 4]) for i in range(4)]
    return np.column_stack([xy, th]), WorldGeometry(circles, np.array(segs).reshape(-1, 4))


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 1e6


def mission_memory(spacing: float) -> dict[str, float]:
    """Resident memory of one pipeline driven along the 1 km route (run in a fresh process).

    The baseline is the process after imports, compilation (a pipeline on a small
    grid) and the precomputed sensor readings; the figure is the largest RSS seen
    while driving, minus that baseline.
    """
    cfg = CarNavConfig()
    poses, world = _mission_route(spacing)
    rng = np.random.default_rng(1)
    readings, state = [], None
    for k, pose in enumerate(poses):
        fix, state = gnss_fix(pose, cfg.gnss, state, 0.05 * k, rng)
        readings.append((lidar_scan(pose, world, cfg.lidar), fix, imu_attitude(pose, cfg.imu, rng)))
    warm = PerceptionPipeline(cfg, GridSpec(-20.0, -20.0, cfg.grid.cell, 80, 80))
    for r in readings[:5]:
        warm.step(*r)
    del warm
    x0, y0 = poses[:, :2].min(axis=0)
    x1, y1 = poses[:, :2].max(axis=0)
    spec = GridSpec.covering((x0, y0, x1, y1), cfg.grid)
    base = _rss_mb()
    pipe = PerceptionPipeline(cfg, spec)
    peak = base
    for k, r in enumerate(readings):
        pipe.step(*r)
        if k % 200 == 0:
            peak = max(peak, _rss_mb())
    peak = max(peak, _rss_mb())
    dense_mb = spec.nx * spec.ny * 21 / 1e6
    return {
        "rss_mb": peak - base,
        "grid_mb": pipe.grid.nbytes / 1e6,
        "tiles": pipe.grid.tiles_in_use,
        "dense_mb": dense_mb,
        "steps": len(readings),
    }


def tiled_map_rows(quick: bool) -> list[tuple[str, float, str]]:
    """The global map at kilometre scale (issue 15): memory, update and step costs, window read.

    Along the 1 km, 8-waypoint route of :func:`_mission_route` with clutter (poses
    every 0.5 m with ``quick``, else every 0.1 m, i.e. 2 m/s at 20 Hz), on a grid
    covering the route's bounding box plus the margin; the paper scenario's
    perception step is measured in the same run for comparison. The memory figure
    comes from a fresh process (:func:`mission_memory`).
    """
    spacing = 0.5 if quick else 0.1
    code = f"import json, {__name__} as m; print(json.dumps(m.mission_memory({spacing})))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    mem = json.loads(done.stdout.strip().splitlines()[-1])
    rows = [
        ("1 km route: pipeline RSS above process baseline", mem["rss_mb"], "MB"),
        (f"1 km route: grid storage, {mem['tiles']} tiles", mem["grid_mb"], "MB"),
        ("1 km route: same extent as a dense grid would take", mem["dense_mb"], "MB"),
    ]
    cfg = CarNavConfig()
    poses, world = _mission_route(spacing)
    x0, y0 = poses[:, :2].min(axis=0)
    x1, y1 = poses[:, :2].max(axis=0)
    spec = GridSpec.covering((x0, y0, x1, y1), cfg.grid)
    m = min(len(poses), 3000 if quick else 10000)
    rng = np.random.default_rng(1)
    readings, state = [], None
    for k, pose in enumerate(poses[:m]):
        fix, state = gnss_fix(pose, cfg.gnss, state, 0.05 * k, rng)
        readings.append((lidar_scan(pose, world, cfg.lidar), fix, imu_attitude(pose, cfg.imu, rng)))
    pipe = PerceptionPipeline(cfg, spec)
    rows.append(
        (
            "perception step, 181 beams, 1 km route (tiled grid)",
            _median_us(lambda k: pipe.step(*readings[k % m]), m),
            "us",
        )
    )
    paper = make_scenario("paper").sample(np.random.default_rng(0))
    p_poses = np.linspace([0.0, 0.0, 0.8], [30.0, 30.0, 0.7], 200)
    p_geom = paper.geometry()
    p_read, state = [], None
    for k, pose in enumerate(p_poses):
        fix, state = gnss_fix(pose, cfg.gnss, state, 0.05 * k, rng)
        p_read.append((lidar_scan(pose, p_geom, cfg.lidar), fix, imu_attitude(pose, cfg.imu, rng)))
    p_pipe = PerceptionPipeline(cfg, GridSpec.covering(paper.bounds, cfg.grid))
    rows.append(
        (
            "perception step, 181 beams, paper scenario (reference)",
            _median_us(lambda k: p_pipe.step(*p_read[k % 200]), m),
            "us",
        )
    )
    lidar = LidarConfig(n_beams=361)
    scans = [scan_to_world(lidar_scan(p, world, lidar), p, lidar, cfg.vehicle) for p in poses[:m]]
    grid = OccupancyGrid(spec, cfg.grid)
    rows.append(
        (
            "grid update, 361 beams, 1 km route (tiled, growing)",
            _median_us(lambda k: grid.update(scans[k % m], poses[k % m]), m),
            "us",
        )
    )
    buf = np.empty((128, 128), dtype=np.uint8)
    args = grid.kernel_args

    def window(k: int) -> None:
        x, y = poses[(7 * k) % m, :2]
        ix0, iy0, _, _ = window_origin(args, x, y, 128)
        read_window(args, ix0, iy0, buf)

    rows.append(("map window 128x128 (compiled read_window)", _median_us(window, 2000), "us"))
    rows.append(
        (
            "map window 128x128 (OccupancyGrid.window)",
            _median_us(lambda k: grid.window(poses[(7 * k) % m], 128, out=buf), 2000),
            "us",
        )
    )
    return rows
