"""Observation parts of ``CarNav-v0``: the ``state`` vector layout and the Dict space.

The observation is a ``gymnasium.spaces.Dict`` with three keys:

``scan``
    float32 ranges [m], one per beam, beam 0 at −fov/2 (right), counter-clockwise.
``grid``
    uint8 ``(1, S, S)`` egocentric crop of the occupancy-probability map that the
    env builds from its own simulated GNSS + IMU + laser (never from ground truth).
    Value = round(255 · P) with P the probability of occurrence (ALGORITHMS §2.3).
    Crop cell ``(r, c)`` has its centre at body-frame coordinates
    ``x_b = (c + 0.5 − S/2)·cell`` (forward) and ``y_b = (r + 0.5 − S/2)·cell`` (left),
    relative to the *estimated* car centre and heading. So columns run forward and
    rows run to the left: shown with ``origin="lower"`` it is a heading-up map.
``state``
    float32 vector, fields in :data:`STATE_FIELDS` order (see their docs there).
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from carnav_env.config import CarNavConfig

STATE_FIELDS: tuple[str, ...] = (
    "goal_x",  # target position along the body x axis (forward), estimated [m]
    "goal_y",  # target position along the body y axis (left), estimated [m]
    "goal_distance",  # distance car centre → target, estimated [m]
    "goal_bearing_sin",  # sin of the target bearing in the body frame
    "goal_bearing_cos",  # cos of the target bearing in the body frame
    "speed",  # front-axle speed u1 applied during the last decision [m/s]
    "steer",  # steering angle φ (wheels left > 0), from the steering encoder [rad]
    "yaw_rate",  # heading rate θ̇ = (u1/ℓ) sin φ [rad/s]
    "goal_vx",  # target velocity over ground along the body x axis [m/s] (0: fixed target)
    "goal_vy",  # target velocity over ground along the body y axis [m/s]
)
"""Names of the ``state`` observation entries, in order."""

STATE_INDEX: dict[str, int] = {name: i for i, name in enumerate(STATE_FIELDS)}
"""Index of each ``state`` entry by name."""

MAX_GOAL_DISTANCE = 1000.0
"""Goal coordinates and distance are clipped to this [m]."""

MAX_GOAL_SPEED = 10.0
"""Target velocity components are clipped to this [m/s]."""


def state_bounds(config: CarNavConfig) -> tuple[np.ndarray, np.ndarray]:
    """Finite lower and upper bounds of the ``state`` vector."""
    v = config.vehicle
    yaw_rate_max = v.max_speed / v.wheelbase * math.sin(v.max_steer)
    high = np.array(
        [
            MAX_GOAL_DISTANCE,
            MAX_GOAL_DISTANCE,
            MAX_GOAL_DISTANCE,
            1.0,
            1.0,
            v.max_speed,
            v.max_steer,
            yaw_rate_max,
            MAX_GOAL_SPEED,
            MAX_GOAL_SPEED,
        ],
        dtype=np.float32,
    )
    low = -high
    low[STATE_INDEX["goal_distance"]] = 0.0
    return low, high


def observation_space(config: CarNavConfig) -> spaces.Dict:
    """The Dict observation space for a given config."""
    s = config.grid.crop_size
    low, high = state_bounds(config)
    return spaces.Dict(
        {
            "scan": spaces.Box(
                0.0, config.lidar.max_range, (config.lidar.n_beams,), dtype=np.float32
            ),
            "grid": spaces.Box(0, 255, (1, s, s), dtype=np.uint8),
            "state": spaces.Box(low, high, dtype=np.float32),
        }
    )


def make_state(
    goal_body: tuple[float, float],
    speed: float,
    steer: float,
    yaw_rate: float,
    low: np.ndarray,
    high: np.ndarray,
    goal_velocity_body: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """Build a fresh, clipped ``state`` vector (float32) in :data:`STATE_FIELDS` order.

    Args:
        goal_body: Target position in the body frame of the estimated pose [m].
        speed: Front-axle speed u1 of the last decision [m/s].
        steer: Steering angle φ [rad].
        yaw_rate: Heading rate [rad/s].
        low: Lower bounds (from :func:`state_bounds`).
        high: Upper bounds.
        goal_velocity_body: Target velocity over ground in the body frame [m/s].
    """
    gx, gy = goal_body
    d = math.hypot(gx, gy)
    if d > 0.0:
        s, c = gy / d, gx / d
    else:
        s, c = 0.0, 1.0
    vx, vy = goal_velocity_body
    out = np.array([gx, gy, d, s, c, speed, steer, yaw_rate, vx, vy], dtype=np.float32)
    np.clip(out, low, high, out=out)
    return out
