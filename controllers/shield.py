"""An optional action shield: brake or steer away when the next decision would hit the grid.

:class:`ActionShield` wraps a ``CarNav`` env, at training or evaluation time, and filters
every action before the env applies it. It perceives only through the observation the
policy saw (the occupancy-grid crop of docs/ALGORITHMS.md §2.3, built from the simulated
sensors, never the ground truth, and the ``state``'s speed and steering angle):

1. **Prediction.** The commanded (u1, φ̇) (``decode_action``) is held for ``horizon``
   seconds (one decision period by default) through the front-axle model of
   docs/ALGORITHMS.md §4.1 (:func:`carnav_env.vehicle.integrate`), in the body frame of
   the estimated car centre, and the car's rectangle (inflated by ``margin``) is placed
   at ``samples`` poses along that sweep.
2. **Conflict.** An occupied cell is a crop cell with value ≥ round(255·τ) (τ: the grid's
   obstacle threshold), taken as a disc of radius c/2 at its centre. The sweep conflicts
   when a pose's rectangle meets such a disc whose centre is not under the car's body now
   (those cannot be avoided and are map noise; counting them would freeze the car). The
   crop's cells are up to about one cell off the true surface (quantisation), so the
   shield stops the car up to about a cell short of an obstacle.
3. **Remedy.** If the command conflicts, the shield keeps its speed and tries the
   steering-rate commands of ``steer_candidates`` nearest to the commanded one first
   (clamping the steering); if every one conflicts it brakes (speed 0, the commanded
   steering rate). With the default unlimited acceleration (``max_accel = inf``) the car
   then stands still for the next period, so a free sweep now always leaves a safe
   option next time.

``info["shield"]`` reports each step: 0 passed, 1 steering changed, 2 braked. The shield
must not hide a bad policy: ``carnav evaluate --shield both`` reports every agent with
and without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from carnav_env.action import decode_action
from carnav_env.config import CarNavConfig
from carnav_env.observation import STATE_INDEX
from carnav_env.validate import in_range, integer
from carnav_env.vehicle import integrate

PASSED, STEERED, BRAKED = 0, 1, 2
"""``info["shield"]`` values."""


@dataclass(frozen=True)
class ShieldConfig:
    """Settings of :class:`ActionShield`."""

    horizon: float = 0.0
    """Predicted sweep length [s]; 0: one decision period."""
    margin: float = 0.1
    """Inflation of the car's rectangle [m]."""
    samples: int = 6
    """Poses checked along the sweep (the last at the horizon)."""
    steer_candidates: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)
    """Normalised steering-rate commands tried (nearest to the command first) before braking."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        in_range(o, "horizon", self.horizon, 0.0, 10.0)
        in_range(o, "margin", self.margin, 0.0, 2.0)
        integer(o, "samples", self.samples, 1)
        cands = tuple(float(c) for c in self.steer_candidates)
        for c in cands:
            in_range(o, "steer_candidates", c, -1.0, 1.0)
        object.__setattr__(self, "steer_candidates", cands)


class SweepChecker:
    """Whether a normalised action's predicted sweep meets an occupied crop cell."""

    def __init__(self, env_config: CarNavConfig, config: ShieldConfig | None = None) -> None:
        """Set up for the env's vehicle, grid and decision period."""
        self.env_config = env_config
        self.config = config or ShieldConfig()
        veh, grid = env_config.vehicle, env_config.grid
        self.vehicle = veh
        self.horizon = self.config.horizon or 1.0 / env_config.decision_hz
        self.threshold = int(round(255 * grid.threshold))
        s = grid.crop_size
        self.coords = (np.arange(s) + 0.5 - 0.5 * s) * grid.cell
        reach = 0.5 * grid.cell + self.config.margin
        self.half = (0.5 * veh.length + reach, 0.5 * veh.width + reach)
        self.body = (0.5 * veh.length, 0.5 * veh.width)
        self.steps = max(self.config.samples, 1)

    def occupied(self, grid: NDArray[np.uint8]) -> NDArray[np.float64]:
        """Body-frame centres ``(k, 2)`` of the crop's occupied cells (x forward, y left)."""
        rows, cols = np.nonzero(np.asarray(grid).reshape(grid.shape[-2:]) >= self.threshold)
        return np.stack([self.coords[cols], self.coords[rows]], axis=1)

    def poses(self, state: NDArray[np.float32], action: NDArray[np.float32]) -> NDArray[np.float64]:
        """Car-centre poses ``(samples, 3)`` along the sweep, body frame of the current pose."""
        u1, rate = decode_action(np.asarray(action, dtype=np.float64), self.vehicle)
        half = 0.5 * self.vehicle.wheelbase
        steer = float(state[STATE_INDEX["steer"]])
        start = np.array([half, 0.0, 0.0, steer])
        dt = self.horizon / self.steps
        traj = integrate(
            start, u1, rate, self.vehicle.wheelbase, self.vehicle.max_steer, dt, self.steps, True
        )
        th = traj[:, 2]
        return np.stack([traj[:, 0] - half * np.cos(th), traj[:, 1] - half * np.sin(th), th], 1)

    def inside(
        self,
        cells: NDArray[np.float64],
        pose: NDArray[np.float64],
        half: tuple[float, float] | None = None,
    ) -> NDArray[np.bool_]:
        """Which cell centres lie within the rectangle ``half`` (default: inflated) at ``pose``."""
        hx, hy = self.half if half is None else half
        c, s = math.cos(pose[2]), math.sin(pose[2])
        dx, dy = cells[:, 0] - pose[0], cells[:, 1] - pose[1]
        along, across = c * dx + s * dy, -s * dx + c * dy
        return (np.abs(along) <= hx) & (np.abs(across) <= hy)

    def conflicts(
        self, cells: NDArray[np.float64], state: NDArray[np.float32], action: NDArray[np.float32]
    ) -> bool:
        """Whether the sweep of ``action`` meets a cell the current footprint does not."""
        if cells.shape[0] == 0:
            return False
        free_now = ~self.inside(cells, np.zeros(3), self.body)
        if not free_now.any():
            return False
        todo = cells[free_now]
        return any(self.inside(todo, pose).any() for pose in self.poses(state, action))

    def filter(self, obs: dict[str, Any], action: Any) -> tuple[Any, int]:
        """The shielded action and what was done (:data:`PASSED`: ``action`` itself)."""
        raw = action
        action = np.clip(np.asarray(action, dtype=np.float32).reshape(2), -1.0, 1.0)
        cells = self.occupied(obs["grid"])
        state = np.asarray(obs["state"])
        if not self.conflicts(cells, state, action):
            return raw, PASSED
        order = sorted(self.config.steer_candidates, key=lambda r: abs(r - float(action[1])))
        for rate in order:
            alt = np.array([action[0], rate], dtype=np.float32)
            if not self.conflicts(cells, state, alt):
                return alt, STEERED
        return np.array([0.0, action[1]], dtype=np.float32), BRAKED


class ActionShield(gym.Wrapper):
    """Filters a ``CarNav`` env's actions through :class:`SweepChecker` (module docstring).

    The wrapped env's observation must hold ``grid`` and ``state`` (wrap before any
    observation filter). ``info["shield"]`` is 0 (passed), 1 (steered) or 2 (braked).
    """

    def __init__(self, env: gym.Env, config: ShieldConfig | None = None) -> None:
        """Shield ``env`` with ``config`` (defaults: one decision period, 0.1 m margin)."""
        super().__init__(env)
        keys = set(getattr(env.observation_space, "spaces", {}))
        if not {"grid", "state"} <= keys:
            raise ValueError(
                f"ActionShield needs observation keys 'grid' and 'state', got {sorted(keys)}"
            )
        self.checker = SweepChecker(env.unwrapped.config, config)
        self.last_obs: dict[str, Any] | None = None
        self.interventions = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env and remember its observation."""
        obs, info = self.env.reset(**kwargs)
        self.last_obs = obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Filter ``action``, step the env, report ``info["shield"]``."""
        if self.last_obs is None:
            raise RuntimeError("ActionShield.step before reset")
        safe, what = self.checker.filter(self.last_obs, action)
        obs, reward, terminated, truncated, info = self.env.step(safe)
        self.last_obs = obs
        self.interventions += int(what != PASSED)
        info["shield"] = what
        return obs, reward, terminated, truncated, info


__all__ = ["BRAKED", "PASSED", "STEERED", "ActionShield", "ShieldConfig", "SweepChecker"]
