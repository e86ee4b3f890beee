"""The seeded ``trap`` family: solvable by construction, a trap for the straight line."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import carnav_env  # noqa: F401
from carnav_env import layout_routes as lr
from carnav_env import pathfinding as pf
from carnav_env.config import VehicleParams
from carnav_env.metrics import min_clearance
from carnav_env.scenarios import SCENARIOS, TRAP_KINDS, Layout, TrapScenario, make_scenario


def straight_line_clearance(layout: Layout) -> float:
    """Smallest clearance of the points on the straight start–target segment."""
    t = np.linspace(0.0, 1.0, 400)
    a, b = np.asarray(layout.start[:2]), np.asarray(layout.target)
    pts = a + t[:, None] * (b - a)
    lat = pf.Lattice(0.0, 0.0, 1.0, 1, 1)
    best = math.inf
    for p in pts:
        sample = pf.Lattice(p[0] - 0.5 * lat.cell, p[1] - 0.5 * lat.cell, lat.cell, 1, 1)
        best = min(best, float(lr.clearance_field(layout, sample, walls=False)[0, 0]))
    return best


@pytest.mark.parametrize("kind", TRAP_KINDS)
@pytest.mark.parametrize("difficulty", [0.0, 0.5, 1.0])
def test_every_layout_is_solvable_and_blocks_the_straight_line(kind, difficulty):
    scen = make_scenario("trap", kind=kind, difficulty=difficulty)
    veh = VehicleParams()
    for seed in range(6):
        lay = scen.sample(np.random.default_rng(seed))
        assert lay.walls
        route = lr.shortest_path(lay, scen.solvable_radius)
        assert math.isfinite(route.length)
        straight = math.dist(lay.start[:2], lay.target)
        assert route.length > straight  # the obstacles are in the way ...
        assert straight_line_clearance(lay) < 0.5 * veh.width  # ... of the car's body
        # Start footprint and target clear of every obstacle.
        assert min_clearance(np.array(lay.start), lay, veh, walls=True) > 0.5
        target_lat = pf.Lattice(lay.target[0] - 0.05, lay.target[1] - 0.05, 0.1, 1, 1)
        assert lr.clearance_field(lay, target_lat)[0, 0] > 2.0
        x0, y0, x1, y1 = lay.bounds
        assert x0 < lay.target[0] < x1 and y0 < lay.target[1] < y1


def test_kinds_have_their_shapes():
    rng = np.random.default_rng(3)
    curtain = make_scenario("trap", kind="curtain").sample(rng)
    assert len(curtain.circles) >= 10 and not curtain.polygons
    wall = make_scenario("trap", kind="wall-gap").sample(rng)
    assert len(wall.polygons) == 2 and len(wall.circles) == 0
    assert len(make_scenario("trap", kind="pocket").sample(rng).polygons) == 3
    assert len(make_scenario("trap", kind="corridor").sample(rng).polygons) == 5
    kinds = set()
    for seed in range(40):
        lay = make_scenario("trap").sample(np.random.default_rng(seed))
        kinds.add((len(lay.circles) > 0, len(lay.polygons)))
    assert kinds == {(True, 0), (False, 2), (False, 3), (False, 5)}  # mixed draws all four


def test_trap_is_seeded_and_registered():
    assert SCENARIOS["trap"] is TrapScenario
    scen = make_scenario("trap", difficulty=0.7)
    a = scen.sample(np.random.default_rng(11))
    b = scen.sample(np.random.default_rng(11))
    c = scen.sample(np.random.default_rng(12))
    assert a.start == b.start and a.target == b.target
    assert all(np.array_equal(p, q) for p, q in zip(a.polygons, b.polygons, strict=True))
    assert np.array_equal(a.circles, b.circles)
    assert (a.target, a.start) != (c.target, c.start)


def test_unsolvable_draws_are_rejected():
    # No car fits through a gap when the check inflates by 2 m: every draw is rejected.
    scen = TrapScenario(kind="wall-gap", solvable_radius=2.0, max_attempts=3)
    with pytest.raises(RuntimeError, match="no solvable layout"):
        scen.sample(np.random.default_rng(0))


@pytest.mark.parametrize(
    "kw, name",
    [
        ({"kind": "maze"}, "kind"),
        ({"difficulty": 1.5}, "difficulty"),
        ({"min_distance": 5.0}, "min_distance"),
        ({"min_distance": 20.0, "max_distance": 15.0}, "max_distance"),
        ({"solvable_radius": 0.0}, "solvable_radius"),
        ({"max_attempts": 0}, "max_attempts"),
    ],
)
def test_bad_settings_name_the_field(kw, name):
    with pytest.raises(ValueError, match=f"TrapScenario.{name}="):
        TrapScenario(**kw)


def test_gymnasium_and_sb3_checkers_pass_on_trap():
    env = gym.make("CarNav-v0", scenario="trap", render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
    env.close()
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("CarNav-v0", scenario="trap", scenario_options={"kind": "corridor"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_the_reference_field_is_trapped_where_a_route_exists():
    """The purely local controller stalls in a pocket; the layout is solvable anyway."""
    from controllers import make_policy

    env = gym.make("CarNav-v0", scenario="trap", scenario_options={"kind": "pocket"})
    policy = make_policy("potential-field-paper", env.unwrapped.config)
    obs, _ = env.reset(seed=4)
    assert math.isfinite(lr.shortest_path(env.unwrapped.layout, 0.75).length)
    state = None
    for _ in range(600):
        action, state = policy.predict(obs, state)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert not info["goal_reached"]
