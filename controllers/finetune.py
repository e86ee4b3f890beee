"""PPO from an imitation policy without forgetting it: ``carnav train --init-from bc.zip``.

:func:`init_agent_config` takes the network settings of the saved model (so the weights
fit), :func:`load_initial_weights` copies its policy (actor, critic, features, log std)
into the fresh PPO model, and :func:`finetune_callbacks` returns the two guards of
:class:`controllers.imitation_config.FineTuneConfig`:

* :class:`CriticWarmup`: for the first ``critic_warmup`` env steps only the value head
  learns (features, actor and log std frozen), so the first policy updates use advantages
  of a critic that fits the cloned policy instead of a random one (the usual cause of a
  BC-initialised PPO collapsing in its first updates);
* :class:`BCRegulariser`: after every PPO update, ``bc_reg_batches`` Adam steps on
  ``bc_reg_coef``·(−log π(a_E|s)) over the demonstrations, which keeps the policy near
  the expert where the RL signal is silent (the "BC + RL" auxiliary loss of e.g. Rajeswaran
  et al. 2018's DAPG, applied between updates rather than inside the PPO loss).

A lower learning rate (``--learning-rate 1e-4``) is the third setting; it lives in
:class:`controllers.rl_config.AgentConfig`.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from controllers.bc_objective import obs_batch
from controllers.demonstrations import Demonstrations
from controllers.imitation_config import FineTuneConfig
from controllers.rl_config import AgentConfig, sidecar_path

NETWORK_FIELDS: tuple[str, ...] = (
    "grid",
    "grid_encoder",
    "grid_patch",
    "grid_embed",
    "cnn_dim",
    "mlp_dims",
    "net_arch",
    "scan_clip",
    "goal_scale",
)
"""``AgentConfig`` fields that shape the network, taken from the initial model."""


def init_agent_config(agent_cfg: AgentConfig, init_from: str) -> AgentConfig:
    """``agent_cfg`` with the initial model's network settings (from its sidecar).

    Raises:
        ValueError: for a missing model or sidecar, or a non-PPO agent.
    """
    side = sidecar_path(init_from)
    if not side.is_file():
        raise ValueError(f"--init-from {init_from!r}: no sidecar {str(side)!r} next to it")
    if agent_cfg.algo != "ppo":
        raise ValueError(f"--init-from continues with PPO, got algo={agent_cfg.algo!r}")
    saved = json.loads(side.read_text()).get("agent_config", {})
    net = {k: saved[k] for k in NETWORK_FIELDS if k in saved}
    net = {k: tuple(v) if isinstance(v, list) else v for k, v in net.items()}
    return dataclasses.replace(agent_cfg, **net)


def load_initial_weights(model: BaseAlgorithm, cfg: FineTuneConfig) -> None:
    """Copy the policy weights of ``cfg.init_from`` into ``model`` (and reset the log std)."""
    assert cfg.init_from is not None
    source = PPO.load(cfg.init_from, device=model.device)
    model.policy.load_state_dict(source.policy.state_dict())
    if cfg.init_log_std is not None:
        with th.no_grad():
            model.policy.log_std.fill_(cfg.init_log_std)


class CriticWarmup(BaseCallback):
    """Freezes everything but the value head for the first ``steps`` env steps."""

    def __init__(self, steps: int) -> None:
        """Train only the critic until ``num_timesteps`` reaches ``steps``."""
        super().__init__()
        self.steps = int(steps)
        self.frozen: list[th.nn.Parameter] = []

    def _on_training_start(self) -> None:
        policy = self.model.policy
        critic = {
            id(p)
            for m in (policy.value_net, policy.mlp_extractor.value_net)
            for p in m.parameters()
        }
        self.frozen = [p for p in policy.parameters() if id(p) not in critic and p.requires_grad]
        for p in self.frozen:
            p.requires_grad_(False)

    def release(self) -> None:
        """Unfreeze the actor and the features."""
        for p in self.frozen:
            p.requires_grad_(True)
        self.frozen = []

    def _on_step(self) -> bool:
        if self.frozen and self.num_timesteps >= self.steps:
            self.release()
        return True

    def _on_training_end(self) -> None:
        self.release()


class BCRegulariser(BaseCallback):
    """Adam steps on the demonstrations' NLL between PPO updates (module docstring)."""

    def __init__(
        self, demos: Demonstrations, cfg: FineTuneConfig, seed: int, after_steps: int = 0
    ) -> None:
        """Regularise towards ``demos`` once ``after_steps`` env steps have passed."""
        super().__init__()
        self.demos = demos
        self.cfg = cfg
        self.rng = np.random.default_rng(seed)
        self.after = int(after_steps)
        self.updates = 0
        self.last_nll = float("nan")

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps <= max(self.after, 0) or self.model.num_timesteps == 0:
            return
        policy = self.model.policy
        device = policy.device
        policy.set_training_mode(True)
        for _ in range(self.cfg.bc_reg_batches):
            idx = np.sort(self.rng.choice(len(self.demos), self.cfg.bc_reg_batch_size))
            obs = obs_batch(self.demos, idx, device)
            actions = th.as_tensor(self.demos.action[idx], device=device)
            _, log_prob, _ = policy.evaluate_actions(obs, actions)
            loss = -self.cfg.bc_reg_coef * log_prob.mean()
            policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(policy.parameters(), self.model.max_grad_norm)
            policy.optimizer.step()
            self.last_nll = float(-log_prob.mean().detach())
        policy.set_training_mode(False)
        self.updates += 1


def finetune_callbacks(cfg: FineTuneConfig, seed: int) -> list[BaseCallback]:
    """The critic warm-up and BC regulariser callbacks that ``cfg`` asks for."""
    out: list[BaseCallback] = []
    if cfg.critic_warmup > 0:
        out.append(CriticWarmup(cfg.critic_warmup))
    if cfg.bc_reg_dataset is not None:
        demos = Demonstrations.load(cfg.bc_reg_dataset)
        out.append(BCRegulariser(demos, cfg, seed, cfg.critic_warmup))
    return out


def finetune_summary(callbacks: list[BaseCallback]) -> dict[str, Any]:
    """What the guards did, for the run's sidecar."""
    out: dict[str, Any] = {}
    for cb in callbacks:
        if isinstance(cb, BCRegulariser):
            out["bc_reg_updates"] = cb.updates
            out["bc_reg_last_nll"] = cb.last_nll
    return out


__all__ = [
    "BCRegulariser",
    "CriticWarmup",
    "NETWORK_FIELDS",
    "finetune_callbacks",
    "finetune_summary",
    "init_agent_config",
    "load_initial_weights",
]
