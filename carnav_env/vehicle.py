"""Kinematic car model with the front-axle midpoint as reference point (ALGORITHMS §4.1, Eqn 11).

State ``s = [x, y, θ, β]``: front-axle midpoint (x, y) [m], body heading θ [rad],
absolute front-wheel direction β = θ + φ [rad] (φ: steering angle, left > 0).

Eqn 11::

    ẋ = u1 cos β,   ẏ = u1 sin β,   θ̇ = (u1/ℓ) sin(β − θ),   β̇ = u2

with u1 the front-axle speed [m/s] and u2 = β̇ [rad/s]. The steering motor sets
the steering-angle rate φ̇ = u2 − θ̇; :func:`steer_rate_dynamics` takes φ̇ as input
(the env's action) so that φ stays exactly constant when φ̇ = 0.

The dynamics are pure functions; integrators are separate. Both are compiled
with numba and remain callable from Python (tests call them directly).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env.config import VehicleParams
from carnav_env.geometry import wrap_angle

X, Y, THETA, BETA = 0, 1, 2, 3


@numba.njit(cache=True)
def front_axle_dynamics(state, u1, u2, wheelbase):
    """Eqn 11: time derivative of [x, y, θ, β] for inputs u1 [m/s], u2 = β̇ [rad/s]."""
    out = np.empty(4)
    beta = state[3]
    out[0] = u1 * math.cos(beta)
    out[1] = u1 * math.sin(beta)
    out[2] = u1 / wheelbase * math.sin(beta - state[2])
    out[3] = u2
    return out


@numba.njit(cache=True)
def steer_rate_dynamics(state, u1, steer_rate, wheelbase):
    """Eqn 11 driven by the steering-angle rate φ̇: u2 = φ̇ + θ̇ = φ̇ + (u1/ℓ) sin φ."""
    u2 = steer_rate + u1 / wheelbase * math.sin(state[3] - state[2])
    return front_axle_dynamics(state, u1, u2, wheelbase)


@numba.njit(cache=True)
def rk4_step(state, u1, steer_rate, wheelbase, dt):
    """One classical Runge–Kutta step of :func:`steer_rate_dynamics` at constant inputs."""
    k1 = steer_rate_dynamics(state, u1, steer_rate, wheelbase)
    k2 = steer_rate_dynamics(state + 0.5 * dt * k1, u1, steer_rate, wheelbase)
    k3 = steer_rate_dynamics(state + 0.5 * dt * k2, u1, steer_rate, wheelbase)
    k4 = steer_rate_dynamics(state + dt * k3, u1, steer_rate, wheelbase)
    return state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@numba.njit(cache=True)
def euler_step(state, u1, steer_rate, wheelbase, dt):
    """One explicit Euler step of :func:`steer_rate_dynamics`."""
    return state + dt * steer_rate_dynamics(state, u1, steer_rate, wheelbase)


@numba.njit(cache=True)
def _clamp_steer(state, max_steer):
    phi = state[3] - state[2]
    if phi > max_steer:
        state[3] = state[2] + max_steer
    elif phi < -max_steer:
        state[3] = state[2] - max_steer


@numba.njit(cache=True)
def integrate(state, u1, steer_rate, wheelbase, max_steer, dt, n_steps, use_rk4):
    """Integrate ``n_steps`` steps of length ``dt`` at constant (u1, φ̇).

    The steering angle is clamped to ±max_steer after every step (the steering
    actuator's end stops). Returns the ``(n_steps, 4)`` states after each step.
    """
    out = np.empty((n_steps, 4))
    s = state.copy()
    for k in range(n_steps):
        if use_rk4:
            s = rk4_step(s, u1, steer_rate, wheelbase, dt)
        else:
            s = euler_step(s, u1, steer_rate, wheelbase, dt)
        _clamp_steer(s, max_steer)
        for j in range(4):  # not out[k] = s: numba's row-assignment overload costs ~4 s to compile
            out[k, j] = s[j]
    return out


def centre_pose(state: NDArray[np.float64], params: VehicleParams) -> NDArray[np.float64]:
    """Car-centre (wheelbase midpoint) pose [x, y, θ] of a model state."""
    th = float(state[THETA])
    h = 0.5 * params.wheelbase
    return np.array([state[X] - h * math.cos(th), state[Y] - h * math.sin(th), th])


def rear_axle_point(state: NDArray[np.float64], params: VehicleParams) -> NDArray[np.float64]:
    """Rear-axle midpoint p_r = p_f − ℓ(cos θ, sin θ) [m]."""
    th = float(state[THETA])
    return np.array(
        [state[X] - params.wheelbase * math.cos(th), state[Y] - params.wheelbase * math.sin(th)]
    )


def steering_angle(state: NDArray[np.float64]) -> float:
    """Steering angle φ = β − θ [rad], wrapped to [-π, π)."""
    return wrap_angle(float(state[BETA] - state[THETA]))


def state_from_centre(
    pose: NDArray[np.float64] | tuple[float, float, float],
    steer: float,
    params: VehicleParams,
) -> NDArray[np.float64]:
    """Model state for a car-centre pose (x, y, θ) and steering angle φ."""
    x, y, th = (float(v) for v in pose)
    h = 0.5 * params.wheelbase
    return np.array([x + h * math.cos(th), y + h * math.sin(th), th, th + steer])


@numba.njit(cache=True)
def integrate_with_centres(state, u1, steer_rate, wheelbase, max_steer, dt, n_steps, use_rk4):
    """:func:`integrate`, also returning the ``(n_steps, 3)`` car-centre poses [x, y, θ]."""
    states = integrate(state, u1, steer_rate, wheelbase, max_steer, dt, n_steps, use_rk4)
    centres = np.empty((n_steps, 3))
    h = 0.5 * wheelbase
    for k in range(n_steps):
        th = states[k, 2]
        centres[k, 0] = states[k, 0] - h * math.cos(th)
        centres[k, 1] = states[k, 1] - h * math.sin(th)
        centres[k, 2] = th
    return states, centres
