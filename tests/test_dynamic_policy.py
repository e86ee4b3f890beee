"""Dynamic worlds, policy side: Ge & Cui's relative velocities (docs/ALGORITHMS.md §3.1)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401
from carnav_env.config import CarNavConfig
from carnav_env.observation import OBSTACLE_FIELDS, OBSTACLE_SLOTS, STATE_FIELDS, STATE_INDEX
from controllers.potential_field import (
    STATUS_ACTIVE,
    STATUS_EMERGENCY,
    cluster_repulsion,
    repulsive_force,
)
from controllers.reference import PotentialFieldConfig, PotentialFieldPolicy

ENV_CFG = CarNavConfig()
S, CELL = ENV_CFG.grid.crop_size, ENV_CFG.grid.cell
FIELD = dict(eta=2.0, rho_0=3.0, a_max=2.0, eps=0.05, f_max=100.0)


def _obstacles(*rows):
    """Flat ``obstacles`` observation from (x, y, vx, vy, radius) rows, all valid."""
    out = np.zeros((OBSTACLE_SLOTS, len(OBSTACLE_FIELDS)), dtype=np.float32)
    for i, row in enumerate(rows):
        out[i, :5] = row
        out[i, 5] = 1.0
    return out.reshape(-1)


def _obs(goal=(10.0, 0.0), speed=0.0, goal_v=(0.0, 0.0), cells=(), obstacles=()):
    grid = np.zeros((1, S, S), dtype=np.uint8)
    for x, y in cells:
        grid[0, int(round(y / CELL - 0.5 + S / 2)), int(round(x / CELL - 0.5 + S / 2))] = 255
    state = np.zeros(len(STATE_FIELDS), dtype=np.float32)
    d = math.hypot(*goal)
    for name, v in {
        "goal_x": goal[0],
        "goal_y": goal[1],
        "goal_distance": d,
        "goal_bearing_sin": goal[1] / d,
        "goal_bearing_cos": goal[0] / d,
        "speed": speed,
        "goal_vx": goal_v[0],
        "goal_vy": goal_v[1],
    }.items():
        state[STATE_INDEX[name]] = v
    return {
        "scan": np.full(ENV_CFG.lidar.n_beams, 80.0, np.float32),
        "grid": grid,
        "state": state,
        "obstacles": _obstacles(*obstacles),
    }


# --------------------------------------------------------------------------- the field
def test_a_moving_obstacle_repels_with_the_relative_velocity_hand_values():
    """p = 0, v = (1, 0), disc at (3, 0): clearance offset 0.25 + 0.5 = 0.75."""
    p, v, cell = np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([[3.0, 0.0]])

    def force(v_obs):
        f, _, status = cluster_repulsion(
            p, v, cell, [0], 0.25, 0.5, **FIELD, cluster_velocities=[v_obs]
        )
        return f[0], int(status[0])

    # Static: v_RO = 1, ρ_m = 1/4, g = 2.25 − 0.25 = 2: F = −(2/4)(1 + 1/2) = −0.75.
    np.testing.assert_allclose(force((0.0, 0.0))[0], [-0.75, 0.0])
    # Oncoming at 1 m/s: v_RO = 2, ρ_m = 1, g = 1.25: F = −(2/1.5625)(1 + 1) = −2.56.
    np.testing.assert_allclose(force((-1.0, 0.0))[0], [-2.56, 0.0])
    # Crossing at (0, 1): v − v_obs = (1, −1), v_RO = 1, v_RO⊥ = 1 towards −y, g = 2:
    # F_rep1 = −0.75 n, F_rep2 = 2·1·1/(3·2·4) = 1/12 along −y.
    np.testing.assert_allclose(force((0.0, 1.0))[0], [-0.75, -1.0 / 12.0])
    # Same as the one-disc force of the relative velocity (independent code path).
    for v_obs in [(-1.0, 0.0), (0.3, 0.8), (0.0, -1.5)]:
        want, _ = repulsive_force(p[0], v[0] - np.array(v_obs), cell[0], 0.25, 0.5, **FIELD)
        np.testing.assert_allclose(force(v_obs)[0], want)
    # Receding faster than the car: nothing.
    np.testing.assert_allclose(force((2.0, 0.0))[0], [0.0, 0.0])


def test_per_cluster_radii_and_velocities_default_to_the_static_field():
    rng = np.random.default_rng(0)
    pts, vel = rng.normal(0, 1, (6, 2)), rng.normal(0, 1, (6, 2))
    cells = rng.uniform(-3, 3, (20, 2))
    labels = rng.integers(0, 4, 20)
    plain = cluster_repulsion(pts, vel, cells, labels, 0.25, 0.72, **FIELD)
    same = cluster_repulsion(
        pts,
        vel,
        cells,
        labels,
        0.25,
        0.72,
        **FIELD,
        cluster_radii=np.full(4, 0.25),
        cluster_velocities=np.zeros((4, 2)),
    )
    for a, b in zip(plain, same, strict=True):
        np.testing.assert_array_equal(a, b)
    # A bigger radius is a nearer surface: a disc of radius 1 at 3 m is a cell at 2.25 m.
    big = cluster_repulsion(
        pts[:1], vel[:1], [[3.0, 0.0]], [0], 0.25, 0.5, **FIELD, cluster_radii=[1.0]
    )
    near = cluster_repulsion(pts[:1], vel[:1], [[2.25, 0.0]], [0], 0.25, 0.5, **FIELD)
    np.testing.assert_allclose(big[0], near[0])
    with pytest.raises(ValueError, match="one row per cluster"):
        cluster_repulsion(pts, vel, cells, labels, 0.25, 0.72, **FIELD, cluster_radii=[0.25])
    with pytest.raises(ValueError, match="finite"):
        cluster_repulsion(
            pts, vel, cells, labels, 0.25, 0.72, **FIELD, cluster_velocities=np.full((4, 2), np.nan)
        )


def test_no_emergency_brake_against_a_mover_that_closes_in_by_itself():
    """§3.5's brake only cancels the car's own closing speed."""
    p, cell = np.zeros((1, 2)), np.array([[1.0, 0.0]])  # ρ_s = 1 − 0.75 = 0.25

    def status(v_car, v_obs):
        f, _, st = cluster_repulsion(
            p, np.array([v_car]), cell, [0], 0.25, 0.5, **FIELD, cluster_velocities=[v_obs]
        )
        return int(st[0]), f[0]

    # Car still, mover closing at 2 m/s: ρ_m = 1 > ρ_s, "not defined" → F_max, no brake.
    st, f = status((0.0, 0.0), (-2.0, 0.0))
    assert st == STATUS_ACTIVE
    np.testing.assert_allclose(f, [-100.0, 0.0])
    # The car closes in as well: braking helps, so it is an emergency.
    assert status((0.5, 0.0), (-2.0, 0.0))[0] == STATUS_EMERGENCY
    # A static obstacle keeps the published rule.
    assert status((1.5, 0.0), (0.0, 0.0))[0] == STATUS_EMERGENCY


# --------------------------------------------------------------------------- the policy
def test_tracks_and_crop_clusters_are_combined():
    cells = np.array([[5.0, 0.0], [5.5, 0.0], [-3.0, 4.0], [-3.0, 3.5]])
    labels = np.array([0, 0, 1, 1])
    tracks = _obstacles(
        (5.2, 0.1, 0.02, 0.0, 0.6),  # static, matches cluster 0
        (-2.9, 4.0, 1.0, 0.0, 0.5),  # moving, matches cluster 1
        (2.0, -2.0, 0.0, 0.5, 0.4),  # matches nothing (e.g. not in the map yet)
        (30.0, 0.0, 0.0, 0.0, 1.0),  # beyond reach
    )
    dyn = PotentialFieldPolicy(ENV_CFG, PotentialFieldConfig.dynamic())
    c, lab, radii, vel = dyn.moving_obstacles(cells, labels, tracks)
    # Cluster 1 is replaced by the moving track's disc; the unmatched track is a disc.
    np.testing.assert_array_equal(lab, [0, 0, 2, 3])
    np.testing.assert_allclose(c[2:], [[-2.9, 4.0], [2.0, -2.0]], atol=1e-6)
    np.testing.assert_allclose(radii[[0, 2, 3]], [0.25, 0.5, 0.4], atol=1e-6)
    np.testing.assert_allclose(vel[[0, 2, 3]], [[0.02, 0.0], [1.0, 0.0], [0.0, 0.5]], atol=1e-6)
    # Positions only: the same obstacles, all static.
    pos = PotentialFieldPolicy(ENV_CFG, PotentialFieldConfig(track_obstacles=True))
    c2, lab2, radii2, vel2 = pos.moving_obstacles(cells, labels, tracks)
    np.testing.assert_array_equal(lab2, lab)
    np.testing.assert_array_equal(vel2, 0.0)
    # Velocities only: crop clusters take their track's velocity, no discs are added.
    vonly = PotentialFieldPolicy(ENV_CFG, PotentialFieldConfig(use_velocities=True))
    c3, lab3, _, vel3 = vonly.moving_obstacles(cells, labels, tracks)
    np.testing.assert_array_equal(lab3, labels)
    np.testing.assert_allclose(vel3, [[0.02, 0.0], [1.0, 0.0]], atol=1e-6)


def test_target_velocity_enters_the_attraction_and_is_fed_forward():
    obs = _obs(goal=(10.0, 0.0), goal_v=(0.5, 0.0))
    att = {}
    for name, cfg in {
        "off": PotentialFieldConfig(),
        "ge_cui": PotentialFieldConfig(use_velocities=True, target_feedforward=False),
        "on": PotentialFieldConfig(use_velocities=True),
    }.items():
        pol = PotentialFieldPolicy(ENV_CFG, cfg)
        pol.predict(obs)
        att[name] = pol.last_diagnostics["forces"]["attractive"]
    # Front point at (0.4, 0) at rest: 2α_p(p_tar − p) = 0.2·9.6; + 2α_v v_tar = 0.05;
    # + v_tar/k_f1 = 0.2.
    np.testing.assert_allclose(att["off"], [1.92, 0.0], atol=1e-6)
    np.testing.assert_allclose(att["ge_cui"], [1.97, 0.0], atol=1e-6)
    np.testing.assert_allclose(att["on"], [2.17, 0.0], atol=1e-6)


def test_switches_off_ignore_the_tracks_and_on_need_them():
    obs = _obs(goal=(10.0, 0.0), speed=1.0, cells=[(3.0, 0.5)])
    base = PotentialFieldPolicy(ENV_CFG).predict(obs)[0]
    tracked = dict(obs, obstacles=_obstacles((3.0, -1.0, 0.0, 1.5, 0.5)))
    np.testing.assert_array_equal(PotentialFieldPolicy(ENV_CFG).predict(tracked)[0], base)
    no_key = {k: v for k, v in obs.items() if k != "obstacles"}
    np.testing.assert_array_equal(PotentialFieldPolicy(ENV_CFG).predict(no_key)[0], base)
    dyn = PotentialFieldPolicy(ENV_CFG, PotentialFieldConfig.dynamic())
    assert not np.array_equal(dyn.predict(tracked)[0], base)
    with pytest.raises(ValueError, match="obstacles"):
        dyn.predict(no_key)
    with pytest.raises(ValueError, match="obstacles"):
        dyn.predict(dict(obs, obstacles=np.zeros(5, np.float32)))
    # Batched calls equal single ones.
    batch = {k: np.stack([v, v]) for k, v in tracked.items()}
    np.testing.assert_array_equal(dyn.predict(batch)[0][1], dyn.predict(tracked)[0])
    from controllers import make_policy

    made = make_policy("potential-field-dynamic", ENV_CFG)
    assert made.config == PotentialFieldConfig.dynamic()
    assert made.config.use_velocities and made.config.track_obstacles
    assert PotentialFieldConfig.dynamic(moving_speed=0.5).moving_speed == 0.5
    with pytest.raises(ValueError, match="moving_speed"):
        PotentialFieldConfig(moving_speed=-1.0)
    with pytest.raises(ValueError, match="use_velocities"):
        PotentialFieldConfig(use_velocities=1)


# --------------------------------------------------------------------------- through the env
def _episode(scenario, cfg, seed, env_cfg=ENV_CFG, options=None, max_time=60.0):
    env = gym.make("CarNav-v0", scenario=scenario, config=env_cfg, scenario_options=options)
    policy = PotentialFieldPolicy(env_cfg, cfg)
    obs, info = env.reset(seed=seed)
    state, infos = None, []
    while info["sim_time"] < max_time:
        action, state = policy.predict(obs, state, np.array([not infos]))
        obs, _, term, trunc, info = env.step(action)
        infos.append(info)
        if term or trunc:
            break
    return infos


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_crossing_velocity_policy_succeeds_where_the_static_one_collides(seed):
    static = _episode("crossing", PotentialFieldConfig(), seed)[-1]
    assert static["collision"] and not static["goal_reached"]
    dyn = _episode("crossing", PotentialFieldConfig.dynamic(), seed)[-1]
    assert dyn["goal_reached"] and not dyn["collision"]


def test_a_moving_target_is_reached_and_followed():
    env_cfg = CarNavConfig(terminate_on_goal=False)
    infos = _episode("moving-target", PotentialFieldConfig.dynamic(), 0, env_cfg, max_time=35.0)
    d = np.array([i["distance_to_goal"] for i in infos])
    reached = np.flatnonzero([i["goal_reached"] for i in infos])
    assert reached.size and infos[reached[0]]["sim_time"] < 25.0
    after = d[reached[0] :]
    assert after.size * ENV_CFG.dt >= 10.0  # followed for at least 10 s
    assert after.max() < 1.0  # within ~1 m of the target all along
    assert not any(i["collision"] for i in infos)
    # Without the velocity terms the car trails the target and never reaches it.
    static = _episode("moving-target", PotentialFieldConfig(), 0, env_cfg, max_time=35.0)
    assert not any(i["goal_reached"] for i in static)
    assert np.mean([i["distance_to_goal"] for i in static[-200:]]) > 1.2


def test_terminate_on_goal_off_keeps_the_episode_running():
    with pytest.raises(ValueError, match="terminate_on_goal"):
        CarNavConfig(terminate_on_goal="no")
    for flag in (True, False):
        cfg = CarNavConfig(terminate_on_goal=flag)
        env = gym.make("CarNav-v0", scenario="empty", config=cfg)
        policy = PotentialFieldPolicy(cfg)
        obs, _ = env.reset(seed=1)
        state, steps_at_goal, term = None, 0, False
        for _ in range(1200):
            action, state = policy.predict(obs, state)
            obs, reward, term, trunc, info = env.step(action)
            steps_at_goal += info["goal_reached"]
            if term or trunc or steps_at_goal >= 40:
                break
        if flag:
            assert term and steps_at_goal == 1
        else:
            assert not term and steps_at_goal == 40 and info["reward_terms"]["goal"] == 1.0


# --------------------------------------------------------------------------- acceptance runs
def test_crossing_acceptance_rows():
    from benchmarks.dynamic_acceptance import crossing_acceptance

    rows = {r["variant"]: r for r in crossing_acceptance(2, seed=0)}
    assert set(rows) == {"static", "positions", "velocities"}
    assert rows["static"]["collision"] == 1.0 and rows["velocities"]["success"] == 1.0
    for r in rows.values():
        assert r["n"] == 2
        assert r["success"] + r["collision"] + r["timeout"] == pytest.approx(1.0)
        assert r["success_lo"] <= r["success"] <= r["success_hi"]
    assert rows["static"]["min_distance"] < rows["velocities"]["min_distance"]
    with pytest.raises(ValueError, match="variants"):
        crossing_acceptance(1, variants=("fast",))


def test_moving_target_following_summary():
    from benchmarks.dynamic_acceptance import moving_target_following

    res = moving_target_following(1, seed=3)
    assert res["reached"] == 1.0 and res["followed"] == 1.0
    assert res["max_distance"] <= ENV_CFG.goal_tolerance + 0.5
    assert 0.0 < res["mean_distance"] <= res["max_distance"]
    with pytest.raises(ValueError, match="variant"):
        moving_target_following(1, variant="nope")
