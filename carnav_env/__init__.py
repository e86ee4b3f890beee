"""carnav_env: the ``CarNav-v0`` Gymnasium environment and the paper's pure perception.

Importing this package registers ``CarNav-v0`` and ``CarNav-fast-v0`` and has no
other side effects.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from carnav_env.config import (
    CarNavConfig,
    GnssConfig,
    GridConfig,
    ImuConfig,
    LidarConfig,
    RewardConfig,
    VehicleParams,
)

__all__ = [
    "CarNavConfig",
    "GnssConfig",
    "GridConfig",
    "ImuConfig",
    "LidarConfig",
    "RewardConfig",
    "VehicleParams",
    "FAST_CONFIG",
]

__version__ = "0.1.0"

FAST_CONFIG = {"physics_hz": 50.0, "decision_hz": 10.0}
"""Settings of ``CarNav-fast-v0``: 10 Hz decisions on 50 Hz physics, for RL training."""

if "CarNav-v0" not in registry:
    register(
        id="CarNav-v0",
        entry_point="carnav_env.env:CarNavEnv",
        max_episode_steps=1200,
    )
if "CarNav-fast-v0" not in registry:
    register(
        id="CarNav-fast-v0",
        entry_point="carnav_env.env:CarNavEnv",
        max_episode_steps=600,
        kwargs={"config": FAST_CONFIG},
    )
