"""Tests of expert demonstrations (controllers/demonstrations.py), BC / DAgger
(controllers/imitation.py), PPO fine-tuning from them (controllers/finetune.py) and
``carnav train --algo bc|dagger``."""

from __future__ import annotations

import json
import time

import gymnasium as gym
import numpy as np
import pytest
import torch as th

import carnav_env  # noqa: F401
from benchmarks.cli import main
from controllers import make_policy, registry
from controllers.demonstrations import Demonstrations, RolloutSpec, collect, episode_seed
from controllers.evaluation import run_episode
from controllers.finetune import CriticWarmup, init_agent_config, load_initial_weights
from controllers.imitation import behaviour_clone, model_env, train_imitation
from controllers.imitation_config import FineTuneConfig, ImitationConfig
from controllers.rl import make_model
from controllers.rl_config import AgentConfig
from controllers.training import TrainConfig, train

FAST = gym.make("CarNav-fast-v0").unwrapped.config
EMPTY = RolloutSpec(scenario="empty", max_difficulty=None, learner_keys=("scan", "state"))


class KeyRecordingExpert:
    """Drives straight; records the observation keys it was shown."""

    seen: list[tuple[str, ...]] = []

    def __init__(self, env_config, **kw):
        pass

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        KeyRecordingExpert.seen.append(tuple(sorted(obs)))
        return np.array([0.5, 0.0], dtype=np.float32), state


@pytest.fixture
def key_recorder(monkeypatch):
    """Registers ``test-key-recorder`` for one test only (other modules list the names)."""
    monkeypatch.setitem(registry._REGISTRY, "test-key-recorder", KeyRecordingExpert)
    KeyRecordingExpert.seen.clear()


def _same(a: Demonstrations, b: Demonstrations) -> None:
    assert sorted(a.obs) == sorted(b.obs)
    for k in a.obs:
        np.testing.assert_array_equal(a.obs[k], b.obs[k])
    for name in ("action", "reward", "episode", "expert_acted"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for k in a.episodes:
        np.testing.assert_array_equal(a.episodes[k], b.episodes[k])


def test_collection_is_seeded_chunk_independent_and_round_trips(tmp_path):
    full = collect(EMPTY, range(3), progress=False)
    again = collect(EMPTY, range(3), chunk_size=1, progress=False)
    _same(full, again)
    assert full.n_episodes == 3 and full.episodes["reached"].all()
    np.testing.assert_array_equal(full.episodes["seed"], [episode_seed(0, i) for i in range(3)])
    assert episode_seed(0, 0) == 1_000_000 and episode_seed(1, 5) == 2_000_005
    # the rows of one episode are its steps, in order; the labels are the expert's
    tail = collect(EMPTY, [2], progress=False)
    mask = full.episode == 2
    np.testing.assert_array_equal(tail.action, full.action[mask])
    np.testing.assert_array_equal(tail.obs["scan"], full.obs["scan"][mask])
    assert np.bincount(full.episode).tolist() == full.episodes["steps"].tolist()
    other = collect(RolloutSpec(**{**EMPTY.__dict__, "seed": 1}), range(1), progress=False)
    assert not np.array_equal(other.obs["state"][0], full.obs["state"][0])
    # learner keys only; expert labels in range; returns end at the last reward
    assert sorted(full.obs) == ["scan", "state"] and full.obs["state"].dtype == np.float32
    assert np.all(np.abs(full.action) <= 1.0)
    ret = full.returns(0.9)
    last = np.flatnonzero(np.diff(full.episode, append=99))
    np.testing.assert_allclose(ret[last], full.reward[last])
    np.testing.assert_allclose(ret[0], full.reward[0] + 0.9 * ret[1], rtol=1e-5)
    path = full.save(tmp_path / "demos.npz")
    loaded = Demonstrations.load(path)
    _same(full, loaded)
    meta = json.loads((tmp_path / "demos.json").read_text())
    assert meta["format_version"] == 1 and meta["rows"] == len(full) and meta["episodes"] == 3
    assert meta["rollout_spec"]["expert"] == "potential-field"
    assert meta["rollout_spec"]["scenario"] == "empty"
    assert meta["env_config"]["decision_hz"] == 10.0


def test_expert_sees_the_full_observation_learner_rows_only_its_keys(key_recorder):
    spec = RolloutSpec(
        expert="test-key-recorder",
        scenario="empty",
        max_difficulty=None,
        learner_keys=("state",),
        keep_expert_failures=True,
    )
    demos = collect(spec, [0], progress=False)
    assert set(KeyRecordingExpert.seen) == {("grid", "obstacles", "scan", "state")}
    assert len(KeyRecordingExpert.seen) == len(demos)
    assert list(demos.obs) == ["state"]
    np.testing.assert_array_equal(demos.action, np.tile([0.5, 0.0], (len(demos), 1)))


def test_expert_reads_the_map_keys_the_learner_never_gets(key_recorder):
    """An expert that needs obs['map'] (a global planner) runs on an env with the map on."""
    from carnav_env.config import CarNavConfig, MapObservationConfig

    cfg = CarNavConfig(decision_hz=10.0, map=MapObservationConfig(size=48))
    spec = RolloutSpec(
        expert="test-key-recorder",
        env_config=cfg,
        scenario="empty",
        max_difficulty=None,
        keep_expert_failures=True,
    )
    demos = collect(spec, [0], progress=False)
    assert {"map", "map_pose"} <= set(KeyRecordingExpert.seen[0])
    assert sorted(demos.obs) == ["grid", "scan", "state"]
    assert demos.meta["env_config"]["map"] == {"size": 48}


def test_keep_success_drops_failed_expert_episodes():
    spec = RolloutSpec(expert="random", scenario="empty", max_difficulty=None)
    assert collect(spec, [0], progress=False).n_episodes == 0  # random never arrives
    kept = collect(
        RolloutSpec(**{**spec.__dict__, "keep_expert_failures": True}), [0], progress=False
    )
    assert kept.n_episodes == 1 and not kept.episodes["reached"][0]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: RolloutSpec(expert="nope"), "unknown policy 'nope'"),
        (lambda: RolloutSpec(scenario="empty"), "RolloutSpec.max_difficulty=1.0 is invalid"),
        (lambda: ImitationConfig(keep="best"), "ImitationConfig.keep='best' is invalid"),
        (lambda: ImitationConfig(episodes=0), "ImitationConfig.episodes=0 is invalid"),
        (lambda: FineTuneConfig(bc_reg_dataset="d.npz"), "FineTuneConfig.bc_reg_dataset="),
        (lambda: Demonstrations.load("missing.npz"), "no dataset file at 'missing.npz'"),
    ],
)
def test_bad_settings_name_the_value(make, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        make()


def test_beta_schedule_is_linear_rampdown():
    cfg = ImitationConfig(beta_rampdown=2)
    assert [cfg.beta(r) for r in range(4)] == [1.0, 0.5, 0.0, 0.0]


def test_bc_clones_the_expert_on_empty_within_a_minute(tmp_path):
    """The CI learnability case: BC of the potential field on ``empty``, ≥ 90 % success.

    10 expert episodes (seeds 1,000,000+), 100 BC epochs of a vector-input policy; then 20
    held-out episodes (seeds 500–519) driven deterministically by the saved model loaded
    through ``make_policy``. The random baseline never arrives on these seeds.
    """
    t0 = time.perf_counter()
    md = train_imitation(
        TrainConfig(
            scenario="empty", curriculum=False, out=str(tmp_path), name="bc", progress=False
        ),
        AgentConfig(algo="bc", grid=False),
        ImitationConfig(episodes=10, epochs=100),
    )
    train_s = time.perf_counter() - t0
    assert md["algo"] == "ppo" and md["trained_by"] == "bc" and md["dataset_episodes"] == 10
    env = gym.make("CarNav-fast-v0", scenario="empty")
    pol = make_policy(md["model_path"], env.unwrapped.config)
    results = [run_episode(env, pol, seed) for seed in range(500, 520)]
    rnd = make_policy("random", rng=0)
    assert not any(run_episode(env, rnd, s).reached for s in range(500, 503))
    env.close()
    success = np.mean([r.reached for r in results])
    assert success >= 0.9, (success, [r.outcome for r in results])
    print(f"BC on empty: train {train_s:.1f} s, success {success:.2f}")
    # the dataset is saved with the producing config next to it
    demos = Demonstrations.load(md["dataset_path"])
    assert len(demos) == md["dataset_rows"]


def _bc_model(tmp_path, **im):
    cfg = TrainConfig(
        scenario="empty", curriculum=False, out=str(tmp_path), name="m", progress=False
    )
    return train_imitation(
        cfg,
        AgentConfig(algo="bc", grid=False),
        ImitationConfig(**{"episodes": 2, "epochs": 2, **im}),
    )


def test_bc_is_reproducible_and_ppo_continues_from_it(tmp_path):
    a = _bc_model(tmp_path / "a")
    b = _bc_model(tmp_path / "b")
    pa = make_policy(a["model_path"], FAST).model.policy.state_dict()
    pb = make_policy(b["model_path"], FAST).model.policy.state_dict()
    for k in pa:
        assert th.equal(pa[k], pb[k]), k
    # PPO --init-from: same network, same weights, log std reset, warm-up freezes the actor
    ft = FineTuneConfig(
        init_from=a["model_path"],
        init_log_std=-1.0,
        critic_warmup=10**6,
        bc_reg_dataset=a["dataset_path"],
        bc_reg_batches=1,
    )
    agent = init_agent_config(AgentConfig(grid=True, net_arch=(8,)), a["model_path"])
    assert agent.uses_grid is False and agent.net_arch == (64, 64)
    model = make_model(agent, model_env(TrainConfig(), agent, None), seed=0)
    load_initial_weights(model, ft)
    sd = model.policy.state_dict()
    for k in pa:
        if k != "log_std":
            assert th.equal(sd[k], pa[k]), k
    assert th.all(sd["log_std"] == -1.0)
    warm = CriticWarmup(100)
    warm.init_callback(model)
    warm.on_training_start({}, {})
    trainable = {n for n, p in model.policy.named_parameters() if p.requires_grad}
    assert trainable and all("value_net" in n for n in trainable)
    warm.release()
    assert all(p.requires_grad for p in model.policy.parameters())
    run = TrainConfig(
        scenario="empty",
        curriculum=False,
        timesteps=128,
        n_envs=2,
        out=str(tmp_path),
        name="ft",
        checkpoint_every=0,
        progress=False,
    )
    res = train(
        run, AgentConfig(n_steps=32, batch_size=32, n_epochs=1), finetune=ft, command="test"
    )
    actor = res.model.policy.action_net.weight
    assert th.equal(actor, pa["action_net.weight"])  # frozen throughout (warm-up > budget)
    assert not th.equal(res.model.policy.value_net.weight, pa["value_net.weight"])
    assert res.metadata["finetune"]["init_from"] == a["model_path"]


def test_dagger_aggregates_learner_visited_states(tmp_path):
    cfg = TrainConfig(
        scenario="empty", curriculum=False, out=str(tmp_path), name="d", progress=False
    )
    md = train_imitation(
        cfg,
        AgentConfig(algo="dagger", grid=False),
        ImitationConfig(episodes=2, epochs=2, rounds=3, beta_rampdown=2),
    )
    demos = Demonstrations.load(md["dataset_path"])
    rounds = demos.episodes["round"]
    assert 0 in rounds and set(rounds.tolist()) <= {0, 1, 2}
    assert (rounds == 1).sum() == 2 and (rounds == 2).sum() == 2  # learner rounds keep all
    np.testing.assert_array_equal(demos.episodes["beta"][rounds == 2], [0.0, 0.0])
    row_round = rounds[demos.episode]
    assert demos.expert_acted[row_round == 0].all()
    assert not demos.expert_acted[row_round == 2].any()  # β = 0: the learner drove
    half = demos.expert_acted[row_round == 1].mean()
    assert 0.3 < half < 0.7
    assert demos.episodes["index"][rounds == 2].tolist() == [200_000, 200_001]


def test_a_dagger_run_stopped_in_a_later_round_keeps_the_aggregate_so_far(tmp_path, monkeypatch):
    import controllers.imitation as imitation

    calls = []
    real = imitation.behaviour_clone

    def clone_then_stop(*args, **kwargs):
        calls.append(len(args[1]))
        if len(calls) == 3:
            raise KeyboardInterrupt  # stopped in round 2's cloning
        return real(*args, **kwargs)

    monkeypatch.setattr(imitation, "behaviour_clone", clone_then_stop)
    cfg = TrainConfig(
        scenario="empty", curriculum=False, out=str(tmp_path), name="s", progress=False
    )
    with pytest.raises(KeyboardInterrupt):
        train_imitation(
            cfg,
            AgentConfig(algo="dagger", grid=False),
            ImitationConfig(episodes=2, epochs=1, rounds=3, beta_rampdown=2),
        )
    assert not (tmp_path / "s" / "model.zip").exists()
    demos = Demonstrations.load(tmp_path / "s" / "demos.npz")
    assert sorted(set(demos.episodes["round"].tolist())) == [0, 1]  # rounds 0 and 1 kept
    assert len(demos) == calls[1]  # what round 1 cloned on
    assert demos.meta["rollout_spec"]["seed"] == cfg.seed


def test_behaviour_clone_rejects_mismatched_data(tmp_path):
    agent = AgentConfig(algo="bc", grid=False)
    model = make_model(agent, model_env(TrainConfig(), agent, None), seed=0)
    demos = collect(
        RolloutSpec(scenario="empty", max_difficulty=None, learner_keys=("state",)),
        [0],
        progress=False,
    )
    with pytest.raises(ValueError, match="dataset keys \\['state'\\] differ"):
        behaviour_clone(model.policy, demos, ImitationConfig(), 0)


def test_ray_collection_matches_local():
    pytest.importorskip("ray")
    local = collect(EMPTY, range(2), chunk_size=1, progress=False)
    remote = collect(EMPTY, range(2), chunk_size=1, ray_address="local", ray_cpus=2, progress=False)
    _same(local, remote)


def test_cli_bc_writes_model_and_dataset(tmp_path, capsys):
    args = ["train", "--algo", "bc", "--scenario", "empty", "--no-curriculum", "--grid", "no"]
    args += ["--episodes", "1", "--epochs", "1", "--no-progress", "--out", str(tmp_path)]
    assert main([*args, "--name", "cli"]) == 0
    out = capsys.readouterr().out
    assert "model:" in out and "dataset:" in out
    assert (tmp_path / "cli" / "demos.npz").is_file() and (
        tmp_path / "cli" / "demos.json"
    ).is_file()
    assert make_policy(str(tmp_path / "cli" / "model.zip"), FAST).keys == ("scan", "state")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--algo", "bc", "--expert", "nope"], "unknown policy 'nope'"),
        (["--algo", "bc", "--rounds", "0"], "ImitationConfig.rounds=0 is invalid"),
        (["--init-from", "missing.zip"], "--init-from 'missing.zip': no such file"),
        (["--algo", "bc", "--dataset", "nope.npz"], "--dataset 'nope.npz': no such file"),
    ],
)
def test_cli_imitation_bad_input_is_one_line_exit_2(args, message, tmp_path, capsys):
    assert main(["train", *args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("carnav train: error: ") and message in err
    assert err.count("\n") == 1 and not any(tmp_path.iterdir())


def test_global_expert_gets_its_map_and_labels_what_it_returns():
    """``potential-field-global`` as the expert: its episodes run with the map window on.

    Replayed independently (a map-on env built by ``policy_env_config``, the same reset
    seed), every stored label is the action the global policy returns on that step's
    observation, and every stored learner row is that observation's grid/scan/state; an env
    without the map, driven by the stored actions, gives the same learner rows (the map
    keys change nothing the learner sees). The same seed gives the same dataset.
    """
    from controllers.curriculum import CurriculumScenario

    spec = RolloutSpec(expert="potential-field-global", max_difficulty=0.5)
    assert spec.expert_env_config().map is not None and FAST.map is None
    demos = collect(spec, range(2), chunk_size=1, progress=False)
    assert sorted(demos.obs) == ["grid", "scan", "state"] and demos.episodes["reached"].all()
    assert demos.meta["env_config"]["map"] is not None
    _same(collect(spec, range(2), chunk_size=2, progress=False), demos)
    rows = np.flatnonzero(demos.episode == 0)
    map_cfg = registry.policy_env_config("potential-field-global", FAST)
    expert = make_policy("potential-field-global", map_cfg)
    for cfg, drive in ((map_cfg, "expert"), (FAST, "stored")):
        env = gym.make("CarNav-fast-v0", config=cfg, scenario=CurriculumScenario(0.5, {}))
        obs, _ = env.reset(seed=episode_seed(0, 0))
        state, start = None, True
        for r in rows:
            for k in ("grid", "scan", "state"):
                np.testing.assert_array_equal(demos.obs[k][r], obs[k], err_msg=f"{drive} {k}")
            if drive == "expert":
                action, state = expert.predict(obs, state, np.array([start]), True)
                np.testing.assert_array_equal(demos.action[r], action)
            else:
                action = demos.action[r]
            start = False
            obs, *_ = env.step(action)
        env.close()


def test_dagger_with_the_global_expert_keeps_the_learner_off_the_map(tmp_path):
    """DAgger labelled by ``potential-field-global``: the learner drives round 1 on the
    map-on env, yet its model, its dataset and its sidecar know only grid/scan/state."""
    cfg = TrainConfig(
        scenario="empty", curriculum=False, out=str(tmp_path), name="g", progress=False
    )
    md = train_imitation(
        cfg,
        AgentConfig(algo="dagger"),
        ImitationConfig(
            expert="potential-field-global", episodes=1, epochs=1, rounds=2, beta_rampdown=1
        ),
    )
    demos = Demonstrations.load(md["dataset_path"])
    assert sorted(demos.obs) == ["grid", "scan", "state"]
    assert demos.episodes["round"].tolist() == [0, 1]
    assert not demos.expert_acted[demos.episode == 1].any()  # β = 0: the learner drove
    assert md["env_config"]["map"] is None and demos.meta["env_config"]["map"] is not None
    pol = make_policy(md["model_path"], FAST)  # loads on an env without the map
    assert pol.keys == ("grid", "scan", "state")
