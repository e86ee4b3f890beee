"""The one observation path of the env and the vehicle: perception step + observation dict.

:class:`ObservationBuilder` owns the paper's perception
(:class:`carnav_env.perception.PerceptionPipeline`: pose from GNSS + IMU, Eqns 1–2;
scan to world, Eqns 3–4; occupancy grid and tracks, §2) and the ``state`` bounds,
and turns one set of raw sensor readings plus the vehicle's own speed and steering
into the observation dict of :mod:`carnav_env.observation`. The env
(:class:`carnav_env.env.CarNavEnv`) calls it with its simulated readings, the
hardware adapter (:mod:`hw.adapter`) with the decoded device samples, so a policy
sees the same thing in simulation and on the vehicle.

The target is an argument of every call, not of the builder, so a mission can move
it from waypoint to waypoint; new observation keys go into :meth:`ObservationBuilder.observe`
(and :func:`carnav_env.observation.observation_space`), where both callers get them:
so the optional ``map`` / ``map_pose`` keys (``config.map``, :func:`map_observation`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from carnav_env.config import CarNavConfig
from carnav_env.grid import OccupancyGrid
from carnav_env.observation import assemble_observation, state_bounds
from carnav_env.perception import GridSpec, PerceptionPipeline, PerceptionResult
from carnav_env.sensors import Attitude, GnssFix


def map_observation(
    grid: OccupancyGrid, pose: ArrayLike, size: int
) -> tuple[np.ndarray, np.ndarray]:
    """The ``map`` and ``map_pose`` observation entries (:mod:`carnav_env.observation`).

    Args:
        grid: The global occupancy grid.
        pose: The estimated car-centre pose (x, y, θ) [m, m, rad].
        size: Side M of the window [cells].

    Returns:
        ``(map, map_pose)``: fresh uint8 ``(1, M, M)`` and float32 ``(3,)`` arrays.
    """
    window = np.empty((1, size, size), dtype=np.uint8)
    win = grid.window(pose, size, out=window[0])
    x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    return window, np.array([x - win.x0, y - win.y0, th], dtype=np.float32)


class ObservationBuilder:
    """Perception over a global grid plus the assembly of the observation dict.

    Args:
        config: The env config (sensors, vehicle limits, grid) the policy was trained with.
        spec: Global grid geometry, e.g. ``GridSpec.covering(bounds, config.grid)``.
    """

    def __init__(self, config: CarNavConfig, spec: GridSpec) -> None:
        self.config = config
        self.perception = PerceptionPipeline(config, spec)
        self.state_low, self.state_high = state_bounds(config)
        self.state_low.setflags(write=False)
        self.state_high.setflags(write=False)

    @property
    def spec(self) -> GridSpec:
        """The global grid geometry."""
        return self.perception.spec

    def reset(self, spec: GridSpec | None = None) -> None:
        """Start a new map and drop every track, optionally with a new grid geometry."""
        self.perception.reset(spec)

    def observe(
        self,
        ranges: ArrayLike,
        fix: GnssFix,
        attitude: Attitude,
        *,
        target: tuple[float, float] | np.ndarray,
        speed: float,
        steer: float,
        target_velocity: tuple[float, float] | np.ndarray = (0.0, 0.0),
        integrate: bool = True,
    ) -> tuple[dict[str, np.ndarray], PerceptionResult]:
        """Run one perception step and assemble the observation.

        Args:
            ranges: ``(n_beams,)`` laser ranges [m] in the env's beam order (no echo:
                ``max_range``); a float32 array becomes ``obs["scan"]`` as is (no copy).
            fix: GNSS fix of the antenna (``valid=False`` holds the position, no mapping).
            attitude: IMU roll, pitch and NED yaw [rad].
            target: Target (x east, y north) in the world (tangent-plane) frame [m].
            speed: Front-axle speed u1 of the last decision [m/s].
            steer: Steering angle φ [rad].
            target_velocity: Target velocity over ground in the world frame [m/s].
            integrate: Map this scan into the grid; False when the scan is not new (the
                pose and the crop are still produced, as for a fix that is not valid).

        Returns:
            ``(obs, result)``: the observation dict and the perception step behind it
            (estimated pose, crop, this scan's world points, tracks).

        Raises:
            ValueError: from the perception on malformed readings.
        """
        if not integrate and fix.valid:
            fix = fix._replace(valid=False)
        scan = np.asarray(ranges, dtype=np.float32)
        result = self.perception.step(scan, fix, attitude)
        obs = assemble_observation(
            scan,
            result.pose,
            result.crop,
            target,
            speed,
            steer,
            self.config,
            self.state_low,
            self.state_high,
            target_velocity,
            result.obstacles,
        )
        if self.config.map is not None:
            grid = self.perception.grid
            obs["map"], obs["map_pose"] = map_observation(grid, result.pose, self.config.map.size)
        return obs, result
