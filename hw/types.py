"""Typed, timestamped samples that the drivers publish (PROTOCOLS.md §5.3, §7).

Plain frozen dataclasses whose fields follow the ROS messages they mirror
(``sensor_msgs/LaserScan``, ``NavSatFix``, ``Imu``) one for one, plus the stamp
every sample carries. Units are SI, angles radians.
Vendor frames are kept where the rest of the project expects them: the attitude is
stored as the device's NED Euler angles (what ``carnav_env``'s perception consumes,
ALGORITHMS §1.3) and the ROS (ENU/FLU) orientation is derived from it (PROTOCOLS §2.7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from carnav_env.geometry import wrap_angle

NO_FIX = -1
"""``NavSatStatus.status``: no fix."""
FIX = 0
"""``NavSatStatus.status``: unaugmented fix."""
SBAS_FIX = 1
"""``NavSatStatus.status``: satellite-based augmentation."""
GBAS_FIX = 2
"""``NavSatStatus.status``: ground-based augmentation (DGNSS, RTK)."""


@dataclass(frozen=True, slots=True)
class Stamp:
    """When and in which order a sample arrived."""

    host_time: float
    """Host clock time at which the bytes were received [s] (the injectable clock's)."""
    seq: int
    """Per-driver publish counter, starting at 0."""
    device_time: float | None = None
    """Device clock of the measurement, unwrapped [s]; ``None`` if the device sends none."""


@dataclass(frozen=True, slots=True, eq=False)
class LaserScan:
    """One planar scan, ROS ``sensor_msgs/LaserScan`` semantics (REP-117)."""

    stamp: Stamp
    angle_min: float
    """Angle of sample 0 in the ``laser`` frame (0 = forward, CCW positive) [rad]."""
    angle_increment: float
    """Angle between samples [rad]."""
    time_increment: float
    """Time between samples [s]."""
    scan_time: float
    """Time between scans [s]."""
    range_min: float
    """Minimum valid range [m]."""
    range_max: float
    """Maximum valid range [m]."""
    ranges: np.ndarray
    """float32 ranges [m]; ``+inf`` = no echo, ``nan`` = invalid."""
    intensities: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    """float32 remission values, empty when the scanner sends none."""
    degraded: bool = False
    """The device reported a non-zero status (contamination warning/error)."""
    telegram_counter: int = 0
    """Device telegram counter (gaps = lost telegrams)."""
    scan_counter: int = 0
    """Device scan counter."""

    @property
    def angle_max(self) -> float:
        """Angle of the last sample [rad]."""
        return self.angle_min + (len(self.ranges) - 1) * self.angle_increment

    def angles(self) -> np.ndarray:
        """Angles of all samples (float64) [rad]."""
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))


@dataclass(frozen=True, slots=True)
class NavSatFix:
    """A GNSS position, ROS ``sensor_msgs/NavSatFix`` semantics."""

    stamp: Stamp
    status: int
    """One of :data:`NO_FIX`, :data:`FIX`, :data:`SBAS_FIX`, :data:`GBAS_FIX`."""
    latitude: float
    """Geodetic latitude [deg], + north; ``nan`` without a fix."""
    longitude: float
    """Longitude [deg], + east; ``nan`` without a fix."""
    altitude: float
    """Height above the WGS-84 ellipsoid [m]; ``nan`` if unknown."""
    position_covariance: tuple[float, ...] = (0.0,) * 9
    """ENU covariance, row-major [m²]."""
    position_covariance_type: int = 0
    """0 unknown, 1 approximated, 2 diagonal known, 3 known."""
    source: str = ""
    """Which stream produced it (``nmea``, ``mip-gps``, ``mip-nav``)."""

    @property
    def has_fix(self) -> bool:
        """True when the status is a fix and the coordinates are finite."""
        return self.status >= FIX and math.isfinite(self.latitude) and math.isfinite(self.longitude)


@dataclass(frozen=True, slots=True)
class Imu:
    """Attitude and rates, ROS ``sensor_msgs/Imu`` plus the vendor NED Euler angles."""

    stamp: Stamp
    roll: float
    """Roll about the forward axis, NED/FRD 3-2-1 convention [rad]."""
    pitch: float
    """Pitch, NED/FRD 3-2-1 convention [rad]."""
    yaw: float
    """Yaw from north towards east (NED) [rad]."""
    angular_velocity: tuple[float, float, float] = (math.nan,) * 3
    """Body rates in FLU [rad/s] (``nan`` if not provided)."""
    linear_acceleration: tuple[float, float, float] = (math.nan,) * 3
    """Specific force in FLU, gravity included [m/s²] (``nan`` if not provided)."""
    valid: bool = True
    """The device flagged the attitude valid."""

    @property
    def heading_enu(self) -> float:
        """Planar ENU heading θ = wrap(π/2 − ψ) (ALGORITHMS §1.3) [rad]."""
        return wrap_angle(math.pi / 2 - self.yaw)

    @property
    def orientation(self) -> tuple[float, float, float, float]:
        """ROS orientation quaternion (x, y, z, w) of FLU relative to ENU (PROTOCOLS §2.7)."""
        return euler_to_quaternion(self.roll, -self.pitch, wrap_angle(math.pi / 2 - self.yaw))


@dataclass(frozen=True, slots=True)
class InsStatus:
    """Navigation-filter status (MIP 0x82/10)."""

    stamp: Stamp
    filter_state: int
    """0 start-up, 1 initialising, 2 running valid, 3 running with error."""
    dynamics_mode: int
    status_flags: int

    @property
    def valid(self) -> bool:
        """Filter running with a valid solution and GPS available."""
        return self.filter_state == 2 and not self.status_flags & 0x0002


@dataclass(frozen=True, slots=True)
class ActuatorFeedback:
    """What the actuator backend measures (encoders) and its enable state."""

    stamp: Stamp
    steering_angle: float
    """Measured steering angle φ [rad]."""
    speed: float
    """Measured front-axle speed u1 [m/s]."""
    enabled: bool


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )
