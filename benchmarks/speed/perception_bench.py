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
import time
from collections.abc import Callable

import numpy as np

from carnav_env.config import CarNavConfig, LidarConfig
from carnav_env.perception import (
    GridSpec,
    ObstacleTracker,
    OccupancyGrid,
    PerceptionPipeline,
    TrackerConfig,
    scan_to_world,
)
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
