"""One policy interface for every controller: stable-baselines3's ``predict`` (STYLE §11).

**The protocol.** A :class:`Policy` has
``predict(observation, state=None, episode_start=None, deterministic=False) -> (action, state)``
exactly like SB3's ``PolicyPredictor``, so ``stable_baselines3.common.evaluation.evaluate_policy``,
the project's evaluator and ``hw/`` drive the potential-field controller, trained agents and
baselines the same way.

* ``observation``: one ``CarNav-v0`` observation dict (``scan``, ``grid``, ``state``; see
  :mod:`carnav_env.observation`) or a batched one with a leading batch dimension on every key
  (a VecEnv observation). Policies see only this, never the simulator or ``info``.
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

**Factory.** :func:`make_policy` builds a policy by name (``potential-field``: the reference
controller with the §6 remedies, ``potential-field-paper``: as published,
``potential-field-dynamic``: with tracked obstacles and Ge & Cui's relative velocities
(issue 8), ``potential-field-global``: a route on the sensor-built map followed by the
field (needs the observation's ``map`` and ``map_pose``), ``random``, or anything added with
:func:`register_policy`) or loads a trained model from a path.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from carnav_env.config import CarNavConfig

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


PolicyFactory = Callable[..., Policy]
_REGISTRY: dict[str, PolicyFactory] = {}


def register_policy(name: str, factory: PolicyFactory) -> None:
    """Make ``make_policy(name, env_config, **kw)`` call ``factory(env_config, **kw)``.

    Raises:
        ValueError: if ``name`` is already registered to a different factory.
    """
    if _REGISTRY.get(name, factory) is not factory:
        raise ValueError(f"policy name {name!r} is already registered")
    _REGISTRY[name] = factory


def policy_names() -> tuple[str, ...]:
    """Registered policy names, sorted."""
    return tuple(sorted(_REGISTRY))


def _make_potential_field(env_config: CarNavConfig, **kw: Any) -> Policy:
    from controllers.reference import PotentialFieldPolicy

    return PotentialFieldPolicy(env_config, **kw)


def _make_potential_field_paper(env_config: CarNavConfig, **kw: Any) -> Policy:
    from controllers.reference import PotentialFieldConfig, PotentialFieldPolicy

    return PotentialFieldPolicy(env_config, PotentialFieldConfig.paper(**kw))


def _make_potential_field_dynamic(env_config: CarNavConfig, **kw: Any) -> Policy:
    from controllers.reference import PotentialFieldConfig, PotentialFieldPolicy

    return PotentialFieldPolicy(env_config, PotentialFieldConfig.dynamic(**kw))


def _make_potential_field_global(env_config: CarNavConfig, **kw: Any) -> Policy:
    from controllers.global_policy import GlobalPotentialFieldPolicy

    return GlobalPotentialFieldPolicy(env_config, **kw)


def _make_random(env_config: CarNavConfig, **kw: Any) -> Policy:
    return RandomPolicy(**kw)


register_policy("potential-field", _make_potential_field)
register_policy("potential-field-paper", _make_potential_field_paper)
register_policy("potential-field-dynamic", _make_potential_field_dynamic)
register_policy("potential-field-global", _make_potential_field_global)
register_policy("random", _make_random)


def make_policy(name: str, env_config: CarNavConfig | None = None, **kw: Any) -> Policy:
    """Build a policy by registered name, or load a trained model from a path.

    Args:
        name: A registered name (:func:`policy_names`: ``potential-field``, ``random``, …), or
            the path of a saved model (a ``.zip`` or an existing file), which is handed to
            ``controllers.rl.load_policy(path, env_config, **kw)``.
        env_config: The env's configuration (limits, geometry, grid, decision period);
            ``CarNavConfig()`` if omitted.
        **kw: Passed to the factory, e.g. ``config=PotentialFieldConfig.paper()`` or
            ``rng=seed`` for ``random``.

    Raises:
        ValueError: for an unknown name that is not a model path.
    """
    env_config = CarNavConfig() if env_config is None else env_config
    if not isinstance(env_config, CarNavConfig):
        raise ValueError(f"env_config must be a CarNavConfig, got {env_config!r}")
    if name in _REGISTRY:
        return _REGISTRY[name](env_config, **kw)
    if name.endswith(".zip") or Path(name).is_file():
        try:
            from controllers.rl import load_policy  # type: ignore[attr-defined]
        except ImportError as exc:
            raise ValueError(
                f"cannot load model {name!r}: controllers.rl.load_policy is unavailable ({exc})"
            ) from exc
        return load_policy(name, env_config, **kw)
    raise ValueError(
        f"unknown policy {name!r}; known: {list(policy_names())} or a path to a saved model"
    )
