"""Steering law of the local incremental planner and the mapping to the env's action (Eqn 17).

Implements docs/ALGORITHMS.md §4.6 (Eqn 17, [R]) and the actuation step of §4.7:

* :func:`fold_angle` — ``arcsin(sin δ)/sign(cos δ)``: δ folded into (−π/2, π/2], the angle
  to the nearer of ``β_F`` and ``β_F + π`` (the front wheels align with the *line* of force).
* :func:`steering_law` — Eqn 17,
  ``u2 = −k_β fold(β − β_F) + (u1/‖F‖²) [−F_y  F_x] ∇F (cos β, sin β)ᵀ``,
  ``β_F = atan2(F_y, F_x)``; the second term is the feed-forward ``β̇_F`` along the motion.
  Without reverse the alignment error is ``wrap(β − β_F)`` itself (no folding), so the
  wheels always turn towards the force.
* :func:`steer_rate` — ``φ̇ = u2 − θ̇ = u2 − (u1/ℓ) sin φ``, clipped to ``±φ̇_max``.
* :func:`to_action` — the normalised action of ``CarNav-v0``:
  ``action = (u1/v_max, φ̇/φ̇_max)`` clipped to [−1, 1], float32.

Sign conventions (ENU-planar, §1.3): angles counter-clockwise, φ > 0 = wheels left, so a
force to the left of the wheels gives u2 > 0 (turn left).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.geometry import wrap_angle


def fold_angle(delta: float) -> float:
    """Fold an angle into (−π/2, π/2]: ``arcsin(sin δ)/sign(cos δ)`` of Eqn 17.

    Args:
        delta: Angle [rad], any value.

    Returns:
        The angle between the direction δ and the nearer end of the line at angle 0 [rad].
    """
    fold = -wrap_angle(-delta)  # wrap to (−π, π]
    if fold > 0.5 * math.pi:
        fold -= math.pi
    elif fold <= -0.5 * math.pi:
        fold += math.pi
    return fold


def steering_law(
    wheel_direction: float,
    force: tuple[float, float],
    jacobian: ArrayLike,
    u1: float,
    k_beta: float,
    *,
    allow_reverse: bool = True,
    feedforward: bool = True,
    min_force: float = 1e-6,
    heading: float | None = None,
) -> float:
    """Eqn 17: the rate u2 = β̇ of the absolute front-wheel direction.

    Args:
        wheel_direction: β = θ + φ [rad].
        force: Total force F of Eqn 15.
        jacobian: ∇F of Eqn 18, ``(2, 2)``, rows = force components, columns = x, y.
        u1: Front-axle speed command [m/s].
        k_beta: Alignment gain k_β [1/s].
        allow_reverse: Fold the alignment error (the wheels may align with −F and the car
            reverse); without it the error is ``wrap(β − β_F)``.
        feedforward: Include the ``β̇_F`` feed-forward term.
        min_force: Below ``‖F‖ < min_force`` the direction β_F is undefined (at the goal):
            both terms are 0.
        heading: Body heading θ [rad]. If given (with ``allow_reverse``), forwards or
            backwards is decided by the body axis, ``cos(θ − β_F) ≥ 0``, instead of by the
            wheels, and the error is β − β_F or β − β_F − π accordingly. The wheels stay
            within ±φ_max of the body, so the wheel-based fold can pick an alignment the
            steering cannot reach (force ahead of the body, behind the wheels) and stall.

    Returns:
        u2 [rad/s].
    """
    fx, fy = float(force[0]), float(force[1])
    f2 = fx * fx + fy * fy
    if f2 < min_force * min_force:
        return 0.0
    beta_f = math.atan2(fy, fx)
    delta = wheel_direction - beta_f
    if not allow_reverse:
        error = -wrap_angle(-delta)
    elif heading is None:
        error = fold_angle(delta)
    else:
        backwards = math.cos(heading - beta_f) < 0.0
        error = -wrap_angle(-(delta - math.pi if backwards else delta))
    u2 = -k_beta * error
    if feedforward:
        j = np.asarray(jacobian, dtype=np.float64)
        if j.shape != (2, 2):
            raise ValueError(f"jacobian must be 2x2, got shape {j.shape}")
        cb, sb = math.cos(wheel_direction), math.sin(wheel_direction)
        dfx = j[0, 0] * cb + j[0, 1] * sb
        dfy = j[1, 0] * cb + j[1, 1] * sb
        u2 += u1 * (-fy * dfx + fx * dfy) / f2
    return u2


def steer_rate(
    u2: float, u1: float, steer: float, wheelbase: float, max_steer_rate: float
) -> float:
    """Steering-angle rate ``φ̇ = u2 − (u1/ℓ) sin φ``, clipped to ``±φ̇_max`` (§4.1, §4.6).

    Args:
        u2: Rate of the absolute front-wheel direction β̇ [rad/s].
        u1: Front-axle speed command [m/s].
        steer: Current steering angle φ [rad].
        wheelbase: ℓ [m].
        max_steer_rate: φ̇_max [rad/s].

    Returns:
        φ̇ [rad/s].
    """
    rate = u2 - u1 / wheelbase * math.sin(steer)
    return min(max(rate, -max_steer_rate), max_steer_rate)


def to_action(u1: float, phi_dot: float, max_speed: float, max_steer_rate: float) -> NDArray:
    """The env's normalised action ``(u1/v_max, φ̇/φ̇_max)``, clipped to [−1, 1].

    Args:
        u1: Front-axle speed [m/s].
        phi_dot: Steering-angle rate [rad/s].
        max_speed: v_max [m/s].
        max_steer_rate: φ̇_max [rad/s].

    Returns:
        ``(2,)`` float32 action.
    """
    a = np.array([u1 / max_speed, phi_dot / max_steer_rate], dtype=np.float32)
    return np.clip(a, -1.0, 1.0, out=a)
