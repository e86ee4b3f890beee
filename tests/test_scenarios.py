"""Scenario geometry as specified (docs/ALGORITHMS.md §5)."""

import math

import numpy as np
import pytest

from carnav_env.config import VehicleParams
from carnav_env.metrics import min_clearance
from carnav_env.scenarios import SCENARIOS, make_scenario


def test_paper_scenario():
    lay = make_scenario("paper").sample(np.random.default_rng(0))
    assert lay.start == (0.0, 0.0, 0.0) and lay.target == (30.0, 30.0)
    assert np.array_equal(lay.circles, [[6, 10, 1], [20, 20, 1]])
    assert lay.polygons == () and not lay.walls
    assert make_scenario("paper", obstacle_radius=2.0).sample(None).circles[0, 2] == 2.0


def test_experiment_box_is_left_of_the_route():
    lay = make_scenario("experiment-box").sample(None)
    (box,) = lay.polygons
    assert np.allclose(box.mean(axis=0), [8.0, 0.5])
    assert np.allclose(box.max(axis=0) - box.min(axis=0), [0.6, 0.6])
    assert lay.start == (0.0, 0.0, 0.0) and lay.target == (16.0, 0.0)


def test_paper_detection_layout():
    lay = make_scenario("paper-detection").sample(None)
    assert np.array_equal(lay.circles, [[45, 60, 4]])
    (rect,) = lay.polygons
    assert np.allclose(rect.min(axis=0), [60, 38]) and np.allclose(rect.max(axis=0), [66, 42])
    assert lay.start[1] == 50.0 and lay.start[2] == 0.0


@pytest.mark.parametrize("difficulty", [0.0, 0.5, 1.0])
def test_random_layouts_never_block_start_or_target(difficulty):
    scen = make_scenario("random", difficulty=difficulty)
    counts = []
    for seed in range(40):
        lay = scen.sample(np.random.default_rng(seed))
        counts.append(len(lay.circles) + len(lay.polygons))
        assert min_clearance(np.array(lay.start), lay, VehicleParams()) >= scen.clearance
        tgt = np.array([*lay.target, 0.0])
        for cx, cy, r in lay.circles:
            assert math.dist((cx, cy), lay.target) - r >= scen.clearance
        for poly in lay.polygons:
            assert np.min(np.linalg.norm(poly - tgt[:2], axis=1)) >= scen.clearance
        d = math.dist(lay.start[:2], lay.target)
        assert scen.min_distance <= d <= scen.max_distance
    expected = round(scen.min_obstacles + difficulty * (scen.max_obstacles - scen.min_obstacles))
    assert np.mean(counts) >= 0.8 * expected


def test_random_is_seeded():
    scen = make_scenario("random")
    a = scen.sample(np.random.default_rng(7))
    b = scen.sample(np.random.default_rng(7))
    c = scen.sample(np.random.default_rng(8))
    assert np.array_equal(a.circles, b.circles) and a.target == b.target
    assert a.target != c.target


def test_bad_scenario_names_and_settings():
    with pytest.raises(ValueError, match="papr"):
        make_scenario("papr")
    with pytest.raises(ValueError, match="difficulty"):
        make_scenario("random", difficulty=2.0)
    with pytest.raises(ValueError, match="difficuly"):
        make_scenario("random", difficuly=0.5)
    assert set(SCENARIOS) >= {"paper", "paper-detection", "experiment-box", "random", "empty"}
