"""Settings of imitation learning and of PPO fine-tuning, importable without torch.

:class:`ImitationConfig` drives ``carnav train --algo bc|dagger``
(:mod:`controllers.imitation`): which expert labels the states, how many episodes, how
the DAgger mixture β falls, and the behaviour-cloning optimiser. :class:`FineTuneConfig`
drives ``carnav train --algo ppo --init-from bc.zip``: the settings that keep PPO from
forgetting what imitation taught (a lower learning rate goes in ``AgentConfig``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from carnav_env.validate import check, in_range, integer

Keep = Literal["all", "success"]


@dataclass(frozen=True)
class ImitationConfig:
    """Expert data and behaviour cloning (BC) / DAgger settings (``carnav train --algo bc``)."""

    expert: str = "potential-field"
    """Registered policy that labels the states (``make_policy`` name, e.g.
    ``potential-field-global``). The episodes run with the keys it reads switched on
    (``policy_env_config``: the map window for ``potential-field-global``), and it reads
    them from the same env step; the learner is fed only its own (``observation_keys``),
    and its model and sidecar keep the env config without them."""
    episodes: int = 200
    """Expert episodes (BC), or episodes per round (DAgger)."""
    max_difficulty: float = 1.0
    """``random`` only: each episode's difficulty is drawn from U(0, this)."""
    keep: Keep = "success"
    """Which expert-driven episodes (β = 1) enter the dataset: ``all`` or only those that
    reached the goal. Learner-driven DAgger episodes are always kept whole."""
    rounds: int = 4
    """DAgger: rounds of collect-then-train (round 0 is pure expert data)."""
    beta_rampdown: int = 2
    """DAgger: β (the probability that the expert's action is executed, per step) is
    ``max(0, 1 − round/beta_rampdown)``, as the ``imitation`` library's linear schedule."""
    epochs: int = 10
    """BC passes over the dataset (DAgger: per round, over the aggregate)."""
    bc_batch_size: int = 256
    """BC minibatch size."""
    bc_learning_rate: float = 1e-3
    """BC Adam learning rate."""
    bc_ent_coef: float = 1e-3
    """BC entropy bonus weight (keeps the Gaussian from collapsing onto the labels)."""
    bc_value_coef: float = 0.5
    """Weight of the critic's regression onto the demonstrations' discounted returns
    (0: leave the critic untrained)."""
    max_grad_norm: float = 1.0
    """BC gradient-norm clip."""
    dataset: str | None = None
    """Reuse this saved ``.npz`` dataset instead of generating round 0."""
    ray: str | None = None
    """Fan the rollouts out as Ray tasks: ``local`` or a cluster address (as ``carnav
    evaluate --ray``)."""
    ray_cpus: int | None = None
    """CPUs of a ``local`` Ray (all of this machine's if omitted)."""
    chunk_size: int = 10
    """Episodes per rollout task."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name in ("episodes", "rounds", "epochs", "bc_batch_size", "chunk_size"):
            integer(o, name, getattr(self, name), 1)
        check(self.episodes < 100_000, o, "episodes", self.episodes, "must be < 100000 per round")
        integer(o, "beta_rampdown", self.beta_rampdown, 1)
        check(self.keep in ("all", "success"), o, "keep", self.keep, "must be 'all' or 'success'")
        in_range(o, "max_difficulty", self.max_difficulty, 0.0, 1.0)
        in_range(o, "bc_learning_rate", self.bc_learning_rate, 0.0, 1.0, False)
        in_range(o, "bc_ent_coef", self.bc_ent_coef, 0.0, 1.0)
        in_range(o, "bc_value_coef", self.bc_value_coef, 0.0, 100.0)
        in_range(o, "max_grad_norm", self.max_grad_norm, 0.0, math.inf, False)
        if self.ray_cpus is not None:
            integer(o, "ray_cpus", self.ray_cpus, 1)

    def beta(self, round_index: int) -> float:
        """β of DAgger round ``round_index`` (1 for round 0)."""
        return max(0.0, 1.0 - round_index / self.beta_rampdown)


@dataclass(frozen=True)
class FineTuneConfig:
    """PPO from an imitation policy (``carnav train --algo ppo --init-from bc.zip``).

    Against forgetting: a lower ``--learning-rate`` (1e-4 rather than 3e-4), a critic
    warm-up (the actor and the shared features frozen while the value head learns the
    cloned policy's returns, so the first advantages are not noise), and a BC regulariser
    (after each PPO update, ``bc_reg_batches`` minibatches of the demonstrations' negative
    log-likelihood, weighted by ``bc_reg_coef``).
    """

    init_from: str | None = None
    """Start from this model zip (``carnav train --algo bc|dagger`` output); its network
    settings replace the ``AgentConfig`` ones."""
    critic_warmup: int = 0
    """Env steps at the start during which only the value head trains."""
    init_log_std: float | None = None
    """Reset the actions' log standard deviation to this (BC shrinks it; PPO needs some
    exploration); ``None`` keeps the imitation value."""
    bc_reg_dataset: str | None = None
    """Demonstrations (``.npz``) of the BC regulariser (none: no regulariser)."""
    bc_reg_coef: float = 1.0
    """Weight of the regulariser's loss."""
    bc_reg_batches: int = 4
    """Regulariser minibatches after each PPO update."""
    bc_reg_batch_size: int = 256
    """Regulariser minibatch size."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        integer(o, "critic_warmup", self.critic_warmup, 0)
        integer(o, "bc_reg_batches", self.bc_reg_batches, 1)
        integer(o, "bc_reg_batch_size", self.bc_reg_batch_size, 1)
        in_range(o, "bc_reg_coef", self.bc_reg_coef, 0.0, 100.0)
        if self.init_log_std is not None:
            in_range(o, "init_log_std", self.init_log_std, -5.0, 2.0)
        check(
            self.bc_reg_dataset is None or self.init_from is not None,
            o,
            "bc_reg_dataset",
            self.bc_reg_dataset,
            "needs init_from (the regulariser keeps a fine-tuned policy near its demonstrations)",
        )


__all__ = ["FineTuneConfig", "ImitationConfig", "Keep"]
