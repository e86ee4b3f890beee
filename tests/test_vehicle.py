"""Physics laws of the kinematic car model (docs/ALGORITHMS.md §4.1, Eqn 11)."""

import math

import numpy as np
import pytest

from carnav_env.config import VehicleParams
from carnav_env.vehicle import (
    centre_pose,
    front_axle_dynamics,
    integrate,
    integrate_with_centres,
    rear_axle_point,
    state_from_centre,
    steer_rate_dynamics,
    steering_angle,
)

P = VehicleParams()


def test_eqn11_derivative_by_hand():
    # x_f=(1,2), θ=0.3, β=0.5 (φ=0.2), u1=1.5, u2=0.7
    s = np.array([1.0, 2.0, 0.3, 0.5])
    d = front_axle_dynamics(s, 1.5, 0.7, 0.8)
    assert d == pytest.approx(
        [1.5 * math.cos(0.5), 1.5 * math.sin(0.5), 1.5 / 0.8 * math.sin(0.2), 0.7], abs=1e-15
    )
    # steering-rate input: u2 = φ̇ + θ̇
    d2 = steer_rate_dynamics(s, 1.5, 0.1, 0.8)
    assert d2[3] == pytest.approx(0.1 + 1.5 / 0.8 * math.sin(0.2), abs=1e-15)
    assert d2[3] - d2[2] == pytest.approx(0.1, abs=1e-15)  # φ̇ is exactly the input


@pytest.mark.parametrize("v,t", [(1.0, 3.0), (2.0, 5.0), (-1.5, 2.0)])
def test_straight_drive_moves_v_times_t(v, t):
    s0 = state_from_centre((1.0, -2.0, 0.7), 0.0, P)
    dt = 0.01
    out = integrate(s0, v, 0.0, P.wheelbase, P.max_steer, dt, round(t / dt), True)
    moved = centre_pose(out[-1], P)[:2] - centre_pose(s0, P)[:2]
    assert np.linalg.norm(moved) == pytest.approx(abs(v) * t, rel=1e-12)
    assert math.atan2(moved[1], moved[0]) == pytest.approx(0.7 if v > 0 else 0.7 - math.pi)


@pytest.mark.parametrize("phi", [0.2, -0.4, math.radians(35)])
def test_constant_steering_rear_axle_traces_circle(phi):
    s0 = state_from_centre((0.0, 0.0, 0.0), phi, P)
    radius = P.wheelbase / math.tan(abs(phi))
    # Circle centre lies on the rear axle's normal, to the left for phi > 0.
    rear0 = rear_axle_point(s0, P)
    centre = rear0 + np.array([0.0, math.copysign(radius, phi)])
    out = integrate(s0, 1.0, 0.0, P.wheelbase, P.max_steer, 0.01, 2000, True)
    rear = np.array([rear_axle_point(s, P) for s in out])
    dist = np.linalg.norm(rear - centre, axis=1)
    assert np.max(np.abs(dist - radius)) < 1e-6
    assert np.allclose([steering_angle(s) for s in out], phi, atol=1e-12)


def test_steering_angle_is_clamped_at_the_end_stops():
    s0 = state_from_centre((0.0, 0.0, 0.0), 0.0, P)
    out = integrate(s0, 1.0, P.max_steer_rate, P.wheelbase, P.max_steer, 0.01, 200, True)
    phis = np.array([steering_angle(s) for s in out])
    assert phis.max() == pytest.approx(P.max_steer, abs=1e-12)
    assert np.all(phis <= P.max_steer + 1e-12)
    # It rises at exactly the commanded rate until the stop.
    assert phis[9] == pytest.approx(0.1 * P.max_steer_rate, abs=1e-12)


def test_rk4_converges_at_fourth_order():
    s0 = state_from_centre((0.0, 0.0, 0.0), 0.0, P)

    def end(dt):
        n = round(2.0 / dt)
        return integrate(s0, 2.0, 0.5, P.wheelbase, 1.5, dt, n, True)[-1]

    ref = end(0.0005)
    e1 = np.linalg.norm(end(0.04) - ref)
    e2 = np.linalg.norm(end(0.02) - ref)
    assert 12 < e1 / e2 < 20  # ≈ 2^4


def test_centres_match_states():
    s0 = state_from_centre((3.0, 4.0, 1.0), 0.1, P)
    states, centres = integrate_with_centres(s0, 1.0, 0.3, P.wheelbase, P.max_steer, 0.01, 5, True)
    for s, c in zip(states, centres, strict=True):
        assert np.allclose(centre_pose(s, P), c, atol=1e-14)
    assert np.allclose(centre_pose(s0, P), [3.0, 4.0, 1.0], atol=1e-14)
