"""The simulated vehicle behind the emulators: truth, drives, contacts and raw sensor values.

This is the only part of ``hw/`` that drives the simulator (with the rest of
``hw/emulators``): the Ackermann model of docs/ALGORITHMS.md §4.1
(:mod:`carnav_env.vehicle`), contacts from :mod:`carnav_env.world` (pymunk) and the
sensor models of :mod:`carnav_env.sensors`. The drives behave like the Copley
panels (docs/PROTOCOLS.md §4.4): the steering drive tracks its position command with a
first-order lag and a slew limit, the traction drive tracks its velocity command
with a first-order lag; both hold zero when disabled. A contact stops the car and
latches :attr:`SimPlant.collided`.

All random draws come from the generator passed in (one child stream per sensor).
"""

from __future__ import annotations

import math
import threading

import numpy as np

from carnav_env import sensors
from carnav_env.config import CarNavConfig, LidarConfig
from carnav_env.scenarios import Layout
from carnav_env.vehicle import centre_pose, integrate, state_from_centre, steering_angle
from carnav_env.world import World


class SimPlant:
    """Vehicle truth integrated at ``config.physics_hz`` under the latest drive commands.

    Args:
        config: The env config (vehicle, sensors, physics rate, integrator).
        layout: The world.
        rng: Source of every sensor noise draw.
        steer_tau: Steering drive time constant [s].
        speed_tau: Traction drive time constant [s].
        steer_slew: Steering drive slew limit [rad/s] (default 1.5 × the vehicle limit).
    """

    def __init__(
        self,
        config: CarNavConfig,
        layout: Layout,
        rng: np.random.Generator,
        steer_tau: float = 0.03,
        speed_tau: float = 0.05,
        steer_slew: float | None = None,
    ) -> None:
        for name, v in (("steer_tau", steer_tau), ("speed_tau", speed_tau)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SimPlant.{name}={v!r} must be a finite number > 0")
        self.config = config
        self.layout = layout
        self.walls = layout.walls
        self.geometry = layout.geometry(walls=self.walls)
        self.world = World(config.vehicle)
        self.world.set_layout(layout, walls=self.walls)
        self._rng_lidar, self._rng_gnss, self._rng_imu = rng.spawn(3)
        self.steer_tau = steer_tau
        self.speed_tau = speed_tau
        self.steer_slew = 1.5 * config.vehicle.max_steer_rate if steer_slew is None else steer_slew
        self._lock = threading.RLock()
        self.state = state_from_centre(layout.start, 0.0, config.vehicle)
        self.speed = 0.0
        """Actual front-axle speed u1 [m/s]."""
        self.time = 0.0
        """Plant time [s]."""
        self.enabled = False
        self.steer_command = 0.0
        self.speed_command = 0.0
        self.collided = False
        self.distance_travelled = 0.0
        self._gnss_state: sensors.GnssState | None = None
        self._use_rk4 = config.integrator == "rk4"
        self.world.set_car_pose(*self.pose)

    # ------------------------------------------------------------------ drives
    def set_command(self, steer: float, speed: float) -> None:
        """Latest drive set-points: steering angle [rad], front-axle speed [m/s]."""
        with self._lock:
            self.steer_command = float(steer)
            self.speed_command = float(speed)

    def set_enabled(self, enabled: bool) -> None:
        """Drive enable line."""
        with self._lock:
            self.enabled = bool(enabled)

    # ------------------------------------------------------------------ physics
    @property
    def pose(self) -> np.ndarray:
        """True car-centre pose [x, y, θ]."""
        with self._lock:
            return centre_pose(self.state, self.config.vehicle)

    @property
    def steer(self) -> float:
        """True steering angle φ [rad]."""
        with self._lock:
            return steering_angle(self.state)

    def advance_to(self, t: float) -> None:
        """Integrate physics steps until the plant time reaches ``t``."""
        dt = self.config.physics_dt
        with self._lock:
            while self.time + 0.5 * dt <= t:
                self._step(dt)

    def _step(self, dt: float) -> None:
        veh = self.config.vehicle
        phi = steering_angle(self.state)
        if self.enabled and not self.collided:
            target_phi = min(max(self.steer_command, -veh.max_steer), veh.max_steer)
            target_v = self.speed_command
        else:
            target_phi, target_v = phi, 0.0
        rate = (target_phi - phi) / max(self.steer_tau, dt)
        rate = min(max(rate, -self.steer_slew), self.steer_slew)
        if self.collided:
            self.speed = 0.0
        else:
            self.speed += (target_v - self.speed) * (1.0 - math.exp(-dt / self.speed_tau))
        new = integrate(
            self.state, self.speed, rate, veh.wheelbase, veh.max_steer, dt, 1, self._use_rk4
        )[0]
        pose = centre_pose(new, veh)
        self.world.set_car_pose(*pose)
        if not self.collided and self.world.in_collision():
            self.collided = True
            self.speed = 0.0
        self.distance_travelled += abs(self.speed) * dt
        self.state = new
        self.time += dt

    # ------------------------------------------------------------------ sensors
    def scan(self, lidar: LidarConfig | None = None) -> np.ndarray:
        """A simulated scan at the current pose (no echo = ``max_range``)."""
        cfg = self.config.lidar if lidar is None else lidar
        with self._lock:
            return sensors.lidar_scan(self.pose, self.geometry, cfg, self._rng_lidar)

    def gnss(self) -> sensors.GnssFix:
        """The simulated receiver's fix at the current time."""
        with self._lock:
            fix, self._gnss_state = sensors.gnss_fix(
                self.pose, self.config.gnss, self._gnss_state, self.time, self._rng_gnss
            )
            return fix

    def attitude(self) -> sensors.Attitude:
        """The simulated IMU's roll, pitch and NED yaw."""
        with self._lock:
            return sensors.imu_attitude(self.pose, self.config.imu, self._rng_imu)

    def yaw_rate(self) -> float:
        """True heading rate θ̇ = (u1/ℓ) sin φ [rad/s]."""
        with self._lock:
            return self.speed / self.config.vehicle.wheelbase * math.sin(self.steer)

    def velocity_enu(self) -> tuple[float, float]:
        """Velocity of the car centre (east, north) [m/s] (rear-axle speed along the body)."""
        with self._lock:
            th = float(self.state[2])
            v = self.speed * math.cos(self.steer)
            return v * math.cos(th), v * math.sin(th)

    def distance_to_target(self) -> float:
        """Distance from the true car centre to the layout's target [m]."""
        p = self.pose
        return math.dist((p[0], p[1]), self.layout.target)
