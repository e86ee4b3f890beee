"""Training throughput: env steps/s of ``carnav train``'s three set-ups (the ``rl`` extra)."""

from __future__ import annotations

from controllers.rl_config import AgentConfig
from controllers.training import TrainConfig, train


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Training throughput rows for ``carnav bench`` (PPO vector / grid-CNN, SAC vector)."""
    import shutil
    import tempfile

    steps = 2048 if quick else 8192
    rows = []
    out = tempfile.mkdtemp(prefix="carnav-train-bench-")
    try:
        for label, agent, n_envs in (
            ("PPO vector input, 8 envs", AgentConfig(grid=False), 8),
            ("PPO grid CNN + vector, 8 envs", AgentConfig(grid=True), 8),
            ("SAC vector input, 4 envs", AgentConfig(algo="sac", train_freq=1), 4),
        ):
            cfg = TrainConfig(
                scenario="random",
                timesteps=steps,
                n_envs=n_envs,
                out=out,
                name=agent.algo + str(agent.uses_grid),
                checkpoint_every=0,
                progress=False,
            )
            res = train(cfg, agent, command="bench")
            rows.append(
                (
                    f"train {label}",
                    res.metadata["timesteps_done"] / res.metadata["elapsed_s"],
                    "steps/s",
                )
            )
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return rows
