"""Behaviour cloning and DAgger on stable-baselines3's policy classes (``carnav train --algo bc``).

The ``imitation`` library (HumanCompatibleAI) would do this, but its latest release (1.0.1)
pins ``gymnasium~=0.29`` and ``stable-baselines3~=2.2.1``; this module is the small part of
it the project needs, written on SB3's own ``ActorCriticPolicy``:

* **BC** (:func:`behaviour_clone`): minimise the negative log-likelihood of the expert's
  actions, ``−log π(a_E | s)``, computed by ``policy.evaluate_actions`` on minibatches of
  (learner observation, expert action) pairs (:mod:`controllers.demonstrations`), minus a
  small entropy bonus; optionally the critic regresses onto the demonstrations'
  discounted returns, so PPO fine-tuning starts from a value function that fits the
  cloned behaviour.
* **DAgger** (:func:`train_imitation` with ``algo="dagger"``; Ross, Gordon & Bagnell 2011):
  round 0 is BC on expert data; in round r the episodes execute the expert's action with
  probability β_r per step and the learner's otherwise, every visited state is labelled
  with the expert's action, the dataset grows by those rows and BC continues on the
  aggregate. β_r = max(0, 1 − r/``beta_rampdown``) (the ``imitation`` library's linear
  schedule).

The result is an ordinary SB3 PPO model zip with a JSON sidecar (``"algo": "ppo"``,
``"trained_by": "bc"|"dagger"``), so ``make_policy(path, env_config)`` loads it and
``carnav train --algo ppo --init-from`` continues from it (:mod:`controllers.finetune`).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv

from carnav_env.config import CarNavConfig
from controllers.bc_objective import bc_loss, obs_batch
from controllers.demonstrations import Demonstrations, RolloutSpec, collect
from controllers.imitation_config import ImitationConfig
from controllers.rl import make_model, select_observation, set_torch_threads
from controllers.rl_config import AgentConfig, observation_keys, sidecar_path
from controllers.training import TrainConfig, versions

ROUND_STRIDE = 100_000
"""DAgger round r collects the episodes ``r·ROUND_STRIDE + j`` (round 0: the expert's ``j``)."""


def behaviour_clone(
    policy: ActorCriticPolicy,
    demos: Demonstrations,
    cfg: ImitationConfig,
    seed: int,
    gamma: float = 0.99,
    optimizer: th.optim.Optimizer | None = None,
    progress: bool = False,
) -> list[dict[str, float]]:
    """Run ``cfg.epochs`` BC epochs on ``demos``; returns one log row per epoch.

    Minibatches are drawn from a generator seeded by ``seed``, so the same data, seed and
    initial weights give the same weights (torch on one thread).

    Raises:
        ValueError: for an empty dataset or one whose keys differ from the policy's.
    """
    if len(demos) == 0:
        raise ValueError("behaviour_clone: the dataset has no rows (every expert episode failed?)")
    want = set(policy.observation_space.spaces)
    if set(demos.obs) != want:
        raise ValueError(
            f"behaviour_clone: dataset keys {sorted(demos.obs)} differ from the policy's "
            f"{sorted(want)}"
        )
    from tqdm import tqdm

    opt = optimizer or th.optim.Adam(policy.parameters(), lr=cfg.bc_learning_rate)
    rng = np.random.default_rng(seed)
    device = policy.device
    actions = th.as_tensor(demos.action, device=device)
    returns = th.as_tensor(demos.returns(gamma), device=device)
    policy.set_training_mode(True)
    log = []
    for epoch in tqdm(range(cfg.epochs), disable=not progress, desc="BC", unit="epoch"):
        order = rng.permutation(len(demos))
        sums: dict[str, float] = {}
        batches = 0
        for start in range(0, len(order), cfg.bc_batch_size):
            idx = np.sort(order[start : start + cfg.bc_batch_size])
            loss, parts = bc_loss(
                policy,
                obs_batch(demos, idx, device),
                actions[idx],
                returns[idx],
                cfg.bc_ent_coef,
                cfg.bc_value_coef,
            )
            opt.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(policy.parameters(), cfg.max_grad_norm)
            opt.step()
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + v
            batches += 1
        log.append({"epoch": epoch, **{k: v / batches for k, v in sums.items()}})
    policy.set_training_mode(False)
    return log


def model_env(
    train_cfg: TrainConfig, agent_cfg: AgentConfig, env_config: CarNavConfig | None
) -> DummyVecEnv:
    """A one-env VecEnv with the learner's observation keys (gives SB3 its spaces)."""
    kw: dict[str, Any] = {"scenario": "empty"}
    if env_config is not None:
        kw["config"] = env_config
    return DummyVecEnv([lambda: select_observation(gym.make(train_cfg.env_id, **kw), agent_cfg)])


def save_model(model: PPO, path: Path, metadata: dict[str, Any]) -> Path:
    """Save the PPO zip and its sidecar JSON; returns the zip's path."""
    model.save(path)
    sidecar_path(path).write_text(json.dumps(metadata, indent=2, default=str))
    return path


def _payload(model: PPO, folder: Path, metadata: dict[str, Any]) -> tuple[tuple[str, bytes], ...]:
    path = save_model(model, folder / "learner.zip", metadata)
    return tuple((p.name, p.read_bytes()) for p in (path, sidecar_path(path)))


def train_imitation(
    train_cfg: TrainConfig,
    agent_cfg: AgentConfig,
    im_cfg: ImitationConfig,
    env_config: CarNavConfig | None = None,
    scenario_options: dict[str, Any] | None = None,
    command: str = "",
    trap_fraction: float = 0.0,
) -> dict[str, Any]:
    """BC or DAgger (``agent_cfg.algo``), saving ``model.zip``, its sidecar and the dataset.

    The run folder ``train_cfg.out/name`` receives ``model.zip`` + ``model.json`` and
    ``demos.npz`` + ``demos.json`` (the aggregate dataset, also written after each
    DAgger round but the last, so a stopped run keeps what it collected); ``bc_log.csv`` holds the
    per-epoch losses. The expert episodes use ``train_cfg.scenario`` (``random``: each
    difficulty drawn from U(0, ``im_cfg.max_difficulty``), a ``trap`` layout instead with
    probability ``trap_fraction``) and ``train_cfg.seed``.

    Returns:
        The sidecar metadata (with ``model_path`` and ``dataset_path``).

    Raises:
        ValueError: if ``agent_cfg.algo`` is not ``bc`` or ``dagger``.
    """
    if agent_cfg.algo not in ("bc", "dagger"):
        raise ValueError(f"train_imitation: algo={agent_cfg.algo!r} must be 'bc' or 'dagger'")
    set_torch_threads(train_cfg.torch_threads)
    t0 = time.perf_counter()
    name = train_cfg.name or f"{agent_cfg.algo}__{train_cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir = Path(train_cfg.out) / name
    run_dir.mkdir(parents=True, exist_ok=True)
    options = tuple(sorted((scenario_options or {}).items()))
    spec = RolloutSpec(
        expert=im_cfg.expert,
        learner_keys=observation_keys(agent_cfg),
        env_id=train_cfg.env_id,
        env_config=env_config,
        scenario=train_cfg.scenario,
        scenario_options=options,
        max_difficulty=im_cfg.max_difficulty if train_cfg.scenario == "random" else None,
        trap_fraction=trap_fraction,
        seed=train_cfg.seed,
        keep_expert_failures=im_cfg.keep == "all",
        torch_threads=train_cfg.torch_threads,
    )
    rollouts = {
        "ray_address": im_cfg.ray,
        "ray_cpus": im_cfg.ray_cpus,
        "chunk_size": im_cfg.chunk_size,
        "progress": train_cfg.progress,
    }
    timings: dict[str, float] = {}
    t = time.perf_counter()
    if im_cfg.dataset:
        demos = Demonstrations.load(im_cfg.dataset)
        source = {"reused_dataset": str(im_cfg.dataset), **demos.meta}
    else:
        demos = collect(spec, range(im_cfg.episodes), 1.0, 0, **rollouts)
        source = {}
    timings["expert_data_s"] = time.perf_counter() - t
    venv = model_env(train_cfg, agent_cfg, env_config)
    model = make_model(agent_cfg, venv, seed=train_cfg.seed)
    assert isinstance(model, PPO)
    opt = th.optim.Adam(model.policy.parameters(), lr=im_cfg.bc_learning_rate)
    rounds = im_cfg.rounds if agent_cfg.algo == "dagger" else 1
    log: list[dict[str, Any]] = []
    env_used = asdict(venv.get_attr("config", [0])[0])
    base_meta: dict[str, Any] = {
        "algo": "ppo",
        "trained_by": agent_cfg.algo,
        "expert": im_cfg.expert,
        "agent_config": agent_cfg.to_dict(),
        "imitation_config": asdict(im_cfg),
        "train_config": asdict(train_cfg),
        "env_id": train_cfg.env_id,
        "env_config": env_used,
        "scenario": train_cfg.scenario,
        "scenario_options": dict(options),
        "trap_fraction": trap_fraction,
        "seed": train_cfg.seed,
    }
    t = time.perf_counter()
    bc_samples = 0
    for r in range(rounds):
        if r > 0:
            beta = im_cfg.beta(r)
            tr = time.perf_counter()
            payload = _payload(model, run_dir, base_meta)
            start = r * ROUND_STRIDE
            new = collect(
                RolloutSpec(**{**asdict_shallow(spec), "learner_payload": payload}),
                range(start, start + im_cfg.episodes),
                beta,
                r,
                **rollouts,
            )
            demos = Demonstrations.concatenate([demos, new])
            timings[f"round{r}_rollouts_s"] = time.perf_counter() - tr
        epochs = behaviour_clone(
            model.policy,
            demos,
            im_cfg,
            train_cfg.seed + r,
            agent_cfg.gamma,
            opt,
            train_cfg.progress,
        )
        bc_samples += len(demos) * im_cfg.epochs
        log += [{"round": r, "rows": len(demos), **row} for row in epochs]
        if r + 1 < rounds:  # a run stopped later keeps the aggregate so far
            _with_meta(demos, source, spec, env_used).save(run_dir / "demos.npz")
    timings["bc_total_s"] = (
        time.perf_counter() - t - sum(v for k, v in timings.items() if k.startswith("round"))
    )
    dataset_path = _with_meta(demos, source, spec, env_used).save(run_dir / "demos.npz")
    learner = run_dir / "learner.zip"
    for p in (learner, sidecar_path(learner)):
        p.unlink(missing_ok=True)
    elapsed = time.perf_counter() - t0
    metadata = {
        **base_meta,
        "dataset": str(dataset_path),
        "dataset_rows": len(demos),
        "dataset_episodes": demos.n_episodes,
        "bc_samples": bc_samples,
        "timings_s": {k: round(v, 1) for k, v in timings.items()},
        "elapsed_s": round(elapsed, 1),
        "final_bc_nll": log[-1]["nll"],
        "command": command,
        "versions": versions(),
        "created": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    model_path = save_model(model, run_dir / "model.zip", metadata)
    with (run_dir / "bc_log.csv").open("w") as fh:
        keys = list(log[0])
        fh.write(",".join(keys) + "\n")
        for row in log:
            fh.write(",".join(f"{row.get(k, '')}" for k in keys) + "\n")
    venv.close()
    return {**metadata, "model_path": str(model_path), "dataset_path": str(dataset_path)}


def _with_meta(
    demos: Demonstrations, source: dict[str, Any], spec: RolloutSpec, env_used: dict[str, Any]
) -> Demonstrations:
    """``demos`` with the sidecar's provenance: the reused dataset, the spec, the env."""
    demos.meta = {**demos.meta, **source, "rollout_spec": spec.to_dict()}
    demos.meta.setdefault("env_config", env_used)
    return demos


def asdict_shallow(spec: RolloutSpec) -> dict[str, Any]:
    """The spec's fields as a dict without recursing into ``env_config``."""
    return {f: getattr(spec, f) for f in spec.__dataclass_fields__}


__all__ = [
    "asdict_shallow",
    "behaviour_clone",
    "model_env",
    "save_model",
    "train_imitation",
]
