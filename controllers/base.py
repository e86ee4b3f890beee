"""One policy interface for every controller: stable-baselines3's ``predict`` (STYLE §11).

**The protocol.** A :class:`Policy` has
``predict(observation, state=None, episode_start=None, deterministic=False) -> (action, state)``
exactly like SB3's ``PolicyPredictor``, so ``stable_baselines3.common.evaluation.evaluate_policy``,
the project's evaluator and ``hw/`` drive the potential-field controller, trained agents and
baselines the same way.

* ``observation``: one ``CarNav-v0`` observation dict (``scan``, ``grid``, ``state`` and
  ``obstacles``, the tracked moving obstacles; see :mod:`carnav_env.observation`) or a
  batched one with a leading batch dimension on every key (a VecEnv observation). Policies
  see only this, never the simulator or ``info``.
* ``action``: float32 in [−1, 1], ``(2,)`` for a single observation, ``(n, 2)`` for a batch.
* ``state``: whatever the policy carries between calls (``None`` for stateless ones). Stateful
  policies keep *all* their memory here, never in hidden attributes, and return the updated
  value; passing ``None`` starts fresh.
* ``episode_start``: ``(n,)`` bools (or one bool); where true, that row of ``state`` is reset
  before the decision (SB3 passes all-true on the first call).

**Diagnostics side channel.** After each ``predict`` a policy may expose
``policy.last_diagnostics``: ``None`` or a dict describing the decision for the *first*
observation of the batch (the only one for unbatched calls)::

    {
        "frame": "body",
        "points": {"front": (x, y), "rear": (x, y)},          # force application points [m]
        "forces": {"attractive": (fx, fy),                      # on the front point
                   "repulsive_front": (fx, fy),
                   "repulsive_rear": (fx, fy),
                   "total": (fx, fy)},                          # F = F_f + F_r (Eqn 15)
        "emergency": bool,                                      # emergency braking engaged
        "u1": float,                                            # front-axle speed command [m/s]
        "u2": float,                                            # β̇ of Eqn 17 [rad/s]
    }

Positions and forces are in the body frame of the *estimated* car centre (x forward, y left),
so a recorder maps them to the world with ``info["estimated_pose"]``. It is a read-only
report for recording: nothing may feed it back into a decision. Use :func:`diagnostics_of`
to read it from any policy (SB3 models have none).

**Building policies.** :func:`controllers.registry.make_policy` builds a policy by name or
loads a trained model from a path; this module holds only the protocol, its small helpers
and the :class:`RandomPolicy` baseline.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

Observation = Mapping[str, NDArray]
"""A single or batched ``CarNav-v0`` observation dict."""


@runtime_checkable
class Policy(Protocol):
    """Anything with SB3's ``predict`` signature (see the module docstring)."""

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: NDArray[np.bool_] | bool | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[np.float32], Any]:
        """Choose actions for an observation (single or batched)."""
        ...


def diagnostics_of(policy: object) -> dict[str, Any] | None:
    """The policy's ``last_diagnostics`` dict, or ``None`` when it reports none."""
    return getattr(policy, "last_diagnostics", None)


def batch_size(observation: Observation, state_key: str = "state", ndim: int = 1) -> int | None:
    """Batch size of an observation dict, or ``None`` for a single observation.

    Args:
        observation: The observation dict.
        state_key: Key whose array decides (its unbatched rank is ``ndim``).
        ndim: Rank of ``observation[state_key]`` without a batch dimension.

    Raises:
        ValueError: if the key is missing or its rank is neither ``ndim`` nor ``ndim + 1``.
    """
    if state_key not in observation:
        raise ValueError(f"observation has no {state_key!r} key; keys: {sorted(observation)}")
    arr = np.asarray(observation[state_key])
    if arr.ndim == ndim:
        return None
    if arr.ndim == ndim + 1:
        return int(arr.shape[0])
    raise ValueError(
        f"observation[{state_key!r}] has shape {arr.shape}; expected rank {ndim} or {ndim + 1}"
    )


def episode_starts(episode_start: NDArray[np.bool_] | bool | None, n: int) -> NDArray[np.bool_]:
    """Normalise SB3's ``episode_start`` to ``(n,)`` bools (``None`` means no resets)."""
    if episode_start is None:
        return np.zeros(n, dtype=bool)
    starts = np.asarray(episode_start, dtype=bool).reshape(-1)
    if starts.size == 1 and n != 1:
        starts = np.repeat(starts, n)
    if starts.shape != (n,):
        raise ValueError(f"episode_start has {starts.size} entries for a batch of {n}")
    return starts


class RandomPolicy:
    """Uniformly random actions in [−1, 1]², a baseline (stateless).

    Every draw comes from the policy's own ``numpy.random.Generator``. There is no
    distribution mode to return, so ``deterministic`` is ignored: a random baseline stays
    random under evaluators that default to ``deterministic=True``.
    """

    last_diagnostics: dict[str, Any] | None = None

    def __init__(self, rng: np.random.Generator | int | None = None) -> None:
        """Create the policy.

        Args:
            rng: A generator, or a seed for a new one.
        """
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: NDArray[np.bool_] | bool | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[np.float32], Any]:
        """Draw uniform actions, ``(2,)`` or ``(n, 2)`` to match the observation."""
        n = batch_size(observation)
        shape = (2,) if n is None else (n, 2)
        return self.rng.uniform(-1.0, 1.0, shape).astype(np.float32), state
