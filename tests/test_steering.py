"""Steering law (Eqn 17), φ̇ conversion and the normalised action."""

import math

import numpy as np
import pytest

from carnav_env.config import VehicleParams
from carnav_env.vehicle import integrate
from controllers.potential_field import attractive_force, repulsive_force, repulsive_jacobian
from controllers.steering import fold_angle, steer_rate, steering_law, to_action

ZERO_JAC = np.zeros((2, 2))


@pytest.mark.parametrize(
    "delta, expected",
    [
        (0.3, 0.3),
        (2.0, 2.0 - math.pi),
        (-2.0, math.pi - 2.0),
        (math.pi / 2, math.pi / 2),
        (-math.pi / 2, math.pi / 2),
        (math.pi, 0.0),
        (2 * math.pi + 0.1, 0.1),
    ],
)
def test_fold_angle_values(delta, expected):
    assert fold_angle(delta) == pytest.approx(expected, abs=1e-12)


def test_fold_equals_arcsin_sin_over_sign_cos():
    for delta in np.random.default_rng(0).uniform(-10, 10, 200):
        printed = math.asin(math.sin(delta)) / math.copysign(1.0, math.cos(delta))
        assert fold_angle(delta) == pytest.approx(printed, abs=1e-9)


def test_force_to_the_left_turns_the_wheels_left():
    # β = 0, F at 45° left: u2 = −k_β (0 − π/4) = +π/4 (CCW = left in the ENU frame)
    assert steering_law(0.0, (1.0, 1.0), ZERO_JAC, 1.0, 1.0) == pytest.approx(math.pi / 4)
    assert steering_law(0.0, (1.0, -1.0), ZERO_JAC, 1.0, 2.0) == pytest.approx(-math.pi / 2)


def test_force_behind_folds_only_with_reverse():
    f = (-1.0, 0.1)  # behind, slightly left
    beta_f = math.atan2(0.1, -1.0)
    # fold: align with −F (pointing ahead, slightly right), so the wheels turn right
    u_rev = steering_law(0.0, f, ZERO_JAC, -1.0, 1.0, allow_reverse=True)
    assert u_rev == pytest.approx(beta_f - math.pi, abs=1e-12)
    assert u_rev < 0
    # no reverse: turn all the way towards the force, to the left
    u_fwd = steering_law(0.0, f, ZERO_JAC, 0.0, 1.0, allow_reverse=False)
    assert u_fwd == pytest.approx(beta_f)


def test_zero_force_gives_zero_rate():
    assert steering_law(0.4, (0.0, 0.0), np.eye(2), 2.0, 1.0) == 0.0


def test_feedforward_equals_rate_of_force_direction_along_motion():
    # Field: attraction to (8, 5) + one repulsive disc; v fixed. The feed-forward term must
    # equal dβ_F/dt when the front point moves at u1(cos β, sin β).
    v = np.array([1.0, 0.3])
    centre, radius, rb = np.array([3.0, 1.5]), 0.8, 0.5
    rep = dict(eta=2.0, rho_0=3.0, a_max=2.0)

    def field(p):
        f_att = attractive_force(p, v, (8.0, 5.0), alpha_p=0.1, alpha_v=0.05)
        return f_att + repulsive_force(p, v, centre, radius, rb, **rep)[0]

    p = np.array([0.5, 0.2])
    beta, u1, dt = 0.4, 1.5, 1e-6
    jac = -0.2 * np.eye(2) + repulsive_jacobian(p, v, centre, radius, rb, **rep)
    f = field(p)
    ff = steering_law(beta, f, jac, u1, 1.0) - steering_law(
        beta, f, jac, u1, 1.0, feedforward=False
    )
    step = u1 * dt * np.array([math.cos(beta), math.sin(beta)])
    f_plus, f_minus = field(p + step), field(p - step)
    dbeta = (math.atan2(f_plus[1], f_plus[0]) - math.atan2(f_minus[1], f_minus[0])) / (2 * dt)
    assert abs(ff) > 0.01  # the repulsion makes it non-trivial
    assert ff == pytest.approx(dbeta, rel=1e-6)


def test_steer_rate_removes_the_heading_rate():
    # u2 = θ̇ = (u1/ℓ) sin φ means the wheels keep their angle to the body: φ̇ = 0
    u1, phi, ell = 1.5, 0.3, 0.8
    assert steer_rate(u1 / ell * math.sin(phi), u1, phi, ell, 1.5) == pytest.approx(0.0)
    assert steer_rate(5.0, 0.0, 0.0, ell, 1.5) == 1.5
    assert steer_rate(-5.0, 0.0, 0.0, ell, 1.5) == -1.5


def test_steer_rate_through_the_vehicle_model_gives_beta_rate_u2():
    params = VehicleParams()
    u1, phi, u2, dt = 1.2, 0.2, 0.4, 1e-3
    rate = steer_rate(u2, u1, phi, params.wheelbase, params.max_steer_rate)
    s0 = np.array([0.0, 0.0, 0.5, 0.5 + phi])
    s1 = integrate(s0, u1, rate, params.wheelbase, params.max_steer, dt, 1, True)[-1]
    assert (s1[3] - s0[3]) / dt == pytest.approx(u2, rel=1e-3)


def test_to_action_normalises_and_clips():
    a = to_action(1.0, -0.75, 2.0, 1.5)
    assert a.dtype == np.float32 and a.shape == (2,)
    np.testing.assert_allclose(a, [0.5, -0.5])
    np.testing.assert_array_equal(to_action(3.0, 9.0, 2.0, 1.5), [1.0, 1.0])
    np.testing.assert_array_equal(to_action(-3.0, -9.0, 2.0, 1.5), [-1.0, -1.0])
