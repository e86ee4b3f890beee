"""Obstacle tracking across scans (docs/ALGORITHMS.md §2.5; the v_obs of §3.1).

Under ``seen`` (and ``logodds``) a grid cell a mover left decays below τ once seen
empty about as often as it was hit, so no trail is permanent; but a mover entering
cells seen empty many times stays below τ there, so the map alone hardly holds
movers. :class:`ObstacleTracker` therefore clusters each scan's own hit cells (§2.4 B,
:mod:`carnav_env.detection`), associates the clusters across scans (gated nearest
neighbour) and filters each track with a constant-velocity Kalman filter in the world
frame of the estimated pose (this module); the perception pipeline reports the
nearest confirmed tracks (position, velocity, radius) in the body frame as the
observation's ``obstacles``, through the compiled entry point :func:`track_scan`.

Hot parts are numba kernels (``cache=True``, no fastmath); deterministic, no random draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.config import LidarConfig
from carnav_env.detection import (
    DETECTION_PARAMS,
    DetectionScratch,
    detect_clusters,
    detection_scratch,
)
from carnav_env.grid import GridSpec
from carnav_env.observation import (
    MAX_OBSTACLE_DISTANCE,
    MAX_OBSTACLE_RADIUS,
    MAX_OBSTACLE_SPEED,
    OBSTACLE_FIELDS,
    OBSTACLE_SLOTS,
)
from carnav_env.sensors import check_ranges
from carnav_env.types import PackedLayout
from carnav_env.validate import in_range, integer, non_negative, positive

# Columns of the tracker's state array (one row per track slot).
_T_X, _T_Y, _T_VX, _T_VY, _T_P00, _T_P01, _T_P11 = 0, 1, 2, 3, 4, 5, 6
_T_RADIUS, _T_HITS, _T_MISSES, _T_ACTIVE, _T_ID, _T_AGE, _T_USED = 7, 8, 9, 10, 11, 12, 13
_T_UNSEEN = 14
_T_FIELDS = 15

TRACKER_PARAMS = PackedLayout(
    ("lattice", 3), ("detection", DETECTION_PARAMS.size), ("filter", 8), ("sight", 4), ("clip", 3)
)
"""Blocks of :attr:`TrackerState.params`: the grid ``lattice`` (x_min, y_min, cell) [m]
the detections are binned in, the ``detection`` parameters (:data:`DETECTION_PARAMS`),
the ``filter`` parameters (gate, measurement variance, acceleration variance, initial
speed variance, confirm hits, max misses, radius gain, max coast time), the ``sight``
of the scanner (first beam angle, beam increment, max range, occlusion margin) and the
``clip`` bounds of the observation rows (position, speed, radius)."""

_LATTICE = TRACKER_PARAMS.start("lattice")
_DETECT = TRACKER_PARAMS.start("detection")
_FILTER = TRACKER_PARAMS.start("filter")
_SIGHT = TRACKER_PARAMS.start("sight")
_CLIP = TRACKER_PARAMS.start("clip")
_END = TRACKER_PARAMS.size


@dataclass(frozen=True)
class TrackerConfig:
    """Obstacle tracking across scans (docs/ALGORITHMS.md §2.5: v_obs of §3.1).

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
        positive(
            o,
            max_range=self.max_range,
            max_size=self.max_size,
            gate=self.gate,
            measurement_std=self.measurement_std,
            initial_speed_std=self.initial_speed_std,
            occlusion_margin=self.occlusion_margin,
            max_coast_time=self.max_coast_time,
        )
        non_negative(o, accel_std=self.accel_std)
        for name in ("min_points", "confirm_hits", "max_tracks"):
            integer(o, name, getattr(self, name), 1)
        integer(o, "max_misses", self.max_misses, 0)
        in_range(o, "radius_gain", self.radius_gain, 0.0, 1.0, include_lo=False)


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


class TrackerState(NamedTuple):
    """Everything the compiled tracker code reads and writes (arrays shared with the tracker).

    Hot callers pass ``tuple(state)`` (:attr:`ObstacleTracker.kernel_args`: numba
    dispatches a plain tuple about 1 µs faster); :func:`track_scan` takes either.
    """

    tracks: NDArray[np.float64]
    """``(max_tracks, 15)`` one row per track slot (position, velocity, covariance,
    radius, counters, id, age)."""
    detections: NDArray[np.float64]
    """``(n, 6)`` the last scan's detections (:class:`DetectionScratch`)."""
    int_work: NDArray[np.int64]
    """``(6, n)`` detection scratch."""
    float_work: NDArray[np.float64]
    """``(8, n)`` detection scratch."""
    hash_keys: NDArray[np.int64]
    """Detection hash table keys."""
    hash_values: NDArray[np.int64]
    """Detection hash table values."""
    next_id: NDArray[np.int64]
    """``(1,)`` the id the next track gets."""
    params: NDArray[np.float64]
    """Packed constants, blocks :data:`TRACKER_PARAMS`."""


@numba.njit(cache=True, nogil=True, inline="always")
def track_scan(state, pts, ranges, ox, oy, heading, dt, usable, px, py, c, s, out):
    """One scan through the tracker in one call: detect, associate and filter, report.

    Inlined into compiled callers (numba IR; its three kernels stay calls), so a
    caller's build does not optimise and emit those kernels' code once more for this
    layer (a cold start cost, docs/ALGORITHMS.md §2.5 unchanged).

    Args:
        state: A :class:`TrackerState` (or the same arrays as a plain tuple).
        pts: ``(K, 2)`` world points of the scan's valid returns [m].
        ranges: ``(n_beams,)`` the scan's ranges [m].
        ox: Scanner x [m].
        oy: Scanner y [m].
        heading: Heading of the scanner's body frame [rad].
        dt: Time since the previous scan [s].
        usable: Whether the scan has a valid pose; if not, every track is only
            predicted (and counts a miss).
        px: Car-centre x of the reporting pose [m].
        py: Car-centre y [m].
        c: cos θ of the reporting pose.
        s: sin θ.
        out: ``(OBSTACLE_SLOTS · 6,)`` float32 ``obstacles`` rows (body frame of the pose).
    """
    tr, det, iw, fw, hk, hv, next_id, params = state
    nd = -1
    if usable:
        gp = params[_LATTICE:_DETECT]
        dp = params[_DETECT:_FILTER]
        nd = detect_clusters(pts, ranges, ox, oy, heading, gp, dp, det, iw, fw, hk, hv)
    view = np.array(
        [
            ox,
            oy,
            heading,
            params[_SIGHT],
            params[_SIGHT + 1],
            params[_SIGHT + 2],
            params[_SIGHT + 3],
            1.0 if usable else 0.0,
        ]
    )
    kp = params[_FILTER:_SIGHT]
    next_id[0] = _track_kernel(tr, det, nd, dt, kp, next_id[0], view, ranges)
    _report_kernel(tr, kp[4], px, py, c, s, params[_CLIP:_END], out)


class ObstacleTracker:
    """Obstacle tracks across scans: positions, velocities and sizes (§2.5).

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
        wrap = lidar.fov >= 2.0 * math.pi - 1e-9
        detection = DETECTION_PARAMS.pack(
            max_range=config.max_range,
            max_size=config.max_size,
            min_points=config.min_points,
            occlusion_margin=config.occlusion_margin,
            first_angle=-0.5 * lidar.fov,
            increment=lidar.angle_increment,
            wrap=1.0 if wrap else 0.0,
            measurement_var=config.measurement_std**2,
        )
        kalman = [
            config.gate,
            config.measurement_std**2,
            config.accel_std**2,
            config.initial_speed_std**2,
            config.confirm_hits,
            config.max_misses,
            config.radius_gain,
            config.max_coast_time,
        ]
        sight = [-0.5 * lidar.fov, lidar.angle_increment, config.max_range, config.occlusion_margin]
        self._params = TRACKER_PARAMS.pack(
            lattice=(spec.x_min, spec.y_min, spec.cell),
            detection=detection,
            filter=kalman,
            sight=sight,
            clip=OBSTACLE_CLIP,
        )
        self._tracks = np.zeros((config.max_tracks, _T_FIELDS))
        self._next_id = np.zeros(1, dtype=np.int64)
        self._set_scratch(detection_scratch(lidar.n_beams))

    def _set_scratch(self, scratch: DetectionScratch) -> None:
        self._scratch = scratch
        self._state = TrackerState(self._tracks, *scratch, self._next_id, self._params)
        self._args = tuple(self._state)

    @property
    def state(self) -> TrackerState:
        """The arrays :func:`track_scan` takes."""
        return self._state

    @property
    def kernel_args(self) -> tuple:
        """:attr:`state` as a plain tuple (numba dispatches it about 1 µs faster)."""
        return self._args

    def reset(self, spec: GridSpec | None = None) -> None:
        """Drop every track (a new episode), optionally taking the cells of a new grid."""
        self._tracks[:] = 0.0
        self._next_id[0] = 0
        if spec is not None:
            self._params[_LATTICE:_DETECT] = (spec.x_min, spec.y_min, spec.cell)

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
        r = check_ranges(ranges, self.lidar.n_beams)
        if np.isnan(r).any():
            raise ValueError("ObstacleTracker: ranges must not be NaN")
        return pts, r, ox, oy, th

    def _detect(self, pts: NDArray, r: NDArray, ox: float, oy: float, th: float) -> NDArray:
        if self._scratch.detections.shape[0] < pts.shape[0]:
            self._set_scratch(detection_scratch(pts.shape[0]))
        p = self._params
        det, iw, fw, hk, hv = self._scratch
        gp, dp = p[_LATTICE:_DETECT], p[_DETECT:_FILTER]
        nd = detect_clusters(pts, r, ox, oy, th, gp, dp, det, iw, fw, hk, hv)
        return det[:nd]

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
        dt = check_dt(dt)
        pts, r, ox, oy, th = self._inputs(points, origin, heading, ranges)
        det = self._detect(pts, r, ox, oy, th)
        view = np.array([ox, oy, th, *self._params[_SIGHT:_CLIP], 1.0])
        self._run_filter(det, det.shape[0], dt, view, r)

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
        self._step(det, det.shape[0], check_dt(dt))

    def coast(self, dt: float) -> None:
        """A scan that cannot be used (no valid pose): predict by ``dt``, count a miss."""
        self._step(self._scratch.detections[:0], -1, check_dt(dt))

    def _step(self, det: NDArray, nd: int, dt: float) -> None:
        """Associate and filter without a scan: every unmatched track counts a miss."""
        self._run_filter(det, nd, dt, _NO_VIEW, _NO_RANGES)

    def _run_filter(self, det: NDArray, nd: int, dt: float, view: NDArray, r: NDArray) -> None:
        kp = self._params[_FILTER:_SIGHT]
        self._next_id[0] = _track_kernel(self._tracks, det, nd, dt, kp, self._next_id[0], view, r)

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
        p = self._params
        _report_kernel(self._tracks, p[_FILTER + 4], x, y, c, s, p[_CLIP:_END], out)
        return out


_NO_VIEW = np.zeros(8)
_NO_RANGES = np.zeros(0)
OBSTACLE_CLIP = np.array([MAX_OBSTACLE_DISTANCE, MAX_OBSTACLE_SPEED, MAX_OBSTACLE_RADIUS])
"""Clip bounds of the ``obstacles`` rows: position, speed, radius."""


def check_dt(dt: float) -> float:
    """``dt`` as a float, checked finite and > 0 [s]."""
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt!r} must be a finite number > 0 [s]")
    return dt


__all__ = [
    "TrackerConfig",
    "Track",
    "TRACKER_PARAMS",
    "TrackerState",
    "track_scan",
    "ObstacleTracker",
    "OBSTACLE_CLIP",
    "check_dt",
]
