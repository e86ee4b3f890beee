"""Local incremental planning (Eqns 13–16): axle points, virtual work, driving law."""

import math

import numpy as np
import pytest

from carnav_env.config import VehicleParams
from carnav_env.vehicle import front_axle_dynamics, rear_axle_point, state_from_centre
from controllers.local_planner import (
    axle_points,
    axle_velocities,
    brake,
    desired_velocities,
    driving_speed,
    generalised_forces,
    saturate_speed,
)


def test_axle_points_hand_values():
    front, rear = axle_points((1.0, 2.0), math.pi / 2, 0.8)
    np.testing.assert_allclose(front, (1.0, 2.4), atol=1e-15)
    np.testing.assert_allclose(rear, (1.0, 1.6), atol=1e-15)
    front, rear = axle_points((0.0, 0.0), 0.0, 0.8)
    assert front == (0.4, 0.0) and rear == (-0.4, 0.0)


def test_axle_points_agree_with_vehicle_model():
    params = VehicleParams()
    rng = np.random.default_rng(0)
    for _ in range(5):
        pose = rng.uniform(-5, 5, 3)
        s = state_from_centre(pose, 0.2, params)
        front, rear = axle_points(pose[:2], pose[2], params.wheelbase)
        np.testing.assert_allclose(front, s[:2], atol=1e-12)
        np.testing.assert_allclose(rear, rear_axle_point(s, params), atol=1e-12)


def test_axle_velocities_are_derivatives_of_the_axle_points():
    # v_f, v_r must equal d/dt of p_f and p_r under Eqn 11 (rear: p_f − ℓ(cos θ, sin θ)).
    params = VehicleParams()
    ell = params.wheelbase
    rng = np.random.default_rng(1)
    for _ in range(10):
        theta, phi, u1 = rng.uniform(-3, 3), rng.uniform(-0.6, 0.6), rng.uniform(-2, 2)
        s = np.array([1.0, -2.0, theta, theta + phi])
        ds = front_axle_dynamics(s, u1, 0.3, ell)
        v_rear_model = ds[:2] + ell * ds[2] * np.array([math.sin(theta), -math.cos(theta)])
        vf, vr = axle_velocities(u1, theta, phi)
        np.testing.assert_allclose(vf, ds[:2], atol=1e-12)
        np.testing.assert_allclose(vr, v_rear_model, atol=1e-12)


def test_generalised_forces_sign_and_sum():
    # A push in +y on the rear of a car pointing along +x turns it clockwise: M = −ℓ F_r,y.
    force, moment = generalised_forces((1.0, 0.5), (0.0, 2.0), 0.0, 0.8)
    assert force == (1.0, 2.5)
    assert moment == pytest.approx(-1.6)
    # Pointing along +y, a push in +x on the rear swings the nose left: counter-clockwise.
    _, moment = generalised_forces((0.0, 0.0), (2.0, 0.0), math.pi / 2, 0.8)
    assert moment == pytest.approx(1.6)


def test_generalised_forces_equal_virtual_work():
    # δW = F_f·δp_f + F_r·δp_r must equal F·(δx, δy) + M δθ for small displacements.
    rng = np.random.default_rng(2)
    ell = 0.8
    for _ in range(10):
        ff, fr = rng.normal(size=(2, 2))
        theta = rng.uniform(-3, 3)
        dx, dy, dth = rng.normal(size=3) * 1e-6
        pf = np.array([0.3, 0.7])
        pr = pf - ell * np.array([math.cos(theta), math.sin(theta)])
        pf2 = pf + (dx, dy)
        pr2 = pf2 - ell * np.array([math.cos(theta + dth), math.sin(theta + dth)])
        work = ff @ (pf2 - pf) + fr @ (pr2 - pr)
        force, moment = generalised_forces(tuple(ff), tuple(fr), theta, ell)
        assert force[0] * dx + force[1] * dy + moment * dth == pytest.approx(work, rel=1e-5)


def test_desired_velocities():
    assert desired_velocities((1.0, -2.0), 0.5, 2.5, 1.0) == (2.5, -5.0, 0.5)


def test_driving_speed_at_zero_steer_is_the_force_projection():
    k_f1 = 2.5
    for beta in (0.0, 0.7, -2.0):
        xd, yd, thd = desired_velocities((1.2, -0.4), 3.0, k_f1, 1.0)
        u1 = driving_speed(xd, yd, thd, beta, 0.0, 0.8, 0.95)
        assert u1 == pytest.approx(k_f1 * (1.2 * math.cos(beta) - 0.4 * math.sin(beta)))


def test_driving_speed_is_the_least_squares_solution():
    rng = np.random.default_rng(3)
    ell, alpha = 0.8, 0.95
    for _ in range(20):
        xd, yd, thd = rng.normal(size=3) * 2
        theta, phi = rng.uniform(-3, 3), rng.uniform(-0.6, 0.6)
        beta = theta + phi
        g = np.array([[math.cos(beta)], [math.sin(beta)], [alpha / ell * math.sin(phi)]])
        target = np.array([xd, yd, alpha * thd])
        u_ls = np.linalg.lstsq(g, target, rcond=None)[0][0]
        assert driving_speed(xd, yd, thd, theta, phi, ell, alpha) == pytest.approx(u_ls, abs=1e-12)


def test_driving_speed_hand_value_with_steer():
    # φ = 30°, θ = 0, β = 30°: num = 1·cos30 + 0 + (0.95²/0.8)·0.5·0.5, den = 1 + (0.95/0.8)²·0.25
    u1 = driving_speed(1.0, 0.0, 0.5, 0.0, math.radians(30), 0.8, 0.95)
    num = math.cos(math.radians(30)) + 0.95**2 / 0.8 * 0.5 * 0.5
    den = 1 + (0.95 / 0.8) ** 2 * 0.25
    assert u1 == pytest.approx(num / den, rel=1e-14)


def test_saturation_and_brake():
    assert saturate_speed(4.8, 2.0) == 2.0
    assert saturate_speed(-4.8, 2.0) == -2.0
    assert saturate_speed(-1.0, 2.0, allow_reverse=False) == 0.0
    assert saturate_speed(1.3, 2.0) == 1.3
    assert brake(2.0, 2.0, 0.05) == pytest.approx(1.9)
    assert brake(-1.0, 2.0, 0.05) == pytest.approx(-0.9)
    assert brake(0.05, 2.0, 0.05) == 0.0
