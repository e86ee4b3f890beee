"""Ge & Cui forces (Eqns 5–10) and the force Jacobian (Eqn 18) against hand values and FD."""

import math
from functools import partial

import numpy as np
import pytest

from controllers.potential_field import (
    STATUS_ACTIVE,
    STATUS_EMERGENCY,
    STATUS_OFF,
    attractive_force,
    attractive_jacobian,
    attractive_potential,
    central_difference_jacobian,
    cluster_repulsion,
    goal_fade,
    repulsive_force,
    repulsive_jacobian,
    repulsive_potential,
)

REP = dict(eta=2.0, rho_0=3.0, a_max=2.0)


def fd_gradient(fn, args, i, h=1e-6, **kw):
    """Central-difference gradient of fn(*args, **kw) with respect to the 2-vector args[i]."""
    g = np.empty(2)
    for j in range(2):
        hi, lo = list(args), list(args)
        e = np.zeros(2)
        e[j] = h
        hi[i] = np.asarray(args[i], dtype=np.float64) + e
        lo[i] = np.asarray(args[i], dtype=np.float64) - e
        g[j] = (fn(*hi, **kw) - fn(*lo, **kw)) / (2 * h)
    return g


def _att_at(x, v, pt, m_exp):
    return attractive_force(x, v, pt, alpha_p=0.1, alpha_v=0.05, m_exp=m_exp)


def _rep_at(x, v, c, radius, rb):
    return repulsive_force(x, v, c, radius, rb, **REP)[0]


def _torch_force(torch, p_t, v_t, c_t, off):
    """F = −∇_p U − ∇_v U of Eqn 9 by torch autograd (independent of the closed form)."""
    p_in = p_t.clone().requires_grad_(True)
    v_in = v_t.clone().requires_grad_(True)
    d_vec = c_t - p_in
    d = torch.linalg.norm(d_vec)
    v_ro = v_in @ d_vec / d
    g = d - off - v_ro**2 / (2 * REP["a_max"])
    u = REP["eta"] * (1 / g - 1 / REP["rho_0"])
    gp, gv = torch.autograd.grad(u, (p_in, v_in), create_graph=True)
    return -gp - gv


# --- attraction -----------------------------------------------------------------------


def test_attractive_force_hand_value_m2_n2():
    # F = 2α_p(p_tar − p) + 2α_v(v_tar − v) = 0.2·(3, 4) + 0.1·(−0.5, 0)
    f = attractive_force((1, 2), (0.5, 0), (4, 6), alpha_p=0.1, alpha_v=0.05)
    np.testing.assert_allclose(f, [0.55, 0.8], atol=1e-15)


def test_attractive_force_m1_has_constant_magnitude():
    f_near = attractive_force((0, 0), (0, 0), (0.3, 0.4), alpha_p=0.1, alpha_v=0.05, m_exp=1)
    f_far = attractive_force((0, 0), (0, 0), (30, 40), alpha_p=0.1, alpha_v=0.05, m_exp=1)
    np.testing.assert_allclose(f_near, [0.06, 0.08])
    np.testing.assert_allclose(f_far, f_near)


@pytest.mark.parametrize("m_exp, n_exp", [(2.0, 2.0), (3.0, 1.5), (1.5, 2.5)])
def test_attractive_force_is_negative_gradient_of_potential(m_exp, n_exp):
    rng = np.random.default_rng(1)
    for _ in range(5):
        p, v, pt, vt = rng.normal(size=(4, 2)) * 3
        kw = dict(alpha_p=0.1, alpha_v=0.05, m_exp=m_exp, n_exp=n_exp)
        g_p = fd_gradient(attractive_potential, (p, v, pt, vt), 0, **kw)
        g_v = fd_gradient(attractive_potential, (p, v, pt, vt), 1, **kw)
        np.testing.assert_allclose(attractive_force(p, v, pt, vt, **kw), -g_p - g_v, rtol=1e-6)


@pytest.mark.parametrize("m_exp", [2.0, 3.0, 1.5])
def test_attractive_jacobian_matches_finite_differences(m_exp):
    rng = np.random.default_rng(2)
    for _ in range(5):
        p, pt, v = rng.normal(size=(3, 2)) * 4
        jac = attractive_jacobian(p, pt, alpha_p=0.1, m_exp=m_exp)

        force = partial(_att_at, v=v, pt=pt, m_exp=m_exp)
        np.testing.assert_allclose(jac, central_difference_jacobian(force, p, 1e-5), atol=1e-8)
    np.testing.assert_allclose(attractive_jacobian((1, 1), (5, 2), alpha_p=0.1), -0.2 * np.eye(2))


# --- repulsion: hand-derived values ---------------------------------------------------


def test_repulsion_head_on_hand_value():
    # d = 3, ρ_s = 3 − 1 − 0.5 = 1.5, v_RO = 1, ρ_m = 1/(2·2) = 0.25, g = 1.25
    # F_rep1 = −η/g² (1 + v/a) n = −2/1.5625 · 1.5 = −1.92 along +x; F_rep2 = 0 (v⊥ = 0).
    f, st = repulsive_force((0, 0), (1, 0), (3, 0), 1.0, 0.5, **REP)
    np.testing.assert_allclose(f, [-1.92, 0.0], atol=1e-12)
    assert st == STATUS_ACTIVE


def test_repulsion_with_sideways_velocity_hand_value():
    # v = (1, 1): v_RO = 1, v⊥ = (0, 1); F_rep2 = η v_RO v⊥ / (d a g²) = 2/(3·2·1.5625) along +y.
    f, _ = repulsive_force((0, 0), (1, 1), (3, 0), 1.0, 0.5, **REP)
    np.testing.assert_allclose(f, [-1.92, 2.0 / 9.375], atol=1e-12)
    # F_rep2 pushes towards the side the robot already slides to, mirrored for v = (1, −1).
    f2, _ = repulsive_force((0, 0), (1, -1), (3, 0), 1.0, 0.5, **REP)
    np.testing.assert_allclose(f2, [-1.92, -2.0 / 9.375], atol=1e-12)


def test_repulsion_branches():
    # receding or standing still: zero (Ge & Cui switch)
    for v in [(-1, 0), (0, 0), (0, 2)]:
        f, st = repulsive_force((0, 0), v, (3, 0), 1.0, 0.5, **REP)
        assert st == STATUS_OFF and not f.any()
    # out of range: g = 10 − 1.5 − 0.25 ≥ ρ_0
    f, st = repulsive_force((0, 0), (1, 0), (10, 0), 1.0, 0.5, **REP)
    assert st == STATUS_OFF and not f.any()
    # "not defined": v_RO = 2 → ρ_m = 1 > ρ_s = 0.5 → bounded maximal repulsion + emergency
    f, st = repulsive_force((0, 0), (2, 0), (2, 0), 1.0, 0.5, **REP, f_max=50.0)
    assert st == STATUS_EMERGENCY
    np.testing.assert_allclose(f, [-50.0, 0.0])
    # within ε of it (g = 0.03 < ε = 0.05): still the emergency branch
    f, st = repulsive_force((0, 0), (1, 0), (1.78, 0), 1.0, 0.5, **REP, f_max=50.0)
    assert st == STATUS_EMERGENCY
    # contact while receding: pushed out at the cap, no emergency brake
    f, st = repulsive_force((0, 0), (-1, 0), (1.2, 0), 1.0, 0.5, **REP, f_max=50.0)
    assert st == STATUS_ACTIVE
    np.testing.assert_allclose(f, [-50.0, 0.0])


def test_repulsion_is_capped_at_f_max():
    f, st = repulsive_force((0, 0), (0.1, 0), (1.6, 0), 1.0, 0.5, **REP, f_max=10.0)
    # uncapped: η/g² (1+v/a) with g = 0.1 − 0.0025 → about 221
    assert st == STATUS_ACTIVE
    np.testing.assert_allclose(f, [-10.0, 0.0])


def test_hysteresis_band_uses_position_only_repulsion():
    # v_RO = −0.1 inside the band v_switch = −0.3: force −η/ρ_s² n with ρ_s = 1.5.
    f, st = repulsive_force((0, 0), (-0.1, 0.0), (3, 0), 1.0, 0.5, **REP, v_switch=-0.3)
    assert st == STATUS_ACTIVE
    np.testing.assert_allclose(f, [-2.0 / 2.25, 0.0], atol=1e-12)
    # outside the band: off
    f, st = repulsive_force((0, 0), (-0.5, 0.0), (3, 0), 1.0, 0.5, **REP, v_switch=-0.3)
    assert st == STATUS_OFF and not f.any()
    # continuity at v_RO → 0⁺ of the Ge & Cui force
    f0, _ = repulsive_force((0, 0), (1e-9, 0.0), (3, 0), 1.0, 0.5, **REP)
    np.testing.assert_allclose(f0, [-2.0 / 2.25, 0.0], rtol=1e-8)


def test_repulsion_potential_values():
    assert repulsive_potential((0, 0), (1, 0), (3, 0), 1.0, 0.5, **REP) == pytest.approx(
        2.0 * (1 / 1.25 - 1 / 3.0)
    )
    assert repulsive_potential((0, 0), (-1, 0), (3, 0), 1.0, 0.5, **REP) == 0.0
    assert repulsive_potential((0, 0), (2, 0), (2, 0), 1.0, 0.5, **REP) == math.inf


def random_middle_branch_states(rng, count):
    out = []
    while len(out) < count:
        p = rng.uniform(-2, 2, 2)
        c = rng.uniform(-2, 2, 2)
        v = rng.normal(size=2) * 1.5
        radius, rb = rng.uniform(0.2, 1.5), rng.uniform(0.2, 0.7)
        d = np.linalg.norm(c - p)
        n = (c - p) / d
        v_ro = v @ n
        g = d - radius - rb - v_ro**2 / 4.0
        if v_ro > 0.05 and 0.3 < g < 2.7:
            out.append((p, v, c, radius, rb))
    return out


def test_closed_form_force_equals_negative_gradient_of_potential():
    # docs/ALGORITHMS.md §3.4: −∇_p U − ∇_v U, for discs with R > 0 and r_b > 0 (d_RO in F_rep2).
    rng = np.random.default_rng(3)
    for p, v, c, radius, rb in random_middle_branch_states(rng, 30):
        f, st = repulsive_force(p, v, c, radius, rb, **REP)
        assert st == STATUS_ACTIVE
        g_p = fd_gradient(repulsive_potential, (p, v, c, radius, rb), 0, **REP)
        g_v = fd_gradient(repulsive_potential, (p, v, c, radius, rb), 1, **REP)
        np.testing.assert_allclose(f, -g_p - g_v, rtol=1e-6, atol=1e-9)


def test_analytic_jacobian_matches_central_differences():
    rng = np.random.default_rng(4)
    for p, v, c, radius, rb in random_middle_branch_states(rng, 30):
        jac = repulsive_jacobian(p, v, c, radius, rb, **REP)

        force = partial(_rep_at, v=v, c=c, radius=radius, rb=rb)
        fd = central_difference_jacobian(force, p, 1e-5)
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-7)


def test_analytic_jacobian_matches_torch_autograd():
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(5)
    for p, v, c, radius, rb in random_middle_branch_states(rng, 10):
        c_t = torch.tensor(c, dtype=torch.float64)
        v_t = torch.tensor(v, dtype=torch.float64)

        force = partial(_torch_force, torch, v_t=v_t, c_t=c_t, off=radius + rb)

        p_t = torch.tensor(p, dtype=torch.float64)
        np.testing.assert_allclose(
            force(p_t).detach().numpy(), repulsive_force(p, v, c, radius, rb, **REP)[0], rtol=1e-10
        )
        jac_t = torch.autograd.functional.jacobian(force, p_t).numpy()
        np.testing.assert_allclose(
            repulsive_jacobian(p, v, c, radius, rb, **REP), jac_t, rtol=1e-9, atol=1e-12
        )


def test_repulsive_jacobian_zero_outside_and_raises_when_not_defined():
    assert not repulsive_jacobian((0, 0), (-1, 0), (3, 0), 1.0, 0.5, **REP).any()
    with pytest.raises(ValueError, match="not defined"):
        repulsive_jacobian((0, 0), (2, 0), (2, 0), 1.0, 0.5, **REP)


# --- clusters (§2.4 B) ----------------------------------------------------------------


def test_cluster_uses_nearest_cell_per_cluster_and_sums_clusters():
    # cluster 0: a wall of cells ahead-left; cluster 1: two cells to the right
    wall = np.array([[3.0, y] for y in np.arange(0.0, 3.0, 0.5)])
    right = np.array([[1.0, -2.0], [1.0, -2.5]])
    cells = np.vstack([wall, right])
    labels = np.array([0] * len(wall) + [1] * len(right))
    p, v = np.array([0.4, 0.0]), np.array([1.0, -0.2])
    forces, pot, status = cluster_repulsion(p[None], v[None], cells, labels, 0.25, 0.566, **REP)
    f0, _ = repulsive_force(p, v, (3.0, 0.0), 0.25, 0.566, **REP)
    f1, _ = repulsive_force(p, v, (1.0, -2.0), 0.25, 0.566, **REP)
    np.testing.assert_allclose(forces[0], f0 + f1, rtol=1e-12)
    assert status[0] == STATUS_ACTIVE
    u0 = repulsive_potential(p, v, (3.0, 0.0), 0.25, 0.566, **REP)
    u1 = repulsive_potential(p, v, (1.0, -2.0), 0.25, 0.566, **REP)
    assert pot[0] == pytest.approx(u0 + u1, rel=1e-12) and u0 > 0 and u1 > 0
    # a 6-cell wall pushes exactly like its nearest cell, not 6 times as hard
    f_wall, _, _ = cluster_repulsion(
        p[None], v[None], wall, np.zeros(len(wall), int), 0.25, 0.566, **REP
    )
    np.testing.assert_allclose(f_wall[0], f0, rtol=1e-12)


def test_cluster_repulsion_is_invariant_to_cell_order_and_label_names():
    rng = np.random.default_rng(6)
    cells = rng.uniform(-4, 4, (40, 2))
    labels = rng.integers(0, 5, 40)
    pts = rng.uniform(-1, 1, (6, 2))
    vel = rng.normal(size=(6, 2))
    f, u, s = cluster_repulsion(pts, vel, cells, labels, 0.25, 0.5, **REP, f_max=100.0)
    perm = rng.permutation(40)
    relabel = np.array([3, 0, 4, 1, 2])
    f2, u2, s2 = cluster_repulsion(
        pts, vel, cells[perm], relabel[labels[perm]], 0.25, 0.5, **REP, f_max=100.0
    )
    np.testing.assert_allclose(f, f2, rtol=1e-12)
    np.testing.assert_allclose(u, u2, rtol=1e-12)
    np.testing.assert_array_equal(s, s2)


def test_cluster_repulsion_empty_and_bad_input():
    f, u, s = cluster_repulsion(
        np.zeros((3, 2)), np.ones((3, 2)), np.zeros((0, 2)), np.zeros(0, int), 0.25, 0.5, **REP
    )
    assert f.shape == (3, 2) and not f.any() and not u.any() and not s.any()
    with pytest.raises(ValueError, match="velocities shape"):
        cluster_repulsion(
            np.zeros((3, 2)), np.ones((2, 2)), np.zeros((1, 2)), [0], 0.25, 0.5, **REP
        )
    with pytest.raises(ValueError, match="v_switch"):
        cluster_repulsion(
            np.zeros((1, 2)), np.ones((1, 2)), np.ones((1, 2)), [0], 0.25, 0.5, **REP, v_switch=0.1
        )
    with pytest.raises(ValueError, match="eta"):
        repulsive_force((0, 0), (1, 0), (3, 0), 1.0, 0.5, eta=-1.0, rho_0=3.0, a_max=2.0)
    with pytest.raises(ValueError, match="p must be a finite 2-vector"):
        repulsive_force((0, np.nan), (1, 0), (3, 0), 1.0, 0.5, **REP)


# --- goal fade (§6.4) -----------------------------------------------------------------


def _faded_potential(p, v, c, radius, rb, goal, fade_r):
    rho = np.linalg.norm(np.asarray(p) - goal)
    return min(1.0, rho / fade_r) ** 2 * repulsive_potential(p, v, c, radius, rb, **REP)


def test_goal_fade_is_the_gradient_of_the_faded_potential():
    goal, fade_r = np.array([1.0, 0.5]), 3.0
    rng = np.random.default_rng(7)
    checked = 0
    for p, v, c, radius, rb in random_middle_branch_states(rng, 40):
        if np.linalg.norm(p - goal) >= fade_r - 0.01:
            continue
        f, _ = repulsive_force(p, v, c, radius, rb, **REP)
        u = repulsive_potential(p, v, c, radius, rb, **REP)
        faded = goal_fade(f[None], [u], p[None], goal, fade_r)[0]
        args = (p, v, c, radius, rb, goal, fade_r)
        g_p = fd_gradient(_faded_potential, args, 0)
        g_v = fd_gradient(_faded_potential, args, 1)
        np.testing.assert_allclose(faded, -g_p - g_v, rtol=1e-5, atol=1e-8)
        checked += 1
    assert checked >= 10


def test_goal_fade_vanishes_at_the_goal_and_is_inactive_far_away():
    f = np.array([[-1.0, 0.5], [-1.0, 0.5]])
    pts = np.array([[2.0, 0.0], [9.0, 0.0]])
    out = goal_fade(f, [0.7, 0.7], pts, (2.0, 0.0), 3.0)
    np.testing.assert_array_equal(out[0], [0.0, 0.0])
    np.testing.assert_array_equal(out[1], f[1])
    # halfway: f = (1.5/3)² = 0.25 and −U∇f = −0.7·2·1.5/9·(+1, 0) pulls towards the goal
    half = goal_fade(f[:1], [0.7], [[3.5, 0.0]], (2.0, 0.0), 3.0)[0]
    np.testing.assert_allclose(half, [0.25 * -1.0 - 0.7 * 2 * 1.5 / 9, 0.25 * 0.5])
