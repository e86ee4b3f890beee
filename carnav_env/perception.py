"""Perception: GNSS + IMU pose, laser returns to the map (Eqns 3–4) and occupancy grids (§2).

This is the code the env *and* the hardware adapter run (docs/ALGORITHMS.md §1.3–1.4, §2).

Pose (docs/ALGORITHMS.md §1.2–1.3)
    :func:`estimate_pose` turns a geodetic fix (Eqns 1–2, :mod:`carnav_env.geodesy`)
    and the IMU's roll, pitch and NED yaw into the ENU-planar car-centre pose
    ``[x, y, θ]``, removing the antenna lever arm with the full attitude;
    θ = wrap(π/2 − ψ).

Scan to world (Eqns 3–4, docs/ALGORITHMS.md §1.4)
    Eqn 3: ``x_l = r cos θ_l, y_l = r sin θ_l`` with ``θ_l = a + 90°`` for the
    body-frame beam angle ``a`` of :class:`~carnav_env.config.LidarConfig`
    (CCW from the heading); scanner → body FRD: ``p_b = (y_l, x_l, 0) + d_s``
    with the mount lever arm ``d_s``; Eqn 4: ``P_t = R_z(ψ) R_y(θ_p) R_x(φ_r) p_b + t``
    (NED), then x = E, y = N. No-echo returns (``r ≥ max_range``, or +inf as in
    ROS REP 117) and self-hits (inside the car's footprint) are filtered;
    no-echo beams are kept as max-range endpoints for free-space traversal.

Grid and tracks
    :class:`PerceptionPipeline` integrates each scan into the occupancy grid of
    :mod:`carnav_env.grid` (§2) and the obstacle tracks of :mod:`carnav_env.tracking`
    (§2.5), then crops the grid around the estimated pose, all in one compiled call
    that hands the grid's and the tracker's public kernel states to their compiled
    entry points (:func:`~carnav_env.grid_kernels.integrate_scan_as`,
    :func:`~carnav_env.grid_kernels.read_seen_crop_as`, :func:`~carnav_env.tracking.track_scan`).
    That call is compiled per grid storage kind (``OccupancyGrid.tiled``), so a cold
    start compiles only the grid walk its extent uses.
    ``GridSpec``, ``OccupancyGrid``, ``ScanPoints``, ``TrackerConfig`` and friends are
    re-exported here.

Hot parts are numba kernels (``cache=True``, no fastmath); everything is
deterministic and draws no random numbers.
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.config import CarNavConfig, GnssConfig, LidarConfig, VehicleParams
from carnav_env.geodesy import TangentPlane, geodetic_to_enu_kernel
from carnav_env.geometry import wrap_angle
from carnav_env.grid import MAX_GRID_CELLS, Cluster, GridSpec, OccupancyGrid
from carnav_env.grid_kernels import integrate_scan_as, read_crop, read_seen_crop_as
from carnav_env.observation import OBSTACLE_FIELDS, OBSTACLE_SLOTS
from carnav_env.sensors import beam_angles, check_ranges, tangent_plane, yaw_to_heading
from carnav_env.tracking import ObstacleTracker, Track, TrackerConfig, check_dt, track_scan
from carnav_env.types import Attitude, GnssFix, PackedLayout, ScanPoints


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
    full attitude (Eqn 4's matrix); θ = wrap(π/2 − ψ) (docs/ALGORITHMS.md §1.3). A fix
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
    r = check_ranges(ranges, lidar.n_beams)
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


# --------------------------------------------------------------------------- pipeline
PIPELINE_CONSTANTS = PackedLayout(
    ("plane", 13), ("antenna", 3), ("lever", 3), ("limits", 6), tail="beams"
)
"""Blocks of the pipeline's packed constants (one array: each array argument of a
compiled call costs about 0.1 µs to dispatch): the tangent plane's parameters
(:attr:`TangentPlane.params`), the GNSS antenna and scanner lever arms in body FRD
[m], the scan limits (:func:`scan_to_world`), then the tail: cos, then sin, of the
body-frame beam angles. The grid and the tracker keep their own constants in their
kernel states."""

_PLANE = PIPELINE_CONSTANTS.start("plane")
_ANTENNA = PIPELINE_CONSTANTS.start("antenna")
_LEVER = PIPELINE_CONSTANTS.start("lever")
_LIMITS = PIPELINE_CONSTANTS.start("limits")
_BEAMS = PIPELINE_CONSTANTS.start("beams")


def _compiled_step(tiled: bool) -> Any:
    # The compiled PerceptionPipeline.step for one grid storage kind: ``tiled`` (the
    # grid's OccupancyGrid.tiled) is a constant of the closure, so numba compiles only
    # that kind's grid walk and crop gather; the two closures cache apart (numba keys
    # a closure's cache entry on its cell values).
    @numba.njit(cache=True, nogil=True)
    def step(
        ranges, lat, lon, h, valid, roll, pitch, yaw, dt, k, scratch, grid, tracker, pts, crop,
        obstacles,
    ):  # fmt: skip
        # One PerceptionPipeline.step in one call: pose (Eqns 1–2 and the lever arm),
        # scan to world (Eqns 3–4), grid update (if valid), tracker, crop. k = the
        # packed constants (PIPELINE_CONSTANTS), scratch = (3n + 2,) float64 (heights,
        # then no-echo endpoints, then cos θ, sin θ of the pose); grid and tracker are
        # the kernel states of the grid and the tracker.
        # Returns (status, npts, x, y, θ, grow, cropped): status −1 is success, −2 a
        # fix beyond the tangent plane's max_distance, b >= 0 an invalid range in beam
        # b; grow asks for a bigger tile pool before the next scan
        # (OccupancyGrid.ensure_capacity); cropped False: the grid's normalisation is
        # not ``seen``, the caller reads the crop.
        # numba's cache keys on this file only: a change to the grid kernels' storage
        # (docs/ALGORITHMS.md §2.1) must touch this file too, or a stale build runs.
        n = ranges.shape[0]
        rot = _rotation_tuple(roll, pitch, yaw)
        e, nn, _, near = geodetic_to_enu_kernel(lat, lon, h, k[_PLANE:_ANTENNA])
        if not near:
            return -2, 0, e, nn, 0.0, False, True
        dx = k[_ANTENNA]
        dy = k[_ANTENNA + 1]
        dz = k[_ANTENNA + 2]
        x = e - (rot[3] * dx + rot[4] * dy + rot[5] * dz)
        y = nn - (rot[0] * dx + rot[1] * dy + rot[2] * dz)
        th = wrap_angle(0.5 * math.pi - yaw)
        rot_a = np.empty(9)
        for i in range(9):
            rot_a[i] = rot[i]
        cos_a = k[_BEAMS : _BEAMS + n]
        sin_a = k[_BEAMS + n : _BEAMS + 2 * n]
        hts = scratch[:n]
        free = scratch[n : 3 * n].reshape((n, 2))
        npts, nfree, bad, ox, oy = _scan_kernel(
            ranges, cos_a, sin_a, x, y, rot_a, k[_LEVER:_LIMITS], k[_LIMITS:_BEAMS], pts, hts, free
        )
        if bad >= 0:
            return bad, 0, x, y, th, False, True
        c = math.cos(th)
        s = math.sin(th)
        scratch[3 * n] = c
        scratch[3 * n + 1] = s
        points = pts[:npts]
        grow = False
        if valid:
            grow = integrate_scan_as(grid, x, y, c, s, ox, oy, points, free[:nfree], tiled)
        track_scan(tracker, points, ranges, ox, oy, th, dt, valid, x, y, c, s, obstacles)
        cropped = read_seen_crop_as(grid, x, y, c, s, crop, tiled)
        return -1, npts, x, y, th, grow, cropped

    return step


_STEP_SINGLE_TILE = _compiled_step(False)
_STEP_TILES = _compiled_step(True)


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
    not every step; ``pipeline.grid.hits`` / ``.seen`` / ``.returns`` / ``.logodds`` are
    the raw counts (fresh arrays over the extent). ``grid.obstacle_mask()`` and
    ``grid.clusters()`` give labelled cells and obstacles (§2.3–2.4). On a large
    (mission) extent, read ``pipeline.grid.window(centre, size)`` instead: a
    world-aligned byte map of a few µs.

    Moving obstacles: ``pipeline.tracker`` (:class:`ObstacleTracker`) tracks the
    clusters of every scan with a valid fix and gives their velocities; the result's
    ``obstacles`` holds the nearest confirmed tracks in the body frame.

    Args:
        config: The full config (lidar, vehicle footprint, GNSS, grid).
        spec: Global grid geometry, e.g. ``GridSpec.covering(layout.bounds, config.grid)``;
            a kilometre mission's bounding box is fine (tiled storage, see
            :class:`~carnav_env.grid.OccupancyGrid`).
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
        self._dt = config.dt
        self._scratch = np.empty(3 * self._n + 2)
        cfg, lid, gn = config, config.lidar, config.gnss
        cos_a, sin_a = _beam_trig(lid)
        self._consts = PIPELINE_CONSTANTS.pack(
            plane=self.plane.params,
            antenna=(gn.antenna_x, -gn.antenna_y, -gn.antenna_h),
            lever=(lid.mount_x, -lid.mount_y, 0.0),
            limits=_scan_limits(lid, cfg.vehicle, None),
            beams=np.concatenate([cos_a, sin_a]),
        )

    @property
    def spec(self) -> GridSpec:
        """The global grid geometry."""
        return self.grid.spec

    def reset(self, spec: GridSpec | None = None) -> None:
        """Start a new map and drop every track, optionally with a new grid geometry."""
        if spec is None or spec == self.grid.spec:
            self.grid.reset()
            self.tracker.reset()
        else:
            self.grid = OccupancyGrid(spec, self.config.grid)
            self.tracker.reset(spec)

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
        r = check_ranges(ranges, self._n)
        roll, pitch, yaw = _check_attitude(attitude)
        step_dt = self._dt if dt is None else check_dt(dt)
        lat, lon, h = float(fix.lat_deg), float(fix.lon_deg), float(fix.h)
        if not (-90.0 <= lat <= 90.0 and math.isfinite(lon) and math.isfinite(h)):
            self.plane.to_enu(lat, lon, h)  # raises, naming the bad value
        valid = bool(fix.valid)
        n = self._n
        pts = np.empty((n, 2))
        size = self.config.grid.crop_size
        crop = np.empty((1, size, size), dtype=np.uint8)
        obstacles = np.empty(OBSTACLE_SLOTS * len(OBSTACLE_FIELDS), dtype=np.float32)
        kernel = _STEP_TILES if self.grid.tiled else _STEP_SINGLE_TILE
        status, npts, x, y, th, grow, cropped = kernel(
            r, lat, lon, h, valid, roll, pitch, yaw, step_dt, self._consts, self._scratch,
            self.grid.kernel_args, self.tracker.kernel_args, pts, crop, obstacles,
        )  # fmt: skip
        if not cropped:  # a normalisation other than ``seen``: compiled on first use
            read_crop(self.grid.kernel_args, x, y, self._scratch[-2], self._scratch[-1], crop)
        if grow:
            self.grid.ensure_capacity()
        if status != -1:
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
