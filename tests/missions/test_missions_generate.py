"""Seeded random missions and clutter: their stated ranges, determinism and drivability."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from carnav_env.missions import Clutter, Geofence, Mission, MissionGenerator
from carnav_env.missions.generate import convex_hull, grown_hull

SEEDS = range(60)


def sample(seed: int, **kw) -> Mission:
    return MissionGenerator(**kw).sample(np.random.default_rng(seed))


def test_same_seed_same_mission_and_seeds_differ():
    assert sample(3) == sample(3)
    assert len({sample(s) for s in range(20)}) == 20


@pytest.mark.parametrize("random_origin", [False, True])
def test_generated_missions_keep_their_ranges(random_origin):
    gen = MissionGenerator(random_origin=random_origin)
    counts = set()
    for seed in SEEDS:
        m = gen.sample(np.random.default_rng(seed))
        n = len(m.waypoints)
        counts.add(n)
        assert 5 <= n <= 10 and 300.0 <= m.length <= 1000.0 + 1e-6
        np.testing.assert_allclose(m.start_xy, [0.0, 0.0], atol=1e-6)
        legs = m.leg_lengths
        assert len(legs) == n and np.all(legs >= 0.5 * m.length / n - 1e-6)
        d = np.diff(m.path_xy, axis=0)
        course = np.arctan2(d[:, 1], d[:, 0])
        turns = np.abs((np.diff(course) + math.pi) % (2 * math.pi) - math.pi)
        assert np.all(turns <= gen.max_turn + 1e-6)
        assert m.fence is not None
        assert np.min(m.fence.clearances(m.path_xy)) >= gen.fence_margin - 1e-3
        if random_origin:
            assert abs(m.origin_point.lat) <= 60.0
        else:
            assert (m.origin_point.lat, m.origin_point.lon) == (14.036, 100.728)
    assert counts == set(range(5, 11))


def test_options_are_honoured_and_checked():
    m = sample(0, min_waypoints=3, max_waypoints=3, fence_margin=None, acceptance_radius=4.0)
    assert len(m.waypoints) == 3 and m.fence is None and set(m.acceptance_radii) == {4.0}
    with pytest.raises(ValueError, match=r"MissionGenerator.max_waypoints=2 is invalid"):
        MissionGenerator(min_waypoints=3, max_waypoints=2)
    with pytest.raises(ValueError, match=r"MissionGenerator.max_length=100.0 is invalid"):
        MissionGenerator(max_length=100.0)
    with pytest.raises(ValueError, match=r"MissionGenerator.acceptance_radius=20.0 is invalid"):
        MissionGenerator(acceptance_radius=20.0)
    with pytest.raises(ValueError, match=r"GeoPoint.lat=91.0 is invalid"):
        MissionGenerator(origin=(91.0, 0.0, 0.0))


def test_hulls():
    rng = np.random.default_rng(0)
    pts = rng.normal(0, 10, (200, 2))
    hull = convex_hull(pts)
    fence = Geofence(hull)
    assert np.min(fence.clearances(pts)) >= -1e-9  # every point inside or on the hull
    e1, e2 = np.roll(hull, -1, 0) - hull, np.roll(hull, -2, 0) - np.roll(hull, -1, 0)
    cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    assert np.all(cross > 0)  # counter-clockwise, strictly convex
    grown = Geofence(grown_hull(pts, 5.0))
    assert np.min(grown.clearances(pts)) >= 5.0 - 1e-9


def rasterised_free_space(circles, boxes, bounds, robot_radius, res=0.25):
    """Free cells for a disc robot: no obstacle within ``robot_radius`` of the cell centre."""
    x0, y0, x1, y1 = bounds
    xs = np.arange(x0, x1, res) + res / 2
    ys = np.arange(y0, y1, res) + res / 2
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = np.ones(gx.shape, dtype=bool)
    for cx, cy, r in circles:
        free &= np.hypot(gx - cx, gy - cy) > r + robot_radius
    for cx, cy, sx, sy, a in boxes:
        c, s = math.cos(a), math.sin(a)
        u = (gx - cx) * c + (gy - cy) * s
        v = -(gx - cx) * s + (gy - cy) * c
        dx = np.maximum(np.abs(u) - sx / 2, 0)
        dy = np.maximum(np.abs(v) - sy / 2, 0)
        free &= np.hypot(dx, dy) > robot_radius
    return free, xs, ys


@pytest.mark.parametrize("seed", range(6))
def test_clutter_keeps_its_distances_and_every_leg_drivable(seed):
    rng = np.random.default_rng(seed)
    # a tight fence and a wide spread, so that the fence check matters too
    m = sample(seed, max_length=400.0, min_length=300.0, fence_margin=8.0)
    clutter = Clutter(density=6.0, spread=6.0)
    circles, boxes = clutter.place(rng, m.path_xy, m.fence)
    assert circles.shape[1] == 3 and boxes.shape[1] == 5
    n = len(circles) + len(boxes)
    assert n >= 0.8 * round(6.0 * m.length / 100.0)  # nearly every obstacle found room
    centres = np.vstack([circles[:, :2], boxes[:, :2]])
    reach = np.concatenate([circles[:, 2], 0.5 * np.hypot(boxes[:, 2], boxes[:, 3])])
    # clearance round the waypoints, passage between obstacles and to the fence
    d = np.hypot(*(centres[:, None, :] - m.path_xy[None]).transpose(2, 0, 1))
    assert np.all(d - reach[:, None] >= clutter.clearance)
    gap = np.hypot(*(centres[:, None] - centres[None]).transpose(2, 0, 1)) - reach[:, None] - reach
    assert np.all(gap[~np.eye(n, dtype=bool)] >= clutter.passage)
    assert np.all(m.fence.clearances(centres) - reach >= clutter.passage)
    # obstacles sit along the legs, not anywhere
    assert np.median(np.min(d, axis=1)) < 60.0
    # every waypoint reachable from the start for a robot of radius just under half the passage
    lo, hi = m.path_xy.min(axis=0) - 40, m.path_xy.max(axis=0) + 40
    free, xs, ys = rasterised_free_space(circles, boxes, (*lo, *hi), 0.5 * clutter.passage - 0.3)
    labels, _ = ndimage.label(free)
    ix = np.clip(np.searchsorted(xs, m.path_xy[:, 0]), 0, len(xs) - 1)
    iy = np.clip(np.searchsorted(ys, m.path_xy[:, 1]), 0, len(ys) - 1)
    reached = labels[ix, iy]
    assert np.all(reached > 0) and len(set(reached)) == 1


def test_clutter_actually_blocks_straight_legs():
    # Drivable does not mean empty: some obstacles stand on the straight line of a leg.
    hits = 0
    for seed in range(10):
        rng = np.random.default_rng(seed)
        m = sample(seed)
        circles, _ = Clutter(spread=2.0).place(rng, m.path_xy, m.fence)
        for a, b in zip(m.path_xy[:-1], m.path_xy[1:], strict=True):
            u = (b - a) / np.hypot(*(b - a))
            rel = circles[:, :2] - a
            along = rel @ u
            across = np.abs(rel @ np.array([-u[1], u[0]]))
            hits += int(
                np.sum((along > 0) & (along < np.hypot(*(b - a))) & (across < circles[:, 2]))
            )
    assert hits >= 10


def test_clutter_is_deterministic_and_checked():
    m = sample(1)
    a = Clutter().place(np.random.default_rng(5), m.path_xy, m.fence)
    b = Clutter().place(np.random.default_rng(5), m.path_xy, m.fence)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert Clutter(density=0.0).place(np.random.default_rng(5), m.path_xy)[0].shape == (0, 3)
    with pytest.raises(
        ValueError, match=r"Clutter.clearance=1.0 is invalid: must be at least half"
    ):
        Clutter(clearance=1.0, passage=3.0)
    with pytest.raises(ValueError, match=r"Clutter.max_size=0.1 is invalid"):
        Clutter(max_size=0.1)
