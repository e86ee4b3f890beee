"""Policies by name: :func:`make_policy` builds any registered policy or loads a saved model.

Every built-in policy is one entry of :data:`BUILTIN_POLICIES` (a name and a factory
``factory(env_config, **kw) -> Policy``). Factories import their module only when they
are called, so importing :mod:`controllers` imports neither the reference planner's
dependencies nor torch. A new policy is one more line in that table, for example::

    ("my-policy", lazy_factory("my_package.my_module", "MyPolicy")),

or a call of :func:`register_policy` from the code that defines it. A name that is not
registered is read as the path of a model saved by ``carnav train`` (a ``.zip``), loaded
through :func:`controllers.rl.load_policy` (the ``rl`` extra: torch and
stable-baselines3).
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from carnav_env.config import CarNavConfig, MapObservationConfig, from_dict
from controllers.base import Policy, RandomPolicy

PolicyFactory = Callable[..., Policy]
"""``factory(env_config: CarNavConfig, **kw) -> Policy``."""


def lazy_factory(module: str, name: str) -> PolicyFactory:
    """A factory of ``module.name(env_config, **kw)`` that imports ``module`` on first use."""

    def factory(env_config: CarNavConfig, **kw: Any) -> Policy:
        return getattr(importlib.import_module(module), name)(env_config, **kw)

    factory.__qualname__ = f"lazy_factory({module!r}, {name!r})"
    return factory


def potential_field_factory(preset: str | None = None) -> PolicyFactory:
    """A factory of the reference planner with ``PotentialFieldConfig.<preset>(**kw)``.

    Without a preset, ``kw`` goes to ``PotentialFieldPolicy`` itself (e.g. ``config=``).
    """

    def factory(env_config: CarNavConfig, **kw: Any) -> Policy:
        from controllers.reference import PotentialFieldConfig, PotentialFieldPolicy

        if preset is None:
            return PotentialFieldPolicy(env_config, **kw)
        return PotentialFieldPolicy(env_config, getattr(PotentialFieldConfig, preset)(**kw))

    factory.__qualname__ = f"potential_field_factory({preset!r})"
    return factory


def random_factory(env_config: CarNavConfig, **kw: Any) -> Policy:
    """The uniform random baseline (``rng=`` seeds it)."""
    return RandomPolicy(**kw)


BUILTIN_POLICIES: tuple[tuple[str, PolicyFactory], ...] = (
    ("potential-field", potential_field_factory()),  # paper's planner + docs/ALGORITHMS.md §6
    ("potential-field-paper", potential_field_factory("paper")),  # exactly as published
    ("potential-field-dynamic", potential_field_factory("dynamic")),  # + tracked velocities
    (  # a route on the sensor-built map, followed by the field (needs obs map/map_pose)
        "potential-field-global",
        lazy_factory("controllers.global_policy", "GlobalPotentialFieldPolicy"),
    ),
    ("random", random_factory),
)
"""The built-in policies: ``(name, factory)``, one line each."""

_REGISTRY: dict[str, PolicyFactory] = {}


def register_policy(name: str, factory: PolicyFactory) -> None:
    """Make ``make_policy(name, env_config, **kw)`` call ``factory(env_config, **kw)``.

    Raises:
        ValueError: if ``name`` is already registered to a different factory.
    """
    if _REGISTRY.get(name, factory) is not factory:
        raise ValueError(f"policy name {name!r} is already registered")
    _REGISTRY[name] = factory


for _name, _factory in BUILTIN_POLICIES:
    register_policy(_name, _factory)


def policy_names() -> tuple[str, ...]:
    """Registered policy names, sorted."""
    return tuple(sorted(_REGISTRY))


def registered_env_config(env_id: str) -> CarNavConfig:
    """The ``CarNavConfig`` an env id is registered with (``CarNavConfig()`` if none)."""
    import gymnasium as gym

    config = gym.spec(env_id).kwargs.get("config")
    if isinstance(config, dict):  # e.g. CarNav-fast-v0's FAST_CONFIG
        return from_dict(CarNavConfig, config)
    return CarNavConfig() if config is None else config


def policy_env_config(name: str, env_config: CarNavConfig | None = None) -> CarNavConfig:
    """``env_config`` with the observation keys that policy ``name`` reads switched on.

    ``potential-field-global`` reads the map window: ``map = MapObservationConfig()``
    unless ``env_config.map`` is already set. Every other policy gets ``env_config``
    unchanged (``CarNavConfig()`` if omitted).
    """
    env_config = CarNavConfig() if env_config is None else env_config
    if name in MAP_POLICIES and env_config.map is None:
        return dataclasses.replace(env_config, map=MapObservationConfig())
    return env_config


MAP_POLICIES: frozenset[str] = frozenset({"potential-field-global"})
"""Registered policies that read the observation's ``map`` and ``map_pose``."""


def policy_kind(name: str) -> Literal["registered", "model"]:
    """Whether ``name`` is a registered policy or the path of an existing model file.

    Raises:
        ValueError: naming the value and what is accepted, for anything else (a mistyped
            name, or a ``.zip`` that does not exist).
    """
    if name in _REGISTRY:
        return "registered"
    if Path(name).is_file():
        return "model"
    what = "no model file at" if name.endswith(".zip") else "unknown policy"
    raise ValueError(
        f"{what} {name!r}; accepted: {', '.join(policy_names())} or the path of a saved "
        "model (.zip)"
    )


def make_policy(name: str, env_config: CarNavConfig | None = None, **kw: Any) -> Policy:
    """Build a policy by registered name, or load a trained model from a path.

    Args:
        name: A registered name (:func:`policy_names`: ``potential-field``, ``random``, …), or
            the path of a saved model file, which is handed to
            ``controllers.rl.load_policy(path, env_config, **kw)``.
        env_config: The env's configuration (limits, geometry, grid, decision period);
            ``CarNavConfig()`` if omitted.
        **kw: Passed to the factory, e.g. ``config=PotentialFieldConfig.paper()`` or
            ``rng=seed`` for ``random``.

    Raises:
        ValueError: for an unknown name that is not an existing model file (see
            :func:`policy_kind`).
        ModuleNotFoundError: for a model file when the ``rl`` extra is not installed.
    """
    env_config = CarNavConfig() if env_config is None else env_config
    if not isinstance(env_config, CarNavConfig):
        raise ValueError(f"env_config must be a CarNavConfig, got {env_config!r}")
    if policy_kind(name) == "registered":
        return _REGISTRY[name](env_config, **kw)
    try:
        from controllers.rl import load_policy
    except ModuleNotFoundError as exc:
        missing = (exc.name or "").split(".")[0]
        raise ModuleNotFoundError(
            f"policy {name!r} is a saved model: loading it needs torch and "
            f"stable-baselines3, and {missing} is not installed",
            name=exc.name,
        ) from exc
    return load_policy(name, env_config, **kw)


__all__ = [
    "BUILTIN_POLICIES",
    "PolicyFactory",
    "lazy_factory",
    "make_policy",
    "policy_kind",
    "MAP_POLICIES",
    "policy_env_config",
    "policy_names",
    "registered_env_config",
    "potential_field_factory",
    "random_factory",
    "register_policy",
]
