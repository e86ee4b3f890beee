"""Build the env's observation from real sensor samples (the sim ↔ real contract, PROTOCOLS §7).

The laser scan is resampled onto the env's beams (:func:`resample_scan`), the
GNSS fix and the IMU attitude go unchanged into the same
:class:`carnav_env.perception.PerceptionPipeline` the env runs (Eqns 1–4, §2),
and the observation dict is assembled by the env's own
:func:`carnav_env.observation.assemble_observation`: goal in the body frame of the
estimated pose, the last commanded front-axle speed, the measured steering angle
and θ̇ = (u1/ℓ) sin φ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from carnav_env.config import CarNavConfig
from carnav_env.observation import assemble_observation, state_bounds
from carnav_env.perception import GridSpec, PerceptionPipeline, PerceptionResult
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


def to_gnss_fix(fix: NavSatFix, fallback_h: float) -> GnssFix:
    """The perception's :class:`carnav_env.sensors.GnssFix` of a valid NavSatFix."""
    h = fix.altitude if math.isfinite(fix.altitude) else fallback_h
    return GnssFix(fix.latitude, fix.longitude, h, fix.stamp.host_time, fix.has_fix)


def to_attitude(imu: Imu) -> Attitude:
    """The perception's :class:`carnav_env.sensors.Attitude` (roll, pitch, NED yaw)."""
    return Attitude(imu.roll, imu.pitch, imu.yaw)


@dataclass
class Observed:
    """One built observation and what produced it."""

    obs: dict[str, np.ndarray]
    result: PerceptionResult
    distance_to_goal: float


class ObservationBuilder:
    """The env's observation assembly over a perception pipeline.

    Args:
        config: The env config the policy was trained with.
        spec: Global grid geometry.
        target: Target (x, y) in the tangent plane [m].
    """

    def __init__(self, config: CarNavConfig, spec: GridSpec, target: tuple[float, float]) -> None:
        self.config = config
        self.perception = PerceptionPipeline(config, spec)
        self.target = (float(target[0]), float(target[1]))
        self.angles = np.asarray(beam_angles(config.lidar), dtype=np.float64)
        self._low, self._high = state_bounds(config)

    def ranges(self, scan: LaserScan) -> NDArray[np.float32]:
        """The scan resampled onto the env's beams."""
        return resample_scan(scan, self.angles, self.config.lidar.max_range)

    def build(
        self,
        ranges: NDArray[np.float32],
        fix: GnssFix,
        attitude: Attitude,
        speed: float,
        steer: float,
        integrate: bool = True,
    ) -> Observed:
        """Run perception and assemble ``{"scan", "grid", "state"}`` like the env.

        Args:
            ranges: Env-convention ranges (:meth:`ranges`).
            fix: The GNSS fix (``valid=False`` holds the position without mapping).
            attitude: IMU attitude.
            speed: Front-axle speed commanded on the last tick [m/s].
            steer: Measured steering angle [rad].
            integrate: Update the grid with this scan (False when the scan is not new).

        Raises:
            ValueError: from the perception on malformed input.
        """
        if not integrate and fix.valid:
            fix = fix._replace(valid=False)
        result = self.perception.step(ranges, fix, attitude)
        obs = assemble_observation(
            np.array(ranges, dtype=np.float32),
            result.pose,
            result.crop,
            self.target,
            speed,
            steer,
            self.config,
            self._low,
            self._high,
            obstacles=result.obstacles,
        )
        dx, dy = self.target[0] - float(result.pose[0]), self.target[1] - float(result.pose[1])
        return Observed(obs, result, math.hypot(dx, dy))
