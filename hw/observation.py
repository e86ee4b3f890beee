"""Real sensor samples in the env's types, for the shared observation path (PROTOCOLS §7).

The hardware adapter builds its observation with the env's own
:class:`carnav_env.observe.ObservationBuilder` (the same perception, Eqns 1–4, §2,
and the same observation dict). What is specific to the vehicle lives here: the
laser scan resampled onto the env's beams (:func:`env_ranges`, :func:`resample_scan`),
and the decoded ``NavSatFix`` and ``Imu`` as the perception's
:class:`~carnav_env.sensors.GnssFix` and :class:`~carnav_env.sensors.Attitude`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from carnav_env.config import LidarConfig
from carnav_env.sensors import Attitude, GnssFix, beam_angles
from hw.types import Imu, LaserScan, NavSatFix


def resample_scan(
    scan: LaserScan, angles: NDArray[np.float64], max_range: float
) -> NDArray[np.float32]:
    """Ranges of a scan at the given body-frame beam angles, env convention.

    Each beam takes the nearest scanner sample within half an increment; beams
    outside the scanner's aperture, no-echo (``+inf``), invalid (NaN) and
    below-``range_min`` samples read ``max_range`` (the env's "no echo"); ranges
    are clipped to ``[0, max_range]``.
    """
    r = np.asarray(scan.ranges, dtype=np.float64)
    n = r.shape[0]
    out = np.full(angles.shape, max_range, dtype=np.float64)
    if n == 0 or not (math.isfinite(scan.angle_increment) and scan.angle_increment > 0):
        return out.astype(np.float32)
    idx = np.rint((angles - scan.angle_min) / scan.angle_increment).astype(np.int64)
    err = np.abs(scan.angle_min + idx * scan.angle_increment - angles)
    ok = (idx >= 0) & (idx < n) & (err <= 0.5 * scan.angle_increment + 1e-9)
    vals = r[np.clip(idx, 0, n - 1)]
    good = ok & np.isfinite(vals) & (vals >= scan.range_min) & (vals < max_range)
    out[good] = vals[good]
    return np.clip(out, 0.0, max_range).astype(np.float32)


def env_ranges(scan: LaserScan, lidar: LidarConfig) -> NDArray[np.float32]:
    """The scan on the env's beams (:func:`carnav_env.sensors.beam_angles`), a fresh array."""
    return resample_scan(scan, beam_angles(lidar), lidar.max_range)


def to_gnss_fix(fix: NavSatFix, fallback_h: float) -> GnssFix:
    """The perception's :class:`carnav_env.sensors.GnssFix` of a valid NavSatFix."""
    h = fix.altitude if math.isfinite(fix.altitude) else fallback_h
    return GnssFix(fix.latitude, fix.longitude, h, fix.stamp.host_time, fix.has_fix)


def to_attitude(imu: Imu) -> Attitude:
    """The perception's :class:`carnav_env.sensors.Attitude` (roll, pitch, NED yaw)."""
    return Attitude(imu.roll, imu.pitch, imu.yaw)
