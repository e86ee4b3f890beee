"""Obstacle tracking across scans (issue 8; the v_obs of ALGORITHMS §3.1).

Under ``seen`` (and ``logodds``) a grid cell a mover left decays below τ once seen
empty about as often as it was hit, so no trail is permanent; but a mover entering
cells seen empty many times stays below τ there, so the map alone hardly holds
movers. :class:`ObstacleTracker` therefore clusters each scan's own hit cells (§2.4 B),
associates them across scans (gated nearest neighbour) and filters each track with a
constant-velocity Kalman filter in the world frame of the estimated pose; the
perception pipeline reports the nearest confirmed tracks (position, velocity, radius)
in the body frame as the observation's ``obstacles``.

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
from carnav_env.grid import GridSpec
from carnav_env.observation import (
    MAX_OBSTACLE_DISTANCE,
    MAX_OBSTACLE_RADIUS,
    MAX_OBSTACLE_SPEED,
    OBSTACLE_FIELDS,
    OBSTACLE_SLOTS,
)
from carnav_env.sensors import check_ranges
from carnav_env.validate import in_range, integer, non_negative, positive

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
        r = check_ranges(ranges, self.lidar.n_beams)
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
        dt = check_dt(dt)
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
        self._step(det, det.shape[0], check_dt(dt))

    def coast(self, dt: float) -> None:
        """A scan that cannot be used (no valid pose): predict by ``dt``, count a miss."""
        self._step(self._det[:0], -1, check_dt(dt))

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
        _report_kernel(self._tracks, self._kp[4], x, y, c, s, OBSTACLE_CLIP, out)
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


__all__ = ["TrackerConfig", "Track", "ObstacleTracker", "OBSTACLE_CLIP", "check_dt"]
