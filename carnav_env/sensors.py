"""Simulated sensors as pure functions of pose, world geometry, config and rng.

Lidar: a 180° planar scanner like the SICK LMS511 (paper §2, Eqn 3 input).
GNSS and IMU: see below the marker; they report in the devices' own conventions
(geodetic fix, NED yaw) so the perception code converts them exactly as on the vehicle.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray

from carnav_env.config import LidarConfig
from carnav_env.raycast import WorldGeometry, cast_rays


@functools.lru_cache(maxsize=32)
def _beam_angles_cached(cfg: LidarConfig) -> NDArray[np.float64]:
    a = np.linspace(-0.5 * cfg.fov, 0.5 * cfg.fov, cfg.n_beams)
    a.flags.writeable = False
    return a


def beam_angles(cfg: LidarConfig) -> NDArray[np.float64]:
    """Body-frame beam angles [rad], −fov/2 (right) … +fov/2 (left), counter-clockwise.

    The returned array is read-only and shared between calls.
    """
    return _beam_angles_cached(cfg)


def scanner_origin(pose: NDArray[np.float64], cfg: LidarConfig) -> tuple[float, float]:
    """World position of the scanner for the car-centre pose (x, y, θ)."""
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = math.cos(th), math.sin(th)
    return x + c * cfg.mount_x - s * cfg.mount_y, y + s * cfg.mount_x + c * cfg.mount_y


def lidar_scan(
    pose: NDArray[np.float64],
    geometry: WorldGeometry,
    cfg: LidarConfig,
    rng: np.random.Generator | None = None,
) -> NDArray[np.float32]:
    """Simulate one scan.

    Args:
        pose: Car-centre pose (x [m], y [m], θ [rad]) in the world frame.
        geometry: Obstacles the beams can hit.
        cfg: Scanner configuration (beams, range, mount, noise, dropout).
        rng: Random generator; required when noise or dropout is configured.

    Returns:
        ``(n_beams,)`` float32 ranges [m], beam order as :func:`beam_angles`;
        no echo (or a dropped beam) reads exactly ``cfg.max_range``.
    """
    ox, oy = scanner_origin(pose, cfg)
    ranges = cast_rays(ox, oy, beam_angles(cfg) + float(pose[2]), cfg.max_range, geometry)
    if cfg.range_noise_std > 0.0 or cfg.dropout_prob > 0.0:
        if rng is None:
            raise ValueError("lidar_scan: an rng is required when noise or dropout is configured")
        hit = ranges < cfg.max_range
        if cfg.range_noise_std > 0.0:
            noisy = ranges + rng.normal(0.0, cfg.range_noise_std, ranges.shape)
            ranges = np.where(hit, np.clip(noisy, 0.0, np.nextafter(cfg.max_range, 0)), ranges)
        if cfg.dropout_prob > 0.0:
            ranges = np.where(rng.random(ranges.shape) < cfg.dropout_prob, cfg.max_range, ranges)
    return ranges.astype(np.float32)


# --- GNSS and IMU ---
