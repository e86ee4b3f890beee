"""Simulated sensors as pure functions of pose, world geometry, config and rng.

Lidar: a 180° planar scanner like the SICK LMS511 (paper §2, Eqn 3 input).
GNSS and IMU: see below the marker; they report in the devices' own conventions
(geodetic fix, NED yaw) so the perception code converts them exactly as on the vehicle.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.config import LidarConfig
from carnav_env.raycast import WorldGeometry, cast_fan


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


def check_ranges(ranges: ArrayLike, n_beams: int) -> NDArray:
    """A scan as a contiguous float32/float64 ``(n_beams,)`` array (no copy when it is one).

    Raises:
        ValueError: a scan of another shape.
    """
    if (
        type(ranges) is np.ndarray
        and ranges.dtype == np.float32
        and ranges.shape == (n_beams,)
        and ranges.flags.c_contiguous
    ):
        return ranges  # the simulated scan: nothing to convert
    r = np.asarray(ranges)
    if r.dtype not in (np.float32, np.float64):
        r = r.astype(np.float64)
    if r.ndim != 1 or r.shape[0] != n_beams:
        raise ValueError(f"ranges must have shape ({n_beams},), got {r.shape}")
    return np.ascontiguousarray(r)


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
    ranges = cast_fan(
        ox,
        oy,
        float(pose[2]) - 0.5 * cfg.fov,
        cfg.angle_increment,
        cfg.n_beams,
        cfg.max_range,
        geometry,
    )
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
# GNSS and IMU (ALGORITHMS §1.1–1.3): pure functions of the true pose, the config,
# an explicit sensor state and the rng. They report in the devices' conventions
# (a geodetic fix; roll, pitch and NED yaw), so the perception code converts them
# back exactly as on the vehicle (carnav_env.perception.estimate_pose).

from dataclasses import dataclass  # noqa: E402

from carnav_env.config import GnssConfig, ImuConfig  # noqa: E402
from carnav_env.geodesy import TangentPlane  # noqa: E402
from carnav_env.geometry import wrap_angle  # noqa: E402
from carnav_env.types import Attitude, GnssFix  # noqa: E402  (re-exported)


@dataclass(frozen=True)
class GnssState:
    """What the simulated receiver remembers between calls (passed in, returned).

    Attributes:
        last_fix: The last *measured* (valid) fix, or ``None`` before the first one.
    """

    last_fix: GnssFix | None = None


@functools.lru_cache(maxsize=16)
def tangent_plane(cfg: GnssConfig) -> TangentPlane:
    """The (cached, immutable) ENU tangent plane at ``cfg``'s geodetic origin."""
    return TangentPlane(cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_h)


def antenna_position(pose: NDArray[np.float64], cfg: GnssConfig) -> tuple[float, float, float]:
    """ENU position [m] of the antenna for the car-centre pose (x, y, θ) on flat ground.

    The ground plane lies ``cfg.antenna_h`` below the origin height, so the
    antenna itself is at up = 0.
    """
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = math.cos(th), math.sin(th)
    return x + c * cfg.antenna_x - s * cfg.antenna_y, y + s * cfg.antenna_x + c * cfg.antenna_y, 0.0


def gnss_fix(
    pose: NDArray[np.float64],
    cfg: GnssConfig,
    state: GnssState | None,
    t: float,
    rng: np.random.Generator | None = None,
) -> tuple[GnssFix, GnssState]:
    """Simulate the GNSS receiver at time ``t``: latitude, longitude, height of the antenna.

    A new measurement is taken when none exists yet, when ``cfg.rate_hz`` is 0,
    or when ``1 / rate_hz`` has passed since the last one; otherwise the last fix
    is returned unchanged (still valid, its stamp shows its age). A due
    measurement is lost with probability ``cfg.fix_loss_prob``: the last fix is
    then returned with ``valid=False``. The first measurement of a run is never
    lost (the receiver is assumed to have a fix when the episode starts).
    Horizontal noise is Gaussian, ``cfg.noise_std`` per axis, in the ENU plane.

    Args:
        pose: True car-centre pose (x [m], y [m], θ [rad]), world ENU-planar.
        cfg: Receiver configuration (origin, antenna lever arm, noise, rate, loss).
        state: Receiver state from the previous call, or ``None`` at the start.
        t: Current time [s]; must not go backwards.
        rng: Random generator; required when noise or fix loss is configured.

    Returns:
        ``(fix, new_state)``.

    Raises:
        ValueError: non-finite pose or time, time going backwards, a missing rng,
            or an antenna more than 50 km from the origin.
    """
    if not math.isfinite(t):
        raise ValueError(f"gnss_fix: t={t!r} must be finite")
    if state is None:
        state = GnssState()
    if (cfg.noise_std > 0.0 or cfg.fix_loss_prob > 0.0) and rng is None:
        raise ValueError("gnss_fix: an rng is required when noise or fix loss is configured")
    last = state.last_fix
    if last is not None:
        if t < last.stamp:
            raise ValueError(f"gnss_fix: t={t!r} is before the last fix stamp={last.stamp!r}")
        if cfg.rate_hz > 0.0 and t - last.stamp < 1.0 / cfg.rate_hz - 1e-9:
            return last, state
        if cfg.fix_loss_prob > 0.0 and rng.random() < cfg.fix_loss_prob:  # type: ignore[union-attr]
            return last._replace(valid=False), state
    e, n, u = antenna_position(pose, cfg)
    if not (math.isfinite(e) and math.isfinite(n) and math.isfinite(float(pose[2]))):
        raise ValueError(f"gnss_fix: pose={pose!r} must be finite")
    if cfg.noise_std > 0.0:
        de, dn = rng.normal(0.0, cfg.noise_std, 2)  # type: ignore[union-attr]
        e += float(de)
        n += float(dn)
    lat, lon, h = tangent_plane(cfg).from_enu(e, n, u)
    fix = GnssFix(lat, lon, h, float(t), True)
    return fix, GnssState(fix)


def heading_to_yaw(heading: float) -> float:
    """ENU-planar heading θ (CCW from east) → NED yaw ψ = wrap(π/2 − θ) (ALGORITHMS §1.3)."""
    return wrap_angle(0.5 * math.pi - heading)


def yaw_to_heading(yaw: float) -> float:
    """NED yaw ψ (clockwise from north) → ENU-planar heading θ = wrap(π/2 − ψ) (§1.3)."""
    return wrap_angle(0.5 * math.pi - yaw)


def imu_attitude(
    pose: NDArray[np.float64],
    cfg: ImuConfig,
    rng: np.random.Generator | None = None,
    roll: float = 0.0,
    pitch: float = 0.0,
) -> Attitude:
    """Simulate the IMU: roll, pitch and NED yaw with constant bias and white noise.

    Args:
        pose: True car-centre pose (x, y, θ); only θ is used.
        cfg: IMU configuration (noise, yaw bias, roll/pitch bias).
        rng: Random generator; required when ``cfg.noise_std > 0``.
        roll: True roll [rad] (0 in the flat simulated world).
        pitch: True pitch [rad] (0 in the flat simulated world).

    Returns:
        The reported :class:`Attitude`; yaw wrapped to [-π, π).

    Raises:
        ValueError: a non-finite heading, roll or pitch, or a missing rng.
    """
    th = float(pose[2])
    if not (math.isfinite(th) and math.isfinite(roll) and math.isfinite(pitch)):
        raise ValueError(f"imu_attitude: heading={th!r}, roll={roll!r}, pitch={pitch!r}")
    r = roll + cfg.roll_pitch_bias
    p = pitch + cfg.roll_pitch_bias
    y = 0.5 * math.pi - th + cfg.yaw_bias
    if cfg.noise_std > 0.0:
        if rng is None:
            raise ValueError("imu_attitude: an rng is required when noise is configured")
        nr, np_, ny = rng.normal(0.0, cfg.noise_std, 3)
        r += float(nr)
        p += float(np_)
        y += float(ny)
    return Attitude(r, p, wrap_angle(y))
