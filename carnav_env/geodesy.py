"""Geodetic ↔ ECEF ↔ local tangent plane (paper Eqns 1–2, docs/ALGORITHMS.md §1.1–1.2).

Eqn 1 (geodetic → ECEF, WGS-84, docs/ALGORITHMS.md §1.1)::

    R_N = a / sqrt(1 − e² sin²φ)
    x = (R_N + h) cos φ cos λ,  y = (R_N + h) cos φ sin λ,  z = (R_N (1 − e²) + h) sin φ

Eqn 2 as corrected in docs/ALGORITHMS.md §1.2 (subtract the fixed origin *before* rotating,
rotation evaluated at the origin's latitude/longitude)::

    p_t = R_t^e(φ0, λ0) (p_e − p_e0)

with ``R_t^e`` the NED rotation (rows: north, east, down unit vectors in ECEF) or
its ENU counterpart (rows: east, north, up). The inverse ECEF → geodetic uses
Bowring's formula iterated three times (nanometre-level for any point
outside the Earth's inner 1000 km, at any latitude including the poles).

Two layers:

* Vectorised numpy functions (public API, tested against pymap3d):
  :func:`geodetic_to_ecef`, :func:`ecef_to_geodetic`, :func:`ecef_to_tangent`,
  :func:`tangent_to_ecef`, :func:`geodetic_to_tangent`, :func:`tangent_to_geodetic`.
  These are exact rigid transforms valid at any distance from the origin.
* :class:`TangentPlane`, the scalar hot path of the GNSS sensor and the pose
  estimator (origin ECEF point and rotation precomputed, ``math`` only). It
  refuses points more than :data:`MAX_TANGENT_DISTANCE` (50 km) from the origin,
  where a *flat* tangent-plane map (the grid, the planner) degrades: at 50 km the
  ground lies ~196 m below the plane.

Latitudes and longitudes are degrees at every public interface; heights are
ellipsoidal [m] (for NMEA GGA use h = h_MSL + N_geoid, docs/ALGORITHMS.md §1.1).
"""

from __future__ import annotations

import math
from typing import Literal

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

WGS84_A: float = 6378137.0
"""WGS-84 semi-major axis a [m]."""
WGS84_F: float = 1.0 / 298.257223563
"""WGS-84 flattening f."""
WGS84_B: float = WGS84_A * (1.0 - WGS84_F)
"""WGS-84 semi-minor axis b = a (1 − f) [m]."""
WGS84_E2: float = WGS84_F * (2.0 - WGS84_F)
"""First eccentricity squared e² = f (2 − f) ≈ 6.69437999014e-3."""
WGS84_E: float = math.sqrt(WGS84_E2)
"""First eccentricity e ≈ 0.0818191908 (the paper's 0.08181919, unrounded)."""
WGS84_EP2: float = WGS84_E2 / (1.0 - WGS84_E2)
"""Second eccentricity squared e'² = e² / (1 − e²)."""

MAX_TANGENT_DISTANCE: float = 50_000.0
"""Largest horizontal distance from the origin :class:`TangentPlane` accepts [m]."""

Frame = Literal["ned", "enu"]


def _check_frame(frame: str) -> None:
    if frame not in ("ned", "enu"):
        raise ValueError(f"frame={frame!r} is invalid: must be 'ned' or 'enu'")


def _check_latitudes(lat_deg: NDArray[np.float64], name: str = "lat_deg") -> None:
    if not np.all(np.isfinite(lat_deg)):
        raise ValueError(f"{name} must be finite, got {lat_deg[~np.isfinite(lat_deg)][:5]}")
    bad = np.abs(lat_deg) > 90.0
    if np.any(bad):
        raise ValueError(f"{name} must lie in [-90, 90] degrees, got {lat_deg[bad][:5]}")


def _check_finite(value: NDArray[np.float64], name: str) -> None:
    if not np.all(np.isfinite(value)):
        raise ValueError(f"{name} must be finite, got {value[~np.isfinite(value)][:5]}")


def _as_points(xyz: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(xyz, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {arr.shape}")
    _check_finite(arr, name)
    return arr


def tangent_rotation(
    origin_lat_deg: float, origin_lon_deg: float, frame: Frame = "ned"
) -> NDArray[np.float64]:
    """Rotation R_t^e (3×3) from ECEF to the tangent frame at the origin (Eqn 2).

    Args:
        origin_lat_deg: Origin geodetic latitude φ0 [deg], in [-90, 90].
        origin_lon_deg: Origin longitude λ0 [deg].
        frame: ``"ned"`` (rows north, east, down; the paper's) or ``"enu"``.

    Returns:
        The rotation matrix; ``p_t = R @ (p_e − p_e0)``.
    """
    _check_frame(frame)
    _check_latitudes(np.asarray([origin_lat_deg], dtype=np.float64), "origin_lat_deg")
    _check_finite(np.asarray([origin_lon_deg], dtype=np.float64), "origin_lon_deg")
    lat, lon = math.radians(origin_lat_deg), math.radians(origin_lon_deg)
    sp, cp, sl, cl = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    north = [-sp * cl, -sp * sl, cp]
    east = [-sl, cl, 0.0]
    down = [-cp * cl, -cp * sl, -sp]
    if frame == "ned":
        return np.array([north, east, down])
    return np.array([east, north, [-d for d in down]])


def geodetic_to_ecef(lat_deg: ArrayLike, lon_deg: ArrayLike, h: ArrayLike) -> NDArray[np.float64]:
    """Eqn 1: geodetic latitude, longitude [deg] and ellipsoidal height [m] to ECEF [m].

    Args:
        lat_deg: Geodetic latitude(s) φ [deg], in [-90, 90].
        lon_deg: Longitude(s) λ [deg].
        h: Ellipsoidal height(s) [m].

    Returns:
        ``(..., 3)`` ECEF coordinates [m]; the inputs broadcast against each other.

    Raises:
        ValueError: a latitude outside [-90, 90] or any non-finite input.
    """
    lat = np.asarray(lat_deg, dtype=np.float64)
    lon = np.asarray(lon_deg, dtype=np.float64)
    hh = np.asarray(h, dtype=np.float64)
    _check_latitudes(lat)
    _check_finite(lon, "lon_deg")
    _check_finite(hh, "h")
    phi, lam = np.radians(lat), np.radians(lon)
    sp, cp = np.sin(phi), np.cos(phi)
    rn = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sp * sp)
    x = (rn + hh) * cp * np.cos(lam)
    y = (rn + hh) * cp * np.sin(lam)
    z = (rn * (1.0 - WGS84_E2) + hh) * sp
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(
    xyz: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of Eqn 1: ECEF [m] to geodetic latitude, longitude [deg] and height [m].

    Bowring's parametric-latitude iteration (three passes) and the height
    formula ``h = p cos φ + z sin φ − a √(1 − e² sin²φ)``, which stays exact at
    the poles.

    Args:
        xyz: ``(..., 3)`` ECEF coordinates [m].

    Returns:
        ``(lat_deg, lon_deg, h)``, each of shape ``xyz.shape[:-1]``; longitude in (-180, 180].

    Raises:
        ValueError: wrong shape or non-finite input.
    """
    p3 = _as_points(xyz, "xyz")
    x, y, z = p3[..., 0], p3[..., 1], p3[..., 2]
    p = np.hypot(x, y)
    beta = np.arctan2(z, (1.0 - WGS84_F) * p)
    for _ in range(3):
        sb, cb = np.sin(beta), np.cos(beta)
        phi = np.arctan2(z + WGS84_EP2 * WGS84_B * sb**3, p - WGS84_E2 * WGS84_A * cb**3)
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(phi), np.cos(phi))
    sp, cp = np.sin(phi), np.cos(phi)
    h = p * cp + z * sp - WGS84_A * np.sqrt(1.0 - WGS84_E2 * sp * sp)
    return np.degrees(phi), np.degrees(np.arctan2(y, x)), h


def ecef_to_tangent(
    xyz: ArrayLike,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_h: float,
    frame: Frame = "ned",
) -> NDArray[np.float64]:
    """Eqn 2 (corrected): ECEF [m] to the tangent plane at a fixed origin.

    Args:
        xyz: ``(..., 3)`` ECEF coordinates [m].
        origin_lat_deg: Origin latitude φ0 [deg].
        origin_lon_deg: Origin longitude λ0 [deg].
        origin_h: Origin ellipsoidal height [m].
        frame: ``"ned"`` (north, east, down; the paper's) or ``"enu"`` (east, north, up).

    Returns:
        ``(..., 3)`` tangent-plane coordinates [m] in the requested frame.
    """
    p = _as_points(xyz, "xyz")
    rot = tangent_rotation(origin_lat_deg, origin_lon_deg, frame)
    p0 = geodetic_to_ecef(origin_lat_deg, origin_lon_deg, origin_h)
    return (p - p0) @ rot.T


def tangent_to_ecef(
    tangent: ArrayLike,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_h: float,
    frame: Frame = "ned",
) -> NDArray[np.float64]:
    """Inverse of Eqn 2: tangent-plane coordinates [m] to ECEF [m].

    Args:
        tangent: ``(..., 3)`` NED or ENU coordinates [m] (per ``frame``).
        origin_lat_deg: Origin latitude φ0 [deg].
        origin_lon_deg: Origin longitude λ0 [deg].
        origin_h: Origin ellipsoidal height [m].
        frame: ``"ned"`` or ``"enu"``.

    Returns:
        ``(..., 3)`` ECEF coordinates [m].
    """
    t = _as_points(tangent, "tangent")
    rot = tangent_rotation(origin_lat_deg, origin_lon_deg, frame)
    p0 = geodetic_to_ecef(origin_lat_deg, origin_lon_deg, origin_h)
    return t @ rot + p0


def geodetic_to_tangent(
    lat_deg: ArrayLike,
    lon_deg: ArrayLike,
    h: ArrayLike,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_h: float,
    frame: Frame = "ned",
) -> NDArray[np.float64]:
    """Eqns 1 then 2: geodetic [deg, deg, m] to the tangent plane [m] at the origin.

    Args:
        lat_deg: Latitude(s) [deg].
        lon_deg: Longitude(s) [deg].
        h: Ellipsoidal height(s) [m].
        origin_lat_deg: Origin latitude [deg].
        origin_lon_deg: Origin longitude [deg].
        origin_h: Origin ellipsoidal height [m].
        frame: ``"ned"`` or ``"enu"``.

    Returns:
        ``(..., 3)`` tangent-plane coordinates [m].
    """
    return ecef_to_tangent(
        geodetic_to_ecef(lat_deg, lon_deg, h), origin_lat_deg, origin_lon_deg, origin_h, frame
    )


def tangent_to_geodetic(
    tangent: ArrayLike,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_h: float,
    frame: Frame = "ned",
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of :func:`geodetic_to_tangent`.

    Args:
        tangent: ``(..., 3)`` NED or ENU coordinates [m].
        origin_lat_deg: Origin latitude [deg].
        origin_lon_deg: Origin longitude [deg].
        origin_h: Origin ellipsoidal height [m].
        frame: ``"ned"`` or ``"enu"``.

    Returns:
        ``(lat_deg, lon_deg, h)`` arrays of shape ``tangent.shape[:-1]``.
    """
    return ecef_to_geodetic(
        tangent_to_ecef(tangent, origin_lat_deg, origin_lon_deg, origin_h, frame)
    )


@numba.njit(cache=True, nogil=True)
def geodetic_to_enu_kernel(
    lat_deg: float, lon_deg: float, h: float, params: NDArray[np.float64]
) -> tuple[float, float, float, bool]:
    """Compiled Eqns 1–2 for one point: geodetic [deg, deg, m] → (e, n, u) [m], near.

    ``near`` tells whether the point lies within ``max_distance`` of the origin;
    ``params`` is :attr:`TangentPlane.params`. No input checks: :meth:`TangentPlane.to_enu`
    is the checked entry point; the perception pipeline calls this from its compiled step.
    """
    phi = math.radians(lat_deg)
    lam = math.radians(lon_deg)
    sp = math.sin(phi)
    cp = math.cos(phi)
    rn = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sp * sp)
    dx = (rn + h) * cp * math.cos(lam) - params[0]
    dy = (rn + h) * cp * math.sin(lam) - params[1]
    dz = (rn * (1.0 - WGS84_E2) + h) * sp - params[2]
    e = params[3] * dx + params[4] * dy + params[5] * dz
    n = params[6] * dx + params[7] * dy + params[8] * dz
    u = params[9] * dx + params[10] * dy + params[11] * dz
    return e, n, u, math.sqrt(e * e + n * n) <= params[12]


@numba.njit(cache=True, nogil=True)
def _enu_to_ecef_kernel(e, n, u, params):  # noqa: D103
    # Inverse of the rotation in geodetic_to_enu_kernel (its transpose), plus the origin.
    x = params[3] * e + params[6] * n + params[9] * u + params[0]
    y = params[4] * e + params[7] * n + params[10] * u + params[1]
    z = params[5] * e + params[8] * n + params[11] * u + params[2]
    return x, y, z


@numba.njit(cache=True, nogil=True)
def _ecef_to_geodetic_kernel(x, y, z, p):  # noqa: D103
    # Bowring's method, three iterations (as ecef_to_geodetic); p = hypot(x, y).
    beta = math.atan2(z, (1.0 - WGS84_F) * p)
    phi = 0.0
    for _ in range(3):
        sb = math.sin(beta)
        cb = math.cos(beta)
        phi = math.atan2(
            z + WGS84_EP2 * WGS84_B * sb * sb * sb, p - WGS84_E2 * WGS84_A * cb * cb * cb
        )
        beta = math.atan2((1.0 - WGS84_F) * math.sin(phi), math.cos(phi))
    sp = math.sin(phi)
    cp = math.cos(phi)
    h = p * cp + z * sp - WGS84_A * math.sqrt(1.0 - WGS84_E2 * sp * sp)
    return math.degrees(phi), math.degrees(math.atan2(y, x)), h


class TangentPlane:
    """A fixed ENU tangent plane with a fast scalar path (the per-step hot path).

    The origin's ECEF point and the ECEF → ENU rotation are computed once. The
    methods use the ``math`` module only and agree with the vectorised functions
    to well under a micrometre. Both refuse points more than ``max_distance``
    from the origin horizontally (the flat map degrades; see the module docstring).

    Args:
        origin_lat_deg: Origin latitude [deg], in (-90, 90).
        origin_lon_deg: Origin longitude [deg].
        origin_h: Origin ellipsoidal height [m].
        max_distance: Largest accepted horizontal distance from the origin [m].
    """

    __slots__ = ("origin", "max_distance", "params")

    def __init__(
        self,
        origin_lat_deg: float,
        origin_lon_deg: float,
        origin_h: float,
        max_distance: float = MAX_TANGENT_DISTANCE,
    ) -> None:
        if not (math.isfinite(origin_lat_deg) and -90.0 < origin_lat_deg < 90.0):
            raise ValueError(f"origin_lat_deg={origin_lat_deg!r} must be in (-90, 90)")
        if not (math.isfinite(origin_lon_deg) and math.isfinite(origin_h)):
            raise ValueError(
                f"origin_lon_deg={origin_lon_deg!r} and origin_h={origin_h!r} must be finite"
            )
        if not max_distance > 0:
            raise ValueError(f"max_distance={max_distance!r} must be > 0")
        self.origin = (float(origin_lat_deg), float(origin_lon_deg), float(origin_h))
        """Origin (lat [deg], lon [deg], h [m])."""
        self.max_distance = float(max_distance)
        """Largest accepted horizontal distance from the origin [m]."""
        p0 = np.asarray(geodetic_to_ecef(*self.origin), dtype=np.float64).ravel()
        rot = tangent_rotation(*self.origin[:2], "enu").ravel()
        self.params = np.concatenate([p0, rot, [self.max_distance]])
        """``(13,)`` origin ECEF, ENU rotation (row-major) and ``max_distance``, for
        :func:`geodetic_to_enu_kernel`."""
        self.params.flags.writeable = False

    def _check_distance(self, e: float, n: float) -> None:
        d = math.hypot(e, n)
        if not d <= self.max_distance:  # also catches NaN
            raise ValueError(
                f"point at ENU ({e:.1f}, {n:.1f}) m is {d:.0f} m from the tangent-plane origin "
                f"{self.origin}; more than max_distance={self.max_distance:.0f} m, where the "
                "flat tangent-plane map degrades (use an origin nearer the vehicle)"
            )

    def to_enu(self, lat_deg: float, lon_deg: float, h: float) -> tuple[float, float, float]:
        """Geodetic [deg, deg, m] → ENU (east, north, up) [m] (Eqns 1–2).

        Raises:
            ValueError: latitude outside [-90, 90], non-finite input, or a point
                farther than ``max_distance`` from the origin.
        """
        if not (-90.0 <= lat_deg <= 90.0):  # NaN fails too
            raise ValueError(f"lat_deg={lat_deg!r} must be in [-90, 90]")
        if not (math.isfinite(lon_deg) and math.isfinite(h)):
            raise ValueError(f"lon_deg={lon_deg!r} and h={h!r} must be finite")
        e, n, u, ok = geodetic_to_enu_kernel(float(lat_deg), float(lon_deg), float(h), self.params)
        if not ok:
            self._check_distance(e, n)
        return e, n, u

    def from_enu(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        """ENU [m] → geodetic (lat [deg], lon [deg], h [m]); inverse of :meth:`to_enu`.

        Raises:
            ValueError: non-finite input or a point farther than ``max_distance``.
        """
        if not math.isfinite(u):
            raise ValueError(f"u={u!r} must be finite")
        self._check_distance(e, n)
        x, y, z = _enu_to_ecef_kernel(float(e), float(n), float(u), self.params)
        # math.hypot here, not in the kernel: CPython's and libm's (which numba calls)
        # round differently in about 0.5 % of cases; CPython's keeps every fix as before.
        return _ecef_to_geodetic_kernel(x, y, z, math.hypot(x, y))

    def __repr__(self) -> str:
        return f"TangentPlane(origin={self.origin}, max_distance={self.max_distance})"


__all__ = [
    "WGS84_A",
    "WGS84_F",
    "WGS84_B",
    "WGS84_E2",
    "WGS84_E",
    "WGS84_EP2",
    "MAX_TANGENT_DISTANCE",
    "Frame",
    "tangent_rotation",
    "geodetic_to_ecef",
    "ecef_to_geodetic",
    "ecef_to_tangent",
    "tangent_to_ecef",
    "geodetic_to_tangent",
    "tangent_to_geodetic",
    "TangentPlane",
    "geodetic_to_enu_kernel",
]
