"""Development adapter: adds ``map`` and ``map_pose`` to ``CarNav-v0`` observations.

``potential-field-global`` reads a world-aligned window of the global occupancy grid
(see :mod:`controllers.global_policy`). Until the env's observation carries it, this
wrapper builds both keys from the env's own perception (the sensor-built grid and the
GNSS + IMU pose estimate in ``info["estimated_pose"]``), exactly as specified:

* ``map``: uint8 ``(1, M, M)``, ``round(255·P)`` under the ``seen`` normalisation (0 where
  never seen and outside the global grid), row = +y, column = +x, one grid cell per pixel;
  the window's lower-left corner is the grid-lattice corner ``M/2`` cells left of and
  below the car's cell.
* ``map_pose``: float32 ``(x, y, θ)`` of the estimated pose relative to that corner.

Delete this module once the env's observation has the keys (``CarNavConfig.map``).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

MAP_SIZE = 128
"""Side M of the window [cells] (64 m at 0.5 m)."""


def map_window(grid, pose, size: int = MAP_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """The ``(map, map_pose)`` pair of one grid and estimated pose."""
    spec = grid.spec
    p8 = np.rint(255.0 * grid.probability("seen").astype(np.float64)).astype(np.uint8)
    x, y, th = (float(v) for v in pose[:3])
    ix0 = math.floor((x - spec.x_min) / spec.cell) - size // 2
    iy0 = math.floor((y - spec.y_min) / spec.cell) - size // 2
    out = np.zeros((1, size, size), dtype=np.uint8)
    r0, r1 = max(iy0, 0), min(iy0 + size, spec.ny)
    c0, c1 = max(ix0, 0), min(ix0 + size, spec.nx)
    if r0 < r1 and c0 < c1:
        out[0, r0 - iy0 : r1 - iy0, c0 - ix0 : c1 - ix0] = p8[r0:r1, c0:c1]
    corner_x = spec.x_min + ix0 * spec.cell
    corner_y = spec.y_min + iy0 * spec.cell
    return out, np.array([x - corner_x, y - corner_y, th], dtype=np.float32)


class MapWindow(gym.Wrapper):
    """Adds ``map`` and ``map_pose`` (see the module docstring) to every observation."""

    def __init__(self, env: gym.Env, size: int = MAP_SIZE) -> None:
        super().__init__(env)
        self.size = size
        cell = env.unwrapped.config.grid.cell
        extent = size * cell
        self.observation_space = spaces.Dict(
            {
                **env.observation_space.spaces,
                "map": spaces.Box(0, 255, (1, size, size), dtype=np.uint8),
                "map_pose": spaces.Box(
                    np.array([0.0, 0.0, -4.0], dtype=np.float32),
                    np.array([extent, extent, 4.0], dtype=np.float32),
                    dtype=np.float32,
                ),
            }
        )

    def _add(self, obs: dict, info: dict) -> dict:
        grid = self.env.unwrapped.perception.grid
        window, pose = map_window(grid, info["estimated_pose"], self.size)
        return {**obs, "map": window, "map_pose": pose}

    def reset(self, **kwargs):
        """Reset the env; the observation gains the two keys."""
        obs, info = self.env.reset(**kwargs)
        return self._add(obs, info), info

    def step(self, action):
        """Step the env; the observation gains the two keys."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._add(obs, info), reward, terminated, truncated, info
