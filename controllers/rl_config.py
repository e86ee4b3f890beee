"""Settings of the RL agents, importable without torch (the CLI builds ``carnav train --help``).

:class:`AgentConfig` holds the network and algorithm settings that
:func:`controllers.rl.make_model` turns into an SB3 model; :func:`observation_keys` names
the observation keys an agent consumes and :func:`sidecar_path` the JSON of a run's exact
settings written next to its model zip. :mod:`controllers.rl` re-exports all three.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Literal

from carnav_env.validate import in_range, integer, invalid

GridEncoder = Literal["patch", "conv"]
GRID_ENCODERS: tuple[str, ...] = ("patch", "conv")
"""Grid networks of :class:`controllers.rl.CarNavExtractor`."""

Algo = Literal["ppo", "sac", "bc", "dagger"]
ALGORITHM_NAMES: tuple[str, ...] = ("ppo", "sac", "bc", "dagger")
"""The algorithms an agent can use: SB3's PPO and SAC, and behaviour cloning / DAgger
(:mod:`controllers.imitation`), which train a PPO policy from an expert."""


@dataclass(frozen=True)
class AgentConfig:
    """Network and algorithm settings of an RL agent (PPO defaults after docs/STACK.md §3, §8.5)."""

    algo: Algo = "ppo"
    """Algorithm: ``ppo``, ``sac``, or ``bc``/``dagger`` (imitation of ``--expert`` into a
    PPO policy)."""
    grid: bool | None = None
    """Feed the occupancy-grid crop through the CNN; ``None``: yes for PPO (and BC/DAgger),
    no for SAC."""
    grid_encoder: GridEncoder = "patch"
    """Grid network: ``patch`` (non-overlapping ``grid_patch``² patches embedded by one
    shared linear layer, as matrix products: several times cheaper on CPU) or ``conv``
    (the earlier strided 4×4 + 2×2 convolutions)."""
    grid_patch: int = 8
    """``patch``: patch side [cells] (it must divide the crop side)."""
    grid_embed: int = 16
    """``patch``: width of each patch's embedding."""
    cnn_dim: int = 128
    """Output width of the grid network."""
    mlp_dims: tuple[int, ...] = (128, 64)
    """Widths of the vector MLP (scan + state)."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden widths of the policy and value (or Q) heads on top of the features."""
    scan_clip: float = 20.0
    """Ranges beyond this read as this in the network input [m]."""
    goal_scale: float = 20.0
    """Scale of the goal coordinates and distance in the network input [m]."""
    learning_rate: float = 3e-4
    """Adam learning rate."""
    gamma: float = 0.99
    """Discount factor."""
    batch_size: int = 256
    """Minibatch size."""
    n_steps: int = 256
    """PPO: rollout length per env."""
    n_epochs: int = 10
    """PPO: optimisation epochs per rollout."""
    gae_lambda: float = 0.95
    """PPO: GAE λ."""
    clip_range: float = 0.2
    """PPO: clipping of the probability ratio."""
    ent_coef: float = 0.0
    """PPO: entropy bonus weight."""
    log_std_init: float = -0.5
    """PPO: initial log standard deviation of the Gaussian actions."""
    buffer_size: int = 100_000
    """SAC: replay buffer size (transitions)."""
    learning_starts: int = 1_000
    """SAC: transitions collected before the first update."""
    train_freq: int = 4
    """SAC: env steps between updates."""
    tau: float = 0.005
    """SAC: target network soft-update rate."""
    gradient_steps: int = 1
    """SAC: gradient steps per update (−1: as many as env steps since the last one)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        if self.algo not in ALGORITHM_NAMES:
            raise invalid(o, "algo", self.algo, f"must be one of {list(ALGORITHM_NAMES)}")
        if self.grid_encoder not in GRID_ENCODERS:
            why = f"must be one of {list(GRID_ENCODERS)}"
            raise invalid(o, "grid_encoder", self.grid_encoder, why)
        integer(o, "grid_patch", self.grid_patch, 2)
        integer(o, "grid_embed", self.grid_embed, 1)
        if self.grid is not None and not isinstance(self.grid, bool):
            raise invalid(o, "grid", self.grid, "must be a bool or None")
        for name in (
            "cnn_dim",
            "batch_size",
            "n_steps",
            "n_epochs",
            "buffer_size",
            "train_freq",
        ):
            integer(o, name, getattr(self, name), 1)
        gs = self.gradient_steps
        if not (isinstance(gs, int) and not isinstance(gs, bool) and (gs >= 1 or gs == -1)):
            raise invalid(o, "gradient_steps", gs, "must be >= 1 or -1")
        integer(o, "learning_starts", self.learning_starts, 0)
        for name in ("mlp_dims", "net_arch"):
            value = tuple(getattr(self, name))
            if not value or not all(isinstance(v, int) and v >= 1 for v in value):
                raise invalid(o, name, value, "must be positive int widths")
            object.__setattr__(self, name, value)
        in_range(o, "scan_clip", self.scan_clip, 0.0, math.inf, False)
        in_range(o, "goal_scale", self.goal_scale, 0.0, math.inf, False)
        in_range(o, "learning_rate", self.learning_rate, 0.0, 1.0, False)
        in_range(o, "gamma", self.gamma, 0.0, 1.0, False)
        in_range(o, "gae_lambda", self.gae_lambda, 0.0, 1.0, True)
        in_range(o, "clip_range", self.clip_range, 0.0, 1.0, False)
        in_range(o, "ent_coef", self.ent_coef, 0.0, 1.0, True)
        in_range(o, "log_std_init", self.log_std_init, -5.0, 2.0, True)
        in_range(o, "tau", self.tau, 0.0, 1.0, False)

    @property
    def model_algo(self) -> Literal["ppo", "sac"]:
        """The SB3 class of the model: ``sac`` for SAC, else ``ppo`` (BC and DAgger too)."""
        return "sac" if self.algo == "sac" else "ppo"

    @property
    def uses_grid(self) -> bool:
        """Whether the network sees the grid (``grid``, or the algorithm's default)."""
        return (self.model_algo == "ppo") if self.grid is None else self.grid

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict of every field."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AgentConfig:
        """Inverse of :meth:`to_dict`; unknown keys are errors.

        Raises:
            ValueError: naming an unknown key.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown AgentConfig settings {unknown}; known: {sorted(known)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def observation_keys(config: AgentConfig) -> tuple[str, ...]:
    """The observation keys the agent consumes, in a fixed order."""
    return ("grid", "scan", "state") if config.uses_grid else ("scan", "state")


def sidecar_path(model_path: str | Path) -> Path:
    """The JSON written next to a model zip: ``model.zip`` → ``model.json``."""
    p = Path(model_path)
    return p.with_suffix(".json")


def json_default(value: Any) -> Any:
    """``json.dumps(default=...)`` for the sidecars: numpy scalars, tuples, non-finite floats.

    Raises:
        TypeError: for anything else.
    """
    import numpy as np

    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"not JSON serialisable: {value!r}")


__all__ = [
    "ALGORITHM_NAMES",
    "Algo",
    "AgentConfig",
    "json_default",
    "observation_keys",
    "sidecar_path",
]
