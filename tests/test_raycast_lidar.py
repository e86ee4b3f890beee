"""The compiled lidar against pymunk's own segment queries and analytic distances."""

import math

import numpy as np
import pytest

from carnav_env.config import LidarConfig, VehicleParams
from carnav_env.raycast import WorldGeometry, cast_rays
from carnav_env.scenarios import Layout, box_polygon, make_scenario
from carnav_env.sensors import beam_angles, lidar_scan, scanner_origin
from carnav_env.world import World


def _oracle_ranges(world, origin, angles, max_range):
    out = []
    for a in angles:
        end = (origin[0] + max_range * math.cos(a), origin[1] + max_range * math.sin(a))
        d = world.segment_query_first(origin, end)
        out.append(max_range if d is None else d)
    return np.array(out)


def test_beam_order_and_count():
    a = beam_angles(LidarConfig())
    assert a.shape == (181,)
    assert a[0] == pytest.approx(-math.pi / 2) and a[-1] == pytest.approx(math.pi / 2)
    assert a[90] == pytest.approx(0.0, abs=1e-15)
    assert np.all(np.diff(a) > 0)


def test_analytic_disc_and_wall_distances():
    g = WorldGeometry(np.array([[10.0, 0.0, 2.0]]), np.array([[0.0, 5.0, 20.0, 5.0]]))
    r = cast_rays(0.0, 0.0, np.array([0.0, math.pi / 2, math.pi]), 80.0, g)
    assert r == pytest.approx([8.0, 5.0, 80.0], abs=1e-12)
    # a beam grazing a disc at distance exactly r from its centre line
    a = math.asin(2.0 / 10.0)
    r2 = cast_rays(0.0, 0.0, np.array([a - 1e-9]), 80.0, g)[0]
    assert r2 == pytest.approx(math.sqrt(10.0**2 - 2.0**2), abs=1e-3)


@pytest.mark.parametrize("seed", range(6))
def test_matches_pymunk_segment_queries(seed):
    rng = np.random.default_rng(seed)
    layout = make_scenario("random", difficulty=1.0).sample(rng)
    world = World(VehicleParams())
    world.set_layout(layout, walls=True)
    geom = layout.geometry(walls=True)
    cfg = LidarConfig(n_beams=361)
    for _ in range(5):
        pose = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)])
        if world.distance_to_obstacles(scanner_origin(pose, cfg)) < 0.05:
            continue  # the scanner inside an obstacle is not a valid sensing state
        ranges = lidar_scan(pose, geom, cfg).astype(np.float64)
        origin = scanner_origin(pose, cfg)
        # ranges are float32: compare at float32 precision (≤ 1 mm required)
        oracle = _oracle_ranges(world, origin, beam_angles(cfg) + pose[2], cfg.max_range)
        exact = cast_rays(*origin, beam_angles(cfg) + pose[2], cfg.max_range, geom)
        assert np.max(np.abs(exact - oracle)) < 1e-9
        assert np.max(np.abs(ranges - oracle)) < 1e-3


def test_box_edges_are_exact_not_circles():
    # A beam along a box's diagonal direction hits its face, not an enclosing circle.
    box = box_polygon(5.0, 0.0, 2.0, 2.0)
    layout = Layout(np.zeros((0, 3)), (box,), (0, 0, 0), (9, 9), (-10, -10, 10, 10))
    g = layout.geometry()
    r = cast_rays(0.0, 0.0, np.array([0.0, math.atan2(0.9, 4.0)]), 80.0, g)
    assert r[0] == pytest.approx(4.0, abs=1e-12)
    assert r[1] == pytest.approx(math.hypot(4.0, 0.9), abs=1e-12)


def test_noise_and_dropout_are_seeded():
    layout = make_scenario("paper").sample(None)
    g = layout.geometry(walls=True)
    cfg = LidarConfig(range_noise_std=0.05, dropout_prob=0.2)
    pose = np.array([0.0, 0.0, 1.0])
    a = lidar_scan(pose, g, cfg, np.random.default_rng(3))
    b = lidar_scan(pose, g, cfg, np.random.default_rng(3))
    clean = lidar_scan(pose, g, LidarConfig())
    assert np.array_equal(a, b)
    assert a.dtype == np.float32 and np.all((a >= 0) & (a <= cfg.max_range))
    dropped = (a == cfg.max_range) & (clean < cfg.max_range)
    assert 0.1 < dropped.mean() / max((clean < cfg.max_range).mean(), 1e-9) < 0.35
    kept = (a < cfg.max_range) & (clean < cfg.max_range)
    assert 0.02 < np.std(a[kept] - clean[kept]) < 0.08
    with pytest.raises(ValueError, match="rng"):
        lidar_scan(pose, g, cfg, None)


def test_fan_caster_equals_the_per_ray_caster():
    from carnav_env.raycast import cast_fan

    worst, checked = 0.0, 0
    for seed in range(15):
        rng = np.random.default_rng(seed)
        layout = make_scenario("random", difficulty=1.0).sample(rng)
        for walls in (True, False):
            g = layout.geometry(walls=walls)
            for _ in range(10):
                o = rng.uniform(-10, 10, 2)
                a0 = rng.uniform(-7, 7)
                n = int(rng.integers(2, 400))
                fov = float(rng.choice([math.pi, 2 * math.pi * (n - 1) / n, 0.5, 4.0]))
                inc = fov / (n - 1)
                exact = cast_rays(o[0], o[1], a0 + inc * np.arange(n), 80.0, g)
                fan = cast_fan(o[0], o[1], a0, inc, n, 80.0, g)
                worst = max(worst, float(np.max(np.abs(exact - fan))))
                checked += int(np.sum(exact < 80.0))
    assert worst < 1e-9 and checked > 10_000
