"""Training throughput (the ``rl`` extra): ``carnav train``, a grid-PPO step's parts, BC.

* ``train …`` rows: whole ``train()`` runs (rollouts + updates), env steps/s, for the
  vector PPO, the grid PPO with the patch encoder (the default) and with the earlier
  strided convolutions (the 225 steps/s of the earlier 6-minute pilot), and SAC.
* ``grid-PPO …`` rows: the parts of one grid-PPO step, each as the steps/s it alone would
  allow: the 8 envs (``DummyVecEnv``, fixed actions), the policy's forward pass on the
  8-env batch (rollout), and the PPO update (``n_epochs`` passes of forward + backward
  over the rollout, per rollout step).
* ``BC …``: behaviour-cloning samples/s (forward + backward + Adam, batch 256).
"""

from __future__ import annotations

import time

import numpy as np

from controllers.rl_config import AgentConfig
from controllers.training import TrainConfig, train


def _train_rows(steps: int, out: str) -> list[tuple[str, float, str]]:
    rows = []
    for label, agent, n_envs in (
        ("PPO vector input, 8 envs", AgentConfig(grid=False), 8),
        ("PPO grid (patch encoder) + vector, 8 envs", AgentConfig(grid=True), 8),
        ("PPO grid (strided conv, before) + vector, 8 envs", AgentConfig(grid_encoder="conv"), 8),
        ("PPO grid (patch), 16 envs, 4 epochs", AgentConfig(n_epochs=4, n_steps=128), 16),
        ("SAC vector input, 4 envs", AgentConfig(algo="sac", train_freq=1), 4),
    ):
        cfg = TrainConfig(
            scenario="random",
            timesteps=steps,
            n_envs=n_envs,
            out=out,
            name=f"{agent.algo}{agent.uses_grid}{agent.grid_encoder}",
            checkpoint_every=0,
            progress=False,
        )
        res = train(cfg, agent, command="bench")
        rate = res.metadata["timesteps_done"] / res.metadata["elapsed_s"]
        rows.append((f"train {label}", rate, "steps/s"))
    return rows


def _profile_rows(quick: bool) -> list[tuple[str, float, str]]:
    import torch as th

    from controllers.rl import make_model
    from controllers.training import CurriculumSchedule, make_train_env

    rows = []
    for encoder in ("patch", "conv"):
        agent = AgentConfig(grid=True, grid_encoder=encoder)
        cfg = TrainConfig(scenario="random", n_envs=8, progress=False)
        venv = make_train_env(cfg, agent, CurriculumSchedule())
        model = make_model(agent, venv, seed=0)
        obs = venv.reset()
        n = 64 if quick else 256
        actions = np.tile(np.array([0.5, 0.1], dtype=np.float32), (8, 1))
        t0 = time.perf_counter()
        for _ in range(n):
            obs, *_ = venv.step(actions)
        env_rate = 8 * n / (time.perf_counter() - t0)
        tens, _ = model.policy.obs_to_tensor(obs)
        with th.no_grad():
            model.policy(tens)
            t0 = time.perf_counter()
            for _ in range(n):
                model.policy(tens)
        fwd_rate = 8 * n / (time.perf_counter() - t0)
        model.learn(total_timesteps=agent.n_steps * 8)  # fills the rollout buffer, 1 update
        t0 = time.perf_counter()
        model.train()
        upd_rate = agent.n_steps * 8 / (time.perf_counter() - t0)
        venv.close()
        tag = f"grid-PPO ({encoder})"
        rows += [
            (f"{tag} part: 8 envs stepping", env_rate, "steps/s"),
            (f"{tag} part: rollout forward, batch 8", fwd_rate, "steps/s"),
            (f"{tag} part: update, {agent.n_epochs} epochs", upd_rate, "steps/s"),
        ]
    return rows


def _bc_row(quick: bool) -> tuple[str, float, str]:
    import torch as th

    from controllers.bc_objective import bc_loss
    from controllers.imitation import model_env
    from controllers.rl import make_model

    agent = AgentConfig(algo="bc")
    model = make_model(agent, model_env(TrainConfig(), agent, None), seed=0)
    rng = np.random.default_rng(0)
    b = 256
    space = model.observation_space
    obs = {
        "grid": th.as_tensor((rng.random((b, *space["grid"].shape)) < 0.05) * 255.0).float(),
        "scan": th.as_tensor(rng.uniform(0, 20, (b, *space["scan"].shape))).float(),
        "state": th.as_tensor(rng.normal(size=(b, *space["state"].shape))).float(),
    }
    act = th.as_tensor(rng.uniform(-1, 1, (b, 2))).float()
    opt = th.optim.Adam(model.policy.parameters(), lr=1e-3)
    n = 10 if quick else 40
    t0 = time.perf_counter()
    for _ in range(n):
        loss, _ = bc_loss(model.policy, obs, act)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return ("BC grid (patch) + vector, batch 256", n * b / (time.perf_counter() - t0), "samples/s")


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Training throughput rows for ``carnav bench``."""
    import shutil
    import tempfile

    from controllers.rl import set_torch_threads

    set_torch_threads(1)
    steps = 2048 if quick else 8192
    out = tempfile.mkdtemp(prefix="carnav-train-bench-")
    try:
        rows = _train_rows(steps, out)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    rows += _profile_rows(quick)
    rows.append(_bc_row(quick))
    return rows
