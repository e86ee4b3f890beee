"""Ge & Cui potential field: attractive and repulsive forces, their Jacobian (Eqns 5–10, 18).

Implements docs/ALGORITHMS.md §3 (and the grid obstacles of §2.4 B) as pure functions:

* Eqns 5–8, §3.2 — :func:`attractive_potential`, :func:`attractive_force`,
  :func:`attractive_jacobian`:
  ``U_att = α_p‖p_tar − p‖^m + α_v‖v_tar − v‖^n``,
  ``F_att = mα_p‖p_tar − p‖^(m−1) n_RT + nα_v‖v_tar − v‖^(n−1) n_VRT``.
* Eqn 9 (un-squared middle branch, the [F] fix of §3.3) — :func:`repulsive_potential`:
  ``U_rep = η(1/(ρ_s − ρ_m) − 1/ρ_0)`` for ``0 < ρ_s − ρ_m < ρ_0`` and ``v_RO > 0``,
  with ``ρ_m = v_RO²/(2a_max)``.
* Eqn 10, §3.4 — :func:`repulsive_force`:
  ``F_rep1 = −η/(ρ_s − ρ_m)² (1 + v_RO/a_max) n_RO`` and
  ``F_rep2 = η v_RO v_RO⊥ / (d_RO a_max (ρ_s − ρ_m)²) n_RO⊥`` — with the line-of-sight
  distance ``d_RO`` (not the clearance) in ``F_rep2``, the review's correction.
* §3.5 — the "not defined" branch (``ρ_s − ρ_m ≤ ε``, floor ε) and contact (``ρ_s ≤ 0``)
  return the bounded maximal repulsion ``−F_max n_RO`` (potential ``η(1/ε − 1/ρ_0)``); only
  while closing in (``v_RO > 0``) is that the emergency status, since braking cannot help a
  car that is already receding. The magnitude of every repulsion is capped at ``F_max``.
* Eqn 18, §3.6 — :func:`repulsive_jacobian` (analytic, one disc) and
  :func:`central_difference_jacobian` (what the policy uses on grid obstacles).
* §2.4 B — :func:`cluster_repulsion`: one force term per obstacle cluster and per
  application point, from the cluster's nearest cell treated as a disc of radius c/2, so
  ``ρ_s = d_RO − c/2 − r_b``. A compiled kernel over many points at once (the nominal
  points and the finite-difference stencil of the Jacobian); it also sums the potentials.
* §3.5 (recommended option) — :func:`controllers.speed_governor.speed_governor`: the
  speeds from which braking at ``a_max`` stops short of every obstacle ahead (or behind,
  for reverse).
* §6.4 (GNRON) — :func:`goal_fade`: the force of the potential ``min(1, ρ_g/R)^k·U_rep``,
  which vanishes at the goal.

Obstacles are static (``v_obs = 0``) unless :func:`cluster_repulsion` gets per-cluster
velocities (tracked movers, §2.5: then every term uses the relative velocity
``v − v_obs`` of §3.1), and the target is fixed unless ``v_tar`` is given.
Everything is frame-agnostic: the forces are rotation-equivariant, so the policy evaluates
them in the body frame of the estimated car centre.

Switch with hysteresis (§6.3): every repulsion function takes ``v_switch ≤ 0``. The
obstacle repels when ``v_RO > v_switch``; the force itself uses ``max(v_RO, 0)``, so inside
the band ``v_switch < v_RO ≤ 0`` it is the position-only limit ``−η/ρ_s² n_RO`` of
§3.5 (i). ``v_switch = 0`` is exactly Ge & Cui's switch.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.validate import check, positive, positive_or_inf

STATUS_OFF = 0
"""Status: the obstacle exerts no force (out of range or receding)."""
STATUS_ACTIVE = 1
"""Status: the obstacle repels (middle branch of Eqn 10, or contact while receding)."""
STATUS_EMERGENCY = 2
"""Status: "not defined" branch — even full braking cannot stop before contact (§3.5)."""


def _vec2(name: str, value: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (2,) or not (math.isfinite(arr[0]) and math.isfinite(arr[1])):
        raise ValueError(f"{name} must be a finite 2-vector, got {value!r}")
    return arr


# --- attraction (Eqns 5–8) -------------------------------------------------------------


def attractive_potential(
    p: ArrayLike,
    v: ArrayLike,
    p_tar: ArrayLike,
    v_tar: ArrayLike = (0.0, 0.0),
    *,
    alpha_p: float,
    alpha_v: float,
    m_exp: float = 2.0,
    n_exp: float = 2.0,
) -> float:
    """Eqn 5: ``U_att = α_p‖p_tar − p‖^m + α_v‖v_tar − v‖^n``.

    Args:
        p: Position of the point the force acts on [m].
        v: Its velocity [m/s].
        p_tar: Target position [m].
        v_tar: Target velocity [m/s] (0 for a fixed waypoint).
        alpha_p: Position weight α_p.
        alpha_v: Velocity weight α_v (0 switches the velocity term off).
        m_exp: Position exponent m (> 1 for a force that vanishes at the goal).
        n_exp: Velocity exponent n.

    Returns:
        The potential (force units × m).
    """
    dp = _vec2("p_tar", p_tar) - _vec2("p", p)
    dv = _vec2("v_tar", v_tar) - _vec2("v", v)
    return alpha_p * math.hypot(*dp) ** m_exp + alpha_v * math.hypot(*dv) ** n_exp


def attractive_force(
    p: ArrayLike,
    v: ArrayLike,
    p_tar: ArrayLike,
    v_tar: ArrayLike = (0.0, 0.0),
    *,
    alpha_p: float,
    alpha_v: float,
    m_exp: float = 2.0,
    n_exp: float = 2.0,
) -> NDArray[np.float64]:
    """Eqns 6–8: ``F_att = −∇_p U_att − ∇_v U_att``.

    ``= m α_p ‖p_tar − p‖^(m−1) n_RT + n α_v ‖v_tar − v‖^(n−1) n_VRT``; for m = n = 2 this
    is ``2α_p(p_tar − p) + 2α_v(v_tar − v)``. A zero difference contributes nothing.

    Args:
        p: Position of the point the force acts on [m].
        v: Its velocity [m/s].
        p_tar: Target position [m].
        v_tar: Target velocity [m/s].
        alpha_p: Position weight α_p.
        alpha_v: Velocity weight α_v.
        m_exp: Position exponent m (≥ 1).
        n_exp: Velocity exponent n (≥ 1).

    Returns:
        ``(2,)`` force.
    """
    check(m_exp >= 1, "attractive_force", "m_exp", m_exp, "must be >= 1")
    check(n_exp >= 1, "attractive_force", "n_exp", n_exp, "must be >= 1")
    dp = _vec2("p_tar", p_tar) - _vec2("p", p)
    dv = _vec2("v_tar", v_tar) - _vec2("v", v)
    out = np.zeros(2)
    d = math.hypot(*dp)
    if d > 0.0:
        out += m_exp * alpha_p * d ** (m_exp - 2.0) * dp
    s = math.hypot(*dv)
    if s > 0.0:
        out += n_exp * alpha_v * s ** (n_exp - 2.0) * dv
    return out


def attractive_jacobian(
    p: ArrayLike, p_tar: ArrayLike, *, alpha_p: float, m_exp: float = 2.0
) -> NDArray[np.float64]:
    """Analytic ``∂F_att/∂p`` at fixed velocity (§3.6).

    ``= −m α_p d^(m−2) (I + (m−2) n_RT n_RTᵀ)``, i.e. ``−2α_p I`` for m = 2.

    Args:
        p: Position [m].
        p_tar: Target position [m].
        alpha_p: Position weight α_p.
        m_exp: Position exponent m (≥ 1; at the target itself m < 2 is singular and
            returns the m = 2 limit of the isotropic part, i.e. zeros for m ≠ 2).

    Returns:
        ``(2, 2)`` Jacobian, rows = force components, columns = x, y.
    """
    dp = _vec2("p_tar", p_tar) - _vec2("p", p)
    d = math.hypot(*dp)
    if d == 0.0:
        return -2.0 * alpha_p * np.eye(2) if m_exp == 2.0 else np.zeros((2, 2))
    n = dp / d
    return -m_exp * alpha_p * d ** (m_exp - 2.0) * (np.eye(2) + (m_exp - 2.0) * np.outer(n, n))


# --- repulsion (Eqns 9–10) -------------------------------------------------------------


def repulsive_potential(
    p: ArrayLike,
    v: ArrayLike,
    centre: ArrayLike,
    radius: float,
    body_radius: float,
    *,
    eta: float,
    rho_0: float,
    a_max: float,
) -> float:
    """Eqn 9 (Ge & Cui's un-squared form) for one disc obstacle.

    ``ρ_s = ‖centre − p‖ − radius − body_radius`` is the clearance, ``v_RO = vᵀn_RO``.

    Args:
        p: Position of the point [m].
        v: Its velocity [m/s].
        centre: Disc centre [m].
        radius: Disc radius R [m] (c/2 for a grid cell).
        body_radius: Radius r_b of the disc covering the car round the point [m].
        eta: Gain η.
        rho_0: Influence distance ρ_0 [m].
        a_max: Maximum deceleration [m/s²].

    Returns:
        ``0`` (out of range or receding), ``η(1/(ρ_s − ρ_m) − 1/ρ_0)``, or ``inf`` in the
        "not defined" branch (``v_RO > 0`` and ``ρ_s ≤ ρ_m``).
    """
    positive("repulsive_potential", eta=eta, rho_0=rho_0, a_max=a_max)
    d_vec = _vec2("centre", centre) - _vec2("p", p)
    d = math.hypot(*d_vec)
    if d == 0.0:
        return math.inf
    v_ro = float(_vec2("v", v) @ d_vec) / d
    rho_s = d - radius - body_radius
    if v_ro <= 0.0:
        return 0.0
    g = rho_s - v_ro * v_ro / (2.0 * a_max)
    if g <= 0.0:
        return math.inf
    if g >= rho_0:
        return 0.0
    return eta * (1.0 / g - 1.0 / rho_0)


@numba.njit(cache=True)
def _disc_force(px, py, vx, vy, cx, cy, clear_off, eta, rho_0, a_max, eps, f_max, v_switch):
    """One disc: (fx, fy, U, status) of Eqns 9–10 with the §3.5 edge cases (module doc)."""
    u_cap = eta * (1.0 / eps - 1.0 / rho_0)  # the potential with g floored at ε
    dx = cx - px
    dy = cy - py
    d = math.sqrt(dx * dx + dy * dy)
    if d <= 0.0:
        return 0.0, 0.0, u_cap, STATUS_EMERGENCY
    nx = dx / d
    ny = dy / d
    v_ro = vx * nx + vy * ny
    rho_s = d - clear_off
    if rho_s <= 0.0:  # contact: push out at the cap; brake only if still closing in
        status = STATUS_EMERGENCY if v_ro > 0.0 else STATUS_ACTIVE
        return -f_max * nx, -f_max * ny, u_cap, status
    if v_ro <= v_switch:
        return 0.0, 0.0, 0.0, STATUS_OFF
    v_pos = v_ro if v_ro > 0.0 else 0.0
    g = rho_s - v_pos * v_pos / (2.0 * a_max)
    if g >= rho_0:
        return 0.0, 0.0, 0.0, STATUS_OFF
    if g <= eps:  # "not defined" (or within ε of it): bounded maximal repulsion
        status = STATUS_EMERGENCY if v_ro > 0.0 else STATUS_ACTIVE
        return -f_max * nx, -f_max * ny, u_cap, status
    k = eta / (g * g)
    c1 = -k * (1.0 + v_pos / a_max)  # F_rep1 = c1 · n_RO
    c2 = k * v_pos / (d * a_max)  # F_rep2 = c2 · v_RO⊥ (vector), |v_RO⊥| n_RO⊥ = v − v_RO n
    fx = c1 * nx + c2 * (vx - v_ro * nx)
    fy = c1 * ny + c2 * (vy - v_ro * ny)
    mag = math.sqrt(fx * fx + fy * fy)
    if mag > f_max:
        fx *= f_max / mag
        fy *= f_max / mag
    return fx, fy, eta * (1.0 / g - 1.0 / rho_0), STATUS_ACTIVE


def repulsive_force(
    p: ArrayLike,
    v: ArrayLike,
    centre: ArrayLike,
    radius: float,
    body_radius: float,
    *,
    eta: float,
    rho_0: float,
    a_max: float,
    eps: float = 0.05,
    f_max: float = math.inf,
    v_switch: float = 0.0,
) -> tuple[NDArray[np.float64], int]:
    """Eqn 10: ``F_rep = F_rep1 + F_rep2`` of one disc, with the §3.5 edge cases.

    Args:
        p: Position of the point [m].
        v: Its velocity [m/s] (the obstacle is static).
        centre: Disc (or cell) centre c_obs [m]; ``d_RO = ‖centre − p‖``.
        radius: Disc radius R [m] (c/2 for a grid cell).
        body_radius: Car body radius r_b round the point [m]; ``ρ_s = d_RO − R − r_b``.
        eta: Gain η.
        rho_0: Influence distance ρ_0 [m].
        a_max: Maximum deceleration [m/s²].
        eps: Floor ε on ``ρ_s − ρ_m`` below which the force is "not defined" [m].
        f_max: Cap on the force magnitude (the value returned in the undefined branch).
        v_switch: Switch threshold on v_RO (≤ 0; see the module doc on hysteresis) [m/s].

    Returns:
        ``((2,) force, status)`` with status one of :data:`STATUS_OFF`,
        :data:`STATUS_ACTIVE`, :data:`STATUS_EMERGENCY`.
    """
    positive("repulsive_force", eta=eta, rho_0=rho_0, a_max=a_max, eps=eps)
    positive_or_inf("repulsive_force", f_max=f_max)
    check(v_switch <= 0.0, "repulsive_force", "v_switch", v_switch, "must be <= 0")
    p_, v_, c_ = _vec2("p", p), _vec2("v", v), _vec2("centre", centre)
    fx, fy, _, status = _disc_force(
        p_[0],
        p_[1],
        v_[0],
        v_[1],
        c_[0],
        c_[1],
        radius + body_radius,
        eta,
        rho_0,
        a_max,
        eps,
        f_max,
        v_switch,
    )
    return np.array([fx, fy]), int(status)


def repulsive_jacobian(
    p: ArrayLike,
    v: ArrayLike,
    centre: ArrayLike,
    radius: float,
    body_radius: float,
    *,
    eta: float,
    rho_0: float,
    a_max: float,
) -> NDArray[np.float64]:
    """Analytic ``∂F_rep/∂p`` of one disc at fixed velocity (Eqn 18), middle branch.

    With ``F = (η/g²) H``, ``H = −(1 + v_RO/a) n + (v_RO/(a d)) v⊥``, ``g = ρ_s − ρ_m``:
    ``∂F/∂p = −(2η/g³) H ∇gᵀ + (η/g²) ∂H/∂p`` using ``∂d/∂p = −nᵀ``,
    ``∂n/∂p = −(I − nnᵀ)/d``, ``∂v_RO/∂p = −v⊥ᵀ/d`` and ``∇_p g = −n + v_RO v⊥/(a d)``.
    Zero where the force is zero; undefined (raises) in the "not defined" branch.

    Args:
        p: Position of the point [m].
        v: Its velocity [m/s].
        centre: Disc centre [m].
        radius: Disc radius R [m].
        body_radius: Car body radius r_b [m].
        eta: Gain η.
        rho_0: Influence distance ρ_0 [m].
        a_max: Maximum deceleration [m/s²].

    Returns:
        ``(2, 2)`` Jacobian, rows = force components, columns = x, y.

    Raises:
        ValueError: in the "not defined" branch, where the force is a cap, not a gradient.
    """
    positive("repulsive_jacobian", eta=eta, rho_0=rho_0, a_max=a_max)
    p_, v_ = _vec2("p", p), _vec2("v", v)
    d_vec = _vec2("centre", centre) - p_
    d = math.hypot(*d_vec)
    n = d_vec / d
    v_ro = float(v_ @ n)
    rho_s = d - radius - body_radius
    g = rho_s - v_ro * v_ro / (2.0 * a_max)
    if v_ro <= 0.0 or g >= rho_0:
        return np.zeros((2, 2))
    if g <= 0.0 or rho_s <= 0.0:
        raise ValueError(f"repulsive_jacobian: not defined at clearance {rho_s!r}, g={g!r}")
    a = a_max
    eye = np.eye(2)
    v_perp = v_ - v_ro * n
    dn = -(eye - np.outer(n, n)) / d
    dv_ro = -v_perp / d  # row vector ∂v_RO/∂p
    dd = -n  # row vector ∂d/∂p
    dv_perp = -np.outer(n, dv_ro) - v_ro * dn
    grad_g = -n + v_ro * v_perp / (a * d)
    h = -(1.0 + v_ro / a) * n + (v_ro / (a * d)) * v_perp
    dh = (
        -np.outer(n, dv_ro) / a
        - (1.0 + v_ro / a) * dn
        + np.outer(v_perp, dv_ro) / (a * d)
        - (v_ro / (a * d * d)) * np.outer(v_perp, dd)
        + (v_ro / (a * d)) * dv_perp
    )
    return -(2.0 * eta / g**3) * np.outer(h, grad_g) + (eta / g**2) * dh


def central_difference_jacobian(
    force: Callable[[NDArray[np.float64]], NDArray[np.float64]], p: ArrayLike, h: float
) -> NDArray[np.float64]:
    """Eqn 18 by central differences: column j = ``(F(p + h e_j) − F(p − h e_j)) / 2h``.

    Args:
        force: Maps a position (2,) to a force (2,).
        p: Position [m].
        h: Step [m] (≈1e-3 for analytic obstacles, ≈c/4 on grids, §3.6).

    Returns:
        ``(2, 2)`` Jacobian, rows = force components, columns = x, y.
    """
    positive("central_difference_jacobian", h=h)
    p_ = _vec2("p", p)
    jac = np.empty((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        jac[:, j] = (np.asarray(force(p_ + e)) - np.asarray(force(p_ - e))) / (2.0 * h)
    return jac


# --- grid clusters (§2.4 B) ------------------------------------------------------------


@numba.njit(cache=True)
def _cluster_kernel(
    points,
    velocities,
    v_switch,
    cells,
    labels,
    n_clusters,
    clear_offs,
    obstacle_velocities,
    eta,
    rho_0,
    a_max,
    eps,
    f_max,
    forces,
    potentials,
    status,
):
    best_d2 = np.empty(n_clusters)
    best_i = np.empty(n_clusters, dtype=np.int64)
    for q in range(points.shape[0]):
        px = points[q, 0]
        py = points[q, 1]
        for k in range(n_clusters):
            best_d2[k] = np.inf
            best_i[k] = -1
        for i in range(cells.shape[0]):
            dx = cells[i, 0] - px
            dy = cells[i, 1] - py
            d2 = dx * dx + dy * dy
            lab = labels[i]
            if d2 < best_d2[lab]:
                best_d2[lab] = d2
                best_i[lab] = i
        fx = 0.0
        fy = 0.0
        u = 0.0
        st = STATUS_OFF
        for k in range(n_clusters):
            i = best_i[k]
            if i < 0:
                continue
            gx, gy, gu, s = _disc_force(
                px,
                py,
                velocities[q, 0] - obstacle_velocities[k, 0],
                velocities[q, 1] - obstacle_velocities[k, 1],
                cells[i, 0],
                cells[i, 1],
                clear_offs[k],
                eta,
                rho_0,
                a_max,
                eps,
                f_max,
                v_switch[q],
            )
            if s == STATUS_EMERGENCY and (
                obstacle_velocities[k, 0] != 0.0 or obstacle_velocities[k, 1] != 0.0
            ):
                # Braking cancels only the car's own closing speed: against a mover that
                # closes in by itself it would not help (and keeps the car in its way).
                nx = cells[i, 0] - px
                ny = cells[i, 1] - py
                if velocities[q, 0] * nx + velocities[q, 1] * ny <= 0.0:
                    s = STATUS_ACTIVE
            fx += gx
            fy += gy
            u += gu
            if s > st:
                st = s
        forces[q, 0] = fx
        forces[q, 1] = fy
        potentials[q] = u
        status[q] = st


def _cluster_properties(
    n_clusters: int,
    cell_radius: float,
    cluster_radii: ArrayLike | None,
    cluster_velocities: ArrayLike | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-cluster radii ``(C,)`` and velocities ``(C, 2)``, C ≥ the labels' count."""
    if cluster_radii is None:
        n = n_clusters if cluster_velocities is None else max(n_clusters, len(cluster_velocities))
        radii = np.full(n, float(cell_radius))
    else:
        radii = np.ascontiguousarray(cluster_radii, dtype=np.float64).reshape(-1)
        if not (np.all(np.isfinite(radii)) and np.all(radii >= 0.0)):
            raise ValueError(f"cluster_radii must be finite and >= 0, got {cluster_radii!r}")
    if cluster_velocities is None:
        velocities = np.zeros((radii.shape[0], 2))
    else:
        velocities = np.ascontiguousarray(cluster_velocities, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(velocities)):
            raise ValueError(f"cluster_velocities must be finite, got {cluster_velocities!r}")
    if radii.shape[0] < n_clusters or velocities.shape[0] != radii.shape[0]:
        raise ValueError(
            f"cluster_radii ({radii.shape[0]}) and cluster_velocities ({velocities.shape[0]}) "
            f"need one row per cluster (labels reach {n_clusters})"
        )
    return radii, velocities


def cluster_repulsion(
    points: ArrayLike,
    velocities: ArrayLike,
    cells: ArrayLike,
    labels: ArrayLike,
    cell_radius: float,
    body_radius: float,
    *,
    eta: float,
    rho_0: float,
    a_max: float,
    eps: float = 0.05,
    f_max: float = math.inf,
    v_switch: ArrayLike = 0.0,
    cluster_radii: ArrayLike | None = None,
    cluster_velocities: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int8]]:
    """Summed repulsion of obstacle clusters on each of several points (§2.4 B, Eqn 10).

    A cluster may carry its own disc radius (a tracked obstacle as one "cell" at its
    centre) and a velocity v_obs: it then repels with the relative velocity
    ``v − v_obs`` everywhere in Eqns 9–10 (``v_RO = (v − v_obs)ᵀ n_RO``, ρ_m, F_rep1,
    F_rep2; docs/ALGORITHMS.md §3.1), which is Ge & Cui's moving-obstacle field.

    For every point and every cluster, the cluster's nearest cell (by centre distance) is
    a disc of radius ``cell_radius``; its force (:func:`repulsive_force`) is summed over
    clusters.

    Args:
        points: ``(P, 2)`` application points [m].
        velocities: ``(P, 2)`` their velocities [m/s].
        cells: ``(K, 2)`` centres of the obstacle cells [m].
        labels: ``(K,)`` cluster index of each cell, in ``[0, n_clusters)``.
        cell_radius: Radius of each cell disc, c/2 [m].
        body_radius: Car body radius r_b [m].
        eta: Gain η.
        rho_0: Influence distance ρ_0 [m].
        a_max: Maximum deceleration [m/s²].
        eps: Floor on ``ρ_s − ρ_m`` [m].
        f_max: Cap on each cluster's force magnitude.
        v_switch: Switch threshold on v_RO per point (scalar or ``(P,)``, ≤ 0) [m/s].
        cluster_radii: ``(n_clusters,)`` disc radius of each cluster's cells [m];
            ``None``: ``cell_radius`` for every cluster.
        cluster_velocities: ``(n_clusters, 2)`` obstacle velocity v_obs of each cluster,
            in the frame of ``velocities`` [m/s]; ``None``: static obstacles.

    Returns:
        ``(P, 2)`` summed forces, ``(P,)`` summed potentials U_rep (Eqn 9; ``η(1/ε − 1/ρ_0)``
        where not defined) and ``(P,)`` int8 status, the worst over clusters.
    """
    positive("cluster_repulsion", eta=eta, rho_0=rho_0, a_max=a_max, eps=eps)
    positive_or_inf("cluster_repulsion", f_max=f_max)
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    vel = np.ascontiguousarray(velocities, dtype=np.float64).reshape(-1, 2)
    cel = np.ascontiguousarray(cells, dtype=np.float64).reshape(-1, 2)
    lab = np.ascontiguousarray(labels, dtype=np.int64).reshape(-1)
    vs = np.ascontiguousarray(np.broadcast_to(np.asarray(v_switch, np.float64), pts.shape[:1]))
    if vel.shape != pts.shape:
        raise ValueError(f"velocities shape {vel.shape} must match points shape {pts.shape}")
    if lab.shape[0] != cel.shape[0]:
        raise ValueError(f"labels ({lab.shape[0]}) and cells ({cel.shape[0]}) differ in length")
    if np.any(vs > 0.0):
        raise ValueError(f"v_switch must be <= 0, got {v_switch!r}")
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(cel))):
        raise ValueError("points, velocities and cells must be finite")
    n_clusters = int(lab.max()) + 1 if lab.size else 0
    if lab.size and lab.min() < 0:
        raise ValueError(f"labels must be >= 0, got min {lab.min()}")
    radii, obs_vel = _cluster_properties(n_clusters, cell_radius, cluster_radii, cluster_velocities)
    forces = np.zeros_like(pts)
    potentials = np.zeros(pts.shape[0])
    status = np.zeros(pts.shape[0], dtype=np.int8)
    _cluster_kernel(
        pts,
        vel,
        vs,
        cel,
        lab,
        radii.shape[0],
        radii + body_radius,
        obs_vel,
        eta,
        rho_0,
        a_max,
        eps,
        f_max,
        forces,
        potentials,
        status,
    )
    return forces, potentials, status


# --- goal fade (§6.4, GNRON) -----------------------------------------------------------


def goal_fade(
    forces: ArrayLike,
    potentials: ArrayLike,
    points: ArrayLike,
    goal: ArrayLike,
    radius: float,
    exponent: float = 2.0,
) -> NDArray[np.float64]:
    """GNRON remedy (§6.4): repulsion of the potential ``f·U_rep``, ``f = min(1, ρ_g/R)^k``.

    ``ρ_g = ‖p − p_tar‖``. Within ``R`` of the target the repulsive potential is scaled
    down so that it vanishes at the target, and the force becomes
    ``−∇(fU) = f·F_rep − U ∇f`` with ``∇f = k ρ_g^(k−1)/R^k · (p − p_tar)/ρ_g`` (the
    second term pulls towards the target); beyond ``R`` nothing changes. Ge & Cui's
    unbounded factor ``ρ_g^k`` is bounded at 1 here so the field far from the goal
    keeps the paper's gains.

    Args:
        forces: ``(P, 2)`` repulsive forces ``F_rep`` at the points.
        potentials: ``(P,)`` repulsive potentials ``U_rep`` at the points.
        points: ``(P, 2)`` the points [m].
        goal: Target position (2,) [m].
        radius: Fade radius R [m] (> 0).
        exponent: k (≥ 1).

    Returns:
        ``(P, 2)`` faded forces.
    """
    positive("goal_fade", radius=radius)
    check(exponent >= 1, "goal_fade", "exponent", exponent, "must be >= 1")
    f = np.ascontiguousarray(forces, dtype=np.float64).reshape(-1, 2)
    u = np.ascontiguousarray(potentials, dtype=np.float64).reshape(-1)
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    g = _vec2("goal", goal)
    return _goal_fade(f, u, p, float(g[0]), float(g[1]), float(radius), float(exponent))


@numba.njit(cache=True)
def _goal_fade(f, u, p, gx, gy, radius, exponent):  # type: ignore[no-untyped-def]
    out = np.empty_like(f)
    for i in range(f.shape[0]):
        rx, ry = p[i, 0] - gx, p[i, 1] - gy
        rho = np.hypot(rx, ry)
        scale, grad = 1.0, 0.0
        if rho < radius:
            scale = (rho / radius) ** exponent
            if rho > 0:
                grad = exponent * rho ** (exponent - 2.0) / radius**exponent
        out[i, 0] = scale * f[i, 0] - (u[i] * grad) * rx
        out[i, 1] = scale * f[i, 1] - (u[i] * grad) * ry
    return out
