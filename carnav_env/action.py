"""Action part of ``CarNav-v0``: normalised [-1, 1]² → (front-axle speed, steering rate).

The env and the hardware adapter (:mod:`hw.adapter`) both turn a policy's action
into drive commands with :func:`decode_action`; its inverse, for planners that
produce physical commands, is :func:`controllers.steering.to_action`.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from carnav_env.config import VehicleParams


def action_space() -> spaces.Box:
    """``Box(-1, 1, (2,), float32)``: [speed command, steering-rate command]."""
    return spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)


def decode_action(action: object, vehicle: VehicleParams) -> tuple[float, float]:
    """Map a normalised action to (u1 [m/s], φ̇ [rad/s]).

    ``action[0]`` · v_max is the front-axle speed u1 (negative: reverse);
    ``action[1]`` · φ̇_max is the steering-angle rate. Values outside [-1, 1]
    are clipped.

    Raises:
        ValueError: if the action is not two numbers or holds NaN or ±inf.
    """
    if isinstance(action, np.ndarray) and action.shape == (2,):
        a0, a1 = action.tolist()
        a0, a1 = float(a0), float(a1)  # complex or object arrays fail here, clearly
    else:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,), got shape {a.shape}: {action!r}")
        a0, a1 = float(a[0]), float(a[1])
    if not (math.isfinite(a0) and math.isfinite(a1)):
        raise ValueError(f"action contains NaN or infinite values: {[a0, a1]}")
    s = min(max(a0, -1.0), 1.0)
    r = min(max(a1, -1.0), 1.0)
    return s * vehicle.max_speed, r * vehicle.max_steer_rate
