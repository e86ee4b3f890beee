"""Exact 2-D ray casting against discs and line segments (the lidar's geometry kernel).

A compiled (numba) loop over beams × primitives. Each beam is the ray
``o + t·(cos a, sin a)``, ``t ∈ [0, max_range]``; the returned range is the
smallest ``t`` at which it *enters* a disc or crosses a segment, else ``max_range``.
This matches pymunk's ``segment_query_first`` (the test oracle) to float precision:
a ray that starts inside a disc does not hit that disc, as in Chipmunk.

Obstacle primitives are culled per scan by a bounding-circle test against the
beam fan, so far-away obstacles cost one distance check per scan.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env.geometry import point_segment_distance


def _as_array(value: object, cols: int, name: str) -> NDArray[np.float64]:
    arr = np.ascontiguousarray(value, dtype=np.float64).reshape(-1, cols)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"WorldGeometry.{name} contains non-finite values: {arr}")
    return arr


@dataclass(frozen=True, eq=False)
class WorldGeometry:
    """Static obstacle primitives in world coordinates.

    Attributes:
        circles: ``(N, 3)`` discs ``[cx, cy, r]`` [m].
        segments: ``(M, 4)`` segments ``[x0, y0, x1, y1]`` [m]: walls and polygon edges.
    """

    circles: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    segments: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))

    def __post_init__(self) -> None:
        object.__setattr__(self, "circles", _as_array(self.circles, 3, "circles"))
        object.__setattr__(self, "segments", _as_array(self.segments, 4, "segments"))
        if np.any(self.circles[:, 2] <= 0):
            raise ValueError(f"WorldGeometry.circles radii must be > 0, got {self.circles[:, 2]}")


@numba.njit(cache=True, nogil=True, inline="always")
def _ray_circle(fx, fy, dx, dy, cc, best):
    """min(best, entry distance along unit ray (dx, dy) into a disc).

    ``(fx, fy)`` = origin − centre, ``cc`` = |f|² − r².
    """
    bb = dx * fx + dy * fy
    disc = bb * bb - cc
    if disc < 0.0:
        return best
    t = -bb - np.sqrt(disc)
    return t if 0.0 <= t < best else best


@numba.njit(cache=True, nogil=True, inline="always")
def _ray_segment(wx, wy, ex, ey, dx, dy, best):
    """min(best, distance along unit ray (dx, dy) to segment start + s·(ex, ey), s ∈ [0, 1]).

    ``(wx, wy)`` = segment start − origin.
    """
    denom = dx * ey - dy * ex
    if denom == 0.0:
        return best
    t = (wx * ey - wy * ex) / denom
    if t < 0.0 or t >= best:
        return best
    s = (wx * dy - wy * dx) / denom
    return t if 0.0 <= s <= 1.0 else best


@numba.njit(cache=True, nogil=True)
def _cast(ox, oy, angles, max_range, circles, segments, out):  # noqa: D103
    nb = angles.shape[0]
    for b in range(nb):
        out[b] = max_range
    # Cull primitives that cannot be hit within max_range.
    nc = circles.shape[0]
    ns = segments.shape[0]
    keep_c = np.empty(nc, dtype=np.int64)
    kc = 0
    for i in range(nc):
        dx = circles[i, 0] - ox
        dy = circles[i, 1] - oy
        if np.sqrt(dx * dx + dy * dy) - circles[i, 2] <= max_range:
            keep_c[kc] = i
            kc += 1
    keep_s = np.empty(ns, dtype=np.int64)
    ks = 0
    for i in range(ns):
        ex = segments[i, 2] - segments[i, 0]
        ey = segments[i, 3] - segments[i, 1]
        ax = segments[i, 0] - ox
        ay = segments[i, 1] - oy
        if point_segment_distance(0.0, 0.0, ax, ay, ex, ey) <= max_range:
            keep_s[ks] = i
            ks += 1
    for b in range(nb):
        dx = np.cos(angles[b])
        dy = np.sin(angles[b])
        best = max_range
        for k in range(kc):
            i = keep_c[k]
            fx = ox - circles[i, 0]
            fy = oy - circles[i, 1]
            cc = fx * fx + fy * fy - circles[i, 2] * circles[i, 2]
            best = _ray_circle(fx, fy, dx, dy, cc, best)
        for k in range(ks):
            i = keep_s[k]
            wx = segments[i, 0] - ox
            wy = segments[i, 1] - oy
            ex = segments[i, 2] - segments[i, 0]
            ey = segments[i, 3] - segments[i, 1]
            best = _ray_segment(wx, wy, ex, ey, dx, dy, best)
        out[b] = best
    return out


def cast_rays(
    origin_x: float,
    origin_y: float,
    angles_world: NDArray[np.float64],
    max_range: float,
    geometry: WorldGeometry,
    out: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Ranges [m] of rays from ``(origin_x, origin_y)`` at world angles [rad].

    Args:
        origin_x: Ray origin x [m].
        origin_y: Ray origin y [m].
        angles_world: ``(B,)`` world-frame ray directions [rad].
        max_range: Range reported when nothing is hit [m].
        geometry: Obstacle primitives.
        out: Optional ``(B,)`` float64 output buffer.

    Returns:
        ``(B,)`` float64 ranges in ``[0, max_range]``.
    """
    angles = np.ascontiguousarray(angles_world, dtype=np.float64)
    if out is None:
        out = np.empty(angles.shape[0], dtype=np.float64)
    return _cast(
        float(origin_x),
        float(origin_y),
        angles,
        float(max_range),
        geometry.circles,
        geometry.segments,
        out,
    )


@numba.njit(cache=True, nogil=True, inline="always")
def _wrap_2pi(a):
    two_pi = 2.0 * np.pi
    a = a % two_pi
    if a < 0.0:
        a += two_pi
    return a


@numba.njit(cache=True, nogil=True)
def _beam_span(lo, span, a0, inc, n, bounds):
    """Beam index ranges (two, for the wrap) whose angles a0 + i·inc lie in [lo, lo + span]."""
    period = 2.0 * np.pi / inc
    rel = _wrap_2pi(lo - a0)
    eps = 1e-9
    i_lo = int(np.ceil((rel - eps) / inc))
    i_hi = int(np.floor((rel + span + eps) / inc))
    bounds[0] = max(i_lo, 0)
    bounds[1] = min(i_hi, n - 1)
    j_lo = int(np.ceil((rel - eps) / inc - period))
    j_hi = int(np.floor((rel + span + eps) / inc - period))
    bounds[2] = max(j_lo, 0)
    bounds[3] = min(j_hi, n - 1)


@numba.njit(cache=True, nogil=True)
def _cast_uniform(ox, oy, a0, inc, n, max_range, circles, segments, out):  # noqa: D103
    for b in range(n):
        out[b] = max_range
    bounds = np.empty(4, dtype=np.int64)
    for i in range(circles.shape[0]):
        cx = circles[i, 0]
        cy = circles[i, 1]
        r = circles[i, 2]
        fx = ox - cx
        fy = oy - cy
        d2 = fx * fx + fy * fy
        if d2 <= r * r:
            continue  # origin inside: a ray leaving a disc does not hit it (as in Chipmunk)
        d = np.sqrt(d2)
        if d - r > max_range:
            continue
        w = np.arcsin(r / d)
        _beam_span(np.arctan2(-fy, -fx) - w, 2.0 * w, a0, inc, n, bounds)
        cc = d2 - r * r
        for part in range(2):
            for b in range(bounds[2 * part], bounds[2 * part + 1] + 1):
                a = a0 + b * inc
                out[b] = _ray_circle(fx, fy, np.cos(a), np.sin(a), cc, out[b])
    for i in range(segments.shape[0]):
        x0 = segments[i, 0]
        y0 = segments[i, 1]
        ex = segments[i, 2] - x0
        ey = segments[i, 3] - y0
        wx = x0 - ox
        wy = y0 - oy
        # nearest point of the segment (relative to the origin): cull beyond max_range
        if point_segment_distance(0.0, 0.0, wx, wy, ex, ey) > max_range:
            continue
        al0 = np.arctan2(wy, wx)
        al1 = np.arctan2(wy + ey, wx + ex)
        dal = al1 - al0
        if dal > np.pi:
            dal -= 2.0 * np.pi
        elif dal < -np.pi:
            dal += 2.0 * np.pi
        if dal >= 0.0:
            _beam_span(al0, dal, a0, inc, n, bounds)
        else:
            _beam_span(al1, -dal, a0, inc, n, bounds)
        for part in range(2):
            for b in range(bounds[2 * part], bounds[2 * part + 1] + 1):
                a = a0 + b * inc
                out[b] = _ray_segment(wx, wy, ex, ey, np.cos(a), np.sin(a), out[b])
    return out


def cast_fan(
    origin_x: float,
    origin_y: float,
    first_angle: float,
    increment: float,
    n_beams: int,
    max_range: float,
    geometry: WorldGeometry,
    out: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """:func:`cast_rays` for an evenly spaced fan ``first_angle + i·increment``, i < n_beams.

    Each primitive is only tested against the beams inside the angle it subtends,
    so the cost grows with what the scanner sees rather than beams × primitives.
    Same results as :func:`cast_rays`.
    """
    if not increment > 0:
        raise ValueError(f"cast_fan: increment={increment!r} must be > 0")
    if out is None:
        out = np.empty(n_beams, dtype=np.float64)
    return _cast_uniform(
        float(origin_x),
        float(origin_y),
        float(first_angle),
        float(increment),
        int(n_beams),
        float(max_range),
        geometry.circles,
        geometry.segments,
        out,
    )
