"""Tests of carnav_env.viz.wrapper: RecordEpisode on the real env, SB3 included."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from viz_fixtures import Recording, angle_of, diag, wrap

import carnav_env  # noqa: F401  (registers the ids)
from carnav_env.config import CarNavConfig, GridConfig
from carnav_env.viz import RecordEpisode, open_recorder


def make_env(max_steps: int, **kw) -> gym.Env:
    return gym.make("CarNav-v0", scenario="paper", max_episode_steps=max_steps, **kw)


def drive(env: gym.Env, n: int, action=(0.6, 0.3)):
    obs, info = env.reset(seed=0)
    out = [(obs, None, info)]
    for _ in range(n):
        obs, reward, term, trunc, info = env.step(np.asarray(action, dtype=np.float32))
        out.append((obs, reward, info))
        if term or trunc:
            break
    return out


def test_record_episode_matches_the_env(tmp_path):
    path = tmp_path / "env.rrd"
    env = RecordEpisode(make_env(40), path, recording_id="env-test")
    trace = drive(env, 100)
    base = env.unwrapped
    last_obs, last_reward, last_info = trace[-1]
    last_points = base.last_scan_points.copy()
    last_prob = base.perception.grid.probability().copy()
    spec = base.perception.grid.spec
    env.close()
    assert len(trace) == 41  # reset + 40 steps, truncated by the time limit
    r = Recording(path)
    steps, times, trans = r.column("/world/car", "Transform3D:translation")
    assert steps == list(range(41))
    assert times[-1] == pytest.approx(last_info["sim_time"], abs=1e-9)
    # the car pose at the last step equals the env's
    assert np.allclose(trans[-1][0][:2], last_info["pose"][:2], atol=1e-5)
    q = r.column("/world/car", "Transform3D:quaternion")[2][-1][0]
    assert abs(wrap(angle_of(q) - last_info["pose"][2])) < 1e-6
    poses = np.array([t[2]["pose"] for t in trace])
    assert np.allclose(np.array(trans)[:, 0, :2], poses[:, :2], atol=1e-5)
    est = r.column("/world/estimate", "Transform3D:translation")[2][-1][0]
    assert np.allclose(est[:2], last_info["estimated_pose"][:2], atol=1e-5)
    # lidar hits: the perception's own world points
    hits = r.column("/world/lidar/hits", "Points2D:positions")[2]
    assert len(hits) == 41 and np.allclose(hits[-1], last_points, atol=1e-5)
    # local grid = the observation crop, exactly
    _, _, crops = r.column("/local/grid", "Image:buffer")
    assert len(crops) == 41
    assert np.array_equal(np.array(crops[-1][0], np.uint8).reshape(64, 64), last_obs["grid"][0])
    # global grid: every 10th step and at the end, round(255·P) of the env's perception
    gsteps, _, grids = r.column("/world/grid", "Image:buffer")
    assert gsteps == [0, 10, 20, 30, 40]
    expected = np.rint(np.clip(last_prob, 0, 1) * 255).astype(np.uint8)
    assert np.array_equal(np.array(grids[-1][0], np.uint8).reshape(spec.ny, spec.nx), expected)
    assert expected.max() > 0  # the obstacles ahead were seen
    (tx, ty, _) = r.column("/world/grid", "Transform3D:translation")[2][0][0]
    assert (tx, ty) == (spec.x_min, spec.y_min)
    # scalars: speed, steering and the reward terms of every step
    _, _, steer = r.column("/plots/steer", "Scalars:scalars")
    assert np.allclose([s[0] for s in steer], [t[2]["steer"] for t in trace])
    rsteps, _, rewards = r.column("/plots/reward", "Scalars:scalars")
    assert rsteps == list(range(1, 41))  # the reset has no reward
    names = r.static["/plots/reward"]["SeriesLines:names"]
    assert names == [*sorted(last_info["reward_terms"]), "total (weighted)"]
    assert rewards[-1][-1] == pytest.approx(last_reward)
    assert rewards[-1][:-1] == pytest.approx(
        [last_info["reward_terms"][k] for k in sorted(last_info["reward_terms"])]
    )
    walls = r.column("/world/bounds", "LineStrips2D:strips")[2][0][0]
    assert np.allclose(np.min(walls, 0), base.layout.bounds[:2])


def test_record_every_keeps_the_last_step(tmp_path):
    path = tmp_path / "every.rrd"
    env = RecordEpisode(make_env(10), path, record_every=3)
    trace = drive(env, 100)
    env.close()
    steps, _, trans = Recording(path).column("/world/car", "Transform3D:translation")
    assert steps == [0, 3, 6, 9, 10]
    assert np.allclose(trans[-1][0][:2], trace[-1][2]["pose"][:2], atol=1e-5)


def test_policy_diagnostics_land_on_the_step_they_describe(tmp_path):
    """The callable is read right after predict: its forces belong to the current obs."""
    path = tmp_path / "diag.rrd"
    seen = []

    def report():
        k = len(seen)  # number of env.step calls so far = the step of the current obs
        seen.append(k)
        return diag(att=(float(k), 0.0))

    env = RecordEpisode(make_env(6), path, diagnostics=report)
    drive(env, 100)
    env.log_diagnostics(diag())  # after the episode ended: ignored
    env.close()
    steps, _, mags = Recording(path).column("/plots/forces", "Scalars:scalars")
    assert steps == [0, 1, 2, 3, 4, 5]
    assert [m[0] for m in mags] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_error_inside_step_flushes_before_it_propagates(tmp_path):
    """E.g. Ctrl-C in a notebook: the recorder is never closed, the file still reads."""

    class Interrupt(gym.Wrapper):
        calls = 0

        def step(self, action):
            self.calls += 1
            if self.calls == 12:  # 11 steps went through
                raise KeyboardInterrupt
            return self.env.step(action)

    path = tmp_path / "interrupt.rrd"
    env = RecordEpisode(Interrupt(make_env(100)), path)
    with pytest.raises(KeyboardInterrupt):
        drive(env, 100)
    steps, _, trans = Recording(path).column("/world/car", "Transform3D:translation")
    assert steps == list(range(12))
    assert np.allclose(trans[-1][0][:2], env.unwrapped._pose[:2], atol=1e-5)
    env.close()


def test_exception_in_the_rollout_loop_leaves_a_complete_file(tmp_path):
    path = tmp_path / "loop.rrd"
    with pytest.raises(RuntimeError, match="policy bug"), RecordEpisode(make_env(100), path) as env:
        env.reset(seed=0)
        for k in range(1, 100):
            _, _, _, _, info = env.step(np.array([0.5, 0.0], dtype=np.float32))
            if k == 20:
                raise RuntimeError("policy bug")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # closed properly: footer present, no warning
        steps, _, trans = Recording(path).column("/world/car", "Transform3D:translation")
    assert steps == list(range(21))
    assert np.allclose(trans[-1][0][:2], info["pose"][:2], atol=1e-5)


def test_sb3_evaluation_is_recorded_like_the_baseline(tmp_path):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Straight:
        def predict(self, obs, state=None, episode_start=None, deterministic=False):
            return np.tile([[0.5, 0.1]], (len(obs["state"]), 1)).astype(np.float32), state

    path = tmp_path / "sb3.rrd"
    venv = DummyVecEnv([lambda: RecordEpisode(make_env(15), path)])
    rewards, lengths = evaluate_policy(
        Straight(), venv, n_eval_episodes=2, return_episode_rewards=True, warn=False
    )
    venv.close()
    assert lengths == [15, 15]
    r = Recording(path)
    steps, _, _ = r.column("/world/car", "Transform3D:translation")
    # two full episodes (reset + 15 steps each) and the reset the VecEnv did afterwards
    assert steps == list(range(33))
    assert r.column("/episode/info", "TextDocument:text")[0] == [0, 16, 32]
    _, _, rew = r.column("/plots/reward", "Scalars:scalars")
    assert sum(v[-1] for v in rew[:15]) == pytest.approx(rewards[0])


def test_wrapper_arguments_are_checked(tmp_path):
    with pytest.raises(TypeError, match="CarNav env"):
        RecordEpisode(gym.make("CartPole-v1"), tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="record_every=0"):
        RecordEpisode(make_env(5), tmp_path / "x.rrd", record_every=0)
    rec = open_recorder(tmp_path / "y.rrd")
    with pytest.raises(ValueError, match="only when RecordEpisode opens"):
        RecordEpisode(make_env(5), rec, grid_every=3)
    env = RecordEpisode(make_env(5, config=CarNavConfig(grid=GridConfig(cell=1.0))), rec)
    drive(env, 10)
    env.close()
    assert rec.closed  # close_recorder defaults to True
