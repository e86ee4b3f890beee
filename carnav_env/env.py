"""``CarNav-v0``: a car-like robot reaching a goal among obstacles with lidar, GNSS and IMU.

The env is a thin composition of pure parts: the kinematic car model
(:mod:`carnav_env.vehicle`), the pymunk world for contacts (:mod:`carnav_env.world`),
the simulated sensors (:mod:`carnav_env.sensors`) and the observation builder
(:mod:`carnav_env.observe`: the paper's perception and the observation dict), which
turns those readings into the observation exactly as the hardware adapter does on
the vehicle.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np

from carnav_env import sensors
from carnav_env.action import action_space, decode_action
from carnav_env.config import CarNavConfig, from_dict
from carnav_env.geometry import wrap_angle
from carnav_env.missions.progress import MissionProgress
from carnav_env.observation import observation_space
from carnav_env.observe import ObservationBuilder
from carnav_env.perception import GridSpec, PerceptionPipeline
from carnav_env.render import render_top_down
from carnav_env.reward import TERMS, reward_terms, total_reward
from carnav_env.scenarios import Layout, Scenario, make_scenario
from carnav_env.vehicle import integrate_with_centres, state_from_centre
from carnav_env.world import World


class CarNavEnv(gym.Env):
    """Navigate an Ackermann ATV (1.2 m × 0.8 m) to a target among obstacles, fixed or moving.

    ## Description
    Re-enacts Boonyarak & Prempraneerach's electric ATV: a 180° laser, GNSS and
    IMU feed an occupancy grid (docs/ALGORITHMS.md §2) from which a policy must steer to the
    target. The world frame is planar: x east, y north, heading counter-clockwise
    from +x. The car follows the kinematic model of docs/ALGORITHMS.md §4.1 (front-axle
    reference point), integrated with RK4 at ``physics_hz``; the policy acts at
    ``decision_hz`` and each action is held over the physics steps in between.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``

    | index | meaning | physical value |
    |---|---|---|
    | 0 | front-axle speed command u1 | ``action[0] · max_speed`` [m/s]; < 0 reverses |
    | 1 | steering-angle rate φ̇ | ``action[1] · max_steer_rate`` [rad/s] |

    A planner's u2 = β̇ converts as φ̇ = u2 − θ̇. The steering angle is held within
    ±``max_steer`` by the actuator's end stops. A NaN or infinite action raises
    ``ValueError``.

    ## Observation Space
    ``Dict`` with four keys; see :mod:`carnav_env.observation` for the layouts.

    | key | shape, dtype | meaning |
    |---|---|---|
    | ``scan`` | ``(n_beams,)`` float32 | laser ranges [m], beam 0 at −fov/2 (right) |
    | ``grid`` | ``(1, 64, 64)`` uint8 | egocentric crop of the occupancy-probability map |
    | ``state`` | ``(10,)`` float32 | goal, target velocity, speed, steering angle, yaw rate |
    | ``obstacles`` | ``(48,)`` float32 | 8 nearest tracks × (x, y, vx, vy, radius, valid) |

    ``state`` entries are in :data:`~carnav_env.observation.STATE_FIELDS` order,
    ``obstacles`` rows in :data:`~carnav_env.observation.OBSTACLE_FIELDS` order (body
    frame of the estimated pose, nearest first, empty rows all 0).

    The grid, the tracks and the goal coordinates use the pose *estimated* from
    GNSS + IMU and the scans, never the ground truth.

    ## Rewards
    Weighted named terms ``progress``, ``collision``, ``goal``, ``time`` and
    ``smoothness`` (:class:`carnav_env.config.RewardConfig`); the unweighted values
    are in ``info["reward_terms"]``.

    ## Starting State
    The scenario's start pose with zero steering angle and zero speed.

    ## Episode End
    ``terminated`` when the car centre is within ``goal_tolerance`` of the target
    (unless ``config.terminate_on_goal`` is False, for following a moving target)
    or the footprint touches an obstacle; ``truncated`` by ``max_episode_steps``
    (1200 decisions = 60 s for ``CarNav-v0``).

    A ``mission`` scenario (docs/ALGORITHMS.md §5.5) is a list of waypoints: the goal
    is the active waypoint, which moves on when the car centre comes within its
    acceptance radius; the episode terminates when the last one is reached, on a
    collision, or when the estimated car centre leaves the geofence (less than the
    layout's ``fence_margin`` inside it); it is truncated at the layout's
    ``time_limit``, which scales with the mission's length (make the env with
    ``max_episode_steps=-1`` so the registered step limit does not cut it short).
    The GNSS tangent plane is the mission's (its origin replaces ``config.gnss``'s),
    and the ``goal`` reward term is paid once per waypoint reached.

    ## Arguments
    ``gymnasium.make("CarNav-v0", scenario="paper", config=CarNavConfig(...),
    scenario_options={...}, render_mode="rgb_array")``. ``scenario`` is a name in
    :data:`carnav_env.scenarios.SCENARIOS` or any object with ``sample(rng)``;
    ``scenario_options`` are the named scenario's dataclass fields (e.g.
    ``{"difficulty": 0.8}`` for ``random``); ``config`` may also be a nested dict.

    ## Info
    ``pose`` [x, y, θ] true car centre, ``estimated_pose`` (GNSS + IMU),
    ``steer`` [rad], ``speed`` [m/s], ``collision``, ``goal_reached``,
    ``distance_to_goal`` [m], ``target`` (its position now, for moving targets),
    ``sim_time`` [s], ``reward_terms``; ``waypoint_index`` (the active waypoint; the
    number of waypoints once all are reached), ``waypoints``, ``mission_complete`` and
    ``geofence_breach`` (a single target is a mission of one waypoint without a fence);
    for a mission also ``distance_along`` (route covered) and ``distance_left`` [m].

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        scenario: str | Scenario = "paper",
        config: CarNavConfig | dict[str, Any] | None = None,
        scenario_options: dict[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        """Build the env; see the class docstring for the arguments."""
        if config is None:
            config = CarNavConfig()
        elif isinstance(config, dict):
            config = from_dict(CarNavConfig, config)
        elif not isinstance(config, CarNavConfig):
            raise ValueError(f"config must be a CarNavConfig or a dict, got {config!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported; use one of "
                f"{self.metadata['render_modes']} or None"
            )
        if isinstance(scenario, str):
            self.scenario: Scenario = make_scenario(scenario, **(scenario_options or {}))
            self.scenario_name = scenario
        elif hasattr(scenario, "sample"):
            if scenario_options:
                raise ValueError("scenario_options only apply to a scenario given by name")
            self.scenario = scenario
            self.scenario_name = type(scenario).__name__
        else:
            raise ValueError(f"scenario must be a name or have sample(rng), got {scenario!r}")
        self.config = config
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(config.decision_hz))}
        self.observation_space = observation_space(config)
        self.action_space = action_space()

        self._world = World(config.vehicle)
        self.layout: Layout | None = None
        self.observer: ObservationBuilder | None = None
        """Perception + observation assembly (made at the first reset, which gives the grid)."""
        self.last_scan_points = np.zeros((0, 2))
        self._use_rk4 = config.integrator == "rk4"
        v = config.vehicle
        self._max_dv = v.max_accel * config.dt if math.isfinite(v.max_accel) else None

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Sample a layout from the scenario and place the car at its start pose."""
        super().reset(seed=seed)
        cfg = self.config
        layout = self.scenario.sample(self.np_random)
        self.layout = layout
        self._walls = layout.walls
        self._episode_config = self._config_for(layout)
        self._mission = None if layout.mission is None else MissionProgress(layout.mission)
        self._world.set_layout(layout, walls=self._walls)
        self._static_geometry = layout.geometry(walls=self._walls)
        self._geometry = layout.geometry_at(0.0, self._static_geometry)
        self._dynamic = layout.is_dynamic
        self._target = layout.target_at(0.0)

        spec = GridSpec.covering(layout.bounds, cfg.grid)
        if self.observer is None or self.observer.config != self._episode_config:
            self.observer = ObservationBuilder(self._episode_config, spec)
        else:
            self.observer.reset(spec)
        self._gnss_state: sensors.GnssState | None = None

        self._vstate = state_from_centre(layout.start, 0.0, cfg.vehicle)
        self._pose = np.asarray(layout.start, dtype=np.float64)
        self._world.set_car_pose(*self._pose)
        self._speed = 0.0
        self._steer = 0.0
        self._sim_time = 0.0
        self._prev_action = (0.0, 0.0)
        self._distance = float(math.dist(self._pose[:2], self._target))
        self._collision = self._world.in_collision()
        self._breach = False
        if self._mission is None:
            self._goal = self._distance <= cfg.goal_tolerance
        else:
            self._goal = False
            if self._advance_mission(*self._pose[:2].tolist()):  # it starts on waypoint 0
                self._distance = float(math.dist(self._pose[:2], self._target))
        obs = self._observe()
        if self._mission is not None:
            self._breach = self._mission_breach()
        info = self._info(dict.fromkeys(TERMS, 0.0))
        return obs, info

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Hold the action over ``substeps`` physics steps, sense, perceive and observe."""
        if self.layout is None:
            raise RuntimeError("call reset() before step()")
        cfg = self.config
        veh = cfg.vehicle
        u1, steer_rate = decode_action(action, veh)
        if self._mission is not None:  # the active leg's speed limit
            u1 = self._mission.limit_speed(u1)
        if self._max_dv is not None:
            u1 = min(max(u1, self._speed - self._max_dv), self._speed + self._max_dv)

        states, centres = integrate_with_centres(
            self._vstate,
            u1,
            steer_rate,
            veh.wheelbase,
            veh.max_steer,
            cfg.physics_dt,
            cfg.substeps,
            self._use_rk4,
        )
        if self._dynamic:
            times = self._sim_time + cfg.physics_dt * np.arange(1, cfg.substeps + 1)
            k = self._world.first_collision(centres, self.layout.mover_centres(times))
        else:
            k = self._world.first_collision(centres, sweep=abs(u1) * cfg.dt)
        if k >= 0:
            self._collision = True
        else:
            k = cfg.substeps - 1
        vstate = states[k]
        turns = round(float(vstate[2]) / (2 * math.pi))
        if turns:  # keep θ (and β with it) bounded; φ = β − θ is unchanged
            vstate[2:] -= 2 * math.pi * turns
        self._vstate = vstate.copy()
        theta, beta = vstate[2:].tolist()
        cx, cy, _ = centres[k].tolist()
        self._pose = np.array([cx, cy, theta])
        self._sim_time += (k + 1) * cfg.physics_dt
        self._speed = u1
        self._steer = wrap_angle(beta - theta)

        prev_distance = self._distance
        if self._dynamic:
            self._target = self.layout.target_at(self._sim_time)
            self._geometry = self.layout.geometry_at(self._sim_time, self._static_geometry)
        self._distance = math.hypot(cx - self._target[0], cy - self._target[1])
        if self._mission is None:
            self._goal = self._distance <= cfg.goal_tolerance and not self._collision
            reached = self._goal
        else:
            reached = not self._collision and self._advance_mission(cx, cy)
            self._goal = self._mission.complete

        obs = self._observe()
        act = (u1 / veh.max_speed, steer_rate / veh.max_steer_rate)
        terms = reward_terms(
            prev_distance,
            self._distance,
            self._collision,
            reached,
            (k + 1) * cfg.physics_dt,
            act,
            self._prev_action,
            cfg.reward.stall_speed,
        )
        self._prev_action = act
        reward = total_reward(terms, cfg.reward)
        terminated = self._collision or (self._goal and cfg.terminate_on_goal)
        if self._mission is not None:
            self._breach = self._mission_breach()
            if reached:  # progress counts to the waypoint reached, then to the next one
                self._distance = math.dist((cx, cy), self._target)
            terminated = terminated or self._breach
        limit = self.layout.time_limit
        truncated = limit is not None and not terminated and self._sim_time >= limit
        return obs, reward, terminated, truncated, self._info(terms)

    def render(self) -> np.ndarray | None:
        """Top-down RGB image of the world, the car, its beams and the target."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; nothing to render")
            return None
        if self.layout is None:
            raise RuntimeError("call reset() before render()")
        return render_top_down(
            self.layout,
            self._pose,
            self._steer,
            self.last_scan_points,
            self.config,
            walls=self._walls,
            t=self._sim_time,
        )

    @property
    def perception(self) -> PerceptionPipeline | None:
        """The perception pipeline (grid, tracker) behind the observations; None before reset."""
        return None if self.observer is None else self.observer.perception

    # ---------------------------------------------------------------- internals
    def _config_for(self, layout: Layout) -> CarNavConfig:
        """The env config with the GNSS tangent plane at the mission's origin, if any."""
        if layout.mission is None:
            return self.config
        o = layout.mission.origin_point
        gnss = dataclasses.replace(
            self.config.gnss, origin_lat_deg=o.lat, origin_lon_deg=o.lon, origin_h=o.height
        )
        return dataclasses.replace(self.config, gnss=gnss)

    def _advance_mission(self, x: float, y: float) -> bool:
        """Pass the active waypoint if (x, y) reached it; the target becomes the next one."""
        reached = self._mission.update(x, y, self._sim_time)
        if reached:
            self._target = np.asarray(self._mission.target, dtype=np.float64)
        return reached

    def _mission_breach(self) -> bool:
        """Whether the estimated car centre lies less than the margin inside the fence."""
        x, y = float(self._estimated_pose[0]), float(self._estimated_pose[1])
        return self._mission.clearance(x, y) < self.layout.fence_margin

    def _observe(self) -> dict[str, np.ndarray]:
        cfg = self.config
        rng = self.np_random
        ranges = sensors.lidar_scan(self._pose, self._geometry, cfg.lidar, rng)
        fix, self._gnss_state = sensors.gnss_fix(
            self._pose, self._episode_config.gnss, self._gnss_state, self._sim_time, rng
        )
        attitude = sensors.imu_attitude(self._pose, cfg.imu, rng)
        target_velocity = (
            self.layout.target_velocity_at(self._sim_time) if self._dynamic else (0.0, 0.0)
        )
        obs, result = self.observer.observe(
            ranges,
            fix,
            attitude,
            target=self._target,
            speed=self._speed,
            steer=self._steer,
            target_velocity=target_velocity,
        )
        self._estimated_pose = result.pose
        self.last_scan_points = result.points
        return obs

    def _info(self, terms: dict[str, float]) -> dict[str, Any]:
        info = {
            "pose": self._pose.copy(),
            "estimated_pose": self._estimated_pose,  # a fresh array from the perception
            "steer": self._steer,
            "speed": self._speed,
            "collision": self._collision,
            "goal_reached": self._goal,
            "distance_to_goal": self._distance,
            "target": np.array(self._target, dtype=np.float64),  # a copy
            "sim_time": self._sim_time,
            "reward_terms": terms,
        }
        m = self._mission
        if m is None:
            info.update(
                waypoint_index=int(self._goal),
                waypoints=1,
                mission_complete=self._goal,
                geofence_breach=False,
            )
        else:
            x, y = float(self._pose[0]), float(self._pose[1])
            info.update(
                waypoint_index=m.index,
                waypoints=m.n,
                mission_complete=m.complete,
                geofence_breach=self._breach,
                distance_along=m.distance_along(x, y),
                distance_left=m.distance_left(x, y),
            )
        return info
