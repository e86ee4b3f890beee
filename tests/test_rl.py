"""Tests of controllers/rl.py (extractor, config, policy, loading), controllers/training.py
(curriculum, train) and the ``carnav train`` command."""

from __future__ import annotations

import argparse
import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from PIL import Image

import carnav_env  # noqa: F401
from benchmarks.cli import main
from benchmarks.options import add_dataclass_arguments, dataclass_from_args, field_docs
from carnav_env.config import CarNavConfig, LidarConfig
from carnav_env.observation import STATE_FIELDS, STATE_INDEX, observation_space
from carnav_env.scenarios import RandomScenario
from controllers import make_policy
from controllers.callbacks import CurriculumCallback
from controllers.evaluation import run_episode
from controllers.rl import (
    AgentConfig,
    CarNavExtractor,
    RLPolicy,
    detect_algo,
    load_policy,
    make_model,
    observation_keys,
    select_observation,
    sidecar_path,
)
from controllers.training import (
    CurriculumScenario,
    CurriculumSchedule,
    TrainConfig,
    make_train_env,
    train,
)

th.set_num_threads(1)

FAST = {"physics_hz": 50.0, "decision_hz": 10.0}


def _space(cfg=None, keys=("grid", "scan", "state")):
    """The env's Dict space restricted to the keys the agents use."""
    full = observation_space(cfg or CarNavConfig())
    return spaces.Dict({k: full[k] for k in keys})


def _obs_tensors(space: spaces.Dict, n: int, seed: int = 0) -> dict[str, th.Tensor]:
    space.seed(seed)
    samples = [space.sample() for _ in range(n)]
    out = {}
    for k in space.spaces:
        arr = np.stack([s[k] for s in samples]).astype(np.float32)
        if k == "grid":
            arr = arr / 255.0
        out[k] = th.as_tensor(arr)
    return out


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"algo": "dqn"}, "algo"),
        ({"batch_size": 0}, "batch_size"),
        ({"gamma": 1.5}, "gamma"),
        ({"mlp_dims": ()}, "mlp_dims"),
        ({"net_arch": (64, -1)}, "net_arch"),
        ({"grid": "yes"}, "grid"),
        ({"learning_rate": float("nan")}, "learning_rate"),
        ({"learning_starts": -1}, "learning_starts"),
        ({"scan_clip": 0.0}, "scan_clip"),
        ({"gradient_steps": 0}, "gradient_steps"),
    ],
)
def test_agent_config_names_the_bad_field(kw, name):
    with pytest.raises(ValueError, match=name):
        AgentConfig(**kw)


def test_agent_config_grid_default_and_dict_roundtrip():
    assert AgentConfig().uses_grid and not AgentConfig(algo="sac").uses_grid
    assert not AgentConfig(grid=False).uses_grid and AgentConfig(algo="sac", grid=True).uses_grid
    assert observation_keys(AgentConfig()) == ("grid", "scan", "state")
    assert observation_keys(AgentConfig(algo="sac")) == ("scan", "state")
    cfg = AgentConfig(algo="sac", mlp_dims=(32, 16), gamma=0.98)
    assert AgentConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    with pytest.raises(ValueError, match="gama"):
        AgentConfig.from_dict({"gama": 0.9})


# -------------------------------------------------------------------------- extractor
def test_extractor_vector_input_hand_values():
    cfg = CarNavConfig()
    ext = CarNavExtractor(_space(cfg), scan_clip=20.0, goal_scale=20.0)
    scan = np.full(cfg.lidar.n_beams, 80.0, dtype=np.float32)
    scan[:4] = [0.0, 5.0, 20.0, 40.0]
    state = np.zeros(len(STATE_FIELDS), dtype=np.float32)
    state[STATE_INDEX["goal_x"]] = 10.0
    state[STATE_INDEX["goal_y"]] = -30.0
    state[STATE_INDEX["goal_distance"]] = 200.0
    state[STATE_INDEX["goal_bearing_sin"]] = -0.6
    state[STATE_INDEX["speed"]] = 1.0  # max_speed 2
    state[STATE_INDEX["steer"]] = -cfg.vehicle.max_steer
    obs = {"scan": th.as_tensor(scan[None]), "state": th.as_tensor(state[None])}
    v = ext.vector_input(obs).numpy()[0]
    n = cfg.lidar.n_beams
    np.testing.assert_allclose(v[:4], [0.0, 0.25, 1.0, 1.0])
    np.testing.assert_allclose(v[4:n], 1.0)
    s = v[n:]
    assert s[STATE_INDEX["goal_x"]] == pytest.approx(0.5)
    assert s[STATE_INDEX["goal_y"]] == pytest.approx(-1.5)
    assert s[STATE_INDEX["goal_distance"]] == pytest.approx(5.0)  # 10 clipped to vector_clip
    assert s[STATE_INDEX["goal_bearing_sin"]] == pytest.approx(-0.6)
    assert s[STATE_INDEX["speed"]] == pytest.approx(0.5)
    assert s[STATE_INDEX["steer"]] == pytest.approx(-1.0)


def test_extractor_shapes_and_grid_dependence():
    space = _space()
    ext = CarNavExtractor(space, cnn_dim=32, mlp_dims=(48, 24))
    assert ext.features_dim == 32 + 24
    obs = _obs_tensors(space, 3)
    out = ext(obs)
    assert out.shape == (3, 56)
    changed = dict(obs, grid=1.0 - obs["grid"])
    assert not th.allclose(ext(changed)[:, :32], out[:, :32])
    th.testing.assert_close(ext(changed)[:, 32:], out[:, 32:])  # the MLP ignores the grid

    vec_space = spaces.Dict({k: space[k] for k in ("scan", "state")})
    vec = CarNavExtractor(vec_space, mlp_dims=(16,))
    assert vec.features_dim == 16
    assert vec({k: obs[k] for k in ("scan", "state")}).shape == (3, 16)


def test_extractor_rejects_bad_spaces():
    space = _space()
    with pytest.raises(ValueError, match="keys"):
        CarNavExtractor(spaces.Dict({"scan": space["scan"]}))
    tiny = spaces.Dict({**space.spaces, "grid": spaces.Box(0, 255, (1, 4, 4), np.uint8)})
    with pytest.raises(ValueError, match="8×8"):
        CarNavExtractor(tiny)
    with pytest.raises(ValueError, match="goal_scale"):
        CarNavExtractor(space, goal_scale=-1.0)
    with pytest.raises(ValueError, match="Dict"):
        CarNavExtractor(space["scan"])
    extra = spaces.Dict({**space.spaces, "other": spaces.Box(-1, 1, (3, 6), np.float32)})
    assert CarNavExtractor(extra).features_dim == CarNavExtractor(space).features_dim


def test_make_model_checks_observation_keys():
    env = gym.make("CarNav-fast-v0", scenario="empty")
    with pytest.raises(ValueError, match="select_observation"):
        make_model(AgentConfig(algo="sac"), env, seed=0)
    filtered = select_observation(env, AgentConfig(algo="sac"))
    assert set(filtered.observation_space.spaces) == {"scan", "state"}
    grid_env = select_observation(env, AgentConfig())
    assert set(grid_env.observation_space.spaces) == {"grid", "scan", "state"}
    assert select_observation(filtered, AgentConfig(algo="sac")) is filtered  # nothing to drop
    env.close()


# --------------------------------------------------------------- curriculum (pure parts)
def test_curriculum_schedule_ramp_and_promotion():
    s = CurriculumSchedule(
        start_level=0.2, level_step=0.1, promote_at=0.8, window=10, ramp_fraction=0.5
    )
    assert s.ramp(0, 1000) == pytest.approx(0.2)
    assert s.ramp(250, 1000) == pytest.approx(0.6)  # halfway up a ramp ending at step 500
    assert s.ramp(900, 1000) == pytest.approx(1.0)
    assert s.next_level(0.2, [True] * 9, 0, 1000) == (pytest.approx(0.2), False)  # window short
    assert s.next_level(0.2, [True] * 8 + [False] * 2, 0, 1000) == (pytest.approx(0.3), True)
    assert s.next_level(0.2, [True] * 7 + [False] * 3, 0, 1000) == (pytest.approx(0.2), False)
    assert s.next_level(0.3, [False] * 10, 250, 1000) == (pytest.approx(0.6), False)  # ramp floor
    assert s.next_level(1.0, [True] * 10, 0, 1000) == (1.0, False)
    off = CurriculumSchedule(start_level=0.0, ramp_fraction=0.0)
    assert off.ramp(10**6, 10) == 0.0
    for kw in ({"start_level": 1.5}, {"level_step": 0.0}, {"window": 0}, {"promote_at": -0.1}):
        with pytest.raises(ValueError, match=next(iter(kw))):
            CurriculumSchedule(**kw)


def test_curriculum_scenario_draws_difficulty_from_its_rng():
    sc = CurriculumScenario(level=0.6, options={"max_obstacles": 20})
    rng = np.random.default_rng(5)
    twin = np.random.default_rng(5)
    for _ in range(20):
        layout = sc.sample(rng)
        d = twin.uniform(0.0, 0.6)
        expected = RandomScenario(difficulty=d, max_obstacles=20).sample(twin)
        assert sc.last_difficulty == d and 0.0 <= d <= 0.6
        np.testing.assert_array_equal(layout.circles, expected.circles)
        assert len(layout.polygons) == len(expected.polygons)
        assert layout.target == expected.target
    with pytest.raises(ValueError, match="level"):
        sc.level = 1.2
    with pytest.raises(ValueError, match="difficulty"):
        CurriculumScenario(options={"difficulty": 0.5})
    with pytest.raises(ValueError, match="option"):
        CurriculumScenario(options={"no_such_knob": 1})


def test_curriculum_scenario_mixes_in_trap_layouts_at_its_fraction():
    """With ``trap_fraction`` p each draw is, by one uniform of the rng, a trap layout at
    the curriculum's difficulty (checked against TrapScenario / RandomScenario twins)."""
    from carnav_env.scenarios import TrapScenario

    sc = CurriculumScenario(level=0.8, trap_fraction=0.3)
    rng = np.random.default_rng(11)
    twin = np.random.default_rng(11)
    traps = 0
    for _ in range(60):
        layout = sc.sample(rng)
        trap = twin.random() < 0.3
        d = twin.uniform(0.0, 0.8)
        expected = (TrapScenario if trap else RandomScenario)(difficulty=d).sample(twin)
        traps += trap
        assert sc.last_difficulty == d
        np.testing.assert_array_equal(layout.circles, expected.circles)
        assert len(layout.polygons) == len(expected.polygons) and layout.start == expected.start
    assert 8 <= traps <= 30  # Binomial(60, 0.3): mean 18
    t = TrainConfig(n_envs=2, timesteps=1_000, checkpoint_every=0, progress=False)
    venv = make_train_env(t, AgentConfig(grid=False), CurriculumSchedule(trap_fraction=0.4))
    assert [s.trap_fraction for s in venv.get_attr("scenario")] == [0.4, 0.4]
    venv.close()
    with pytest.raises(ValueError, match="trap_fraction=1.5"):
        CurriculumScenario(trap_fraction=1.5)
    with pytest.raises(ValueError, match="trap_fraction"):
        CurriculumSchedule(trap_fraction=-0.1)


def _curriculum_env(vec_env_cls=None, **kw):
    t = TrainConfig(n_envs=2, timesteps=10_000, checkpoint_every=0, progress=False)
    return make_train_env(
        t, AgentConfig(algo="sac"), CurriculumSchedule(), vec_env_cls=vec_env_cls, **kw
    )


def _promote_twice(venv):
    cb = CurriculumCallback(
        venv, CurriculumSchedule(window=4, promote_at=0.75, ramp_fraction=0.0), 10_000
    )
    ok, bad = {"goal_reached": True}, {"goal_reached": False}
    cb.record([True, False], [ok, bad], 10)  # only finished episodes count
    cb.record([True, True], [ok, bad], 20)
    assert cb.level == pytest.approx(0.2) and len(cb.outcomes) == 3
    assert [s.level for s in venv.get_attr("scenario")] == [pytest.approx(0.2)] * 2
    cb.record([True, False], [ok, ok], 30)  # 3 of 4 succeeded -> promote, window cleared
    assert cb.level == pytest.approx(0.3) and len(cb.outcomes) == 0
    assert cb.promotions == [(30, pytest.approx(0.3))]
    assert cb.success_rate == pytest.approx(0.75)
    cb.record([True, True], [ok, ok], 40)
    cb.record([True, True], [ok, ok], 50)  # promoted again
    return cb


def test_curriculum_callback_moves_every_env_in_process():
    venv = _curriculum_env()
    cb = _promote_twice(venv)
    assert cb.level == pytest.approx(0.4)
    assert venv.get_attr("curriculum_level") == [pytest.approx(0.4)] * 2
    scenarios = [e.unwrapped.scenario for e in venv.envs]
    assert all(s.level == pytest.approx(0.4) for s in scenarios)
    venv.close()


def test_curriculum_callback_moves_subprocess_envs_and_their_draws():
    """Through a SubprocVecEnv the level reaches the scenarios in the workers."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = _curriculum_env(SubprocVecEnv, vec_env_kwargs={"start_method": "fork"})
    assert [s.level for s in venv.get_attr("scenario")] == [pytest.approx(0.2)] * 2
    cb = _promote_twice(venv)
    assert cb.level == pytest.approx(0.4)
    assert [s.level for s in venv.get_attr("scenario")] == [pytest.approx(0.4)] * 2
    venv.env_method("set_curriculum_level", 1.0)  # what the callback sends
    drawn = []
    for _ in range(6):
        venv.reset()
        drawn += [s.last_difficulty for s in venv.get_attr("scenario")]
    assert max(drawn) > 0.4 and all(0.0 <= d <= 1.0 for d in drawn)
    venv.close()


# ------------------------------------------------------------------------- dataclass CLI
def test_dataclass_cli_docs_types_and_defaults():
    docs = field_docs(TrainConfig)
    assert "Total env steps" in docs["timesteps"]
    p = argparse.ArgumentParser()
    add_dataclass_arguments(p, TrainConfig)
    add_dataclass_arguments(p, AgentConfig)
    args = p.parse_args(
        [
            "--timesteps",
            "123",
            "--no-curriculum",
            "--scenario",
            "empty",
            "--grid",
            "no",
            "--mlp-dims",
            "32",
            "16",
            "--algo",
            "sac",
        ]
    )
    t = dataclass_from_args(TrainConfig, args)
    a = dataclass_from_args(AgentConfig, args)
    assert t == TrainConfig(timesteps=123, curriculum=False, scenario="empty")
    assert a == AgentConfig(algo="sac", grid=False, mlp_dims=(32, 16))
    assert dataclass_from_args(AgentConfig, p.parse_args([])) == AgentConfig()
    with pytest.raises(SystemExit):
        p.parse_args(["--algo", "dqn"])
    with pytest.raises(ValueError, match="curriculum"):
        TrainConfig(scenario="empty")  # the curriculum needs 'random'
    with pytest.raises(ValueError, match="env_id"):
        TrainConfig(env_id="NoSuchEnv-v0")


# ------------------------------------------------------------------ training + loading
def _tiny(tmp_path, name, seed=0, algo="ppo", grid=None, steps=256, n_envs=2):
    t = TrainConfig(
        scenario="empty",
        curriculum=False,
        timesteps=steps,
        n_envs=n_envs,
        seed=seed,
        out=str(tmp_path),
        name=name,
        checkpoint_every=0,
        progress=False,
    )
    a = AgentConfig(
        algo=algo,
        grid=grid,
        n_steps=64,
        batch_size=64,
        n_epochs=2,
        cnn_dim=16,
        mlp_dims=(32,),
        net_arch=(16,),
        learning_starts=64,
        buffer_size=1000,
    )
    return train(t, a, command="test")


def _params(model):
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


def test_training_is_seeded_and_saves_model_with_sidecar(tmp_path):
    r1 = _tiny(tmp_path, "a", seed=3)
    r2 = _tiny(tmp_path, "b", seed=3)
    r3 = _tiny(tmp_path, "c", seed=4)
    np.testing.assert_array_equal(_params(r1.model), _params(r2.model))
    assert not np.array_equal(_params(r1.model), _params(r3.model))
    assert r1.model_path == tmp_path / "a" / "model.zip" and r1.model_path.is_file()
    meta = json.loads(sidecar_path(r1.model_path).read_text())
    assert meta["algo"] == "ppo" and meta["seed"] == 3 and meta["timesteps_done"] >= 256
    assert meta["setup_s"] > 0 and meta["elapsed_s"] > 0  # set-up and learning, apart
    assert meta["env_id"] == "CarNav-fast-v0" and meta["env_config"]["decision_hz"] == 10.0
    assert AgentConfig.from_dict(meta["agent_config"]).n_steps == 64
    assert TrainConfig(**meta["train_config"]).seed == 3
    assert (tmp_path / "a" / "progress.csv").read_text().startswith("timesteps,")
    curve = np.asarray(Image.open(tmp_path / "a" / "progress.png").convert("L"))
    assert curve.shape[0] > 300 and curve.std() > 5.0  # drawn, not a blank canvas


def test_loaded_policy_matches_model_single_and_batched(tmp_path):
    res = _tiny(tmp_path, "ppo")
    env_cfg = CarNavConfig(**FAST)
    pol = make_policy(str(res.model_path), env_cfg)
    assert isinstance(pol, RLPolicy) and pol.last_diagnostics is None
    assert pol.keys == ("grid", "scan", "state") and pol.metadata["seed"] == 0
    env = gym.make("CarNav-fast-v0", scenario="random")
    obs_list = []
    obs, _ = env.reset(seed=11)
    for _ in range(4):
        obs_list.append(obs)
        obs, *_ = env.step(np.array([0.5, 0.2], dtype=np.float32))
    env.close()
    for obs in obs_list:
        a, state = pol.predict(obs, deterministic=True)
        ref, _ = res.model.predict({k: obs[k] for k in pol.keys}, deterministic=True)
        assert a.dtype == np.float32 and a.shape == (2,) and state is None
        np.testing.assert_array_equal(a, np.clip(ref, -1, 1))
    batch = {k: np.stack([o[k] for o in obs_list]) for k in obs_list[0]}
    ab, _ = pol.predict(batch, deterministic=True)
    assert ab.shape == (4, 2) and np.all(np.abs(ab) <= 1.0)
    np.testing.assert_allclose(
        ab, np.stack([pol.predict(o, deterministic=True)[0] for o in obs_list]), atol=1e-6
    )
    with pytest.raises(ValueError, match="grid"):
        pol.predict({"scan": batch["scan"], "state": batch["state"]})


def test_sac_vector_agent_trains_loads_and_ignores_grid(tmp_path):
    res = _tiny(tmp_path, "sac", algo="sac", steps=160)
    assert set(res.model.observation_space.spaces) == {"scan", "state"}
    sidecar_path(res.model_path).unlink()  # detection must fall back to the zip's contents
    assert detect_algo(res.model_path) == "sac"
    pol = load_policy(res.model_path)
    obs = observation_space(CarNavConfig()).sample()  # every key the env gives
    a1, _ = pol.predict(obs, deterministic=True)
    a2, _ = pol.predict(dict(obs, grid=np.zeros_like(obs["grid"])), deterministic=True)
    np.testing.assert_array_equal(a1, a2)


def test_load_policy_errors(tmp_path):
    with pytest.raises(ValueError, match="no model file"):
        load_policy(tmp_path / "missing.zip")
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="stable-baselines3"):
        load_policy(junk)
    with pytest.raises(ValueError, match="unknown policy|no model"):
        make_policy(str(tmp_path / "nothing_here"))
    res = _tiny(tmp_path, "p", steps=128)
    with pytest.raises(ValueError, match="scan"):
        load_policy(res.model_path, CarNavConfig(lidar=LidarConfig(n_beams=91), **FAST))
    with pytest.warns(UserWarning, match="decision_hz"):
        load_policy(res.model_path, CarNavConfig())  # trained at 10 Hz, env at 20 Hz
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_policy(res.model_path, CarNavConfig(**FAST))


@pytest.mark.slow
def test_ppo_learns_empty_to_reward_threshold(tmp_path):
    """PPO (vector input) reaches the goal of ``empty`` within about two minutes.

    A random policy earns about −12 per episode here (it times out); reaching a target
    5–15 m away earns the distance + 10 − 0.1·time, so the threshold 12 needs nearly every
    episode to succeed.
    """
    cfg = TrainConfig(
        scenario="empty",
        curriculum=False,
        timesteps=40_960,
        n_envs=8,
        seed=0,
        out=str(tmp_path),
        name="empty",
        checkpoint_every=0,
        progress=False,
    )
    res = train(cfg, AgentConfig(grid=False), command="test")
    assert res.metadata["timesteps_done"] >= 40_960 and not res.metadata["stopped_by_time_limit"]
    pol = load_policy(res.model_path, CarNavConfig(**FAST))
    env = gym.make("CarNav-fast-v0", scenario="empty")
    returns, reached = [], []
    for seed in range(500, 520):
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            a, _ = pol.predict(obs, deterministic=True)
            obs, r, term, trunc, info = env.step(a)
            total += r
            done = term or trunc
        returns.append(total)
        reached.append(info["goal_reached"])
    env.close()
    rnd = make_policy("random", rng=0)
    env = gym.make("CarNav-fast-v0", scenario="empty")
    baseline = [run_episode(env, rnd, s).reached for s in range(500, 505)]
    env.close()
    assert not any(baseline)
    assert np.mean(returns) >= 12.0, (np.mean(returns), reached)
    assert np.mean(reached) >= 0.9


def test_cli_train_writes_model_sidecar_and_checkpoints(tmp_path, capsys):
    args = ["train", "--scenario", "empty", "--no-curriculum", "--timesteps", "128"]
    args += ["--n-envs", "1", "--n-steps", "64", "--batch-size", "32", "--n-epochs", "1"]
    args += ["--grid", "no", "--checkpoint-every", "64", "--no-progress", "--out", str(tmp_path)]
    args += ["--name", "cli", "--seed", "5", "--scenario-option", "max_distance=8"]
    assert main(args) == 0
    run_dir = tmp_path / "cli"
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == [
        "model_128_steps.zip",
        "model_64_steps.zip",
    ]
    meta = json.loads((run_dir / "model.json").read_text())
    assert meta["seed"] == 5 and meta["scenario_options"] == {"max_distance": 8}
    assert meta["agent_config"]["grid"] is False
    assert "model.zip" in capsys.readouterr().out
    pol = load_policy(run_dir / "checkpoints" / "model_64_steps.zip")  # no sidecar: detected
    assert pol.keys == ("scan", "state")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--scenario", "empty"],
            "TrainConfig.curriculum=True is invalid: needs scenario=",
        ),
        (
            ["--scenario", "nope", "--no-curriculum"],
            "TrainConfig.scenario='nope' is invalid",
        ),
        (["--timesteps", "0"], "TrainConfig.timesteps=0 is invalid"),
        (["--gamma", "1.5"], "AgentConfig.gamma=1.5 is invalid"),
        (["--window", "0"], "CurriculumSchedule.window=0 is invalid"),
        (["--config", "missing.toml"], "--config 'missing.toml': no such file"),
        (["--scenario-option", "difficulty=1"], "'difficulty' is set by the curriculum"),
        (["--scenario-option", "nokey"], "--scenario-option 'nokey': expected KEY=VALUE"),
    ],
)
def test_cli_train_bad_input_is_one_line_exit_2(args, message, tmp_path, capsys):
    assert main(["train", *args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("carnav train: error: ") and message in err
    assert err.count("\n") == 1 and not any(tmp_path.iterdir())


def test_patch_encoder_equals_the_strided_convolution():
    """PatchEncoder is Conv2d(C, e, p, stride=p) + ReLU computed as one matrix product."""
    from controllers.rl import PatchEncoder

    th.manual_seed(0)
    enc = PatchEncoder((1, 64, 64), 8, 16)
    x = th.rand(3, 1, 64, 64)
    conv = th.nn.functional.conv2d(x, enc.embed.weight.reshape(16, 1, 8, 8), enc.embed.bias, 8)
    expected = th.relu(conv).permute(0, 2, 3, 1).reshape(3, -1)  # (n, rows, cols, e)
    th.testing.assert_close(enc(x), expected, rtol=1e-5, atol=1e-6)
    assert enc.out_dim == 8 * 8 * 16
    with pytest.raises(ValueError, match="patch=6 must divide the grid 64×64"):
        PatchEncoder((1, 64, 64), 6, 16)
    space = observation_space(CarNavConfig())
    ext = CarNavExtractor(space, grid_encoder="patch")
    assert isinstance(ext.cnn, PatchEncoder)
    with pytest.raises(ValueError, match="grid_encoder='fft'"):
        CarNavExtractor(space, grid_encoder="fft")
