"""Observation parts of ``CarNav-v0``: the ``state`` and ``obstacles`` layouts and the Dict space.

The observation is a ``gymnasium.spaces.Dict`` with four keys:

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
``obstacles``
    float32 ``(OBSTACLE_SLOTS · 6,)``, i.e. ``OBSTACLE_SLOTS`` rows of 6 flattened
    row-major (SB3 wants 1-D vectors; :func:`obstacle_rows` gives the ``(K, 6)`` view):
    the obstacles the perception tracks across scans
    (:class:`carnav_env.perception.ObstacleTracker`, issue 8), nearest first, one row
    per track, columns in :data:`OBSTACLE_FIELDS` order: centre ``x`` (forward) and ``y``
    (left) in the body frame of the *estimated* car centre [m], velocity over ground
    ``vx``, ``vy`` in the same body axes [m/s] (the v_obs of ALGORITHMS §3.1, like
    ``goal_vx``/``goal_vy`` for the target), a ``radius`` that covers the seen outline
    [m], and ``valid`` (1 for a confirmed track, 0 for an empty row, whose other
    entries are 0). Built from the same scans as ``grid``, never from ground truth.

Two more keys when :attr:`CarNavConfig.map <carnav_env.config.CarNavConfig.map>` is set
(:class:`~carnav_env.config.MapObservationConfig`, off by default), for planners and
CNN policies:

``map``
    uint8 ``(1, M, M)`` world-aligned window of the global grid
    (:meth:`carnav_env.grid.OccupancyGrid.window`): round(255 · P) under the ``seen``
    normalisation (0 where never seen and outside the global grid), row = +y (north),
    column = +x (east), one grid cell per pixel. Its lower-left corner is the
    grid-lattice corner M/2 cells left of and below the cell of the *estimated* car
    centre.
``map_pose``
    float32 ``(x, y, θ)``: the *estimated* pose (GNSS + IMU, as in ``state``) with x,
    y relative to the window's lower-left corner [m] (pixel ``(r, q)`` covers
    ``x ∈ [q·cell, (q+1)·cell)``, ``y ∈ [r·cell, (r+1)·cell)``) and θ the heading
    from +x, counter-clockwise [rad].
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


OBSTACLE_FIELDS: tuple[str, ...] = (
    "x",  # track centre along the body x axis (forward), estimated [m]
    "y",  # track centre along the body y axis (left), estimated [m]
    "vx",  # track velocity over ground along the body x axis [m/s]
    "vy",  # track velocity over ground along the body y axis [m/s]
    "radius",  # radius of a disc about the centre that covers the seen outline [m]
    "valid",  # 1: a confirmed track; 0: an empty row (all entries 0)
)
"""Names of the ``obstacles`` columns, in order."""

OBSTACLE_INDEX: dict[str, int] = {name: i for i, name in enumerate(OBSTACLE_FIELDS)}
"""Column of each ``obstacles`` entry by name."""

OBSTACLE_SLOTS = 8
"""Rows of the ``obstacles`` observation: the nearest confirmed tracks."""

MAX_OBSTACLE_DISTANCE = 100.0
"""Obstacle coordinates are clipped to this [m]."""

MAX_OBSTACLE_SPEED = 10.0
"""Obstacle velocity components are clipped to this [m/s]."""

MAX_OBSTACLE_RADIUS = 10.0
"""Obstacle radii are clipped to this [m]."""


def obstacle_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Finite lower and upper bounds ``(OBSTACLE_SLOTS · 6,)`` of the ``obstacles`` vector."""
    row = np.array(
        [
            MAX_OBSTACLE_DISTANCE,
            MAX_OBSTACLE_DISTANCE,
            MAX_OBSTACLE_SPEED,
            MAX_OBSTACLE_SPEED,
            MAX_OBSTACLE_RADIUS,
            1.0,
        ],
        dtype=np.float32,
    )
    high = np.tile(row, (OBSTACLE_SLOTS, 1))
    low = -high
    low[:, OBSTACLE_INDEX["radius"]] = 0.0
    low[:, OBSTACLE_INDEX["valid"]] = 0.0
    return low.reshape(-1), high.reshape(-1)


def obstacle_rows(obstacles: np.ndarray) -> np.ndarray:
    """The ``(..., OBSTACLE_SLOTS, 6)`` row view of (batched) ``obstacles`` vectors."""
    arr = np.asarray(obstacles)
    n = OBSTACLE_SLOTS * len(OBSTACLE_FIELDS)
    if arr.shape[-1:] != (n,):
        raise ValueError(f"obstacles must end in a dimension of {n}, got shape {arr.shape}")
    return arr.reshape(*arr.shape[:-1], OBSTACLE_SLOTS, len(OBSTACLE_FIELDS))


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


MAX_MAP_HEADING = 4.0
"""Bound of ``map_pose``'s θ [rad] (the estimate is wrapped to [−π, π])."""


def map_pose_bounds(config: CarNavConfig) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``(3,)`` of ``map_pose``: x, y within the window's extent, |θ| ≤ 4."""
    if config.map is None:
        raise ValueError("config.map is None: the observation has no map keys")
    extent = config.map.size * config.grid.cell
    low = np.array([0.0, 0.0, -MAX_MAP_HEADING], dtype=np.float32)
    high = np.array([extent, extent, MAX_MAP_HEADING], dtype=np.float32)
    return low, high


def observation_space(config: CarNavConfig) -> spaces.Dict:
    """The Dict observation space for a given config (``map`` keys if ``config.map``)."""
    s = config.grid.crop_size
    low, high = state_bounds(config)
    obs_low, obs_high = obstacle_bounds()
    keys = {
        "scan": spaces.Box(0.0, config.lidar.max_range, (config.lidar.n_beams,), dtype=np.float32),
        "grid": spaces.Box(0, 255, (1, s, s), dtype=np.uint8),
        "state": spaces.Box(low, high, dtype=np.float32),
        "obstacles": spaces.Box(obs_low, obs_high, dtype=np.float32),
    }
    if config.map is not None:
        m = config.map.size
        keys["map"] = spaces.Box(0, 255, (1, m, m), dtype=np.uint8)
        keys["map_pose"] = spaces.Box(*map_pose_bounds(config), dtype=np.float32)
    return spaces.Dict(keys)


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
    np.maximum(out, low, out=out)  # = np.clip, without its Python-level overhead (3 µs)
    return np.minimum(out, high, out=out)


def goal_in_body_frame(
    pose: np.ndarray, target: tuple[float, float] | np.ndarray
) -> tuple[float, float]:
    """Target position in the body frame (x forward, y left) of ``pose`` = (x, y, θ) [m]."""
    ex, ey, th = float(pose[0]), float(pose[1]), float(pose[2])
    dx, dy = float(target[0]) - ex, float(target[1]) - ey
    c, s = math.cos(th), math.sin(th)
    return c * dx + s * dy, -s * dx + c * dy


def assemble_observation(
    ranges: np.ndarray,
    estimated_pose: np.ndarray,
    crop: np.ndarray,
    target: tuple[float, float] | np.ndarray,
    speed: float,
    steer: float,
    config: CarNavConfig,
    low: np.ndarray,
    high: np.ndarray,
    target_velocity: tuple[float, float] | np.ndarray = (0.0, 0.0),
    obstacles: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The observation dict, from the scan and the perception's pose estimate and crop.

    The env and the hardware adapter both build their observation here, so a
    policy sees the same thing in simulation and on the vehicle.

    Args:
        ranges: Laser ranges [m] (float32, env beam order).
        estimated_pose: Pose (x, y, θ) estimated from GNSS + IMU.
        crop: ``(1, S, S)`` uint8 grid crop from the perception (returned as is).
        target: Target position in the world frame [m].
        speed: Front-axle speed u1 of the last decision [m/s].
        steer: Steering angle φ [rad].
        config: The env config.
        low: Lower ``state`` bounds (:func:`state_bounds`).
        high: Upper ``state`` bounds.
        target_velocity: Target velocity over ground in the world frame [m/s].
        obstacles: The perception's flattened tracked obstacles
            (``PerceptionResult.obstacles``, returned as is); ``None`` gives empty rows.
    """
    if obstacles is None:
        obstacles = np.zeros(OBSTACLE_SLOTS * len(OBSTACLE_FIELDS), dtype=np.float32)
    th = float(estimated_pose[2])
    c, s = math.cos(th), math.sin(th)
    vx, vy = float(target_velocity[0]), float(target_velocity[1])
    state = make_state(
        goal_in_body_frame(estimated_pose, target),
        speed,
        steer,
        speed / config.vehicle.wheelbase * math.sin(steer),
        low,
        high,
        (c * vx + s * vy, -s * vx + c * vy),
    )
    return {"scan": ranges, "grid": crop, "state": state, "obstacles": obstacles}
