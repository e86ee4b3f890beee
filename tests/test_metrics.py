"""Clearance metrics against an independent geometry library (shapely)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from carnav_env.config import VehicleParams
from carnav_env.geometry import rectangle_corners
from carnav_env.metrics import StaticClearance, obstacle_clearances, segment_distance
from carnav_env.scenarios import make_scenario


def test_obstacle_clearances_equal_shapely_distances():
    """Every per-obstacle clearance (discs, boxes, walls) is shapely's distance between
    the filled car rectangle and the filled obstacle, and the compiled minimum agrees."""
    veh = VehicleParams()
    rng = np.random.default_rng(4)
    fast = StaticClearance()
    checked = touching = 0
    for k in range(8):
        layout = make_scenario("random", difficulty=k / 7, max_obstacles=14).sample(
            np.random.default_rng(k)
        )
        x0, y0, x1, y1 = layout.bounds
        walls = [shapely.LineString([w[:2], w[2:]]) for w in layout.wall_segments()]
        for _ in range(30):
            pose = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-4, 4)])
            car = shapely.Polygon(rectangle_corners(pose, veh.length, veh.width))
            ref = [max(car.distance(shapely.Point(c[:2])) - c[2], 0.0) for c in layout.circles]
            ref += [car.distance(shapely.Polygon(p)) for p in layout.polygons]
            ref += [car.distance(w) for w in walls]
            got = obstacle_clearances(pose, layout, veh, walls=True)
            assert got == pytest.approx(np.array(ref), abs=1e-9)
            assert fast(pose, layout, veh, True) == pytest.approx(min(ref), abs=1e-9)
            checked += 1
            touching += min(ref) == 0.0
    assert checked == 240 and touching > 5


def test_segment_distance_against_shapely():
    rng = np.random.default_rng(2)
    for _ in range(2000):
        p0, p1, q0, q1 = rng.uniform(-3, 3, (4, 2))
        ref = shapely.LineString([p0, p1]).distance(shapely.LineString([q0, q1]))
        assert segment_distance(*p0, *p1, *q0, *q1) == pytest.approx(ref, abs=1e-12)
