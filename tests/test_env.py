"""The CarNav-v0 contract: checkers, determinism, termination, rewards, bad input."""

import math
import warnings
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import carnav_env  # noqa: F401
from carnav_env.config import CarNavConfig, LidarConfig, RewardConfig
from carnav_env.observation import STATE_INDEX
from carnav_env.scenarios import SCENARIOS, Layout


@dataclass(frozen=True)
class FixedScenario:
    layout: Layout

    def sample(self, rng):
        return self.layout


def _layout(circles=(), target=(10.0, 0.0), start=(0.0, 0.0, 0.0)):
    return Layout(
        np.array(circles, float).reshape(-1, 3), (), start, target, (-20.0, -20.0, 20.0, 20.0)
    )


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_gymnasium_checker_passes_without_warnings(scenario):
    env = gym.make("CarNav-v0", scenario=scenario, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
    env.close()


def test_sb3_checker_passes_without_warnings():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("CarNav-v0", scenario="random")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env.unwrapped, warn=True)


def _rollout(seed, n=400, env_id="CarNav-v0", scenario="random"):
    env = gym.make(
        env_id,
        scenario=scenario,
        max_episode_steps=150,
        config=CarNavConfig(lidar=LidarConfig(range_noise_std=0.02, dropout_prob=0.05)),
    )
    rng = np.random.default_rng(123)
    obs, _ = env.reset(seed=seed)
    frames = [obs]
    resets = 0
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        frames.append((obs, r, info["pose"]))
        if term or trunc:
            obs, _ = env.reset()
            frames.append(obs)
            resets += 1
    return frames, resets


def _flatten(frames):
    """Every observation key (sorted), then the reward and the true pose of each step."""
    out = []
    for f in frames:
        obs, extra = (f, []) if isinstance(f, dict) else (f[0], [np.array([f[1]]), f[2]])
        out += [obs[k] for k in sorted(obs)] + extra
    return out


@pytest.mark.parametrize("scenario", ["random", "dynamic"])
def test_same_seed_same_episode_bit_for_bit_across_auto_resets(scenario):
    a, resets = _rollout(5, scenario=scenario)
    b, _ = _rollout(5, scenario=scenario)
    c, _ = _rollout(6, scenario=scenario)
    assert resets >= 1  # the run crosses at least one reset
    keys = sorted(a[0])
    assert keys == ["grid", "obstacles", "scan", "state"]  # every key is compared
    tracked = [f[0]["obstacles"] for f in a[1:] if isinstance(f, tuple)]
    assert np.count_nonzero(np.concatenate(tracked)) > 0  # the tracks are not all empty
    fa, fb = _flatten(a), _flatten(b)
    assert len(fa) == len(fb)
    assert all(x.dtype == y.dtype and np.array_equal(x, y) for x, y in zip(fa, fb, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(fa, _flatten(c), strict=False))


def test_observations_are_fresh_and_inside_the_space():
    env = gym.make("CarNav-v0", scenario="paper")
    obs0, _ = env.reset(seed=0)
    obs1, *_ = env.step(np.array([1.0, 0.5], np.float32))
    for k in obs0:
        assert not np.shares_memory(obs0[k], obs1[k])
        assert env.observation_space[k].contains(obs1[k])


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [1.0], [[0.0, 0.0]]])
def test_bad_actions_raise_naming_the_value(bad):
    env = gym.make("CarNav-v0", scenario="empty")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(np.array(bad, dtype=np.float64))


def test_unknown_settings_are_errors():
    with pytest.raises(TypeError):
        gym.make("CarNav-v0", scenario="paper", n_beam=361)
    with pytest.raises(ValueError, match="n_beam"):
        gym.make("CarNav-v0", scenario="paper", config={"lidar": {"n_beam": 361}})
    with pytest.raises(ValueError, match="papr"):
        gym.make("CarNav-v0", scenario="papr")


def test_driving_straight_reaches_the_goal_and_rewards_add_up():
    env = gym.make("CarNav-v0", scenario=FixedScenario(_layout(target=(10.0, 0.0))))
    obs, info = env.reset(seed=0)
    assert obs["state"][STATE_INDEX["goal_x"]] == pytest.approx(10.0, abs=1e-3)
    assert obs["state"][STATE_INDEX["goal_y"]] == pytest.approx(0.0, abs=1e-3)
    w = env.unwrapped.config.reward
    total = 0.0
    for _ in range(200):
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        t = info["reward_terms"]
        assert r == pytest.approx(
            w.progress * t["progress"]
            + w.collision * t["collision"]
            + w.goal * t["goal"]
            + w.time * t["time"]
            + w.smoothness * t["smoothness"]
        )
        total += t["progress"]
        if term:
            break
    assert term and info["goal_reached"] and not info["collision"]
    # 2 m/s for 0.05 s per decision: 9.5 m to cover takes 95 decisions = 4.75 s
    assert info["sim_time"] == pytest.approx(4.75, abs=0.051)
    assert total == pytest.approx(10.0 - info["distance_to_goal"], abs=1e-9)
    assert info["pose"][1] == pytest.approx(0.0, abs=1e-12)


def test_stall_term_charges_standing_still_only_when_weighted():
    """``stall`` = −Δt while |speed| < stall_speed·max: a stopped car pays ``stall``·Δt on
    top of the default reward, a car at full speed pays nothing; weight 0 changes nothing."""
    layout = FixedScenario(_layout(target=(10.0, 0.0)))
    plain = gym.make("CarNav-v0", scenario=layout)
    stall = gym.make(
        "CarNav-v0", scenario=layout, config=CarNavConfig(reward=RewardConfig(stall=0.5))
    )
    for env in (plain, stall):
        env.reset(seed=0)
    for speed, stalled in ((0.0, True), (0.02, True), (1.0, False), (1.0, False)):
        a = np.array([speed, 0.0], np.float32)
        _, r0, *_, i0 = plain.step(a)
        _, r1, *_, i1 = stall.step(a)
        dt = -i0["reward_terms"]["time"]
        assert i1["reward_terms"]["stall"] == i0["reward_terms"]["stall"]
        assert i0["reward_terms"]["stall"] == (-dt if stalled else 0.0)
        assert r1 == pytest.approx(r0 - (0.5 * dt if stalled else 0.0), abs=1e-12)
    with pytest.raises(ValueError, match="stall_speed=1.5"):
        RewardConfig(stall_speed=1.5)


def test_collision_terminates_with_penalty():
    env = gym.make(
        "CarNav-v0",
        scenario=FixedScenario(_layout(circles=[(5.0, 0.0, 1.0)])),
        config=CarNavConfig(reward=RewardConfig(collision=7.0)),
    )
    env.reset(seed=0)
    for _ in range(100):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term:
            break
    assert term and info["collision"] and not info["goal_reached"]
    assert info["reward_terms"]["collision"] == -1.0
    # front edge x + 0.6 touches the disc at x = 4: within one physics step
    assert 3.4 <= info["pose"][0] < 3.4 + 0.021


def test_grid_comes_from_the_sensors_not_ground_truth():
    # An obstacle behind the 180° scanner is not in the first grid; one ahead is.
    behind = gym.make("CarNav-v0", scenario=FixedScenario(_layout(circles=[(-5.0, 0.0, 1.0)])))
    ahead = gym.make("CarNav-v0", scenario=FixedScenario(_layout(circles=[(5.0, 0.0, 1.0)])))
    behind.reset(seed=0)
    ahead.reset(seed=0)
    still = np.zeros(2, np.float32)
    for _ in range(4):  # a cell needs N_min = 3 looks before it can be labelled
        ob, *_ = behind.step(still)
        oa, *_ = ahead.step(still)
    assert ob["grid"].max() == 0
    g = oa["grid"][0]
    rows, cols = np.nonzero(g)
    cell = CarNavConfig().grid.cell
    s = g.shape[0]
    xb = (cols + 0.5 - s / 2) * cell
    yb = (rows + 0.5 - s / 2) * cell
    assert rows.size > 0
    # the marked cells lie on the near face of the disc (x from 3.5 to 5, |y| <= 1.5)
    assert np.all((xb > 3.0) & (xb < 5.5) & (np.abs(yb) < 1.5))


def test_render_is_an_image_and_reads_state_only():
    env = gym.make("CarNav-v0", scenario="paper", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([1.0, 0.0], np.float32))
    before = env.unwrapped._pose.copy()
    img = env.render()
    assert img.shape == (480, 480, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 3
    assert np.array_equal(env.unwrapped._pose, before)


def test_paper_variant_limits_and_fast_variant():
    env = gym.make("CarNav-v0", scenario="paper")
    assert env.spec.max_episode_steps == 1200
    fast = gym.make("CarNav-fast-v0", scenario="paper")
    assert fast.unwrapped.config.decision_hz == 10.0
    obs, _ = fast.reset(seed=0)
    _, _, _, _, info = fast.step(np.array([1.0, 0.0], np.float32))
    assert info["sim_time"] == pytest.approx(0.1)
    assert info["pose"][0] == pytest.approx(0.2, abs=1e-9)


def test_speed_and_steering_limits_hold():
    env = gym.make("CarNav-v0", scenario="empty")
    env.reset(seed=1)
    v = env.unwrapped.config.vehicle
    prev = None
    for _ in range(60):
        _, _, term, _, info = env.step(np.array([5.0, 3.0], np.float32))  # clipped to [-1, 1]
        assert abs(info["steer"]) <= v.max_steer + 1e-12
        if prev is not None:
            step = math.dist(info["pose"][:2], prev)
            assert step <= v.max_speed * 0.05 + 1e-9
        prev = info["pose"][:2].copy()
        if term:
            break
    assert info["steer"] == pytest.approx(v.max_steer)
