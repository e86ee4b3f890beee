"""The shared observation builder: perception step + observation dict, target per call."""

import math

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401 - registers CarNav-v0
from carnav_env import sensors
from carnav_env.config import CarNavConfig
from carnav_env.observation import STATE_INDEX, observation_space
from carnav_env.observe import ObservationBuilder
from carnav_env.perception import GridSpec
from carnav_env.scenarios import make_scenario

CFG = CarNavConfig()
S = STATE_INDEX


def readings(seed=0, steps=5):
    """``steps`` sets of (ranges, fix, attitude) along a straight drive in the paper world."""
    layout = make_scenario("paper").sample(np.random.default_rng(seed))
    geometry = layout.geometry(walls=layout.walls)
    rng = np.random.default_rng(seed)
    pose = np.asarray(layout.start, dtype=np.float64)
    state, out = None, []
    for k in range(steps):
        p = pose + np.array([0.3 * k * math.cos(pose[2]), 0.3 * k * math.sin(pose[2]), 0.0])
        fix, state = sensors.gnss_fix(p, CFG.gnss, state, k * CFG.dt, rng)
        out.append(
            (
                sensors.lidar_scan(p, geometry, CFG.lidar, rng),
                fix,
                sensors.imu_attitude(p, CFG.imu, rng),
            )
        )
    return layout, out


def builder(layout):
    return ObservationBuilder(CFG, GridSpec.covering(layout.bounds, CFG.grid))


def test_the_env_observation_is_the_builders_on_the_env_readings(monkeypatch):
    """A moving target, so the target velocity is part of what the env must pass on."""
    seen = []
    for name in ("lidar_scan", "gnss_fix", "imu_attitude"):
        real = getattr(sensors, name)

        def record(*args, _real=real, **kwargs):
            out = _real(*args, **kwargs)
            seen.append(out[0] if isinstance(out, tuple) and len(out) == 2 else out)
            return out

        monkeypatch.setattr(sensors, name, record)
    env = gym.make("CarNav-v0", scenario="moving-target")
    obs, info = env.reset(seed=4)
    base = env.unwrapped
    twin = builder(base.layout)
    space = observation_space(CFG)
    rng = np.random.default_rng(0)
    moving = compared = 0
    for _ in range(60):
        ranges, fix, att = seen[-3:]
        velocity = base.layout.target_velocity_at(info["sim_time"])
        moving += math.hypot(*velocity) > 0.1
        o_obs, o_res = twin.observe(
            ranges,
            fix,
            att,
            target=info["target"],
            speed=info["speed"],
            steer=info["steer"],
            target_velocity=velocity,
        )
        assert space.contains(obs)
        for key in obs:
            assert obs[key].tobytes() == o_obs[key].tobytes(), key
        assert np.array_equal(info["estimated_pose"], o_res.pose)
        compared += 1
        obs, _, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if term or trunc:
            break
    assert compared >= 30 and moving == compared
    assert base.perception is base.observer.perception


def test_the_target_is_given_per_call_and_only_moves_the_goal_entries():
    layout, data = readings()
    a, b = builder(layout), builder(layout)
    targets = [(30.0, 20.0), (5.0, -3.0)]
    for k, (ranges, fix, att) in enumerate(data):
        ta = targets[0]
        tb = targets[k % 2]  # b's target changes every call, as a mission's waypoints do
        oa, ra = a.observe(ranges, fix, att, target=ta, speed=1.0, steer=0.1)
        ob, rb = b.observe(ranges, fix, att, target=tb, speed=1.0, steer=0.1)
        for key in ("scan", "grid", "obstacles"):
            assert oa[key].tobytes() == ob[key].tobytes()
        assert np.array_equal(ra.pose, rb.pose)
        x, y, th = rb.pose
        dx, dy = tb[0] - x, tb[1] - y
        goal = (math.cos(th) * dx + math.sin(th) * dy, -math.sin(th) * dx + math.cos(th) * dy)
        state = ob["state"]
        assert state[[S["goal_x"], S["goal_y"]]] == pytest.approx(goal, abs=1e-4)
        assert state[S["goal_distance"]] == pytest.approx(math.hypot(dx, dy), rel=1e-6)
        same = np.delete(
            np.arange(len(state)),
            [
                S["goal_x"],
                S["goal_y"],
                S["goal_distance"],
                S["goal_bearing_sin"],
                S["goal_bearing_cos"],
            ],
        )
        assert oa["state"][same].tobytes() == state[same].tobytes()


def test_a_scan_not_integrated_is_a_held_fix():
    layout, data = readings()
    a, b = builder(layout), builder(layout)
    (r0, f0, a0), (r1, f1, a1) = data[:2]
    kwargs = dict(target=(30.0, 20.0), speed=0.5, steer=0.0)
    a.observe(r0, f0, a0, **kwargs)
    b.observe(r0, f0, a0, **kwargs)
    scans = a.perception.grid.scans
    oa, ra = a.observe(r1, f1, a1, integrate=False, **kwargs)
    ob, _ = b.observe(r1, f1._replace(valid=False), a1, **kwargs)
    assert a.perception.grid.scans == scans  # not mapped
    assert not ra.updated
    for key in oa:
        assert oa[key].tobytes() == ob[key].tobytes(), key


def test_scan_dtype_and_no_copy():
    layout, data = readings(steps=1)
    ranges, fix, att = data[0]
    b = builder(layout)
    o, _ = b.observe(ranges, fix, att, target=(1.0, 2.0), speed=0.0, steer=0.0)
    assert o["scan"] is ranges  # the env's float32 scan is handed on as is
    b.reset()
    o64, _ = b.observe(ranges.astype(np.float64), fix, att, target=(1.0, 2.0), speed=0.0, steer=0.0)
    assert o64["scan"].dtype == np.float32 and np.array_equal(o64["scan"], ranges)
    with pytest.raises(ValueError):
        b.state_low[0] = 0.0


def test_reset_starts_a_new_map_like_a_fresh_builder():
    layout, data = readings(steps=4)
    used, fresh = builder(layout), builder(layout)
    kwargs = dict(target=(30.0, 20.0), speed=0.5, steer=0.0)
    for ranges, fix, att in data:
        used.observe(ranges, fix, att, **kwargs)
    used.reset()
    for ranges, fix, att in data[:2]:
        ou, _ = used.observe(ranges, fix, att, **kwargs)
        of, _ = fresh.observe(ranges, fix, att, **kwargs)
        for key in ou:
            assert ou[key].tobytes() == of[key].tobytes(), key
