"""RL agents for ``CarNav-v0``: SB3 model construction, the grid + vector extractor, loading.

The learned policies replace the paper's hand-made controller (Ge & Cui potential field,
Eqns 5–10, with Bemporad's local planning, Eqns 11–17; docs/ALGORITHMS.md §3–4) by a network that
sees the *same* observation: the egocentric crop of the occupancy-probability grid
(docs/ALGORITHMS.md §2.3), the raw 180° scan and the estimated goal/vehicle state
(:mod:`carnav_env.observation`). Nothing here reads the simulator.

* :class:`CarNavExtractor`: a small "patchify" CNN for ``grid`` (two non-overlapping
  strided convolutions, docs/STACK.md §3) and an MLP for the vector part (``scan`` clipped and
  scaled to [0, 1], ``state`` scaled by fixed physical scales), concatenated.
* :class:`AgentConfig` (defined in the torch-free :mod:`controllers.rl_config`) and
  :func:`make_model`: PPO (default) or SAC on a VecEnv, every
  random draw seeded. SAC drops the grid (:func:`observation_keys`): with the CNN it
  trains at about 10 steps/s on these CPUs and its Dict replay buffer would store two
  grids per transition (docs/STACK.md §3).
* :class:`RLPolicy` and :func:`load_policy`: a trained model behind the project's
  ``predict`` interface (:mod:`controllers.base`), so ``make_policy("model.zip", cfg)``
  runs wherever the reference runs. The run's settings are read from the JSON sidecar
  written next to the zip (:func:`sidecar_path`).
"""

from __future__ import annotations

import json
import math
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from carnav_env.config import CarNavConfig
from carnav_env.observation import STATE_FIELDS, STATE_INDEX
from controllers.base import Observation
from controllers.rl_config import AgentConfig, Algo, observation_keys, sidecar_path

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
"""SB3 classes by algorithm name."""

GOAL_FIELDS = ("goal_x", "goal_y", "goal_distance")
"""``state`` entries in metres that :class:`CarNavExtractor` divides by ``goal_scale``."""


# --------------------------------------------------------------------------- extractor
class PatchEncoder(nn.Module):
    """A grid encoder: ``p×p`` patches, each embedded by one shared linear layer + ReLU.

    The output is flattened: ``(batch, (H/p)·(W/p)·embed)``.

    The same function class as a ``Conv2d(C, embed, p, stride=p)``, computed as a reshape
    and one matrix product: on these CPUs its backward pass is several times cheaper than
    the strided convolution's (``carnav bench``, the training rows).
    """

    def __init__(self, shape: tuple[int, int, int], patch: int, embed: int) -> None:
        """Encoder for grids of ``shape`` (C, H, W); ``patch`` must divide H and W.

        Raises:
            ValueError: if it does not, or for a non-positive size.
        """
        super().__init__()
        c, h, w = (int(v) for v in shape)
        if patch < 1 or embed < 1 or h % patch or w % patch:
            raise ValueError(
                f"PatchEncoder: patch={patch} must divide the grid {h}×{w} (and embed={embed} "
                "be >= 1)"
            )
        self.c, self.h, self.w, self.p = c, h, w, patch
        self.embed = nn.Linear(c * patch * patch, embed)
        self.out_dim = (h // patch) * (w // patch) * embed

    def forward(self, x: th.Tensor) -> th.Tensor:
        """Features of a batch ``(n, C, H, W)``."""
        n, p = x.shape[0], self.p
        patches = x.reshape(n, self.c, self.h // p, p, self.w // p, p)
        patches = patches.permute(0, 2, 4, 1, 3, 5).reshape(n, -1, self.c * p * p)
        return th.relu(self.embed(patches)).reshape(n, self.out_dim)


class CarNavExtractor(BaseFeaturesExtractor):
    """Features of a ``CarNav-v0`` Dict observation: grid CNN ⊕ vector MLP.

    ``grid`` (uint8 ``(1, S, S)``, already divided by 255 by SB3's preprocessing) goes
    through ``Conv(4×4, stride 4) → ReLU → Conv(2×2, stride 2) → ReLU → Linear(cnn_dim)``.
    The vector part is ``min(scan, scan_clip) / scan_clip`` followed by ``state`` divided
    by per-field scales (``goal_scale`` for the metric goal entries, the observation
    space's bounds for the bearing, speed, steering angle and yaw rate), clipped to
    ±``vector_clip``, then an MLP of widths ``mlp_dims`` with ReLU. The features are the
    concatenation ``[cnn, mlp]`` (just ``mlp`` when the space has no ``grid``).
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        cnn_dim: int = 128,
        mlp_dims: Sequence[int] = (128, 64),
        scan_clip: float = 20.0,
        goal_scale: float = 20.0,
        vector_clip: float = 5.0,
        grid_encoder: str = "conv",
        grid_patch: int = 8,
        grid_embed: int = 16,
    ) -> None:
        """Build the extractor for ``observation_space``.

        Args:
            observation_space: Dict with ``scan`` and ``state`` and optionally ``grid``;
                other keys are ignored (:func:`select_observation` drops them first).
            cnn_dim: Width of the CNN's output layer.
            mlp_dims: Widths of the vector MLP's layers (at least one).
            scan_clip: Ranges beyond this are treated as this [m].
            goal_scale: Scale of the goal coordinates and distance [m].
            vector_clip: Scaled vector entries are clipped to ±this.
            grid_encoder: ``conv`` (the default, so zips saved before the option load
                unchanged) or ``patch`` (:class:`PatchEncoder`).
            grid_patch: ``patch``: patch side [cells].
            grid_embed: ``patch``: embedding width per patch.

        Raises:
            ValueError: for a space without ``scan``/``state``, a grid smaller than 8×8 or
                bad sizes.
        """
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(f"CarNavExtractor needs a Dict space, got {observation_space!r}")
        keys = set(observation_space.spaces)
        if not {"scan", "state"} <= keys:
            raise ValueError(
                f"CarNavExtractor needs keys 'scan', 'state' (and optionally 'grid'), got "
                f"{sorted(keys)}"
            )
        mlp_dims = tuple(int(d) for d in mlp_dims)
        if not mlp_dims or min(mlp_dims) < 1:
            raise ValueError(f"CarNavExtractor: mlp_dims={mlp_dims!r} must be positive widths")
        if int(cnn_dim) < 1:
            raise ValueError(f"CarNavExtractor: cnn_dim={cnn_dim!r} must be >= 1")
        for name, value in (
            ("scan_clip", scan_clip),
            ("goal_scale", goal_scale),
            ("vector_clip", vector_clip),
        ):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"CarNavExtractor: {name}={value!r} must be finite and > 0")
        state_space = observation_space["state"]
        if state_space.shape != (len(STATE_FIELDS),):
            raise ValueError(
                f"CarNavExtractor: state has shape {state_space.shape}, expected "
                f"({len(STATE_FIELDS)},) for the fields {STATE_FIELDS}"
            )
        use_grid = "grid" in keys
        features = mlp_dims[-1] + (int(cnn_dim) if use_grid else 0)
        super().__init__(observation_space, features_dim=features)

        scan_space = observation_space["scan"]
        n_scan = int(np.prod(scan_space.shape))
        clip = min(float(scan_clip), float(np.max(scan_space.high)))
        self.scan_clip = clip
        state_scale = np.abs(np.asarray(state_space.high, dtype=np.float64)).copy()
        for name in GOAL_FIELDS:
            state_scale[STATE_INDEX[name]] = goal_scale
        state_scale[state_scale == 0] = 1.0
        self.register_buffer("state_scale", th.as_tensor(state_scale, dtype=th.float32))
        self.vector_clip = float(vector_clip)

        layers: list[nn.Module] = []
        width = n_scan + len(STATE_FIELDS)
        for d in mlp_dims:
            layers += [nn.Linear(width, d), nn.ReLU()]
            width = d
        self.mlp = nn.Sequential(*layers)

        self.use_grid = use_grid
        if use_grid:
            c, h, w = observation_space["grid"].shape
            if h < 8 or w < 8:
                raise ValueError(f"CarNavExtractor: grid {h}×{w} is smaller than 8×8")
            if grid_encoder not in ("conv", "patch"):
                raise ValueError(
                    f"CarNavExtractor: grid_encoder={grid_encoder!r} must be 'conv' or 'patch'"
                )
        if use_grid and grid_encoder == "patch":
            self.cnn: nn.Module = PatchEncoder((c, h, w), int(grid_patch), int(grid_embed))
            self.cnn_head = nn.Sequential(nn.Linear(self.cnn.out_dim, int(cnn_dim)), nn.ReLU())
        elif use_grid:
            self.cnn = nn.Sequential(
                nn.Conv2d(c, 16, kernel_size=4, stride=4),
                nn.ReLU(),
                nn.Conv2d(16, 32, kernel_size=2, stride=2),
                nn.ReLU(),
                nn.Flatten(),
            )
            with th.no_grad():
                n_flat = int(self.cnn(th.zeros(1, c, h, w)).shape[1])
            self.cnn_head = nn.Sequential(nn.Linear(n_flat, int(cnn_dim)), nn.ReLU())

    def vector_input(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        """The scaled, clipped vector part ``[scan, state]`` (batch, n_scan + 8)."""
        scan = observations["scan"].flatten(1).clamp(0.0, self.scan_clip) / self.scan_clip
        state = (observations["state"] / self.state_scale).clamp(
            -self.vector_clip, self.vector_clip
        )
        return th.cat([scan, state], dim=1)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        """Features ``[cnn(grid), mlp(vector)]`` (batch, features_dim)."""
        vec = self.mlp(self.vector_input(observations))
        if not self.use_grid:
            return vec
        return th.cat([self.cnn_head(self.cnn(observations["grid"])), vec], dim=1)


def select_observation(env: gym.Env, config: AgentConfig) -> gym.Env:
    """Wrap ``env`` to drop the keys the agent ignores (a no-op when it uses them all)."""
    keys = observation_keys(config)
    if set(keys) == set(env.observation_space.spaces):
        return env
    return gym.wrappers.FilterObservation(env, list(keys))


def make_model(
    config: AgentConfig, env: VecEnv | gym.Env, seed: int, device: str = "cpu"
) -> BaseAlgorithm:
    """Build an untrained SB3 model for ``env`` (already filtered by :func:`select_observation`).

    Args:
        config: The agent's settings.
        env: The training env or VecEnv; its observation space must hold exactly
            :func:`observation_keys` of ``config``.
        seed: Seeds Python's, NumPy's and torch's generators, the action space and the
            envs' first resets (SB3 ``seed=``).
        device: Torch device.

    Raises:
        ValueError: if the env's observation keys do not match the config.
    """
    keys = set(env.observation_space.spaces)
    if keys != set(observation_keys(config)):
        raise ValueError(
            f"env observation keys {sorted(keys)} do not match the agent's "
            f"{list(observation_keys(config))}; wrap it with select_observation()"
        )
    extractor_kwargs = {
        "cnn_dim": config.cnn_dim,
        "mlp_dims": config.mlp_dims,
        "scan_clip": config.scan_clip,
        "goal_scale": config.goal_scale,
    }
    if config.uses_grid:
        extractor_kwargs |= {
            "grid_encoder": config.grid_encoder,
            "grid_patch": config.grid_patch,
            "grid_embed": config.grid_embed,
        }
    policy_kwargs: dict[str, Any] = {
        "features_extractor_class": CarNavExtractor,
        "features_extractor_kwargs": extractor_kwargs,
        "net_arch": list(config.net_arch),
    }
    common = {
        "learning_rate": config.learning_rate,
        "gamma": config.gamma,
        "batch_size": config.batch_size,
        "seed": seed,
        "device": device,
        "verbose": 0,
    }
    if config.model_algo == "ppo":
        policy_kwargs["log_std_init"] = config.log_std_init
        return PPO(
            "MultiInputPolicy",
            env,
            n_steps=config.n_steps,
            n_epochs=config.n_epochs,
            gae_lambda=config.gae_lambda,
            clip_range=config.clip_range,
            ent_coef=config.ent_coef,
            policy_kwargs=policy_kwargs,
            **common,
        )
    return SAC(
        "MultiInputPolicy",
        env,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        tau=config.tau,
        policy_kwargs=policy_kwargs,
        **common,
    )


# --------------------------------------------------------------------------- policy
class RLPolicy:
    """A trained SB3 model behind the project's ``predict`` interface (:mod:`controllers.base`).

    It hands the model only the observation keys it was trained on, returns float32
    actions in [−1, 1] of shape ``(2,)`` (single observation) or ``(n, 2)`` (batch) and
    reports no diagnostics (``last_diagnostics`` is always ``None``).

    Attributes:
        model: The SB3 model.
        keys: Observation keys the model consumes.
        metadata: The sidecar JSON of the training run (empty when there is none).
    """

    last_diagnostics: dict[str, Any] | None = None

    def __init__(self, model: BaseAlgorithm, metadata: dict[str, Any] | None = None) -> None:
        """Wrap ``model`` (its observation space must be a Dict)."""
        if not isinstance(model.observation_space, spaces.Dict):
            raise ValueError(
                f"RLPolicy needs a Dict observation space, got {model.observation_space}"
            )
        self.model = model
        self.keys = tuple(model.observation_space.spaces)
        self.metadata = dict(metadata or {})

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: NDArray[np.bool_] | bool | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[np.float32], Any]:
        """The model's action for a single or batched observation dict.

        Raises:
            ValueError: if a key the model needs is missing.
        """
        missing = [k for k in self.keys if k not in observation]
        if missing:
            raise ValueError(f"observation lacks {missing}; the model needs {list(self.keys)}")
        obs = {k: np.asarray(observation[k]) for k in self.keys}
        starts = None if episode_start is None else np.asarray(episode_start, dtype=bool)
        action, state = self.model.predict(
            obs, state=state, episode_start=starts, deterministic=deterministic
        )
        action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        return action, state


def detect_algo(model_path: str | Path) -> Algo:
    """The algorithm of a saved SB3 zip, from its sidecar or else its stored hyperparameters.

    Raises:
        ValueError: if the file is not an SB3 PPO or SAC zip.
    """
    side = sidecar_path(model_path)
    if side.is_file():
        algo = json.loads(side.read_text()).get("algo")
        if algo in ALGORITHMS:
            return algo  # type: ignore[return-value]
    try:
        with zipfile.ZipFile(model_path) as zf:
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(f"{model_path!s} is not a stable-baselines3 model zip ({exc})") from None
    if "n_epochs" in data and "clip_range" in data:
        return "ppo"
    if "tau" in data and "buffer_size" in data:
        return "sac"
    raise ValueError(f"{model_path!s}: cannot tell PPO from SAC (stored keys {sorted(data)[:8]}…)")


def check_compatible(model: BaseAlgorithm, env_config: CarNavConfig) -> None:
    """Check that a model's observation fits the env built from ``env_config``.

    Raises:
        ValueError: naming the first key whose shape differs or that the env lacks.
    """
    from carnav_env.observation import observation_space

    env_space = observation_space(env_config)
    for key, space in model.observation_space.spaces.items():
        if key not in env_space.spaces:
            raise ValueError(f"the model needs observation {key!r}, which the env lacks")
        if env_space[key].shape != space.shape:
            raise ValueError(
                f"observation {key!r}: the model was trained on shape {space.shape}, the env "
                f"gives {env_space[key].shape}"
            )


def load_policy(
    path: str | Path, env_config: CarNavConfig | None = None, device: str = "cpu"
) -> RLPolicy:
    """Load a trained model saved by ``carnav train`` (or any SB3 PPO/SAC zip) as a policy.

    Args:
        path: The model ``.zip``; its sidecar ``.json`` (if present) supplies the algorithm
            and the training metadata.
        env_config: The env the policy will drive; checked for matching observation shapes
            and, against the sidecar, the decision rate (a mismatch only warns).
        device: Torch device.

    Raises:
        ValueError: for a missing file, a non-SB3 file or an incompatible observation.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"no model file at {str(p)!r}")
    algo = detect_algo(p)
    side = sidecar_path(p)
    metadata = json.loads(side.read_text()) if side.is_file() else {}
    model = ALGORITHMS[algo].load(p, device=device)
    if env_config is not None:
        check_compatible(model, env_config)
        trained_hz = metadata.get("env_config", {}).get("decision_hz")
        if trained_hz is not None and abs(float(trained_hz) - env_config.decision_hz) > 1e-9:
            warnings.warn(
                f"{p.name} was trained at decision_hz={trained_hz}, but the env runs at "
                f"{env_config.decision_hz}; its actions hold for a different period",
                stacklevel=2,
            )
    return RLPolicy(model, metadata)


def set_torch_threads(n: int = 1) -> None:
    """Limit torch's intra-op threads (1 on these 2 shared cores, docs/STACK.md §3).

    Raises:
        ValueError: if ``n`` < 1.
    """
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"torch threads n={n!r} must be an integer >= 1")
    th.set_num_threads(n)


__all__ = [
    "ALGORITHMS",
    "AgentConfig",
    "CarNavExtractor",
    "RLPolicy",
    "check_compatible",
    "detect_algo",
    "load_policy",
    "make_model",
    "observation_keys",
    "select_observation",
    "set_torch_threads",
    "sidecar_path",
]
