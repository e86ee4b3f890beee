"""Bemporad's local incremental planning: axle points, virtual work, driving law (Eqns 13–16).

Implements docs/ALGORITHMS.md §4.1–4.5 as pure scalar functions:

* §4.1/4.2 — :func:`axle_points`, :func:`axle_velocities`: the force application points
  are the front-axle midpoint ``p_f`` (the model's reference point) and the rear-axle
  midpoint ``p_r = p_f − ℓ(cos θ, sin θ)``, with velocities ``v_f = u1(cos β, sin β)`` and
  ``v_r = u1 cos φ (cos θ, sin θ)``, ``β = θ + φ``.
* Eqns 14–15, §4.3 — :func:`generalised_forces`: virtual work gives
  ``F = F_f + F_r`` and ``M_θ = ℓ(F_r,x sin θ − F_r,y cos θ)`` (``M_β = 0``).
* Eqn 16, §4.4 — :func:`desired_velocities`: ``(ẋ_d, ẏ_d) = k_f1 F``, ``θ̇_d = k_f2 M``.
* Eqn 13, §4.5 ([F], the ℓ-explicit least-squares form) — :func:`driving_speed`:
  ``u1 = (ẋ_d cos β + ẏ_d sin β + (α²/ℓ) θ̇_d sin φ) / (1 + (α²/ℓ²) sin² φ)``.
* §4.5/§3.5 — :func:`saturate_speed`, :func:`limit_speed_change`, :func:`brake`: the speed
  limit, the acceleration limit and the emergency braking ramp at ``a_max``.

Every function is frame-agnostic in the sense that rotating the world rotates the points,
velocities and forces and leaves ``M``, ``u1`` unchanged (the policy uses the body frame of
the estimated car centre, where θ = 0 and β = φ).
"""

from __future__ import annotations

import math

Vec2 = tuple[float, float]


def axle_points(centre: Vec2, theta: float, wheelbase: float) -> tuple[Vec2, Vec2]:
    """Front- and rear-axle midpoints of a car whose centre is the wheelbase midpoint.

    Args:
        centre: Car-centre position (x, y) [m].
        theta: Body heading θ [rad].
        wheelbase: ℓ [m].

    Returns:
        ``(p_f, p_r)``, each (x, y) [m]: ``centre ± (ℓ/2)(cos θ, sin θ)``.
    """
    h = 0.5 * wheelbase
    c, s = math.cos(theta), math.sin(theta)
    return (centre[0] + h * c, centre[1] + h * s), (centre[0] - h * c, centre[1] - h * s)


def axle_velocities(u1: float, theta: float, steer: float) -> tuple[Vec2, Vec2]:
    """Velocities of the front- and rear-axle midpoints (§4.1).

    Args:
        u1: Front-axle speed along the front wheels [m/s] (< 0: reverse).
        theta: Body heading θ [rad].
        steer: Steering angle φ [rad] (wheels left > 0).

    Returns:
        ``(v_f, v_r)`` [m/s]: ``u1(cos β, sin β)`` and ``u1 cos φ (cos θ, sin θ)``.
    """
    beta = theta + steer
    vr = u1 * math.cos(steer)
    return (u1 * math.cos(beta), u1 * math.sin(beta)), (
        vr * math.cos(theta),
        vr * math.sin(theta),
    )


def generalised_forces(
    front_force: Vec2, rear_force: Vec2, theta: float, wheelbase: float
) -> tuple[Vec2, float]:
    """Eqns 14–15: total force on the reference point and moment on θ by virtual work.

    A virtual displacement (δx, δy, δθ) moves the rear point by
    ``(δx + ℓ sin θ δθ, δy − ℓ cos θ δθ)``, hence ``M_θ = ℓ(F_r,x sin θ − F_r,y cos θ)``.

    Args:
        front_force: ``F_f`` on the front-axle midpoint.
        rear_force: ``F_r`` on the rear-axle midpoint.
        theta: Body heading θ [rad].
        wheelbase: ℓ [m].

    Returns:
        ``(F, M)`` with ``F = F_f + F_r`` and ``M = M_θ`` [force units × m].
    """
    fx = front_force[0] + rear_force[0]
    fy = front_force[1] + rear_force[1]
    moment = wheelbase * (rear_force[0] * math.sin(theta) - rear_force[1] * math.cos(theta))
    return (fx, fy), moment


def desired_velocities(
    force: Vec2, moment: float, k_f1: float, k_f2: float
) -> tuple[float, float, float]:
    """Eqn 16: quasi-static desired velocities ``(ẋ_d, ẏ_d) = k_f1 F``, ``θ̇_d = k_f2 M``.

    Args:
        force: Total force F.
        moment: Moment M.
        k_f1: Inverse linear damping [m/s per force unit].
        k_f2: Inverse angular damping [rad/s per moment unit].

    Returns:
        ``(ẋ_d [m/s], ẏ_d [m/s], θ̇_d [rad/s])``.
    """
    return k_f1 * force[0], k_f1 * force[1], k_f2 * moment


def driving_speed(
    xd_dot: float,
    yd_dot: float,
    thetad_dot: float,
    theta: float,
    steer: float,
    wheelbase: float,
    theta_weight: float,
) -> float:
    """Eqn 13 (ℓ-explicit): the least-squares front-axle speed for the desired velocities.

    Minimises ``‖g u1 − (ẋ_d, ẏ_d, α θ̇_d)‖²`` with
    ``g = (cos β, sin β, (α/ℓ) sin φ)``, ``β = θ + φ``.

    Args:
        xd_dot: Desired ẋ_d [m/s].
        yd_dot: Desired ẏ_d [m/s].
        thetad_dot: Desired θ̇_d [rad/s].
        theta: Body heading θ [rad].
        steer: Steering angle φ [rad].
        wheelbase: ℓ [m].
        theta_weight: α [m], the length weighting θ against positions.

    Returns:
        u1 [m/s] before saturation.
    """
    beta = theta + steer
    s = math.sin(steer)
    a2 = theta_weight * theta_weight
    num = xd_dot * math.cos(beta) + yd_dot * math.sin(beta) + a2 / wheelbase * thetad_dot * s
    return num / (1.0 + a2 / (wheelbase * wheelbase) * s * s)


def saturate_speed(u1: float, max_speed: float, allow_reverse: bool = True) -> float:
    """Clip u1 to ``[−v_max, v_max]``, or to ``[0, v_max]`` without reverse (§4.5, §4.6).

    Args:
        u1: Speed command [m/s].
        max_speed: v_max [m/s].
        allow_reverse: Whether negative speeds are allowed.

    Returns:
        The saturated speed [m/s].
    """
    low = -max_speed if allow_reverse else 0.0
    return min(max(u1, low), max_speed)


def limit_speed_change(u1: float, previous_speed: float, max_change: float) -> float:
    """Keep u1 within ``max_change`` of the previous speed (``a_max·dt``: an accel limit).

    Args:
        u1: Speed command [m/s].
        previous_speed: Speed applied during the last period [m/s].
        max_change: Largest allowed change [m/s].

    Returns:
        The limited speed command [m/s].
    """
    return min(max(u1, previous_speed - max_change), previous_speed + max_change)


def brake(previous_speed: float, a_max: float, dt: float) -> float:
    """Emergency braking (§3.5): move the speed towards 0 by at most ``a_max·dt``.

    Args:
        previous_speed: Speed applied during the last period [m/s].
        a_max: Maximum deceleration [m/s²].
        dt: Decision period [s].

    Returns:
        The braked speed command [m/s], same sign as ``previous_speed`` or 0.
    """
    step = a_max * dt
    if previous_speed > step:
        return previous_speed - step
    if previous_speed < -step:
        return previous_speed + step
    return 0.0
