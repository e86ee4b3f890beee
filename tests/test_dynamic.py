"""Dynamic worlds: moving obstacles and targets in the world, the lidar and the env."""

import math

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401
from carnav_env.config import VehicleParams
from carnav_env.motion import LinearMotion, PathMotion, random_walk
from carnav_env.observation import STATE_INDEX
from carnav_env.scenarios import Layout, Mover, make_scenario
from carnav_env.world import World


def test_linear_motion():
    m = LinearMotion((1.0, 2.0), (0.5, -1.0))
    assert np.allclose(m.position([0.0, 2.0]), [[1.0, 2.0], [2.0, 0.0]])
    assert np.allclose(m.velocity(3.0), [0.5, -1.0])


@pytest.mark.parametrize("mode", ["stop", "loop", "bounce"])
def test_path_motion_speed_and_velocity_is_the_derivative(mode):
    m = PathMotion(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]]), 1.0, mode)
    t = np.linspace(0.05, 19.95, 400)
    h = 1e-5
    fd = (m.position(t + h) - m.position(t - h)) / (2 * h)
    v = m.velocity(t)
    corner = np.min(np.abs(np.mod(t[:, None], 12.0) - np.array([0, 4, 7, 11, 12])), axis=1) < 0.01
    ok = ~corner
    assert np.allclose(fd[ok], v[ok], atol=1e-6)
    speeds = np.linalg.norm(v, axis=1)
    if mode == "stop":
        assert np.allclose(m.position(100.0), [4.0, 3.0]) and np.allclose(speeds[t > 7.01], 0)
    else:
        assert np.allclose(speeds, 1.0)
    if mode == "loop":  # closed patrol: back at the start after the perimeter (12 m)
        assert np.allclose(m.position(12.0), [0.0, 0.0])
    if mode == "bounce":  # back at the start after twice the length (14 m)
        assert np.allclose(m.position(14.0), [0.0, 0.0])


def test_random_walk_stays_in_bounds_with_bounded_speed():
    rng = np.random.default_rng(0)
    m = random_walk(rng, (0.0, 0.0), 1.0, (-10.0, -10.0, 10.0, 10.0))
    p = m.position(np.linspace(0, 200, 2001))
    assert np.all(np.abs(p) <= 10.0 + 1e-9)
    assert np.all(np.linalg.norm(m.velocity(np.linspace(0, 200, 2001)), axis=1) <= 1.0 + 1e-12)
    m2 = random_walk(np.random.default_rng(0), (0.0, 0.0), 1.0, (-10.0, -10.0, 10.0, 10.0))
    assert np.array_equal(m.waypoints, m2.waypoints)


def test_world_detects_collisions_with_movers_at_the_right_time():
    lay = Layout(
        np.zeros((0, 3)),
        (),
        (0, 0, 0),
        (30, 0),
        (-10, -10, 40, 10),
        movers=(Mover(LinearMotion((5.0, -5.0), (0.0, 1.0)), radius=0.5),),
    )
    w = World(VehicleParams())
    w.set_layout(lay, walls=False)
    t = np.linspace(0, 10, 1001)
    k = w.first_collision(np.tile([5.0, 0.0, 0.0], (t.size, 1)), lay.mover_centres(t))
    # the disc's edge (y + 0.5) meets the car's side (y = -0.4) at t = 4.1 s
    assert t[k] == pytest.approx(4.1, abs=0.011)


def test_world_without_mover_times_checks_movers_where_they_stand():
    """Without mover times, first_collision holds the movers where they stand."""
    lay = Layout(
        np.zeros((0, 3)),
        (),
        (0, 0, 0),
        (30, 0),
        (-10, -10, 40, 10),
        movers=(Mover(LinearMotion((3.0, 0.0), (0.0, 1.0)), radius=0.5),),
    )
    w = World(VehicleParams())
    w.set_layout(lay, walls=False)  # the mover stands at (3, 0)
    poses = np.stack([np.linspace(0.0, 2.5, 6), np.zeros(6), np.zeros(6)], axis=1)
    # The car's front (x + 0.6) meets the disc's edge (2.5) from x = 1.9: pose 4, x = 2.0.
    assert w.first_collision(poses) == 4
    assert w.first_collision(poses[:4]) == -1


def test_lidar_sees_the_crosser_where_it_is():
    env = gym.make("CarNav-v0", scenario="crossing")
    obs, _ = env.reset(seed=3)
    lay = env.unwrapped.layout
    still = np.zeros(2, np.float32)
    for _ in range(20):
        obs, _, term, _, info = env.step(still)
    (mover,) = lay.movers
    c = lay.mover_centres(info["sim_time"])[0]
    # range of the beam pointing at the crosser's centre hits its near face
    lidar = env.unwrapped.config.lidar
    ox = lidar.mount_x  # car at the origin heading east
    bearing = math.atan2(c[1], c[0] - ox)
    beams = np.linspace(-lidar.fov / 2, lidar.fov / 2, lidar.n_beams)
    b = int(np.argmin(np.abs(beams - bearing)))
    expected = None
    from carnav_env.raycast import cast_rays

    expected = cast_rays(
        ox,
        0.0,
        beams[b : b + 1],
        lidar.max_range,
        lay.geometry_at(info["sim_time"], lay.geometry()),
    )[0]
    assert obs["scan"][b] == pytest.approx(expected, abs=1e-4)
    assert expected < math.hypot(c[0] - ox, c[1])  # it hit the box, in front of its centre


def test_driving_straight_into_the_crossing_collides():
    env = gym.make("CarNav-v0", scenario="crossing")
    hits = 0
    for seed in range(10):
        env.reset(seed=seed)
        while True:
            *_, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
            if term or trunc:
                break
        hits += info["collision"]
    assert hits == 10


def test_moving_target_moves_and_its_velocity_is_observed_in_the_body_frame():
    env = gym.make("CarNav-v0", scenario="moving-target")
    obs, info = env.reset(seed=2)
    p0 = info["target"].copy()
    for _ in range(40):
        obs, _, _, _, info = env.step(np.array([0.0, 0.0], np.float32))
    assert math.dist(p0, info["target"]) == pytest.approx(0.5 * 2.0, abs=1e-9)
    v_world = (info["target"] - p0) / 2.0
    th = info["estimated_pose"][2]
    c, s = math.cos(th), math.sin(th)
    vx, vy = obs["state"][STATE_INDEX["goal_vx"]], obs["state"][STATE_INDEX["goal_vy"]]
    assert vx == pytest.approx(c * v_world[0] + s * v_world[1], abs=1e-5)
    assert vy == pytest.approx(-s * v_world[0] + c * v_world[1], abs=1e-5)


def test_dynamic_scenario_is_seeded_and_has_movers():
    a = make_scenario("dynamic", difficulty=1.0).sample(np.random.default_rng(4))
    b = make_scenario("dynamic", difficulty=1.0).sample(np.random.default_rng(4))
    assert len(a.movers) == 6
    assert np.array_equal(a.mover_centres(3.7), b.mover_centres(3.7))
    start = np.asarray(a.start[:2])
    assert np.all(np.linalg.norm(a.mover_centres(0.0) - start, axis=1) >= 4.0)
