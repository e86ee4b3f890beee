"""Obstacle detection in one scan: clusters of the cells its returns fall in (§2.4 B).

The first step of the obstacle tracker (:mod:`carnav_env.tracking`): the returns
within range are binned into the global grid's cells, the occupied cells grouped
into 8-connected clusters (a hash table and a union-find, compiled), and each
cluster's seen outline turned into a disc (centre, radius), with a flag when the
outline is cut by the field of view or hidden behind a nearer return, and the
variance of its centre. See :class:`carnav_env.tracking.ObstacleTracker`.

Hot parts are numba kernels (``cache=True``, no fastmath); deterministic, no random draws.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env.types import PackedLayout

DETECTION_PARAMS = PackedLayout(
    ("max_range", 1),
    ("max_size", 1),
    ("min_points", 1),
    ("occlusion_margin", 1),
    ("first_angle", 1),
    ("increment", 1),
    ("wrap", 1),
    ("measurement_var", 1),
)
"""Packed parameters of :func:`detect_clusters`: range and size limits [m], the
least returns, the occlusion margin [m], the first beam's body angle and the beam
increment [rad], 1 when the beams wrap round (360°), and the variance of a centre
near the scanner [m²]."""

_MAX_RANGE = DETECTION_PARAMS.start("max_range")
_MAX_SIZE = DETECTION_PARAMS.start("max_size")
_MIN_POINTS = DETECTION_PARAMS.start("min_points")
_MARGIN = DETECTION_PARAMS.start("occlusion_margin")
_FIRST_ANGLE = DETECTION_PARAMS.start("first_angle")
_INCREMENT = DETECTION_PARAMS.start("increment")
_WRAP = DETECTION_PARAMS.start("wrap")
_MEAS_VAR = DETECTION_PARAMS.start("measurement_var")

_CELL_OFFSET = 1 << 20
_CELL_STRIDE = 1 << 21


class DetectionScratch(NamedTuple):
    """Work arrays of :func:`detect_clusters` for scans of up to n returns."""

    detections: NDArray[np.float64]
    """``(n, 6)`` output rows ``(cx, cy, radius, truncated, variance, spare)``."""
    int_work: NDArray[np.int64]
    """``(6, n)`` int64 scratch."""
    float_work: NDArray[np.float64]
    """``(8, n)`` float64 scratch."""
    hash_keys: NDArray[np.int64]
    """``(H,)`` open-addressing keys, H a power of two ≥ 4n."""
    hash_values: NDArray[np.int64]
    """``(H,)`` values."""


def detection_scratch(n: int) -> DetectionScratch:
    """Fresh work arrays for scans of up to ``n`` returns."""
    size = 1 << max(4, (4 * n - 1).bit_length())
    return DetectionScratch(
        np.zeros((n, 6)),
        np.zeros((6, n), dtype=np.int64),
        np.zeros((8, n)),
        np.zeros(size, dtype=np.int64),
        np.zeros(size, dtype=np.int64),
    )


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
def detect_clusters(pts, ranges, ox, oy, heading, gp, dp, out, iw, fw, hk, hv):
    """Detections of one scan: clusters of the cells holding its returns (§2.4 B).

    Clusters (8-connectivity) of the lattice cells holding this scan's returns within
    range; ``out[k] = (cx, cy, radius, truncated, variance)`` of each kept cluster.

    Args:
        pts: ``(K, 2)`` world points of the scan's valid returns [m].
        ranges: ``(n_beams,)`` the scan's ranges [m] (occlusion test).
        ox: Scanner x [m].
        oy: Scanner y [m].
        heading: Heading of the scanner's body frame [rad]; beam b points at
            ``heading + first_angle + b·increment``.
        gp: The grid lattice ``(x_min, y_min, cell)`` [m].
        dp: Packed parameters, blocks :data:`DETECTION_PARAMS`.
        out: ``(n, 6)`` output rows (column 5 is left for the association).
        iw: ``(6, n)`` int64 scratch, n >= K.
        fw: ``(8, n)`` float64 scratch.
        hk: ``(H,)`` int64 hash keys, H a power of two > 2n.
        hv: ``(H,)`` int64 hash values.

    Returns:
        The number of detections written.
    """
    x_min = gp[0]
    y_min = gp[1]
    inv = 1.0 / gp[2]
    r2 = dp[_MAX_RANGE] * dp[_MAX_RANGE]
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
    a0 = dp[_FIRST_ANGLE]
    inc = dp[_INCREMENT]
    wrap = dp[_WRAP] > 0.0
    nb = ranges.shape[0]
    margin = dp[_MARGIN]
    nd = 0
    for c in range(nc):
        if cnt[c] < dp[_MIN_POINTS] or lo_t[c] == np.inf:
            continue
        mean_d = 0.5 * (lo_d[c] + hi_d[c])
        width = hi_l[c] - lo_l[c] + mean_d * inc  # half a beam gap beyond each edge
        depth = hi_d[c] - lo_d[c]
        if width > dp[_MAX_SIZE] or depth > dp[_MAX_SIZE]:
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
        out[nd, 4] = dp[_MEAS_VAR] + spacing * spacing / 12.0
        nd += 1
    return nd


__all__ = ["DETECTION_PARAMS", "DetectionScratch", "detection_scratch", "detect_clusters"]
