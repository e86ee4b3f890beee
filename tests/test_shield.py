"""Tests of the action shield (controllers/shield.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401
from carnav_env.observation import STATE_INDEX
from carnav_env.scenarios import Layout, box_polygon
from controllers import make_policy
from controllers.shield import BRAKED, PASSED, ActionShield, ShieldConfig, SweepChecker


class WallAhead:
    """A 1 m thick, 12 m wide wall 8 m ahead of the start; the target behind it."""

    def sample(self, rng):
        wall = box_polygon(8.5, 0.0, 1.0, 12.0)
        return Layout(np.zeros((0, 3)), (wall,), (0.0, 0.0, 0.0), (14.0, 0.0), (-5, -10, 20, 10))


def _drive(env, actions, seed=0):
    obs, _ = env.reset(seed=seed)
    log = []
    for a in actions:
        obs, _, term, trunc, info = env.step(a)
        log.append((obs, info))
        if term or trunc:
            break
    return log


def test_shield_stops_a_car_driven_at_a_wall():
    full = [np.array([1.0, 0.0], dtype=np.float32)] * 80
    bare = _drive(gym.make("CarNav-fast-v0", scenario=WallAhead()), full)
    assert bare[-1][1]["collision"], "without the shield the car hits the wall"
    env = ActionShield(gym.make("CarNav-fast-v0", scenario=WallAhead()))
    log = _drive(env, full)
    assert len(log) == 80 and not any(info["collision"] for _, info in log)
    assert BRAKED in {info["shield"] for _, info in log}
    last_obs, last_info = log[-1]
    assert last_obs["state"][STATE_INDEX["speed"]] == pytest.approx(0.0)
    # stopped in front of the wall (front face at x = 8), not far short of it
    front = last_info["pose"][0] + 0.6
    assert 6.5 < front < 8.0, front
    assert env.interventions > 0


def test_shield_leaves_free_space_driving_unchanged():
    """On ``empty`` the potential field's episodes are bit-identical with the shield."""
    for seed in (3, 4):
        plain = gym.make("CarNav-fast-v0", scenario="empty")
        shielded = ActionShield(gym.make("CarNav-fast-v0", scenario="empty"))
        runs = []
        for env in (plain, shielded):
            pol = make_policy("potential-field", env.unwrapped.config)
            obs, _ = env.reset(seed=seed)
            state, start, seq = None, True, []
            while True:
                a, state = pol.predict(obs, state, np.array([start]), True)
                start = False
                obs, _, term, trunc, info = env.step(a)
                seq.append((obs["state"].copy(), obs["grid"].copy(), info.get("shield")))
                if term or trunc:
                    break
            runs.append((seq, info["goal_reached"]))
        (a_seq, a_ok), (b_seq, b_ok) = runs
        assert a_ok and b_ok and len(a_seq) == len(b_seq)
        for (sa, ga, _), (sb, gb, what) in zip(a_seq, b_seq, strict=True):
            np.testing.assert_array_equal(sa, sb)
            np.testing.assert_array_equal(ga, gb)
            assert what == PASSED


def test_sweep_checker_geometry_by_hand():
    env = gym.make("CarNav-fast-v0", scenario="empty")
    chk = SweepChecker(env.unwrapped.config, ShieldConfig(margin=0.0))
    s = env.unwrapped.config.grid.crop_size
    grid = np.zeros((1, s, s), dtype=np.uint8)
    # one occupied cell 1.25 m ahead of the car's front face (x = 0.6 + 1.25 + c/2 = 2.1)
    col = int(round(2.1 / 0.5 - 0.5 + s / 2))
    grid[0, s // 2, col] = 255
    cells = chk.occupied(grid)
    assert cells.shape == (1, 2) and cells[0, 0] == pytest.approx(2.25)
    state = np.zeros(10, dtype=np.float32)
    # full speed (2 m/s for 0.1 s) sweeps 0.2 m: free; a 2 s horizon sweeps 4 m: conflict
    assert not chk.conflicts(cells, state, np.array([1.0, 0.0]))
    far = SweepChecker(env.unwrapped.config, ShieldConfig(horizon=2.0, margin=0.0))
    assert far.conflicts(cells, state, np.array([1.0, 0.0]))
    assert not far.conflicts(cells, state, np.array([-1.0, 0.0]))  # reversing away
    assert not far.conflicts(cells, state, np.array([0.0, 0.0]))
    # a cell under the car now is ignored (map noise cannot be avoided)
    grid2 = np.zeros_like(grid)
    grid2[0, s // 2, s // 2] = 255
    assert not far.conflicts(far.occupied(grid2), state, np.array([1.0, 0.0]))


def test_shield_config_and_wrapper_reject_bad_input():
    with pytest.raises(ValueError, match="ShieldConfig.margin=-1"):
        ShieldConfig(margin=-1)
    with pytest.raises(ValueError, match="ShieldConfig.steer_candidates=2.0"):
        ShieldConfig(steer_candidates=(2.0,))
    env = gym.wrappers.FilterObservation(gym.make("CarNav-fast-v0"), ["scan", "state"])
    with pytest.raises(ValueError, match="needs observation keys 'grid' and 'state'"):
        ActionShield(env)
    with pytest.raises(RuntimeError, match="before reset"):
        ActionShield(gym.make("CarNav-fast-v0")).step(np.zeros(2))


def test_evaluate_reports_each_policy_with_and_without_the_shield(tmp_path, capsys):
    from benchmarks.cli import main

    args = ["evaluate", "--policy", "pf=potential-field", "--paper-scenarios", "paper"]
    args += ["--difficulties", "--dynamic-layouts", "0", "--trap-layouts", "0"]
    args += ["--no-plots", "--no-progress", "--shield", "both", "--out", str(tmp_path)]
    assert main(args) == 0
    csv = (tmp_path / "episodes.csv").read_text().splitlines()
    labels = sorted(line.split(",")[0] for line in csv[1:])
    assert labels == ["pf", "pf+shield"]


def test_training_envs_can_run_behind_the_shield():
    from controllers.rl_config import AgentConfig
    from controllers.training import CurriculumSchedule, TrainConfig, make_train_env

    cfg = TrainConfig(scenario="empty", curriculum=False, n_envs=2, shield=True)
    venv = make_train_env(cfg, AgentConfig(grid=False), CurriculumSchedule())
    venv.reset()
    _, _, _, infos = venv.step(np.tile([1.0, 0.0], (2, 1)).astype(np.float32))
    assert all(info["shield"] == PASSED for info in infos)
    assert venv.observation_space.spaces.keys() == {"scan", "state"}
    venv.close()
