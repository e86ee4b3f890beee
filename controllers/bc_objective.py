"""The behaviour-cloning objective on an SB3 ``ActorCriticPolicy`` (shared by BC and fine-tuning).

``−mean log π(a_E | s)`` of the expert's actions through ``policy.evaluate_actions``, an
entropy bonus, and optionally the critic's regression onto discounted returns; used by
:mod:`controllers.imitation` (BC, DAgger) and :mod:`controllers.finetune` (the BC
regulariser of PPO fine-tuning).
"""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy

from controllers.demonstrations import Demonstrations


def obs_batch(demos: Demonstrations, idx: np.ndarray, device: th.device) -> dict[str, th.Tensor]:
    """Rows ``idx`` of the demonstrations' observations as float tensors (SB3 scales uint8)."""
    return {k: th.as_tensor(v[idx], device=device).float() for k, v in demos.obs.items()}


def bc_loss(
    policy: ActorCriticPolicy,
    obs: dict[str, th.Tensor],
    actions: th.Tensor,
    returns: th.Tensor | None = None,
    ent_coef: float = 0.0,
    value_coef: float = 0.0,
) -> tuple[th.Tensor, dict[str, float]]:
    """BC loss ``−mean log π(a|s) − ent_coef·H + value_coef·MSE(V, G)`` and its parts."""
    values, log_prob, entropy = policy.evaluate_actions(obs, actions)
    nll = -log_prob.mean()
    ent = entropy.mean() if entropy is not None else th.zeros(())
    loss = nll - ent_coef * ent
    parts = {"nll": float(nll.detach()), "entropy": float(ent.detach())}
    if returns is not None and value_coef > 0:
        v_loss = th.nn.functional.mse_loss(values.flatten(), returns)
        loss = loss + value_coef * v_loss
        parts["value_mse"] = float(v_loss.detach())
    return loss, parts


__all__ = ["bc_loss", "obs_batch"]
