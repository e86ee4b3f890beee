"""Perception: GNSS + IMU pose, laser returns to the map (Eqns 3–4) and occupancy grids (§2).

This is the code the env *and* the hardware adapter run (ALGORITHMS §1.3–1.4, §2).

Pose (ALGORITHMS §1.2–1.3)
    :func:`estimate_pose` turns a geodetic fix (Eqns 1–2, :mod:`carnav_env.geodesy`)
    and the IMU's roll, pitch and NED yaw into the ENU-planar car-centre pose
    ``[x, y, θ]``, removing the antenna lever arm with the full attitude;
    θ = wrap(π/2 − ψ).

Scan to world (Eqns 3–4, ALGORITHMS §1.4)
    Eqn 3: ``x_l = r cos θ_l, y_l = r sin θ_l`` with ``θ_l = a + 90°`` for the
    body-frame beam angle ``a`` of :class:`~carnav_env.config.LidarConfig`
    (CCW from the heading); scanner → body FRD: ``p_b = (y_l, x_l, 0) + d_s``
    with the mount lever arm ``d_s``; Eqn 4: ``P_t = R_z(ψ) R_y(θ_p) R_x(φ_r) p_b + t``
    (NED), then x = E, y = N. No-echo returns (``r ≥ max_range``, or +inf as in
    ROS REP 117) and self-hits (inside the car's footprint) are filtered;
    no-echo beams are kept as max-range endpoints for free-space traversal.

Occupancy grids (ALGORITHMS §2.1–2.4)
    A fixed global grid (:class:`GridSpec`, origin at the lower-left corner) and
    a local window that moves and rotates with the vehicle (``centred`` or
    ``forward``, §2.2). Each scan updates, for the cells whose centre is inside
    the window (§2.2 membership test): ``hits`` (cells with a return), ``seen``
    (hit cells plus cells traversed by a beam, Amanatides–Woo) and clipped
    log-odds, each at most once per cell per scan (§2.3 steps 2–4), plus the
    paper's per-return occurrence count ``returns``.
    :meth:`OccupancyGrid.probability` gives the "probability of occurrence" as
    ``hits/seen`` (``seen ≥ N_min``), ``hits/K`` (paper-literal ``scans``) or
    ``1 − 1/(1 + e^ℓ)`` (``logodds``); thresholding labels obstacle cells and
    :meth:`OccupancyGrid.clusters` groups them (8-connectivity, §2.4 option B).

Moving obstacles (issue 8; the v_obs of ALGORITHMS §3.1)
    Under ``seen`` (and ``logodds``) a cell a mover left decays below τ once seen empty
    about as often as it was hit, so no trail is permanent; but a mover entering cells
    seen empty many times stays below τ there, so the map alone hardly holds movers.
    :class:`ObstacleTracker` therefore clusters each scan's own hit cells (§2.4 B),
    associates them across scans (gated nearest neighbour) and filters each track
    with a constant-velocity Kalman filter in the world frame of the estimated pose;
    the pipeline reports the nearest confirmed tracks (position, velocity, radius) in
    the body frame as the observation's ``obstacles``.

Hot parts are numba kernels (``cache=True``, no fastmath); everything is
deterministic and draws no random numbers.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from carnav_env.config import CarNavConfig, GnssConfig, GridConfig, LidarConfig, VehicleParams
from carnav_env.geodesy import TangentPlane, geodetic_to_enu_kernel
from carnav_env.observation import (
    MAX_OBSTACLE_DISTANCE,
    MAX_OBSTACLE_RADIUS,
    MAX_OBSTACLE_SPEED,
    OBSTACLE_FIELDS,
    OBSTACLE_SLOTS,
)
from carnav_env.sensors import Attitude, GnssFix, beam_angles, tangent_plane, yaw_to_heading

MAX_GRID_CELLS = 16_000_000
"""Largest global grid accepted (about 320 MB of per-cell state) [cells]."""

_NORMALISATION_CODE = {"seen": 0, "scans": 1, "logodds": 2}


# --------------------------------------------------------------------------- Eqn 4 maths
@numba.njit(cache=True, nogil=True)
def _rotation_tuple(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    # R_z(ψ) R_y(θ_p) R_x(φ_r) row-major (Eqn 4), compiled: the pipeline's kernel calls it.
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (
        cp * cy,
        sr * sp * cy - cr * sy,
        cr * sp * cy + sr * sy,
        cp * sy,
        sr * sp * sy + cr * cy,
        cr * sp * sy - sr * cy,
        -sp,
        sr * cp,
        cr * cp,
    )


def rotation_body_to_ned(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """R_b^t = R_z(ψ) R_y(θ_p) R_x(φ_r), the ZYX rotation of Eqn 4 (body FRD → NED).

    Args:
        roll: Roll φ_r [rad].
        pitch: Pitch θ_p [rad].
        yaw: NED yaw ψ (from north towards east) [rad].

    Returns:
        The 3×3 rotation matrix.
    """
    return np.array(_rotation_tuple(float(roll), float(pitch), float(yaw))).reshape(3, 3)


def laser_to_body(
    ranges: ArrayLike, theta_l: ArrayLike, lever_arm: ArrayLike = (0.0, 0.0, 0.0)
) -> NDArray[np.float64]:
    """Eqn 3 and the scanner → body permutation: polar returns to body FRD points [m].

    ``x_l = r cos θ_l`` (to the right), ``y_l = r sin θ_l`` (forward),
    ``p_b = (y_l, x_l, 0) + d_s``.

    Args:
        ranges: ``(B,)`` ranges r_l [m].
        theta_l: ``(B,)`` scanner beam angles θ_l [rad], CCW from the right-hand side.
        lever_arm: Scanner position d_s in the body FRD frame [m].

    Returns:
        ``(B, 3)`` points in the body FRD frame [m].
    """
    r = np.asarray(ranges, dtype=np.float64)
    th = np.asarray(theta_l, dtype=np.float64)
    xl, yl = r * np.cos(th), r * np.sin(th)
    return np.stack([yl, xl, np.zeros_like(r)], axis=-1) + np.asarray(lever_arm, dtype=np.float64)


def body_to_tangent(
    points_body: ArrayLike, t_ned: ArrayLike, roll: float, pitch: float, yaw: float
) -> NDArray[np.float64]:
    """Eqn 4: body FRD points to the NED tangent plane, ``P_t = R_b^t p_b + t``.

    Args:
        points_body: ``(B, 3)`` body FRD points [m].
        t_ned: Tangent-plane NED position of the body origin [m].
        roll: Roll [rad].
        pitch: Pitch [rad].
        yaw: NED yaw [rad].

    Returns:
        ``(B, 3)`` NED points [m].
    """
    p = np.asarray(points_body, dtype=np.float64).reshape(-1, 3)
    return p @ rotation_body_to_ned(roll, pitch, yaw).T + np.asarray(t_ned, dtype=np.float64)


def _check_attitude(attitude: Attitude) -> tuple[float, float, float]:
    roll, pitch, yaw = attitude
    roll, pitch, yaw = float(roll), float(pitch), float(yaw)
    if not (math.isfinite(roll) and math.isfinite(pitch) and math.isfinite(yaw)):
        raise ValueError(f"attitude={attitude!r} must be finite")
    return roll, pitch, yaw


def _estimate(
    fix: GnssFix, rot: tuple[float, ...], yaw: float, cfg: GnssConfig, plane: TangentPlane
) -> NDArray[np.float64]:
    e, n, _ = plane.to_enu(fix.lat_deg, fix.lon_deg, fix.h)
    # Antenna lever arm in body FRD: forward, right = −left, down = −height.
    dx, dy, dz = cfg.antenna_x, -cfg.antenna_y, -cfg.antenna_h
    off_n = rot[0] * dx + rot[1] * dy + rot[2] * dz
    off_e = rot[3] * dx + rot[4] * dy + rot[5] * dz
    return np.array([e - off_e, n - off_n, yaw_to_heading(yaw)])


def estimate_pose(
    fix: GnssFix,
    attitude: Attitude,
    gnss_cfg: GnssConfig,
    plane: TangentPlane | None = None,
) -> NDArray[np.float64]:
    """Car-centre pose ``[x, y, θ]`` (ENU-planar) from a GNSS fix and the IMU attitude.

    The antenna position (Eqns 1–2) minus the antenna lever arm rotated by the
    full attitude (Eqn 4's matrix); θ = wrap(π/2 − ψ) (ALGORITHMS §1.3). A fix
    with ``valid=False`` is used as it is (the held position); callers decide
    whether to trust it.

    Args:
        fix: The receiver's fix (antenna latitude, longitude, ellipsoidal height).
        attitude: IMU roll, pitch and NED yaw [rad].
        gnss_cfg: Antenna lever arm and tangent-plane origin.
        plane: The tangent plane; defaults to the one at ``gnss_cfg``'s origin.

    Returns:
        ``[x, y, θ]`` [m, m, rad] of the car centre (wheelbase midpoint, on the ground).

    Raises:
        ValueError: a latitude outside ±90°, non-finite values, or a fix more
            than 50 km from the origin.
    """
    roll, pitch, yaw = _check_attitude(attitude)
    if plane is None:
        plane = tangent_plane(gnss_cfg)
    return _estimate(fix, _rotation_tuple(roll, pitch, yaw), yaw, gnss_cfg, plane)


# --------------------------------------------------------------------------- scan to world
class ScanPoints(NamedTuple):
    """One scan mapped to the planar world frame (fresh arrays)."""

    points: NDArray[np.float64]
    """``(K, 2)`` world positions of the valid returns [m]."""
    heights: NDArray[np.float64]
    """``(K,)`` height of each return above the car-centre ground point [m]."""
    free_ends: NDArray[np.float64]
    """``(F, 2)`` world endpoints of the no-echo beams, at maximum range [m]."""
    origin: NDArray[np.float64]
    """``(2,)`` world position of the scanner (start of every beam) [m]."""


@numba.njit(cache=True, nogil=True)
def _scan_kernel(ranges, cos_a, sin_a, cx, cy, rot, lever, limits, pts, hts, free):  # noqa: D103
    # lever = d_s in FRD; limits = (max_range, half_len, half_wid, band_lo, band_hi, use_band)
    max_range = limits[0]
    half_len = limits[1]
    half_wid = limits[2]
    use_band = limits[5] > 0.0
    dx = lever[0]
    dy = lever[1]
    dz = lever[2]
    on = rot[0] * dx + rot[1] * dy + rot[2] * dz
    oe = rot[3] * dx + rot[4] * dy + rot[5] * dz
    npts = 0
    nfree = 0
    for b in range(ranges.shape[0]):
        r = np.float64(ranges[b])
        if not (r >= 0.0):  # NaN, negative or −inf
            return npts, nfree, b, cx + oe, cy + on
        echo = r < max_range
        if not echo:
            r = max_range
        bx = r * cos_a[b] + dx
        by = -r * sin_a[b] + dy
        if echo and abs(bx) <= half_len and abs(by) <= half_wid:
            continue  # self-hit inside the footprint
        pn = rot[0] * bx + rot[1] * by + rot[2] * dz
        pe = rot[3] * bx + rot[4] * by + rot[5] * dz
        if echo:
            up = -(rot[6] * bx + rot[7] * by + rot[8] * dz)
            if use_band and not (limits[3] <= up <= limits[4]):
                continue
            pts[npts, 0] = cx + pe
            pts[npts, 1] = cy + pn
            hts[npts] = up
            npts += 1
        else:
            free[nfree, 0] = cx + pe
            free[nfree, 1] = cy + pn
            nfree += 1
    return npts, nfree, -1, cx + oe, cy + on


def _scan_limits(
    lidar: LidarConfig, vehicle: VehicleParams, height_band: tuple[float, float] | None
) -> NDArray[np.float64]:
    lo, hi, use = (0.0, 0.0, 0.0) if height_band is None else (*height_band, 1.0)
    if use and not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"height_band={height_band!r} must be finite (low, high), low < high")
    return np.array(
        [lidar.max_range, 0.5 * vehicle.length, 0.5 * vehicle.width, lo, hi, use],
        dtype=np.float64,
    )


def _validate_ranges(ranges: ArrayLike, n_beams: int) -> NDArray:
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


def _raise_bad_range(ranges: NDArray, b: int) -> None:
    raise ValueError(
        f"ranges[{b}]={float(ranges[b])!r} is invalid: ranges must be >= 0 and not NaN "
        "(no echo is max_range or +inf)"
    )


@functools.lru_cache(maxsize=32)
def _beam_trig(lidar: LidarConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a = beam_angles(lidar)
    cos_a, sin_a = np.cos(a), np.sin(a)
    cos_a.flags.writeable = False
    sin_a.flags.writeable = False
    return cos_a, sin_a


def scan_to_world(
    ranges: ArrayLike,
    pose: ArrayLike,
    lidar: LidarConfig,
    vehicle: VehicleParams,
    roll: float = 0.0,
    pitch: float = 0.0,
    *,
    scanner_height: float = 0.0,
    height_band: tuple[float, float] | None = None,
) -> ScanPoints:
    """Eqns 3–4: map one scan to the planar world frame and filter it.

    Args:
        ranges: ``(n_beams,)`` ranges [m], beam order of :func:`~carnav_env.sensors.beam_angles`.
            ``r ≥ max_range`` or ``+inf`` means no echo.
        pose: Car-centre pose (x [m], y [m], θ [rad]), ENU-planar; the NED yaw of
            Eqn 4 is ψ = π/2 − θ.
        lidar: Scanner configuration (beam angles, max range, mount lever arm).
        vehicle: Footprint (length × width about the car centre) for the self-hit filter.
        roll: IMU roll [rad] (0 in the flat simulated world).
        pitch: IMU pitch [rad].
        scanner_height: Scanner height above the car-centre ground point [m].
        height_band: Keep only returns whose height above that point lies in
            ``[low, high]`` [m] (ground-strike rejection, §1.4); ``None`` keeps all.

    Returns:
        :class:`ScanPoints` with fresh arrays.

    Raises:
        ValueError: wrong shape, NaN, negative or −inf ranges (naming the beam),
            or a non-finite pose or attitude.
    """
    r = _validate_ranges(ranges, lidar.n_beams)
    x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    roll, pitch = float(roll), float(pitch)
    if not all(math.isfinite(v) for v in (x, y, th, roll, pitch, scanner_height)):
        raise ValueError(
            f"pose={pose!r}, roll={roll!r}, pitch={pitch!r}, "
            f"scanner_height={scanner_height!r} must be finite"
        )
    rot = np.array(_rotation_tuple(roll, pitch, 0.5 * math.pi - th))
    lever = np.array([lidar.mount_x, -lidar.mount_y, -float(scanner_height)])
    cos_a, sin_a = _beam_trig(lidar)
    n = r.shape[0]
    pts = np.empty((n, 2))
    hts = np.empty(n)
    free = np.empty((n, 2))
    npts, nfree, bad, ox, oy = _scan_kernel(
        r, cos_a, sin_a, x, y, rot, lever, _scan_limits(lidar, vehicle, height_band), pts, hts, free
    )
    if bad >= 0:
        _raise_bad_range(r, bad)
    return ScanPoints(pts[:npts], hts[:npts], free[:nfree], np.array([ox, oy]))


# --------------------------------------------------------------------------- grid geometry
@dataclass(frozen=True)
class GridSpec:
    """Geometry of the fixed global grid (ALGORITHMS §2.1).

    Cell ``(ix, iy)`` covers ``[x_min + ix·c, x_min + (ix+1)·c) × [y_min + iy·c, …)``;
    arrays are indexed ``[iy, ix]`` (row = iy, y up).
    """

    x_min: float
    """x of the lower-left (south-west) corner [m]."""
    y_min: float
    """y of the lower-left corner [m]."""
    cell: float
    """Cell size c [m]."""
    nx: int
    """Number of columns (along x)."""
    ny: int
    """Number of rows (along y)."""

    def __post_init__(self) -> None:
        for name in ("x_min", "y_min", "cell"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"GridSpec.{name}={v!r} is invalid: must be a finite number")
        if not self.cell > 0:
            raise ValueError(f"GridSpec.cell={self.cell!r} is invalid: must be > 0")
        for name in ("nx", "ny"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise ValueError(f"GridSpec.{name}={v!r} is invalid: must be an integer >= 1")
        if self.nx * self.ny > MAX_GRID_CELLS:
            raise ValueError(
                f"GridSpec.nx={self.nx!r} × ny={self.ny!r} is invalid: more than "
                f"{MAX_GRID_CELLS} cells; use a larger cell or smaller bounds"
            )

    @classmethod
    def covering(cls, bounds: tuple[float, float, float, float], grid_cfg: GridConfig) -> GridSpec:
        """The grid covering ``bounds`` (x_min, y_min, x_max, y_max) plus ``grid_cfg.margin``."""
        x0, y0, x1, y1 = (float(v) for v in bounds)
        if not (all(math.isfinite(v) for v in (x0, y0, x1, y1)) and x1 > x0 and y1 > y0):
            raise ValueError(f"bounds={bounds!r} must be finite (x_min, y_min, x_max, y_max)")
        m, c = grid_cfg.margin, grid_cfg.cell
        nx = max(1, math.ceil((x1 - x0 + 2 * m) / c - 1e-9))
        ny = max(1, math.ceil((y1 - y0 + 2 * m) / c - 1e-9))
        return cls(x0 - m, y0 - m, c, nx, ny)

    @property
    def x_max(self) -> float:
        """Right edge x_max = x_min + nx·c [m]."""
        return self.x_min + self.nx * self.cell

    @property
    def y_max(self) -> float:
        """Top edge y_max = y_min + ny·c [m]."""
        return self.y_min + self.ny * self.cell

    @property
    def shape(self) -> tuple[int, int]:
        """Array shape ``(ny, nx)``."""
        return (self.ny, self.nx)

    def index(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Cell indices ``(ix, iy)`` = floor((p − p_min)/c) of world points (may be outside)."""
        ix = np.floor((np.asarray(x, dtype=np.float64) - self.x_min) / self.cell)
        iy = np.floor((np.asarray(y, dtype=np.float64) - self.y_min) / self.cell)
        return ix.astype(np.int64), iy.astype(np.int64)

    def centre(
        self, ix: ArrayLike, iy: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World centres of cells ``(ix, iy)`` [m]."""
        cx = self.x_min + (np.asarray(ix, dtype=np.float64) + 0.5) * self.cell
        cy = self.y_min + (np.asarray(iy, dtype=np.float64) + 0.5) * self.cell
        return cx, cy


def _window_params(pose: ArrayLike, cfg: GridConfig) -> tuple[float, ...]:
    x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise ValueError(f"pose={pose!r} must be finite")
    off = 0.5 * cfg.local_length if cfg.placement == "forward" else 0.0
    return x, y, math.cos(th), math.sin(th), 0.5 * cfg.local_length, 0.5 * cfg.local_width, off


# --------------------------------------------------------------------------- grid kernels
@numba.njit(cache=True, nogil=True, inline="always")
def _in_window(ix, iy, x_min, y_min, cell, px, py, c, s, hx, hy, off):
    # ALGORITHMS §2.2 membership of the centre of cell (ix, iy).
    cx = x_min + (ix + 0.5) * cell - px
    cy = y_min + (iy + 0.5) * cell - py
    return abs(c * cx + s * cy - off) <= hx and abs(-s * cx + c * cy) <= hy


@numba.njit(cache=True, nogil=True, inline="always")
def _clip_box(a0, da, a_lo, a_hi, b0, db, b_lo, b_hi, t0, t1):
    # Liang–Barsky: the part [t0, t1] of a0 + t·da, b0 + t·db inside the box; empty
    # (t0 >= t1) when the box is empty or missed.
    if a_lo >= a_hi or b_lo >= b_hi:
        return 1.0, 0.0
    for j in range(4):
        if j == 0:
            p, q = -da, a0 - a_lo
        elif j == 1:
            p, q = da, a_hi - a0
        elif j == 2:
            p, q = -db, b0 - b_lo
        else:
            p, q = db, b_hi - b0
        if p == 0.0:
            if q < 0.0:
                return 1.0, 0.0
        else:
            r = q / p
            if p < 0.0:
                if r > t0:
                    t0 = r
            elif r < t1:
                t1 = r
    return t0, t1


@numba.njit(cache=True, nogil=True, inline="always")
def _seen_byte(cf, b, min_seen, min_returns):
    # round(255·P) of the cell whose counts start at cf[b], P = hits/seen under the
    # ``seen`` normalisation (exactly as OccupancyGrid.probability, then as the crop).
    n = cf[b + 1]
    if n >= min_seen and cf[b + 2] >= min_returns:
        return np.uint8(np.rint(255.0 * np.float64(np.float32(cf[b] / n))))
    return np.uint8(0)


@numba.njit(cache=True, nogil=True)
def _update_kernel(counts, logodds, p8, gp, wp, lp, min_seen, min_returns, origin, pts, free, scan):  # noqa: D103,E501
    # counts (ny, nx, 4) int32: [..., 0] hits (scans with a return), 1 seen (scans that
    # hit or traversed the cell), 2 returns (every return), 3 stamp = 2·scan + hit flag.
    # p8 (ny, nx) uint8 caches round(255·P) under ``seen`` for the crop; it changes only
    # where a cell with hits changes. gp = (x_min, y_min, cell); wp = window (px, py,
    # cos θ, sin θ, L_x/2, L_y/2, o_x); lp = (l_occ, l_free, l_clip). The arrays are
    # used flat (cell j = iy·nx + ix) and scalars unpacked once: several times faster.
    ny = counts.shape[0]
    nx = counts.shape[1]
    cf = counts.reshape(ny * nx * 4)
    lf = logodds.reshape(ny * nx)
    pf = p8.reshape(ny * nx)
    x_min = gp[0]
    y_min = gp[1]
    cell = gp[2]
    x_max = x_min + nx * cell
    y_max = y_min + ny * cell
    px = wp[0]
    py = wp[1]
    c = wp[2]
    s = wp[3]
    whx = wp[4] + 1e-9
    why = wp[5] + 1e-9
    off = wp[6]
    l_occ = lp[0]
    l_free = lp[1]
    l_clip = lp[2]
    hit_mark = np.int32(2 * scan + 1)
    free_mark = np.int32(2 * scan)
    # Phase 1: the cells holding a return (hits and seen at most once per scan).
    for k in range(pts.shape[0]):
        ix = int(math.floor((pts[k, 0] - x_min) / cell))
        iy = int(math.floor((pts[k, 1] - y_min) / cell))
        if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
            continue
        if not _in_window(ix, iy, x_min, y_min, cell, px, py, c, s, whx, why, off):
            continue
        j = iy * nx + ix
        b = 4 * j
        cf[b + 2] += 1
        if cf[b + 3] != hit_mark:
            cf[b + 3] = hit_mark
            cf[b] += 1
            cf[b + 1] += 1
            v = lf[j] + l_occ
            lf[j] = v if v < l_clip else l_clip
        pf[j] = _seen_byte(cf, b, min_seen, min_returns)
    # Phase 2: free space along every beam (Amanatides–Woo), clipped (Liang–Barsky)
    # to the window inflated by 0.75 cell and to the grid; the membership test
    # then decides per cell.
    ox = origin[0]
    oy = origin[1]
    qx0 = c * (ox - px) + s * (oy - py) - off
    qy0 = -s * (ox - px) + c * (oy - py)
    hx = wp[4] + 0.75 * cell
    hy = wp[5] + 0.75 * cell
    shx = wp[4] - 0.7072 * cell
    shy = wp[5] - 0.7072 * cell
    n_pts = pts.shape[0]
    for k in range(n_pts + free.shape[0]):
        is_hit = k < n_pts
        if is_hit:
            ex = pts[k, 0]
            ey = pts[k, 1]
        else:
            ex = free[k - n_pts, 0]
            ey = free[k - n_pts, 1]
        dx = ex - ox
        dy = ey - oy
        dqx = c * dx + s * dy
        dqy = -s * dx + c * dy
        t0, t1 = _clip_box(qx0, dqx, -hx, hx, qy0, dqy, -hy, hy, 0.0, 1.0)
        t0, t1 = _clip_box(ox, dx, x_min, x_max, oy, dy, y_min, y_max, t0, t1)
        if t0 >= t1:
            continue
        # Where the beam runs inside the window shrunk by a cell half-diagonal, every
        # cell it crosses has its centre inside the window: no membership test there.
        ua, ub = _clip_box(qx0, dqx, -shx, shx, qy0, dqy, -shy, shy, 0.0, 1.0)
        ua = (ua - t0) / (t1 - t0)
        ub = (ub - t0) / (t1 - t0)
        whole = t1 >= 1.0
        if t0 <= 0.0:
            gx0 = (ox - x_min) / cell
            gy0 = (oy - y_min) / cell
        else:
            gx0 = (ox + t0 * dx - x_min) / cell
            gy0 = (oy + t0 * dy - y_min) / cell
        if whole:
            gx1 = (ex - x_min) / cell
            gy1 = (ey - y_min) / cell
        else:
            gx1 = (ox + t1 * dx - x_min) / cell
            gy1 = (oy + t1 * dy - y_min) / cell
        ix = int(math.floor(gx0))
        iy = int(math.floor(gy0))
        ixe = int(math.floor(gx1))
        iye = int(math.floor(gy1))
        ddx = gx1 - gx0
        ddy = gy1 - gy0
        if ddx > 0.0:
            sx = 1
            tdx = 1.0 / ddx
            tmx = (ix + 1 - gx0) * tdx
        elif ddx < 0.0:
            sx = -1
            tdx = -1.0 / ddx
            tmx = (gx0 - ix) * tdx
        else:
            sx = 0
            tdx = np.inf
            tmx = np.inf
        if ddy > 0.0:
            sy = 1
            tdy = 1.0 / ddy
            tmy = (iy + 1 - gy0) * tdy
        elif ddy < 0.0:
            sy = -1
            tdy = -1.0 / ddy
            tmy = (gy0 - iy) * tdy
        else:
            sy = 0
            tdy = np.inf
            tmy = np.inf
        nsteps = abs(ixe - ix) + abs(iye - iy)
        if is_hit and whole:
            nsteps -= 1  # the end cell is the hit cell, already counted
        u_in = 0.0
        j = iy * nx + ix
        row = sy * nx
        for _ in range(nsteps + 1):
            u_out = tmx if tmx < tmy else tmy
            if (
                0 <= ix < nx
                and 0 <= iy < ny
                and (
                    (u_in >= ua and u_out <= ub)
                    or _in_window(ix, iy, x_min, y_min, cell, px, py, c, s, whx, why, off)
                )
            ):
                b = 4 * j
                if cf[b + 3] < free_mark:  # not yet hit or traversed in this scan
                    cf[b + 3] = free_mark
                    cf[b + 1] += 1
                    v = lf[j] + l_free
                    lf[j] = v if v > -l_clip else -l_clip
                    if cf[b] > 0:
                        pf[j] = _seen_byte(cf, b, min_seen, min_returns)
            u_in = u_out
            if tmx < tmy:
                ix += sx
                j += sx
                tmx += tdx
            else:
                iy += sy
                j += row
                tmy += tdy


@numba.njit(cache=True, nogil=True)
def _sample_kernel(counts, logodds, gp, sp, mode, min_seen, min_returns, scans, out_u8, out_f):  # noqa: D103,E501
    # sp = (px, py, cos θ, sin θ, x0_body, y0_body): sample (r, q) sits at body
    # (x0 + (q + 0.5)·cell, y0 + (r + 0.5)·cell), nearest global cell. Writes uint8
    # round(255·P) into out_u8 (1, R, C) when it has rows, else float32 P into out_f.
    # P per cell exactly as OccupancyGrid.probability (float64 maths, then float32).
    ny = counts.shape[0]
    nx = counts.shape[1]
    x_min = gp[0]
    y_min = gp[1]
    cell = gp[2]
    inv = 1.0 / cell
    to_u8 = out_u8.shape[1] > 0
    rows = out_u8.shape[1] if to_u8 else out_f.shape[0]
    cols = out_u8.shape[2] if to_u8 else out_f.shape[1]
    c = sp[2]
    s = sp[3]
    xb0 = sp[4] + 0.5 * cell
    for r in range(rows):
        yb = sp[5] + (r + 0.5) * cell
        bx = sp[0] + c * xb0 - s * yb - x_min
        by = sp[1] + s * xb0 + c * yb - y_min
        for q in range(cols):
            ix = int(math.floor((bx + c * cell * q) * inv))
            iy = int(math.floor((by + s * cell * q) * inv))
            p = np.float32(0.0)
            if 0 <= ix < nx and 0 <= iy < ny:
                if mode == 0:
                    n = counts[iy, ix, 1]
                    if n >= min_seen and counts[iy, ix, 2] >= min_returns:
                        p = np.float32(counts[iy, ix, 0] / n)
                elif mode == 1:
                    if scans > 0 and counts[iy, ix, 2] >= min_returns:
                        p = np.float32(min(counts[iy, ix, 0] / scans, 1.0))
                else:
                    p = np.float32(1.0 - 1.0 / (1.0 + math.exp(np.float64(logodds[iy, ix]))))
            elif mode == 2:
                p = np.float32(0.5)
            if to_u8:
                out_u8[0, r, q] = np.uint8(np.rint(255.0 * np.float64(p)))
            else:
                out_f[r, q] = p


@numba.njit(cache=True, nogil=True)
def _gather_kernel(p8, gp, sp, out):  # noqa: D103
    # The crop of _sample_kernel under ``seen``, read from the cached bytes p8: same
    # sample positions, same arithmetic. A row whose two ends lie inside the grid
    # (with a margin far above rounding) has every sample inside: no bounds tests.
    ny = p8.shape[0]
    nx = p8.shape[1]
    pf = p8.reshape(ny * nx)
    x_min = gp[0]
    y_min = gp[1]
    cell = gp[2]
    inv = 1.0 / cell
    rows = out.shape[1]
    cols = out.shape[2]
    of = out.reshape(rows * cols)
    c = sp[2]
    s = sp[3]
    xb0 = sp[4] + 0.5 * cell
    last = cols - 1
    for r in range(rows):
        yb = sp[5] + (r + 0.5) * cell
        bx = sp[0] + c * xb0 - s * yb - x_min
        by = sp[1] + s * xb0 + c * yb - y_min
        gx0 = bx * inv
        gy0 = by * inv
        gx1 = (bx + c * cell * last) * inv
        gy1 = (by + s * cell * last) * inv
        o = r * cols
        if (
            min(gx0, gx1) > 1e-6
            and max(gx0, gx1) < nx - 1e-6
            and min(gy0, gy1) > 1e-6
            and max(gy0, gy1) < ny - 1e-6
        ):
            for q in range(cols):
                ix = int((bx + c * cell * q) * inv)
                iy = int((by + s * cell * q) * inv)
                of[o + q] = pf[iy * nx + ix]
        else:
            for q in range(cols):
                ix = int(math.floor((bx + c * cell * q) * inv))
                iy = int(math.floor((by + s * cell * q) * inv))
                v = np.uint8(0)
                if 0 <= ix < nx and 0 <= iy < ny:
                    v = pf[iy * nx + ix]
                of[o + q] = v


# --------------------------------------------------------------------------- occupancy grid
class Cluster(NamedTuple):
    """A connected group of obstacle cells (ALGORITHMS §2.4 option B)."""

    cells: NDArray[np.int64]
    """``(n, 2)`` cell indices ``[ix, iy]``."""
    centres: NDArray[np.float64]
    """``(n, 2)`` world cell centres [m]."""
    centroid: NDArray[np.float64]
    """``(2,)`` mean of the cell centres [m]."""

    def nearest(self, point: ArrayLike) -> tuple[NDArray[np.float64], float]:
        """The cell centre nearest to ``point`` and its distance d_RO [m] (§2.4)."""
        d = np.hypot(*(self.centres - np.asarray(point, dtype=np.float64)[:2]).T)
        i = int(np.argmin(d))
        return self.centres[i].copy(), float(d[i])


class OccupancyGrid:
    """The global occupancy grid with its per-cell counts (ALGORITHMS §2.1–2.4).

    Attributes (views, do not write), all ``(ny, nx)``: ``hits`` (int32, scans with a
    return in the cell, §2.3 H_k), ``seen`` (int32, scans that hit or traversed it,
    V_k ∪ H_k), ``returns`` (int32, every return: the paper's occurrence count),
    ``logodds`` (float32, one update per cell per scan: ``l_occ`` if hit, else
    ``l_free`` if traversed, clipped); ``scans`` is the number K of scans
    integrated. Every statistic is kept, so every normalisation is available.

    Args:
        spec: Grid geometry.
        cfg: Window, counting, normalisation and threshold settings.
    """

    def __init__(self, spec: GridSpec, cfg: GridConfig) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"spec must be a GridSpec, got {spec!r}")
        if not isinstance(cfg, GridConfig):
            raise ValueError(f"cfg must be a GridConfig, got {cfg!r}")
        self.spec = spec
        self.cfg = cfg
        self._counts = np.zeros((spec.ny, spec.nx, 4), dtype=np.int32)
        self.logodds = np.zeros(spec.shape, dtype=np.float32)
        # round(255·P) under ``seen`` per cell, kept by the update for a fast crop.
        self._p8 = np.zeros(spec.shape, dtype=np.uint8)
        self.scans = 0
        self._gp = np.array([spec.x_min, spec.y_min, spec.cell])
        self._lp = np.array([cfg.logodds_occ, cfg.logodds_free, cfg.logodds_clip])

    @property
    def hits(self) -> NDArray[np.int32]:
        """Occurrence counts ``(ny, nx)``: scans with at least one return in the cell."""
        return self._counts[:, :, 0]

    @property
    def seen(self) -> NDArray[np.int32]:
        """Observation counts ``(ny, nx)`` (scans that hit or traversed the cell)."""
        return self._counts[:, :, 1]

    @property
    def returns(self) -> NDArray[np.int32]:
        """Laser returns per cell ``(ny, nx)`` (the paper's occurrence value, Fig. 6)."""
        return self._counts[:, :, 2]

    def reset(self) -> None:
        """Zero every count (K = 0)."""
        self._counts[:] = 0
        self.logodds[:] = 0.0
        self._p8[:] = 0
        self.scans = 0

    def update(self, scan: ScanPoints, pose: ArrayLike) -> None:
        """Integrate one scan (§2.3): hits, free-space traversal, log-odds; K += 1.

        Only cells whose centre lies in the local window at ``pose`` change.

        Args:
            scan: The scan in world coordinates (:func:`scan_to_world`).
            pose: Car-centre pose (x, y, θ) that places the local window.
        """
        pts = np.ascontiguousarray(scan.points, dtype=np.float64).reshape(-1, 2)
        free = np.ascontiguousarray(scan.free_ends, dtype=np.float64).reshape(-1, 2)
        origin = np.ascontiguousarray(scan.origin, dtype=np.float64).reshape(2)
        if not (np.isfinite(pts).all() and np.isfinite(free).all() and np.isfinite(origin).all()):
            raise ValueError("OccupancyGrid.update: scan contains non-finite coordinates")
        self._update(pts, free, origin, np.array(_window_params(pose, self.cfg)))

    def _update(self, pts, free, origin, wp) -> None:
        self.scans += 1
        _update_kernel(
            self._counts,
            self.logodds,
            self._p8,
            self._gp,
            wp,
            self._lp,
            self.cfg.min_seen,
            self.cfg.min_returns,
            origin,
            pts,
            free,
            self.scans,
        )

    def _mode(self, normalisation: str | None) -> int:
        norm = self.cfg.normalisation if normalisation is None else normalisation
        if norm not in _NORMALISATION_CODE:
            raise ValueError(f"normalisation={norm!r} must be 'seen', 'scans' or 'logodds'")
        return _NORMALISATION_CODE[norm]

    def probability(self, normalisation: str | None = None) -> NDArray[np.float32]:
        """Probability of occurrence P ``(ny, nx)`` float32 (§2.3), a fresh array.

        Cost O(nx·ny): about 20–60 µs for 160 × 160 cells.

        Args:
            normalisation: ``seen`` (hits/seen where seen ≥ ``min_seen``, else 0),
                ``scans`` (hits/K) or ``logodds`` (1 − 1/(1 + e^ℓ)); default from the
                config. Under ``seen`` and ``scans`` a cell with fewer than
                ``min_returns`` returns has P = 0.
        """
        mode = self._mode(normalisation)
        hits = self.hits.astype(np.float64)
        enough = self.returns >= self.cfg.min_returns
        if mode == 0:
            seen = self.seen
            out = np.zeros(self.spec.shape)
            ok = (seen >= self.cfg.min_seen) & enough
            out[ok] = hits[ok] / seen[ok]
            return out.astype(np.float32)
        if mode == 1:
            if self.scans == 0:
                return np.zeros(self.spec.shape, dtype=np.float32)
            return np.where(enough, np.minimum(hits / self.scans, 1.0), 0.0).astype(np.float32)
        return (1.0 - 1.0 / (1.0 + np.exp(self.logodds.astype(np.float64)))).astype(np.float32)

    def threshold(self, normalisation: str | None = None) -> float:
        """The obstacle threshold in force: ``logodds_threshold`` for log-odds, else τ."""
        mode = self._mode(normalisation)
        return self.cfg.logodds_threshold if mode == 2 else self.cfg.threshold

    def obstacle_mask(
        self, threshold: float | None = None, normalisation: str | None = None
    ) -> NDArray[np.bool_]:
        """Cells labelled as obstacles, ``P ≥ threshold`` ``(ny, nx)`` (§2.3)."""
        tau = self.threshold(normalisation) if threshold is None else float(threshold)
        if not 0.0 < tau <= 1.0:
            raise ValueError(f"threshold={threshold!r} must be in (0, 1]")
        return self.probability(normalisation) >= np.float32(tau)

    def clusters(
        self,
        threshold: float | None = None,
        normalisation: str | None = None,
        max_extent: float | None = None,
    ) -> list[Cluster]:
        """Connected components (8-connectivity) of the obstacle mask (§2.4 option B).

        Args:
            threshold: Obstacle threshold; default from the config.
            normalisation: Probability normalisation; default from the config.
            max_extent: Split clusters into square tiles of this side [m] so that
                large non-convex clusters stay close to the convexity assumption
                of the potential field; ``None`` keeps them whole.

        Returns:
            Clusters in scan order of their first cell (row-major from the bottom).
        """
        if max_extent is not None and not (math.isfinite(max_extent) and max_extent > 0):
            raise ValueError(f"max_extent={max_extent!r} must be > 0")
        labels, n = ndimage.label(self.obstacle_mask(threshold, normalisation), np.ones((3, 3)))
        out: list[Cluster] = []
        if n == 0:
            return out
        iy, ix = np.nonzero(labels)
        lab = labels[iy, ix]
        order = np.argsort(lab, kind="stable")
        iy, ix, lab = iy[order], ix[order], lab[order]
        splits = np.flatnonzero(np.diff(lab)) + 1
        for gx, gy in zip(np.split(ix, splits), np.split(iy, splits), strict=True):
            groups = [(gx, gy)]
            if max_extent is not None:
                tile = max(1, int(max_extent // self.spec.cell))
                key = ((gx - gx.min()) // tile) * (gy.max() + 1) + (gy - gy.min()) // tile
                groups = [(gx[key == k], gy[key == k]) for k in np.unique(key)]
            for cx_i, cy_i in groups:
                cells = np.stack([cx_i, cy_i], axis=1).astype(np.int64)
                centres = np.stack(self.spec.centre(cx_i, cy_i), axis=1)
                out.append(Cluster(cells, centres, centres.mean(axis=0)))
        return out

    def in_window(self, pose: ArrayLike) -> NDArray[np.bool_]:
        """Cells whose centre lies in the local window at ``pose`` ``(ny, nx)`` (§2.2)."""
        px, py, c, s, hx, hy, off = _window_params(pose, self.cfg)
        cx, cy = self.spec.centre(np.arange(self.spec.nx), np.arange(self.spec.ny))
        dx, dy = cx[None, :] - px, cy[:, None] - py
        qx, qy = c * dx + s * dy - off, -s * dx + c * dy
        return (np.abs(qx) <= hx + 1e-9) & (np.abs(qy) <= hy + 1e-9)

    def _sample(self, pose, rows, cols, x0, y0, normalisation, to_u8):
        x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            raise ValueError(f"pose={pose!r} must be finite")
        sp = np.array([x, y, math.cos(th), math.sin(th), x0, y0])
        mode = self._mode(normalisation)
        u8 = np.zeros((1, rows, cols) if to_u8 else (1, 0, 0), dtype=np.uint8)
        if to_u8 and mode == 0:
            _gather_kernel(self._p8, self._gp, sp, u8)
            return u8
        f = np.zeros((0, 0) if to_u8 else (rows, cols), dtype=np.float32)
        _sample_kernel(
            self._counts,
            self.logodds,
            self._gp,
            sp,
            mode,
            self.cfg.min_seen,
            self.cfg.min_returns,
            self.scans,
            u8,
            f,
        )
        return u8 if to_u8 else f

    def crop(
        self, pose: ArrayLike, size: int | None = None, normalisation: str | None = None
    ) -> NDArray[np.uint8]:
        """Egocentric ``(1, S, S)`` uint8 crop, value round(255·P), nearest cell.

        Crop cell ``(r, c)`` is centred at body ``x_b = (c + 0.5 − S/2)·cell``
        (forward), ``y_b = (r + 0.5 − S/2)·cell`` (left) of ``pose`` (the convention
        of :mod:`carnav_env.observation`); outside the global grid P is that of an
        unknown cell (0, or 0.5 under ``logodds``).

        Args:
            pose: Car-centre pose (x, y, θ), normally the estimated one.
            size: Side S [cells]; default ``cfg.crop_size``.
            normalisation: Default from the config.

        Returns:
            A fresh uint8 array.
        """
        s = self.cfg.crop_size if size is None else int(size)
        if s < 1:
            raise ValueError(f"size={size!r} must be >= 1")
        h = -0.5 * s * self.spec.cell
        return self._sample(pose, s, s, h, h, normalisation, True)

    def local_view(self, pose: ArrayLike, normalisation: str | None = None) -> NDArray[np.float32]:
        """The local grid (§2.2) as P ``(rows, cols)``: rows to the left, columns forward.

        Sizes are ``round(local_width / cell)`` × ``round(local_length / cell)``;
        the window is centred on the car or ahead of it per ``placement``.
        """
        cfg, c = self.cfg, self.spec.cell
        rows = max(1, round(cfg.local_width / c))
        cols = max(1, round(cfg.local_length / c))
        x0 = 0.0 if cfg.placement == "forward" else -0.5 * cols * c
        return self._sample(pose, rows, cols, x0, -0.5 * rows * c, normalisation, False)


# --------------------------------------------------------------------------- obstacle tracking
_CELL_OFFSET = 1 << 20
_CELL_STRIDE = 1 << 21

# Columns of the tracker's state array (one row per track slot).
_T_X, _T_Y, _T_VX, _T_VY, _T_P00, _T_P01, _T_P11 = 0, 1, 2, 3, 4, 5, 6
_T_RADIUS, _T_HITS, _T_MISSES, _T_ACTIVE, _T_ID, _T_AGE, _T_USED = 7, 8, 9, 10, 11, 12, 13
_T_UNSEEN = 14
_T_FIELDS = 15


@dataclass(frozen=True)
class TrackerConfig:
    """Obstacle tracking across scans (issue 8: v_obs of ALGORITHMS §3.1).

    Detections are the 8-connected clusters (§2.4 B) of the cells hit by *this*
    scan's returns; each is tracked by a constant-velocity Kalman filter in the
    world frame of the estimated pose, associated by gated nearest neighbour.
    """

    max_range: float = 25.0
    """Returns farther than this from the scanner are not tracked [m]."""
    max_size: float = 3.0
    """Clusters wider or deeper than this are structure (walls), not tracked [m]."""
    min_points: int = 2
    """Clusters with fewer returns than this are not tracked."""
    gate: float = 1.0
    """Association gate: largest distance between a track's predicted centre and a
    detection [m]."""
    measurement_std: float = 0.05
    """Standard deviation of a detected centre, per axis, near the scanner [m]; the
    beam spacing adds ``(d·Δθ)²/12`` to its variance at range d (the outline's edges
    are quantised to the beams)."""
    accel_std: float = 0.2
    """Process noise: white acceleration, standard deviation per axis [m/s²]."""
    initial_speed_std: float = 1.5
    """Prior standard deviation of a new track's velocity (which starts at 0) [m/s]."""
    confirm_hits: int = 3
    """Detections that confirm a track (``valid`` = 1 in the observation)."""
    max_misses: int = 5
    """A confirmed track coasts on its prediction for this many scans without a
    detection where it should be seen, then is dropped (a tentative track is dropped
    at its first miss)."""
    max_coast_time: float = 2.0
    """A confirmed track whose predicted centre is out of sight (outside the field of
    view, beyond ``max_range`` or behind a nearer return) is not missed but coasts, for
    at most this long [s]: a mover passing beside or behind the car stays known."""
    max_tracks: int = 32
    """Capacity (track slots)."""
    radius_gain: float = 0.3
    """Exponential smoothing gain of a track's radius per detection, in (0, 1]."""
    occlusion_margin: float = 0.3
    """A cluster whose neighbouring beam (just beyond its first or last beam) returns
    nearer than its edge by more than this is partly hidden [m]; like a cluster cut
    by the edge of the field of view, it keeps its track alive but does not update it."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name in (
            "max_range",
            "max_size",
            "gate",
            "measurement_std",
            "initial_speed_std",
            "occlusion_margin",
            "max_coast_time",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{o}.{name}={v!r} is invalid: must be a finite number > 0")
        if not (isinstance(self.accel_std, (int, float)) and math.isfinite(self.accel_std)):
            raise ValueError(f"{o}.accel_std={self.accel_std!r} is invalid: must be finite")
        if self.accel_std < 0:
            raise ValueError(f"{o}.accel_std={self.accel_std!r} is invalid: must be >= 0")
        for name in ("min_points", "confirm_hits", "max_tracks"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{o}.{name}={v!r} is invalid: must be an integer >= 1")
        if not (isinstance(self.max_misses, int) and self.max_misses >= 0):
            raise ValueError(
                f"{o}.max_misses={self.max_misses!r} is invalid: must be an integer >= 0"
            )
        if not (isinstance(self.radius_gain, (int, float)) and 0 < self.radius_gain <= 1):
            raise ValueError(f"{o}.radius_gain={self.radius_gain!r} is invalid: must be in (0, 1]")


class Track(NamedTuple):
    """One tracked obstacle in the world frame (fresh arrays)."""

    track_id: int
    """Identifier, unique within a pipeline's episode (counts from 0 at reset)."""
    position: NDArray[np.float64]
    """``(2,)`` estimated centre [m]."""
    velocity: NDArray[np.float64]
    """``(2,)`` estimated velocity over ground [m/s]."""
    radius: float
    """Radius of a disc about the centre that covers the seen outline [m]."""
    hits: int
    """Detections associated so far."""
    misses: int
    """Consecutive scans without a detection."""
    age: float
    """Time since the track started [s]."""
    unseen: float
    """Time it has been coasting out of sight [s]."""
    confirmed: bool
    """Whether ``hits ≥ confirm_hits`` (reported in the observation)."""
    position_std: float
    """Filter standard deviation of each position component [m]."""
    velocity_std: float
    """Filter standard deviation of each velocity component [m/s]."""


@numba.njit(cache=True, nogil=True, inline="always")
def _cell_hash(key):  # noqa: D103
    return (key * 0x9E3779B1) ^ (key >> 16)


@numba.njit(cache=True, nogil=True)
def _uf_find(parent, i):  # noqa: D103
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True, nogil=True)
def _detect_kernel(pts, ranges, ox, oy, heading, gp, dp, out, iw, fw, hk, hv):  # noqa: D103
    # Clusters (8-connectivity) of the cells holding this scan's returns within range;
    # out[k] = (cx, cy, radius, truncated, variance) of each kept cluster; returns their
    # number. gp = (x_min, y_min, cell); dp = (max_range, max_size, min_points,
    # occlusion margin, first beam angle, beam increment, wrap, measurement variance
    # near the scanner): beam b points at heading + dp[4] + b·dp[5]. iw (6, n) int64,
    # fw (8, n) float64 and the hash table hk, hv (H,) int64 (H a power of two > 2n)
    # are scratch space, n >= len(pts).
    x_min = gp[0]
    y_min = gp[1]
    inv = 1.0 / gp[2]
    r2 = dp[0] * dp[0]
    n = pts.shape[0]
    sel = iw[0]
    keys = iw[1]
    m = 0
    for k in range(n):
        dx = pts[k, 0] - ox
        dy = pts[k, 1] - oy
        if dx * dx + dy * dy <= r2:
            sel[m] = k
            ix = int(math.floor((pts[k, 0] - x_min) * inv)) + _CELL_OFFSET
            iy = int(math.floor((pts[k, 1] - y_min) * inv)) + _CELL_OFFSET
            keys[m] = iy * _CELL_STRIDE + ix
            m += 1
    if m == 0:
        return 0
    # Distinct cells by open addressing (hk: keys, -1 free; hv: cell number), then a
    # union-find over them: each cell joins its 8-neighbours further on in (row,
    # column) order, i.e. the right one and the three above.
    ukeys = iw[2]
    cell_of = iw[3]
    parent = iw[4]
    mask = hk.shape[0] - 1
    hk[:] = -1
    nu = 0
    for j in range(m):
        key = keys[j]
        h = _cell_hash(key) & mask
        while hk[h] != -1 and hk[h] != key:
            h = (h + 1) & mask
        if hk[h] == -1:
            hk[h] = key
            hv[h] = nu
            ukeys[nu] = key
            parent[nu] = nu
            nu += 1
        cell_of[j] = hv[h]
    for u in range(nu):
        base = ukeys[u]
        for nbr in range(4):
            want = base + 1 if nbr == 0 else base + _CELL_STRIDE + nbr - 2
            h = _cell_hash(want) & mask
            while hk[h] != -1 and hk[h] != want:
                h = (h + 1) & mask
            if hk[h] == want:
                a = _uf_find(parent, u)
                b = _uf_find(parent, hv[h])
                if a != b:
                    parent[b] = a
    # Cluster label of every distinct cell (reusing ukeys, no longer needed).
    label = ukeys
    nc = 0
    for u in range(nu):
        root = _uf_find(parent, u)
        if root == u:
            label[u] = nc
            nc += 1
    for u in range(nu):
        root = _uf_find(parent, u)
        if root != u:
            label[u] = label[root]
    sx = fw[0, :nc]
    sy = fw[1, :nc]
    lo_l = fw[2, :nc]
    hi_l = fw[3, :nc]
    lo_d = fw[4, :nc]
    hi_d = fw[5, :nc]
    lo_t = fw[6, :nc]
    hi_t = fw[7, :nc]
    # Sums per cluster; the point indices move from sel to keys (free since the sort)
    # so that sel can hold the counts.
    for j in range(m):
        keys[j] = sel[j]
    cnt = iw[0, :nc]
    for c in range(nc):
        sx[c] = 0.0
        sy[c] = 0.0
        cnt[c] = 0
    for j in range(m):
        c = label[cell_of[j]]
        sx[c] += pts[keys[j], 0]
        sy[c] += pts[keys[j], 1]
        cnt[c] += 1
    # Line-of-sight frame of each cluster: u from the scanner to its mean return (ux, uy
    # stored over sx, sy), w = u turned left; l across, d along, t = l/d orders bearings.
    for c in range(nc):
        mx = sx[c] / cnt[c] - ox
        my = sy[c] / cnt[c] - oy
        d = math.sqrt(mx * mx + my * my)
        if d > 0.0:
            sx[c] = mx / d
            sy[c] = my / d
        else:
            sx[c] = 1.0
            sy[c] = 0.0
        lo_l[c] = np.inf
        hi_l[c] = -np.inf
        lo_d[c] = np.inf
        hi_d[c] = -np.inf
        lo_t[c] = np.inf
        hi_t[c] = -np.inf
    lo_k = iw[5, :nc]
    hi_k = parent  # no longer needed
    for j in range(m):
        c = label[cell_of[j]]
        k = keys[j]
        px = pts[k, 0] - ox
        py = pts[k, 1] - oy
        dd = px * sx[c] + py * sy[c]
        ll = -px * sy[c] + py * sx[c]
        if ll < lo_l[c]:
            lo_l[c] = ll
        if ll > hi_l[c]:
            hi_l[c] = ll
        if dd < lo_d[c]:
            lo_d[c] = dd
        if dd > hi_d[c]:
            hi_d[c] = dd
        if dd > 0.0:
            tt = ll / dd
            if tt < lo_t[c]:
                lo_t[c] = tt
                lo_k[c] = k
            if tt > hi_t[c]:
                hi_t[c] = tt
                hi_k[c] = k
    a0 = dp[4]
    inc = dp[5]
    wrap = dp[6] > 0.0
    nb = ranges.shape[0]
    margin = dp[3]
    nd = 0
    for c in range(nc):
        if cnt[c] < dp[2] or lo_t[c] == np.inf:
            continue
        mean_d = 0.5 * (lo_d[c] + hi_d[c])
        width = hi_l[c] - lo_l[c] + mean_d * inc  # half a beam gap beyond each edge
        depth = hi_d[c] - lo_d[c]
        if width > dp[1] or depth > dp[1]:
            continue
        # Cut by the field of view, or a neighbouring beam hits something in front.
        truncated = False
        for side in range(2):
            k = lo_k[c] if side == 0 else hi_k[c]
            px = pts[k, 0] - ox
            py = pts[k, 1] - oy
            bearing = math.atan2(py, px) - heading - a0
            bearing -= 2.0 * math.pi * math.floor(bearing / (2.0 * math.pi) + 1e-9)
            b = int(math.floor(bearing / inc + 0.5))
            if b >= nb:
                b = 0 if wrap else nb - 1
            # lo_t is the rightmost point (clockwise), i.e. the lower beam index.
            b = b - 1 if side == 0 else b + 1
            if wrap:
                b %= nb
            if b < 0 or b >= nb:
                truncated = True
            elif ranges[b] < math.sqrt(px * px + py * py) - margin:
                truncated = True
        # Disc model: the outline subtends 2δ (half a beam beyond each extreme return)
        # and its nearest return lies d_lo away, so sin δ = R/(d_lo + R).
        t_lo = math.atan(lo_t[c])
        t_hi = math.atan(hi_t[c])
        sin_half = min(math.sin(0.5 * (t_hi - t_lo + inc)), 0.9)
        radius = max(lo_d[c] * sin_half / (1.0 - sin_half), 0.5 * depth, 0.5 * gp[2])
        along = lo_d[c] + radius
        mid = 0.5 * (t_lo + t_hi)
        cm = math.cos(mid)
        sm = math.sin(mid)
        out[nd, 0] = ox + along * (cm * sx[c] - sm * sy[c])
        out[nd, 1] = oy + along * (cm * sy[c] + sm * sx[c])
        out[nd, 2] = radius
        out[nd, 3] = 1.0 if truncated else 0.0
        spacing = mean_d * inc
        out[nd, 4] = dp[7] + spacing * spacing / 12.0
        nd += 1
    return nd


@numba.njit(cache=True, nogil=True)
def _in_sight(tr, t, view, ranges):  # noqa: D103
    # Whether the scan should have seen track t: its centre within range and inside the
    # field of view, and the beam towards it not stopped well in front of it.
    dx = tr[t, _T_X] - view[0]
    dy = tr[t, _T_Y] - view[1]
    d = math.sqrt(dx * dx + dy * dy)
    r = tr[t, _T_RADIUS]
    if d - r > view[5]:
        return False
    if d <= r:
        return True
    bearing = math.atan2(dy, dx) - view[2] - view[3]
    bearing -= 2.0 * math.pi * math.floor(bearing / (2.0 * math.pi))
    b = int(math.floor(bearing / view[4] + 0.5))
    if b < 0 or b >= ranges.shape[0]:
        return False
    return not ranges[b] < d - r - view[6]


@numba.njit(cache=True, nogil=True)
def _track_kernel(tr, det, nd, dt, kp, next_id, view, ranges):  # noqa: D103
    # One scan of gated global-nearest-neighbour association + constant-velocity Kalman
    # filter (one 2×2 covariance shared by the x and y axes: same model, same noise).
    # kp = (gate, -, accel var, initial speed var, confirm, max_misses, radius gain,
    # max coast time); det rows (cx, cy, radius, truncated, measurement var, spare);
    # nd < 0: no usable scan (prediction only, a miss). A truncated detection keeps its
    # track alive unchanged and starts none. view = (ox, oy, heading, first beam angle,
    # beam increment, max range, occlusion margin, enabled): with it, an unmatched
    # confirmed track out of sight of this scan (ranges) coasts instead of missing.
    gate = kp[0]
    q = kp[2]
    confirm = kp[4]
    max_miss = kp[5]
    g_rad = kp[6]
    nt = tr.shape[0]
    for t in range(nt):
        if tr[t, _T_ACTIVE] == 0.0:
            continue
        tr[t, _T_X] += tr[t, _T_VX] * dt
        tr[t, _T_Y] += tr[t, _T_VY] * dt
        p00 = tr[t, _T_P00]
        p01 = tr[t, _T_P01]
        p11 = tr[t, _T_P11]
        tr[t, _T_P00] = p00 + 2.0 * dt * p01 + dt * dt * p11 + q * dt * dt * dt / 3.0
        tr[t, _T_P01] = p01 + dt * p11 + 0.5 * q * dt * dt
        tr[t, _T_P11] = p11 + q * dt
        tr[t, _T_AGE] += dt
    n_det = max(nd, 0)
    # Greedy global nearest neighbour: repeatedly take the closest free pair within the
    # gate (t_used / k_used live in the spare columns of tr and det).
    for t in range(nt):
        tr[t, _T_USED] = 0.0
    for k in range(n_det):
        det[k, 5] = 0.0
    while True:
        best = gate
        bt = -1
        bk = -1
        for t in range(nt):
            if tr[t, _T_ACTIVE] == 0.0 or tr[t, _T_USED] != 0.0:
                continue
            for k in range(n_det):
                if det[k, 5] != 0.0:
                    continue
                d = math.hypot(det[k, 0] - tr[t, _T_X], det[k, 1] - tr[t, _T_Y])
                if d <= best:
                    best = d
                    bt = t
                    bk = k
        if bt < 0:
            break
        t = bt
        k = bk
        tr[t, _T_USED] = 1.0
        det[k, 5] = 1.0
        tr[t, _T_MISSES] = 0.0
        if det[k, 3] != 0.0:  # partly hidden: keeps the track alive, no update
            continue
        p00 = tr[t, _T_P00]
        p01 = tr[t, _T_P01]
        p11 = tr[t, _T_P11]
        s = p00 + det[k, 4]
        k0 = p00 / s
        k1 = p01 / s
        ex = det[k, 0] - tr[t, _T_X]
        ey = det[k, 1] - tr[t, _T_Y]
        tr[t, _T_X] += k0 * ex
        tr[t, _T_Y] += k0 * ey
        tr[t, _T_VX] += k1 * ex
        tr[t, _T_VY] += k1 * ey
        tr[t, _T_P00] = (1.0 - k0) * p00
        tr[t, _T_P01] = (1.0 - k0) * p01
        tr[t, _T_P11] = p11 - k1 * p01
        tr[t, _T_RADIUS] += g_rad * (det[k, 2] - tr[t, _T_RADIUS])
        tr[t, _T_HITS] += 1.0
    for t in range(nt):
        if tr[t, _T_ACTIVE] == 0.0:
            continue
        if tr[t, _T_USED] != 0.0:
            tr[t, _T_UNSEEN] = 0.0
            continue
        if tr[t, _T_HITS] < confirm:
            tr[t, _T_ACTIVE] = 0.0
        elif view[7] > 0.0 and not _in_sight(tr, t, view, ranges):
            tr[t, _T_UNSEEN] += dt
            if tr[t, _T_UNSEEN] > kp[7]:
                tr[t, _T_ACTIVE] = 0.0
        else:
            tr[t, _T_MISSES] += 1.0
            if tr[t, _T_MISSES] > max_miss:
                tr[t, _T_ACTIVE] = 0.0
    t = 0
    for k in range(n_det):
        if det[k, 5] != 0.0 or det[k, 3] != 0.0:
            continue
        while t < nt and tr[t, _T_ACTIVE] != 0.0:
            t += 1
        if t == nt:
            break
        tr[t, :] = 0.0
        tr[t, _T_X] = det[k, 0]
        tr[t, _T_Y] = det[k, 1]
        tr[t, _T_P00] = det[k, 4]
        tr[t, _T_P11] = kp[3]
        tr[t, _T_RADIUS] = det[k, 2]
        tr[t, _T_HITS] = 1.0
        tr[t, _T_ACTIVE] = 1.0
        tr[t, _T_ID] = next_id
        next_id += 1
    return next_id


@numba.njit(cache=True, nogil=True)
def _report_kernel(tr, confirm, px, py, c, s, bounds, out):  # noqa: D103
    # The confirmed tracks nearest to (px, py) (by clearance: centre distance − radius)
    # in the body frame of (px, py, θ) with c = cos θ, s = sin θ, into the flat float32
    # out: rows (x, y, vx, vy, radius, 1), clipped to bounds = (max_xy, max_v, max_r);
    # the rest 0. Selection by repeated minimum (few slots, few tracks).
    nt = tr.shape[0]
    nf = 6
    rows = out.shape[0] // nf
    for i in range(out.shape[0]):
        out[i] = 0.0
    for t in range(nt):
        tr[t, _T_USED] = 0.0
    for j in range(rows):
        best = np.inf
        bt = -1
        for t in range(nt):
            if tr[t, _T_ACTIVE] == 0.0 or tr[t, _T_HITS] < confirm or tr[t, _T_USED] != 0.0:
                continue
            key = math.hypot(tr[t, _T_X] - px, tr[t, _T_Y] - py) - tr[t, _T_RADIUS]
            if key < best:
                best = key
                bt = t
        if bt < 0:
            break
        tr[bt, _T_USED] = 1.0
        dx = tr[bt, _T_X] - px
        dy = tr[bt, _T_Y] - py
        vx = tr[bt, _T_VX]
        vy = tr[bt, _T_VY]
        bxy = bounds[0]
        bv = bounds[1]
        o = j * nf
        out[o] = min(max(c * dx + s * dy, -bxy), bxy)
        out[o + 1] = min(max(-s * dx + c * dy, -bxy), bxy)
        out[o + 2] = min(max(c * vx + s * vy, -bv), bv)
        out[o + 3] = min(max(-s * vx + c * vy, -bv), bv)
        out[o + 4] = min(tr[bt, _T_RADIUS], bounds[2])
        out[o + 5] = 1.0


@numba.njit(cache=True, nogil=True)
def _tracker_kernel(pts, ranges, sc, gp, dp, kp, clip, det, iw, fw, hk, hv, tr, out, next_id):  # noqa: D103,E501
    # One pipeline step of the tracker in one call: detect (if sc[8] > 0, a usable scan),
    # associate and filter, report. sc = (ox, oy, heading, dt, px, py, cos θ, sin θ, usable).
    nd = -1
    if sc[8] > 0.0:
        nd = _detect_kernel(pts, ranges, sc[0], sc[1], sc[2], gp, dp, det, iw, fw, hk, hv)
    view = np.array([sc[0], sc[1], sc[2], dp[4], dp[5], dp[0], dp[3], sc[8]])
    next_id = _track_kernel(tr, det, nd, sc[3], kp, next_id, view, ranges)
    _report_kernel(tr, kp[4], sc[4], sc[5], sc[6], sc[7], clip, out)
    return next_id


class ObstacleTracker:
    """Obstacle tracks across scans: positions, velocities and sizes (issue 8).

    Each scan (:meth:`update`) goes through three steps:

    1. **Detection** (:meth:`detect`). The returns within ``max_range`` of the scanner
       are binned into the global grid's cells, and the occupied cells are grouped into
       8-connected clusters (§2.4 B, but of this scan's cells only, so a mover is
       detected where it *is*, not where the hits/seen map remembers it). In the
       line-of-sight frame of each cluster (u from the scanner to its mean return, w
       across), the seen outline spans ``[l_lo, l_hi]`` across (widened by one beam
       gap) and starts at depth ``d_lo``; the cluster's disc has radius
       ``r = max(width/2, depth/2, c/2)`` and its centre lies at depth ``d_lo + r``,
       across ``(l_lo + l_hi)/2``. For a disc that is its centre and radius; for a box,
       a point that moves with it. Clusters with fewer than ``min_points`` returns or
       larger than ``max_size`` (walls) are not tracked. A cluster that touches the
       edge of the field of view, or whose neighbouring beam returns more than
       ``occlusion_margin`` nearer than its edge, is *truncated*: its outline is not
       all in view, so its centre would drift.
    2. **Association.** Every track is predicted to this scan (constant velocity);
       detection–track pairs within ``gate`` are matched greedily, closest first
       (global nearest neighbour).
    3. **Filtering.** A constant-velocity Kalman filter per track, state (p, v) per
       axis, white-acceleration process noise ``accel_std``, measurement variance
       ``measurement_std² + (d·Δθ)²/12`` at range d; a new track starts at its
       detection with v = 0 and prior velocity spread ``initial_speed_std``. A
       truncated detection keeps its track alive without updating it (it coasts) and
       starts no track. Unmatched complete detections start tentative tracks, confirmed
       after ``confirm_hits`` updates. A confirmed track without a detection coasts:
       where the scan should have seen it, ``max_misses`` scans, and out of sight (out
       of the field of view or range, or behind a nearer return) ``max_coast_time``
       seconds; then it is dropped.

    Everything is in the world frame of the *estimated* pose; :meth:`observation` gives
    the ``obstacles`` rows in the body frame (:mod:`carnav_env.observation`).
    A few µs per scan (numba, see ``carnav bench``); deterministic, no random draws.

    Args:
        config: Tracker settings.
        spec: The global grid, whose cells the detection clusters use.
        lidar: The scanner (beam directions, for the truncation test).
    """

    def __init__(self, config: TrackerConfig, spec: GridSpec, lidar: LidarConfig) -> None:
        if not isinstance(config, TrackerConfig):
            raise ValueError(f"config must be a TrackerConfig, got {config!r}")
        if not isinstance(spec, GridSpec):
            raise ValueError(f"spec must be a GridSpec, got {spec!r}")
        if not isinstance(lidar, LidarConfig):
            raise ValueError(f"lidar must be a LidarConfig, got {lidar!r}")
        self.config = config
        self.lidar = lidar
        self._gp = np.array([spec.x_min, spec.y_min, spec.cell])
        wrap = lidar.fov >= 2.0 * math.pi - 1e-9
        self._dp = np.array(
            [
                config.max_range,
                config.max_size,
                config.min_points,
                config.occlusion_margin,
                -0.5 * lidar.fov,
                lidar.angle_increment,
                1.0 if wrap else 0.0,
                config.measurement_std**2,
            ]
        )
        self._kp = np.array(
            [
                config.gate,
                config.measurement_std**2,
                config.accel_std**2,
                config.initial_speed_std**2,
                config.confirm_hits,
                config.max_misses,
                config.radius_gain,
                config.max_coast_time,
            ]
        )
        self._tracks = np.zeros((config.max_tracks, _T_FIELDS))
        self._scratch(lidar.n_beams)
        self._next_id = 0

    def _scratch(self, n: int) -> None:
        self._det = np.zeros((n, 6))
        self._iw = np.zeros((6, n), dtype=np.int64)
        self._fw = np.zeros((8, n))
        size = 1 << max(4, (4 * n - 1).bit_length())
        self._hash = (np.zeros(size, dtype=np.int64), np.zeros(size, dtype=np.int64))

    def reset(self, spec: GridSpec | None = None) -> None:
        """Drop every track (a new episode), optionally taking the cells of a new grid."""
        self._tracks[:] = 0.0
        self._next_id = 0
        if spec is not None:
            self._gp[:] = (spec.x_min, spec.y_min, spec.cell)

    def detect(
        self, points: ArrayLike, origin: ArrayLike, heading: float, ranges: ArrayLike
    ) -> NDArray[np.float64]:
        """Detections of one scan (step 1), a fresh array.

        Args:
            points: ``(K, 2)`` world points of the scan's valid returns [m].
            origin: ``(2,)`` world position of the scanner [m].
            heading: Heading of the scanner's body frame (the car's) [rad].
            ranges: ``(n_beams,)`` the scan's ranges [m] (for the occlusion test).

        Returns:
            ``(D, 5)`` rows ``[cx, cy, radius, truncated, variance]`` [m, m, m, 0/1, m²]:
            centre, radius, whether the outline is cut (field of view or occlusion)
            and the variance of the centre per axis.
        """
        pts, r, ox, oy, th = self._inputs(points, origin, heading, ranges)
        return self._detect(pts, r, ox, oy, th)[:, :5].copy()

    def _inputs(self, points, origin, heading, ranges):
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        ox, oy = (float(v) for v in np.asarray(origin, dtype=np.float64).reshape(2))
        th = float(heading)
        if not (np.isfinite(pts).all() and all(math.isfinite(v) for v in (ox, oy, th))):
            raise ValueError("ObstacleTracker: points, origin and heading must be finite")
        r = _validate_ranges(ranges, self.lidar.n_beams)
        if np.isnan(r).any():
            raise ValueError("ObstacleTracker: ranges must not be NaN")
        return pts, r, ox, oy, th

    def _detect(self, pts: NDArray, r: NDArray, ox: float, oy: float, th: float) -> NDArray:
        if self._det.shape[0] < pts.shape[0]:
            self._scratch(pts.shape[0])
        nd = _detect_kernel(
            pts, r, ox, oy, th, self._gp, self._dp, self._det, self._iw, self._fw, *self._hash
        )
        return self._det[:nd]

    def update(
        self,
        points: ArrayLike,
        origin: ArrayLike,
        heading: float,
        ranges: ArrayLike,
        dt: float,
    ) -> None:
        """Integrate one scan: detect, predict every track by ``dt``, associate, filter.

        Args:
            points: ``(K, 2)`` world points of the scan's valid returns [m].
            origin: ``(2,)`` world position of the scanner [m].
            heading: Heading of the scanner's body frame (the car's) [rad].
            ranges: ``(n_beams,)`` the scan's ranges [m].
            dt: Time since the previous scan [s] (> 0).
        """
        dt = _check_dt(dt)
        pts, r, ox, oy, th = self._inputs(points, origin, heading, ranges)
        det = self._detect(pts, r, ox, oy, th)
        dp = self._dp
        view = np.array([ox, oy, th, dp[4], dp[5], dp[0], dp[3], 1.0])
        self._next_id = _track_kernel(
            self._tracks, det, det.shape[0], dt, self._kp, self._next_id, view, r
        )

    def integrate(self, detections: ArrayLike, dt: float) -> None:
        """Steps 2–3 for given detections: predict by ``dt``, associate, filter.

        Args:
            detections: ``(D, 5)`` rows as :meth:`detect` returns them (centre,
                radius, truncated flag, variance > 0).
            dt: Time since the previous scan [s] (> 0).
        """
        given = np.asarray(detections, dtype=np.float64)
        if given.ndim != 2 or given.shape[1] != 5:
            raise ValueError(f"detections must have shape (D, 5), got {given.shape}")
        if not np.isfinite(given).all() or (given[:, 4] <= 0).any() or (given[:, 2] < 0).any():
            raise ValueError("detections must be finite, with radius >= 0 and variance > 0")
        det = np.zeros((given.shape[0], 6))
        det[:, :5] = given
        self._step(det, det.shape[0], _check_dt(dt))

    def coast(self, dt: float) -> None:
        """A scan that cannot be used (no valid pose): predict by ``dt``, count a miss."""
        self._step(self._det[:0], -1, _check_dt(dt))

    def _step(self, det: NDArray, nd: int, dt: float) -> None:
        """Associate and filter without a scan: every unmatched track counts a miss."""
        self._next_id = _track_kernel(
            self._tracks, det, nd, dt, self._kp, self._next_id, _NO_VIEW, _NO_RANGES
        )

    def tracks(self, confirmed_only: bool = False) -> list[Track]:
        """The live tracks (world frame), in slot order.

        Args:
            confirmed_only: Only the confirmed ones (those in the observation).
        """
        out = []
        confirm = self.config.confirm_hits
        for row in self._tracks:
            if row[_T_ACTIVE] == 0.0:
                continue
            confirmed = bool(row[_T_HITS] >= confirm)
            if confirmed_only and not confirmed:
                continue
            out.append(
                Track(
                    int(row[_T_ID]),
                    row[[_T_X, _T_Y]].copy(),
                    row[[_T_VX, _T_VY]].copy(),
                    float(row[_T_RADIUS]),
                    int(row[_T_HITS]),
                    int(row[_T_MISSES]),
                    float(row[_T_AGE]),
                    float(row[_T_UNSEEN]),
                    confirmed,
                    math.sqrt(row[_T_P00]),
                    math.sqrt(row[_T_P11]),
                )
            )
        return out

    def observation(self, pose: ArrayLike) -> NDArray[np.float32]:
        """The ``obstacles`` observation for a car-centre pose: float32 ``(OBSTACLE_SLOTS · 6,)``.

        Rows (flattened row-major; :func:`carnav_env.observation.obstacle_rows`) are the
        confirmed tracks nearest to the pose (by centre distance minus radius), in its
        body frame; see :mod:`carnav_env.observation`. A fresh array.
        """
        x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            raise ValueError(f"pose={pose!r} must be finite")
        return self._observe(x, y, math.cos(th), math.sin(th))

    def _observe(self, x: float, y: float, c: float, s: float) -> NDArray[np.float32]:
        out = np.empty(OBSTACLE_SLOTS * len(OBSTACLE_FIELDS), dtype=np.float32)
        _report_kernel(self._tracks, self._kp[4], x, y, c, s, _OBSTACLE_CLIP, out)
        return out

    def _pipeline_step(self, pts, ranges, sc) -> NDArray[np.float32]:
        """Detect (when ``sc[8] > 0``), filter and report in one compiled call."""
        if self._det.shape[0] < pts.shape[0]:
            self._scratch(pts.shape[0])
        out = np.empty(OBSTACLE_SLOTS * len(OBSTACLE_FIELDS), dtype=np.float32)
        self._next_id = _tracker_kernel(
            pts,
            ranges,
            sc,
            self._gp,
            self._dp,
            self._kp,
            _OBSTACLE_CLIP,
            self._det,
            self._iw,
            self._fw,
            *self._hash,
            self._tracks,
            out,
            self._next_id,
        )
        return out


_NO_VIEW = np.zeros(8)
_NO_RANGES = np.zeros(0)
_OBSTACLE_CLIP = np.array([MAX_OBSTACLE_DISTANCE, MAX_OBSTACLE_SPEED, MAX_OBSTACLE_RADIUS])


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt!r} must be a finite number > 0 [s]")
    return dt


# --------------------------------------------------------------------------- pipeline
@numba.njit(cache=True, nogil=True, inline="always")
def _wrap(angle):  # noqa: D103
    # geometry.wrap_angle, compiled (same arithmetic, same result).
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


# Layout of the pipeline's packed constants (one array: each array argument of a
# compiled call costs about 0.1 µs to dispatch). Offsets into PerceptionPipeline._consts.
_K_PLANE = 0  # 13: TangentPlane.params
_K_ANTENNA = 13  # 3: GNSS antenna lever arm, body FRD [m]
_K_LEVER = 16  # 3: scanner lever arm d_s, body FRD [m]
_K_LIMITS = 19  # 6: _scan_limits
_K_GRID = 25  # 3: grid (x_min, y_min, cell)
_K_WINDOW = 28  # 3: local window (L_x/2, L_y/2, o_x)
_K_LOGODDS = 31  # 3: (l_occ, l_free, l_clip)
_K_CROP = 34  # 1: body offset of the crop's first sample, −S·cell/2 [m]
_K_DETECT = 35  # 8: tracker detection parameters (ObstacleTracker._dp)
_K_KALMAN = 43  # 8: tracker filter parameters (ObstacleTracker._kp)
_K_CLIP = 51  # 3: _OBSTACLE_CLIP
_K_BEAMS = 54  # 2n: cos, then sin, of the body-frame beam angles


@numba.njit(cache=True, nogil=True)
def _pipeline_kernel(  # noqa: D103
    ranges, lat, lon, h, valid, roll, pitch, yaw, dt, k, scratch, counts, logodds, p8,
    min_seen, min_returns, scans, mode, det, iw, fw, hk, hv, tracks, next_id, pts, crop,
    obstacles,
):  # fmt: skip
    # One PerceptionPipeline.step in one call: pose (Eqns 1–2 and the lever arm), scan
    # to world (Eqns 3–4), grid update (if valid), tracker, crop. k = the packed
    # constants (_K_*), scratch = (3n,) float64 (heights, then no-echo endpoints).
    # Returns (status, npts, x, y, θ, next_id): status −1 is success, −2 a fix beyond
    # the tangent plane's max_distance, b >= 0 an invalid range in beam b.
    n = ranges.shape[0]
    rot = _rotation_tuple(roll, pitch, yaw)
    e, nn, _, near = geodetic_to_enu_kernel(lat, lon, h, k[_K_PLANE:_K_ANTENNA])
    if not near:
        return -2, 0, e, nn, 0.0, next_id
    dx = k[_K_ANTENNA]
    dy = k[_K_ANTENNA + 1]
    dz = k[_K_ANTENNA + 2]
    x = e - (rot[3] * dx + rot[4] * dy + rot[5] * dz)
    y = nn - (rot[0] * dx + rot[1] * dy + rot[2] * dz)
    th = _wrap(0.5 * math.pi - yaw)
    rot_a = np.empty(9)
    for i in range(9):
        rot_a[i] = rot[i]
    cos_a = k[_K_BEAMS : _K_BEAMS + n]
    sin_a = k[_K_BEAMS + n : _K_BEAMS + 2 * n]
    hts = scratch[:n]
    free = scratch[n : 3 * n].reshape((n, 2))
    npts, nfree, bad, ox, oy = _scan_kernel(
        ranges, cos_a, sin_a, x, y, rot_a, k[_K_LEVER:_K_LIMITS], k[_K_LIMITS:_K_GRID], pts,
        hts, free,
    )  # fmt: skip
    if bad >= 0:
        return bad, 0, x, y, th, next_id
    c = math.cos(th)
    s = math.sin(th)
    points = pts[:npts]
    gp = k[_K_GRID:_K_WINDOW]
    if valid:
        wp = np.array([x, y, c, s, k[_K_WINDOW], k[_K_WINDOW + 1], k[_K_WINDOW + 2]])
        origin = np.array([ox, oy])
        _update_kernel(
            counts, logodds, p8, gp, wp, k[_K_LOGODDS:_K_CROP], min_seen, min_returns,
            origin, points, free[:nfree], scans,
        )  # fmt: skip
    sc = np.array([ox, oy, th, dt, x, y, c, s, 1.0 if valid else 0.0])
    next_id = _tracker_kernel(
        points, ranges, sc, gp, k[_K_DETECT:_K_KALMAN], k[_K_KALMAN:_K_CLIP],
        k[_K_CLIP:_K_BEAMS], det, iw, fw, hk, hv, tracks, obstacles, next_id,
    )  # fmt: skip
    sp = np.array([x, y, c, s, k[_K_CROP], k[_K_CROP]])
    if mode == 0:
        _gather_kernel(p8, gp, sp, crop)
    else:
        no_f32 = np.empty((0, 0), dtype=np.float32)
        _sample_kernel(counts, logodds, gp, sp, mode, min_seen, min_returns, scans, crop, no_f32)
    return -1, npts, x, y, th, next_id


class PerceptionResult(NamedTuple):
    """What one perception step produces (fresh arrays)."""

    pose: NDArray[np.float64]
    """Estimated car-centre pose ``[x, y, θ]`` from GNSS + IMU."""
    crop: NDArray[np.uint8]
    """``(1, S, S)`` egocentric crop of the probability map (observation ``grid``)."""
    points: NDArray[np.float64]
    """``(K, 2)`` world points of this scan's valid returns [m]."""
    updated: bool = True
    """False when the grid was not updated because the fix was not valid."""
    obstacles: NDArray[np.float32] | None = None
    """``(OBSTACLE_SLOTS · 6,)`` tracked obstacles in the body frame of ``pose`` (the
    observation's ``obstacles``, :meth:`ObstacleTracker.observation`); always set by
    :meth:`PerceptionPipeline.step`."""


class PerceptionPipeline:
    """GNSS + IMU + laser → pose, occupancy grid and observation crop, one call per scan.

    The env and the hardware adapter both call :meth:`step` with the raw sensor
    readings; nothing here sees the ground truth. A scan is integrated into the
    grid only when the fix is valid (a lost fix holds a stale position that would
    smear the map); the crop is always produced.

    The global map: ``pipeline.grid.probability()`` returns the ``(ny, nx)``
    float32 map (row = iy, y up) in O(nx·ny), about 20–60 µs for 160 × 160
    cells, so call it when needed (e.g. for a plot or a planner every N steps),
    not every step; ``pipeline.grid.hits`` / ``.seen`` / ``.returns`` / ``.logodds`` are the raw
    arrays (views, no copy; do not write). ``grid.obstacle_mask()`` and
    ``grid.clusters()`` give labelled cells and obstacles (§2.3–2.4).

    Moving obstacles: ``pipeline.tracker`` (:class:`ObstacleTracker`) tracks the
    clusters of every scan with a valid fix and gives their velocities; the result's
    ``obstacles`` holds the nearest confirmed tracks in the body frame.

    Args:
        config: The full config (lidar, vehicle footprint, GNSS, grid).
        spec: Global grid geometry, e.g. ``GridSpec.covering(layout.bounds, config.grid)``.
        tracker: Obstacle-tracker settings (default :class:`TrackerConfig`).
    """

    def __init__(
        self, config: CarNavConfig, spec: GridSpec, tracker: TrackerConfig | None = None
    ) -> None:
        if not isinstance(config, CarNavConfig):
            raise ValueError(f"config must be a CarNavConfig, got {config!r}")
        self.config = config
        self.plane = tangent_plane(config.gnss)
        self.grid = OccupancyGrid(spec, config.grid)
        self.tracker = ObstacleTracker(
            TrackerConfig() if tracker is None else tracker, spec, config.lidar
        )
        self._n = config.lidar.n_beams
        self._mode = _NORMALISATION_CODE[config.grid.normalisation]
        self._dt = config.dt
        self._scratch = np.empty(3 * self._n)
        self._consts = self._pack_constants()

    def _pack_constants(self) -> NDArray[np.float64]:
        """The constants of :func:`_pipeline_kernel` in its ``_K_*`` layout."""
        cfg = self.config
        lid, g, gn = cfg.lidar, cfg.grid, cfg.gnss
        cos_a, sin_a = _beam_trig(lid)
        parts = [
            self.plane.params,
            [gn.antenna_x, -gn.antenna_y, -gn.antenna_h],
            [lid.mount_x, -lid.mount_y, 0.0],
            _scan_limits(lid, cfg.vehicle, None),
            self.grid._gp,
            [0.5 * g.local_length, 0.5 * g.local_width],
            [0.5 * g.local_length if g.placement == "forward" else 0.0],
            self.grid._lp,
            [-0.5 * g.crop_size * self.grid.spec.cell],
            self.tracker._dp,
            self.tracker._kp,
            _OBSTACLE_CLIP,
            cos_a,
            sin_a,
        ]
        k = np.concatenate([np.asarray(p, dtype=np.float64) for p in parts])
        assert k.shape[0] == _K_BEAMS + 2 * self._n
        return k

    @property
    def spec(self) -> GridSpec:
        """The global grid geometry."""
        return self.grid.spec

    def reset(self, spec: GridSpec | None = None) -> None:
        """Start a new map and drop every track, optionally with a new grid geometry."""
        if spec is None or spec == self.grid.spec:
            self.grid.reset()
        else:
            self.grid = OccupancyGrid(spec, self.config.grid)
            self.tracker.reset(spec)
            self._consts = self._pack_constants()
            return
        self.tracker.reset()

    def step(
        self, ranges: ArrayLike, fix: GnssFix, attitude: Attitude, dt: float | None = None
    ) -> PerceptionResult:
        """Estimate the pose, map the scan (Eqns 3–4), update the grid and tracks, crop.

        Args:
            ranges: ``(n_beams,)`` laser ranges [m] (no echo: ``max_range`` or +inf).
            fix: GNSS fix of the antenna.
            attitude: IMU roll, pitch and NED yaw [rad].
            dt: Time since the previous step, for the tracker [s]; default the
                config's decision period (the env calls this once per decision).

        Returns:
            :class:`PerceptionResult`.

        Raises:
            ValueError: bad ranges (NaN, negative, −inf, wrong shape), a bad fix or
                attitude, or a fix more than 50 km from the origin.
        """
        r = _validate_ranges(ranges, self._n)
        roll, pitch, yaw = _check_attitude(attitude)
        step_dt = self._dt if dt is None else _check_dt(dt)
        lat, lon, h = float(fix.lat_deg), float(fix.lon_deg), float(fix.h)
        if not (-90.0 <= lat <= 90.0 and math.isfinite(lon) and math.isfinite(h)):
            self.plane.to_enu(lat, lon, h)  # raises, naming the bad value
        valid = bool(fix.valid)
        grid, tracker = self.grid, self.tracker
        if valid:
            grid.scans += 1
        n = self._n
        pts = np.empty((n, 2))
        size = self.config.grid.crop_size
        crop = np.empty((1, size, size), dtype=np.uint8)
        obstacles = np.empty(OBSTACLE_SLOTS * len(OBSTACLE_FIELDS), dtype=np.float32)
        status, npts, x, y, th, tracker._next_id = _pipeline_kernel(
            r, lat, lon, h, valid, roll, pitch, yaw, step_dt, self._consts, self._scratch,
            grid._counts, grid.logodds, grid._p8, grid.cfg.min_seen, grid.cfg.min_returns,
            grid.scans, self._mode, tracker._det, tracker._iw, tracker._fw, *tracker._hash,
            tracker._tracks, tracker._next_id, pts, crop, obstacles,
        )  # fmt: skip
        if status != -1:
            if valid:
                grid.scans -= 1
            if status == -2:
                self.plane.to_enu(lat, lon, h)  # raises, naming the distance
                raise ValueError(f"fix={fix!r} is beyond the tangent plane's max_distance")
            _raise_bad_range(r, status)
        return PerceptionResult(np.array([x, y, th]), crop, pts[:npts], valid, obstacles)


__all__ = [
    "MAX_GRID_CELLS",
    "rotation_body_to_ned",
    "laser_to_body",
    "body_to_tangent",
    "estimate_pose",
    "ScanPoints",
    "scan_to_world",
    "GridSpec",
    "Cluster",
    "OccupancyGrid",
    "TrackerConfig",
    "Track",
    "ObstacleTracker",
    "PerceptionResult",
    "PerceptionPipeline",
]
