"""Geofence clearance and containment with a margin, against independent oracles.

Oracles: shapely (if installed) and, always, matplotlib's ``Path.contains_points`` with a
brute-force numpy point-to-segment distance.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from carnav_env.missions import Geofence
from carnav_env.missions.geofence import self_intersections, signed_area

SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]


def star_polygon(rng: np.random.Generator, k: int) -> np.ndarray:
    """A random simple, usually concave polygon: radii at sorted angles."""
    a = np.sort(rng.uniform(0, 2 * np.pi, k))
    r = rng.uniform(20.0, 200.0, k)
    return np.column_stack([r * np.cos(a), r * np.sin(a)]) + rng.uniform(-500, 500, 2)


def brute_clearance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    t = np.einsum("nkj,kj->nk", points[:, None, :] - a[None], d) / np.sum(d * d, axis=1)
    nearest = a[None] + np.clip(t, 0, 1)[..., None] * d[None]
    dist = np.min(np.linalg.norm(points[:, None, :] - nearest, axis=2), axis=1)
    inside = MplPath(poly).contains_points(points)
    return np.where(inside, dist, -dist)


@pytest.mark.parametrize("seed", range(6))
def test_clearance_matches_brute_force_and_matplotlib(seed):
    rng = np.random.default_rng(seed)
    poly = star_polygon(rng, int(rng.integers(3, 40)))
    fence = Geofence(poly)
    lo, hi = poly.min(axis=0) - 30, poly.max(axis=0) + 30
    pts = rng.uniform(lo, hi, (2000, 2))
    want = brute_clearance(pts, poly)
    got = fence.clearances(pts)
    safe = np.abs(want) > 1e-6  # matplotlib's boundary decision is not ours to compare
    np.testing.assert_allclose(got[safe], want[safe], rtol=0, atol=1e-9)
    assert 0.05 < np.mean(got > 0) < 0.95  # both sides exercised
    # the scalar path agrees with the batch path exactly
    assert [fence.clearance(*p) for p in pts[:50]] == list(got[:50])


@pytest.mark.parametrize("seed", range(4))
def test_clearance_matches_shapely(seed):
    shapely = pytest.importorskip("shapely")
    rng = np.random.default_rng(100 + seed)
    poly = star_polygon(rng, 25)
    sp = shapely.Polygon(poly)
    fence = Geofence(poly)
    pts = rng.uniform(poly.min(axis=0) - 20, poly.max(axis=0) + 20, (1000, 2))
    dist = shapely.distance(sp.exterior, shapely.points(pts))
    inside = shapely.contains_xy(sp, pts[:, 0], pts[:, 1])
    np.testing.assert_allclose(fence.clearances(pts), np.where(inside, dist, -dist), atol=1e-9)
    for margin in (0.0, 2.5, 10.0):
        want = shapely.contains_xy(sp.buffer(-margin, quad_segs=64), pts[:, 0], pts[:, 1])
        got = np.array([fence.contains(x, y, margin) for x, y in pts])
        # the inward buffer is the exact "inside by at least margin" set, up to its arcs
        clear = np.abs(fence.clearances(pts) - margin) > 1e-3
        assert np.array_equal(got[clear], want[clear])


INTEGER_POLYGONS = [
    [(0, 0), (8, 0), (8, 6), (6, 6), (6, 2), (4, 4), (2, 2), (2, 6), (0, 6)],  # a comb
    [(0, 0), (4, 2), (8, 0), (6, 4), (8, 8), (4, 6), (0, 8), (2, 4)],  # a four-point star
    [(0, 3), (3, 0), (6, 3), (3, 6)],  # a diamond: every vertex level with a neighbour's
    [(0, 0), (9, 0), (9, 1), (1, 1), (1, 2), (9, 2), (9, 3), (0, 3)],  # an S-bend
]


@pytest.mark.parametrize("vertices", INTEGER_POLYGONS)
def test_points_level_with_vertices(vertices):
    # Integer vertices and integer points: rays through vertices, points on edges and corners.
    poly = np.array(vertices, dtype=float)
    fence = Geofence(poly)
    lo, hi = poly.min(axis=0) - 2, poly.max(axis=0) + 2
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    want = brute_clearance(pts, poly)
    got = fence.clearances(pts)
    on_boundary = np.abs(want) < 1e-9
    np.testing.assert_allclose(np.abs(got), np.abs(want), atol=1e-9)
    assert np.array_equal(got[~on_boundary] > 0, want[~on_boundary] > 0)
    assert np.any(np.isin(pts[:, 1], poly[:, 1]) & ~on_boundary)  # level with a vertex


def test_margin_semantics_on_a_square():
    f = Geofence(SQUARE)
    assert f.clearance(5.0, 5.0) == 5.0 and f.clearance(11.0, 5.0) == -1.0
    assert f.clearance(13.0, 14.0) == -5.0  # nearest is the corner (10, 10)
    assert f.clearance(10.0, 5.0) == 0.0 and f.contains(10.0, 5.0)  # the boundary counts at 0
    assert f.contains(5.0, 5.0, margin=5.0) and not f.contains(5.0, 5.0, margin=5.0001)
    assert f.contains(2.0, 5.0, margin=1.9) and not f.contains(2.0, 5.0, margin=2.1)
    assert not f.contains(10.5, 5.0) and f.contains(10.5, 5.0, margin=-1.0)  # a lenient margin
    assert f.area == 100.0 and f.bounds == (0.0, 0.0, 10.0, 10.0)


def test_orientation_and_closing_vertex_do_not_matter():
    rng = np.random.default_rng(7)
    poly = star_polygon(rng, 12)
    pts = rng.uniform(poly.min(axis=0), poly.max(axis=0), (300, 2))
    ccw = Geofence(poly).clearances(pts)
    np.testing.assert_allclose(Geofence(poly[::-1]).clearances(pts), ccw, atol=1e-12)
    closed = np.vstack([poly, poly[:1]])
    np.testing.assert_array_equal(Geofence(closed).vertices, poly)
    assert signed_area(poly) > 0 > signed_area(poly[::-1])


def test_self_intersections():
    assert self_intersections(SQUARE) == []
    bow_tie = [(0, 0), (10, 10), (10, 0), (0, 10)]
    assert self_intersections(bow_tie) == [(0, 2)]
    concave = [(0, 0), (10, 0), (10, 10), (5, 2), (0, 10)]
    assert self_intersections(concave) == []
    # a vertex touching a non-neighbouring edge, and an edge folding back on the one before
    touch = [(0, 0), (10, 0), (10, 10), (5, 0), (0, 10)]
    assert (0, 2) in self_intersections(touch) or (0, 3) in self_intersections(touch)
    fold = [(0, 0), (10, 0), (5, 0), (5, 10)]
    assert (0, 1) in self_intersections(fold)


@pytest.mark.parametrize(
    ("vertices", "message"),
    [
        ([(0, 0), (1, 0)], "at least 3 vertices"),
        ([(0, 0), (1, 0), (1, 0), (0, 1)], "vertices 1 and 2 coincide"),
        ([(0, 0), (1, 1), (2, 2)], "edges 0 and 2 cross"),  # collinear: the ring folds back
        ([(0, 0), (10, 10), (10, 0), (0, 10)], "edges 0 and 2 cross"),
        ([(0, 0), (1, np.nan), (0, 1)], "finite"),
    ],
)
def test_bad_polygons_are_refused(vertices, message):
    with pytest.raises(ValueError, match=message):
        Geofence(vertices)


def test_vertices_are_read_only_copies():
    v = np.array(SQUARE)
    f = Geofence(v)
    v[0, 0] = 99.0
    assert f.vertices[0, 0] == 0.0
    with pytest.raises(ValueError):
        f.vertices[0, 0] = 1.0
