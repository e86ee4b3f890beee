"""PotentialFieldPolicy: config, obstacle extraction, one decision, SB3 interface, env runs."""

import math

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401
from carnav_env.config import CarNavConfig
from carnav_env.metrics import obstacle_clearances
from carnav_env.observation import STATE_FIELDS, STATE_INDEX
from carnav_env.scenarios import Layout
from controllers import RandomPolicy, make_policy, policy_names
from controllers.base import Policy, diagnostics_of
from controllers.reference import (
    MEMORY_FIELDS,
    PotentialFieldConfig,
    PotentialFieldPolicy,
    fresh_memory,
)

ENV_CFG = CarNavConfig()
S, CELL = ENV_CFG.grid.crop_size, ENV_CFG.grid.cell
PAPER = PotentialFieldConfig.paper()


def make_obs(goal=(10.0, 0.0), speed=0.0, steer=0.0, cells=(), value=255):
    """A synthetic observation: goal in body coordinates, obstacle cells at body (x, y)."""
    grid = np.zeros((1, S, S), dtype=np.uint8)
    for x, y in cells:
        col = int(round(x / CELL - 0.5 + S / 2))
        row = int(round(y / CELL - 0.5 + S / 2))
        grid[0, row, col] = value
    state = np.zeros(len(STATE_FIELDS), dtype=np.float32)
    d = math.hypot(*goal)
    values = {
        "goal_x": goal[0],
        "goal_y": goal[1],
        "goal_distance": d,
        "goal_bearing_sin": goal[1] / d,
        "goal_bearing_cos": goal[0] / d,
        "speed": speed,
        "steer": steer,
        "yaw_rate": speed / ENV_CFG.vehicle.wheelbase * math.sin(steer),
    }
    for name, v in values.items():
        state[STATE_INDEX[name]] = v
    return {"scan": np.full(ENV_CFG.lidar.n_beams, 80.0, np.float32), "grid": grid, "state": state}


# --- configuration ---------------------------------------------------------------------


def test_paper_gains_and_preset():
    cfg = PotentialFieldConfig()
    assert (cfg.k_beta, cfg.k_f1, cfg.k_f2, cfg.theta_weight) == (1.0, 2.5, 1.0, 0.95)
    assert (cfg.alpha_p, cfg.alpha_v, cfg.eta, cfg.rho_0, cfg.a_max) == (0.1, 0.05, 2.0, 3.0, 2.0)
    assert cfg.trap_detection and cfg.switch_hysteresis > 0
    assert not PAPER.trap_detection and PAPER.switch_hysteresis == 0.0
    assert PAPER.goal_fade_radius == 0.0 and not PAPER.limit_accel and not PAPER.fold_on_body
    assert PAPER.speed_filter_time == 0.0
    assert (PAPER.k_beta, PAPER.k_f1, PAPER.eta) == (cfg.k_beta, cfg.k_f1, cfg.eta)
    assert PotentialFieldConfig.paper(eta=5.0).eta == 5.0


@pytest.mark.parametrize(
    "kw, name",
    [
        ({"k_beta": 0.0}, "k_beta"),
        ({"rho_0": -1.0}, "rho_0"),
        ({"alpha_v": -0.1}, "alpha_v"),
        ({"eta": float("nan")}, "eta"),
        ({"m_exp": 0.5}, "m_exp"),
        ({"trap_detection": 1}, "trap_detection"),
        ({"escape_angle": 4.0}, "escape_angle"),
        ({"jacobian_step": 0.0}, "jacobian_step"),
    ],
)
def test_config_rejects_bad_values_naming_the_field(kw, name):
    with pytest.raises(ValueError, match=f"PotentialFieldConfig.{name}="):
        PotentialFieldConfig(**kw)


# --- obstacles from the crop -----------------------------------------------------------


def test_obstacle_cells_follow_the_crop_convention_and_threshold():
    policy = PotentialFieldPolicy(ENV_CFG)
    grid = np.zeros((1, S, S), np.uint8)
    grid[0, 32, 34] = 128  # x = (34.5 − 32)·0.5 = 1.25 forward, y = 0.25 left: P = 0.5 ≥ τ
    grid[0, 33, 35] = 200  # diagonal neighbour: the same cluster (8-connectivity)
    grid[0, 20, 36] = 127  # below round(255·0.5) = 128: not an obstacle
    grid[0, 28, 38] = 255  # a separate cluster at (3.25, −1.75)
    grid[0, 0, 0] = 255  # (−15.75, −15.75): out of reach of the axle points
    cells, labels = policy.obstacle_cells(grid)
    order = np.lexsort((cells[:, 1], cells[:, 0]))
    np.testing.assert_allclose(cells[order], [[1.25, 0.25], [1.75, 0.75], [3.25, -1.75]])
    lab = labels[order]
    assert lab[0] == lab[1] != lab[2]


# --- one decision: hand-derived numbers ------------------------------------------------


def test_free_space_speed_is_the_force_projection():
    policy = PotentialFieldPolicy(ENV_CFG, PAPER)
    # front point (0.4, 0): F_att = 2·0.1·(3 − 0.4, 0) = (0.52, 0); u1 = k_f1·0.52 = 1.3 m/s
    action, _ = policy.predict(make_obs(goal=(3.0, 0.0)))
    np.testing.assert_allclose(action, [1.3 / 2.0, 0.0], atol=1e-6)
    # moving at 1 m/s adds the damping −2·0.05·1: u1 = 2.5·0.42 = 1.05
    action, _ = policy.predict(make_obs(goal=(3.0, 0.0), speed=1.0))
    np.testing.assert_allclose(action, [1.05 / 2.0, 0.0], atol=1e-6)
    # far goal: saturated at v_max
    action, _ = policy.predict(make_obs(goal=(10.0, 0.0)))
    np.testing.assert_allclose(action, [1.0, 0.0], atol=1e-6)


def test_default_limits_the_acceleration():
    action, _ = PotentialFieldPolicy(ENV_CFG).predict(make_obs(goal=(10.0, 0.0)))
    # a_max·dt = 2·0.05 = 0.1 m/s from standstill
    np.testing.assert_allclose(action, [0.1 / 2.0, 0.0], atol=1e-6)


def test_goal_to_the_left_steers_left_with_hand_derived_rate():
    policy = PotentialFieldPolicy(ENV_CFG, PAPER)
    action, _ = policy.predict(make_obs(goal=(3.0, 3.0)))
    fx, fy = 0.2 * 2.6, 0.2 * 3.0
    u1 = 2.5 * fx  # φ = 0: the projection on the wheels
    beta_f = math.atan2(fy, fx)
    # Eqn 17 with ∇F = −0.2 I: feed-forward = u1/|F|²·[−Fy, Fx]·(−0.2, 0) = 0.2·u1·Fy/|F|²
    u2 = beta_f + u1 * 0.2 * fy / (fx * fx + fy * fy)
    phi_dot = min(u2, 1.5)  # θ̇ = 0 at φ = 0
    np.testing.assert_allclose(action, [u1 / 2.0, phi_dot / 1.5], atol=1e-6)
    assert action[1] > 0
    mirrored, _ = policy.predict(make_obs(goal=(3.0, -3.0)))
    np.testing.assert_allclose(mirrored, action * [1, -1], atol=1e-6)


def test_obstacle_ahead_repels_and_emergency_brakes():
    policy = PotentialFieldPolicy(ENV_CFG, PAPER)
    # wall cells 0.85 m ahead of the front point, closing at 2 m/s: ρ_s ≈ 0.07 m < ρ_m ≈ 0.92 m
    obs = make_obs(goal=(10.0, 0.0), speed=2.0, cells=[(1.25, 0.25), (1.25, -0.25)])
    action, _ = policy.predict(obs)
    diag = policy.last_diagnostics
    assert diag["emergency"] is True
    assert action[0] == pytest.approx((2.0 - 2.0 * 0.05) / 2.0)  # braking at a_max
    assert diag["forces"]["repulsive_front"][0] < 0
    # the same cells 4 m further away: no emergency, weaker push, no braking ramp
    far = make_obs(goal=(10.0, 0.0), speed=2.0, cells=[(4.25, 0.25), (4.25, -0.25)])
    action_far, _ = policy.predict(far)
    assert policy.last_diagnostics["emergency"] is False
    assert (
        -diag["forces"]["repulsive_front"][0]
        > -policy.last_diagnostics["forces"]["repulsive_front"][0]
        > 0
    )


def test_hysteresis_keeps_repelling_while_receding_slowly():
    cells = [(2.25, 0.25), (2.25, -0.25)]
    obs = make_obs(goal=(10.0, 0.0), speed=-0.2, cells=cells)
    default = PotentialFieldPolicy(ENV_CFG, PotentialFieldConfig(speed_filter_time=0.0))
    latched = fresh_memory(1)
    latched[0, MEMORY_FIELDS.index("latch_front")] = 1.0
    default.predict(obs, latched)
    rep = default.last_diagnostics["forces"]["repulsive_front"]
    # position-only limit: −η/ρ_s² along n_RO, ρ_s = |(1.85, ±0.25)| − 0.25 − r_b
    d = math.hypot(1.85, 0.25)
    rho_s = d - 0.25 - ENV_CFG.vehicle.body_radius
    assert rep[0] == pytest.approx(-2.0 / rho_s**2 * 1.85 / d, rel=1e-9)
    paper = PotentialFieldPolicy(ENV_CFG, PAPER)
    paper.predict(obs, latched)
    assert paper.last_diagnostics["forces"]["repulsive_front"] == (0.0, 0.0)


def test_trap_detection_starts_a_sub_goal_escape_and_episode_start_resets_it():
    policy = PotentialFieldPolicy(ENV_CFG, PotentialFieldConfig(limit_accel=False))
    obs = make_obs(goal=(10.0, 0.0))  # the goal distance never shrinks: no progress
    state = None
    steps = int(round(5.0 / ENV_CFG.dt))  # trap_time; the first call sets the reference
    for _ in range(steps):
        action, state = policy.predict(obs, state)
    assert state[0, MEMORY_FIELDS.index("escape_time")] == 0.0
    assert action[1] == pytest.approx(0.0)
    action, state = policy.predict(obs, state)
    assert state[0, MEMORY_FIELDS.index("escape_time")] == pytest.approx(5.0)
    # undecided side → right: the sub-goal is 60° to the right, so the wheels turn right
    assert state[0, MEMORY_FIELDS.index("escape_side")] == -1.0
    assert action[1] < 0
    attr = policy.last_diagnostics["forces"]["attractive"]
    assert math.atan2(attr[1], attr[0]) == pytest.approx(-math.radians(60), abs=0.05)
    action, state = policy.predict(obs, state, episode_start=np.array([True]))
    assert state[0, MEMORY_FIELDS.index("escape_time")] == 0.0
    assert action[1] == pytest.approx(0.0)


# --- SB3 interface ---------------------------------------------------------------------


def test_batched_predict_matches_single_calls_and_shapes():
    policy = PotentialFieldPolicy(ENV_CFG)
    singles = [
        make_obs(goal=(3.0, 3.0)),
        make_obs(goal=(8.0, -2.0), speed=1.0, steer=0.2, cells=[(3.25, -0.75)]),
        make_obs(goal=(-5.0, 1.0), speed=-0.5),
    ]
    batch = {k: np.stack([o[k] for o in singles]) for k in singles[0]}
    actions, state = policy.predict(batch, None, episode_start=np.ones(3, bool))
    assert actions.shape == (3, 2) and actions.dtype == np.float32
    assert state.shape == (3, len(MEMORY_FIELDS))
    assert np.all(np.abs(actions) <= 1.0)
    for i, obs in enumerate(singles):
        single, single_state = policy.predict(obs)
        assert single.shape == (2,) and single.dtype == np.float32
        np.testing.assert_array_equal(single, actions[i])
        np.testing.assert_array_equal(single_state[0], state[i])


def test_diagnostics_follow_the_contract():
    policy = PotentialFieldPolicy(ENV_CFG)
    assert diagnostics_of(policy) is None
    policy.predict(make_obs(goal=(8.0, 2.0), speed=1.5, cells=[(3.25, 1.25), (-2.25, -1.75)]))
    diag = diagnostics_of(policy)
    assert set(diag) == {"frame", "points", "forces", "emergency", "u1", "u2"}
    assert diag["frame"] == "body"
    assert diag["points"] == {"front": (0.4, 0.0), "rear": (-0.4, 0.0)}
    f = diag["forces"]
    assert set(f) == {"attractive", "repulsive_front", "repulsive_rear", "total"}
    total = np.add(np.add(f["attractive"], f["repulsive_front"]), f["repulsive_rear"])
    np.testing.assert_allclose(f["total"], total)
    assert isinstance(diag["emergency"], bool)
    assert isinstance(diag["u1"], float) and isinstance(diag["u2"], float)


def test_bad_observations_are_rejected():
    policy = PotentialFieldPolicy(ENV_CFG)
    obs = make_obs()
    with pytest.raises(ValueError, match="grid"):
        policy.predict({**obs, "grid": np.zeros((1, 32, 32), np.uint8)})
    bad = obs["state"].copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        policy.predict({**obs, "state": bad})
    with pytest.raises(ValueError, match="rows"):
        policy.predict(obs, fresh_memory(2))
    with pytest.raises(ValueError, match="state"):
        policy.predict({"grid": obs["grid"]})


def test_factory_and_random_policy():
    assert {"potential-field", "potential-field-paper", "random"} <= set(policy_names())
    pf = make_policy("potential-field", ENV_CFG, config=PAPER)
    assert isinstance(pf, PotentialFieldPolicy) and pf.config is PAPER
    assert isinstance(pf, Policy)
    paper = make_policy("potential-field-paper", ENV_CFG, eta=3.0)
    assert paper.config == PotentialFieldConfig.paper(eta=3.0)
    rnd = make_policy("random", ENV_CFG, rng=3)
    a, s = rnd.predict(make_obs())
    b, _ = RandomPolicy(3).predict(make_obs())
    assert a.shape == (2,) and a.dtype == np.float32 and s is None
    np.testing.assert_array_equal(a, b)
    batch = {k: np.stack([v, v]) for k, v in make_obs().items()}
    assert rnd.predict(batch)[0].shape == (2, 2)
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        make_policy("nope", ENV_CFG)


# --- through the env (perceiving only through lidar + grid) ----------------------------


def run_env(scenario, config, seed=0):
    env = gym.make("CarNav-v0", scenario=scenario)
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    policy = PotentialFieldPolicy(base.config, config)
    state, start = None, np.array([True])
    trace = []
    while True:
        action, state = policy.predict(obs, state, episode_start=start)
        start = np.array([False])
        diag = policy.last_diagnostics
        obs, _, terminated, truncated, info = env.step(action)
        f = diag["forces"]
        trace.append(
            {
                "pose": info["pose"],
                "t": info["sim_time"],
                "att": math.hypot(*f["attractive"]),
                "rep": math.hypot(*f["repulsive_front"]) + math.hypot(*f["repulsive_rear"]),
                "clear": obstacle_clearances(info["pose"], base.layout, base.config.vehicle),
            }
        )
        if terminated or truncated:
            break
    env.close()
    return info, trace


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_paper_scenario_reaches_the_target(preset):
    config = PAPER if preset == "paper" else PotentialFieldConfig()
    info, trace = run_env("paper", config)
    assert info["goal_reached"] and not info["collision"]
    assert 20.0 <= info["sim_time"] <= 35.0
    clear = np.array([r["clear"] for r in trace]).min(axis=0)
    assert clear.shape == (2,) and np.all(clear >= 0.5)
    att = np.array([r["att"] for r in trace])
    rep = np.array([r["rep"] for r in trace])
    t = np.array([r["t"] for r in trace])
    pos = np.array([r["pose"][:2] for r in trace])
    # the attraction falls steadily to about zero
    assert np.all(np.diff(att) <= 0.01) and att[0] > 8.0 and att[-1] < 0.05
    # the repulsion is zero at the start and at the end and peaks near the second obstacle
    assert rep[t < 3.0].max() == 0.0 and rep[t > t[-1] - 5.0].max() == 0.0
    peak = pos[rep.argmax()]
    assert np.linalg.norm(peak - (20, 20)) < np.linalg.norm(peak - (6, 10))
    assert np.linalg.norm(peak - (20, 20)) < 5.0
    # it passes obstacle (6, 10) on its lower-right and swerves right round (20, 20)
    for centre in [(6.0, 10.0), (20.0, 20.0)]:
        closest = pos[np.argmin(np.linalg.norm(pos - centre, axis=1))]
        assert closest[1] - centre[1] < closest[0] - centre[0]


def test_experiment_box_swerves_right_and_reaches_the_target():
    info, trace = run_env("experiment-box", PotentialFieldConfig())
    assert info["goal_reached"] and not info["collision"]
    pos = np.array([r["pose"][:2] for r in trace])
    at_box = pos[np.argmin(np.abs(pos[:, 0] - 8.0))]
    assert at_box[1] < -0.5  # the box (centre y = +0.5) is passed on the car's right side
    assert min(r["clear"].min() for r in trace) > 0.5


class _TrapScenario:
    """docs/ALGORITHMS.md §6.1: aligned with the target and a single disc on the line."""

    def sample(self, rng):
        return Layout(
            np.array([[20.0, 20.0, 1.0]]),
            (),
            (0.0, 0.0, math.pi / 4),
            (30.0, 30.0),
            (-5, -5, 35, 35),
        )


def test_trap_stalls_the_paper_controller_and_the_escape_frees_it():
    env = gym.make("CarNav-v0", scenario=_TrapScenario(), max_episode_steps=800)
    outcomes = {}
    for preset, config in [("paper", PAPER), ("default", PotentialFieldConfig())]:
        policy = PotentialFieldPolicy(env.unwrapped.config, config)
        obs, info = env.reset(seed=0)
        state = None
        for _ in range(800):
            action, state = policy.predict(obs, state)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        outcomes[preset] = info
    env.close()
    assert not outcomes["paper"]["goal_reached"] and not outcomes["paper"]["collision"]
    assert outcomes["paper"]["distance_to_goal"] > 10.0  # stuck in front of the disc
    assert outcomes["default"]["goal_reached"] and not outcomes["default"]["collision"]


def test_sb3_evaluate_policy_drives_the_policy():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("CarNav-v0", scenario="experiment-box"))
    policy = PotentialFieldPolicy(env.unwrapped.config)
    rewards, lengths = evaluate_policy(policy, env, n_eval_episodes=1, return_episode_rewards=True)
    env.close()
    # reaching the goal ends the episode early (before the 1200-step limit) with the bonus
    assert lengths[0] < 1200 and rewards[0] > 10.0
