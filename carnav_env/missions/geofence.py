"""A geofence polygon in the tangent plane and its per-step containment test.

The fence is a simple polygon (x east, y north [m], docs/ALGORITHMS.md §1.3). Its
*clearance* at a point is the signed distance to the boundary: positive inside,
negative outside. A point is inside *with a margin* m when its clearance is at least
m, so a pose estimate with GNSS error up to m that passes the test is truly inside.
One compiled pass over the edges gives both the even-odd crossing parity and the
nearest edge, so the per-step test costs O(edges) with no allocation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray


@numba.njit(cache=True, nogil=True)
def polygon_clearance(x: float, y: float, vertices: NDArray[np.float64]) -> float:
    """Signed distance [m] from (x, y) to a simple polygon's boundary, positive inside.

    Args:
        x: Point east coordinate [m].
        y: Point north coordinate [m].
        vertices: ``(K, 2)`` polygon vertices, either orientation, not closed
            (the last vertex joins the first), no zero-length edge.

    Returns:
        ``+d`` inside, ``−d`` outside, ``d`` the distance to the nearest edge
        (a point on the boundary has clearance 0).
    """
    n = vertices.shape[0]
    inside = False
    best = math.inf
    j = n - 1
    for i in range(n):
        xi = vertices[i, 0]
        yi = vertices[i, 1]
        xj = vertices[j, 0]
        yj = vertices[j, 1]
        if (yi > y) != (yj > y):  # the edge straddles the horizontal line through the point
            if x < xj + (y - yj) * (xi - xj) / (yi - yj):
                inside = not inside
        ex = xi - xj
        ey = yi - yj
        t = ((x - xj) * ex + (y - yj) * ey) / (ex * ex + ey * ey)
        t = min(max(t, 0.0), 1.0)
        dx = xj + t * ex - x
        dy = yj + t * ey - y
        best = min(best, dx * dx + dy * dy)
        j = i
    d = math.sqrt(best)
    return d if inside else -d


@numba.njit(cache=True, nogil=True)
def polygon_clearances(points: NDArray[np.float64], vertices: NDArray[np.float64]) -> NDArray:
    """:func:`polygon_clearance` for each row of ``(N, 2)`` points."""
    out = np.empty(points.shape[0])
    for k in range(points.shape[0]):
        out[k] = polygon_clearance(points[k, 0], points[k, 1], vertices)
    return out


def signed_area(vertices: ArrayLike) -> float:
    """Shoelace area [m²] of a polygon: positive when counter-clockwise."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def self_intersections(vertices: ArrayLike) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` of polygon edges that cross or touch, ``i < j`` (empty: simple).

    Edge ``i`` joins vertex ``i`` to vertex ``i + 1`` (the last one closes the ring).
    Neighbouring edges share a vertex and count only when they fold back onto each
    other. O(K²) vectorised, meant for load time.
    """
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
    n = v.shape[0]
    a, b = v, np.roll(v, -1, axis=0)
    d = b - a

    def orient(p, q, r):  # sign of the cross product (q − p) × (r − p), broadcast
        return np.sign(
            (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
            - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
        )

    ai, bi = a[:, None, :], b[:, None, :]
    aj, bj = a[None, :, :], b[None, :, :]
    o1, o2 = orient(ai, bi, aj), orient(ai, bi, bj)
    o3, o4 = orient(aj, bj, ai), orient(aj, bj, bi)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)

    def on_segment(p, q, r):  # r collinear with p–q lies within its box
        lo, hi = np.minimum(p, q), np.maximum(p, q)
        return np.all((lo <= r) & (r <= hi), axis=-1)

    touch = (
        ((o1 == 0) & on_segment(ai, bi, aj))
        | ((o2 == 0) & on_segment(ai, bi, bj))
        | ((o3 == 0) & on_segment(aj, bj, ai))
        | ((o4 == 0) & on_segment(aj, bj, bi))
    )
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    neighbours = ((j - i) % n == 1) | ((i - j) % n == 1)
    hits = (proper | touch) & (i < j) & ~neighbours
    # Neighbours share one vertex; they overlap only when collinear and folding back.
    cross = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
    dot = np.sum(d * np.roll(d, -1, axis=0), axis=1)
    folds = [
        (min(k, (k + 1) % n), max(k, (k + 1) % n)) for k in np.flatnonzero((cross == 0) & (dot < 0))
    ]
    return sorted({(int(p), int(q)) for p, q in zip(*np.nonzero(hits), strict=True)} | set(folds))


@dataclass(frozen=True, eq=False)
class Geofence:
    """A simple polygon in the tangent plane that the vehicle must stay inside.

    Attributes:
        vertices: ``(K, 2)`` vertices (x east, y north) [m], K ≥ 3, not closed, either
            orientation; read-only.

    Raises:
        ValueError: fewer than 3 vertices, a non-finite value, a zero-length edge, no area,
            or edges that cross (the even-odd rule would then disagree with the map).
    """

    vertices: NDArray[np.float64]

    def __post_init__(self) -> None:
        v = np.array(self.vertices, dtype=np.float64).reshape(-1, 2)
        if v.shape[0] >= 2 and np.array_equal(v[0], v[-1]):
            v = v[:-1]  # a closed ring repeats its first vertex
        if v.shape[0] < 3:
            raise ValueError(f"Geofence needs at least 3 vertices, got {v.shape[0]}")
        if not np.all(np.isfinite(v)):
            raise ValueError("Geofence vertices must be finite")
        edges = np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)
        if np.any(edges == 0):
            k = int(np.flatnonzero(edges == 0)[0])
            raise ValueError(f"Geofence vertices {k} and {(k + 1) % len(v)} coincide")
        crossings = self_intersections(v)
        if crossings:
            i, j = crossings[0]
            raise ValueError(
                f"Geofence edges {i} and {j} cross ({len(crossings)} crossing pair(s)); "
                "the polygon must be simple"
            )
        if signed_area(v) == 0:  # pragma: no cover - a simple polygon has an area
            raise ValueError("Geofence polygon has no area")
        v.flags.writeable = False
        object.__setattr__(self, "vertices", v)

    def clearance(self, x: float, y: float) -> float:
        """Signed distance [m] from (x, y) to the fence: positive inside."""
        return polygon_clearance(float(x), float(y), self.vertices)

    def clearances(self, points: ArrayLike) -> NDArray[np.float64]:
        """:meth:`clearance` of each row of ``(N, 2)`` points [m]."""
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        return polygon_clearances(p, self.vertices)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether (x, y) lies inside by at least ``margin`` metres (the boundary counts at 0)."""
        return polygon_clearance(float(x), float(y), self.vertices) >= margin

    @property
    def area(self) -> float:
        """Enclosed area [m²]."""
        return abs(signed_area(self.vertices))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box (x_min, y_min, x_max, y_max) [m]."""
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


__all__ = [
    "Geofence",
    "polygon_clearance",
    "polygon_clearances",
    "signed_area",
    "self_intersections",
]
