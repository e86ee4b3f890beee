"""potential-field-global: the route's laws, replanning, no route, and whole episodes."""

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401
from carnav_env.config import CarNavConfig, MapObservationConfig
from carnav_env.metrics import StaticClearance
from carnav_env.observation import OBSTACLE_FIELDS, OBSTACLE_SLOTS, STATE_FIELDS, STATE_INDEX
from carnav_env.scenarios import Layout, box_polygon
from controllers import make_policy
from controllers.global_policy import GlobalPolicyConfig, GlobalPotentialFieldPolicy
from controllers.planning import RoutePlanner, RoutePlannerConfig
from controllers.registry import policy_env_config, registered_env_config

CFG = CarNavConfig()
M, CELL = 128, CFG.grid.cell
S = CFG.grid.crop_size


def crop_of(window, pose):
    """The egocentric crop of a window at a pose (nearest cell, the env's convention)."""
    c = (np.arange(S) + 0.5 - 0.5 * S) * CELL
    xb, yb = np.meshgrid(c, c)  # [row, col] = (y_b, x_b)
    ct, st = math.cos(pose[2]), math.sin(pose[2])
    wx = pose[0] + ct * xb - st * yb
    wy = pose[1] + st * xb + ct * yb
    col, row = np.floor(wx / CELL).astype(int), np.floor(wy / CELL).astype(int)
    ok = (row >= 0) & (row < M) & (col >= 0) & (col < M)
    crop = np.zeros((1, S, S), dtype=np.uint8)
    crop[0][ok] = window[row[ok], col[ok]]
    return crop


def make_obs(window, pose, goal, speed=0.0, steer=0.0):
    """A synthetic observation: a window, the pose in it and the goal in its frame."""
    window = np.asarray(window, dtype=np.uint8)
    dx, dy = goal[0] - pose[0], goal[1] - pose[1]
    ct, st = math.cos(pose[2]), math.sin(pose[2])
    gx, gy = ct * dx + st * dy, -st * dx + ct * dy
    state = np.zeros(len(STATE_FIELDS), dtype=np.float32)
    d = math.hypot(gx, gy)
    for name, v in {
        "goal_x": gx,
        "goal_y": gy,
        "goal_distance": d,
        "goal_bearing_sin": gy / d,
        "goal_bearing_cos": gx / d,
        "speed": speed,
        "steer": steer,
    }.items():
        state[STATE_INDEX[name]] = v
    return {
        "scan": np.full(CFG.lidar.n_beams, CFG.lidar.max_range, np.float32),
        "grid": crop_of(window, pose),
        "state": state,
        "obstacles": np.zeros(OBSTACLE_SLOTS * len(OBSTACLE_FIELDS), np.float32),
        "map": window[None].copy(),
        "map_pose": np.array(pose, dtype=np.float32),
    }


def world_route(policy, obs):
    """The diagnostics route in the window's frame."""
    d = policy.last_diagnostics
    x, y, th = (float(v) for v in obs["map_pose"])
    r = np.asarray(d["route"]).reshape(-1, 2)
    ct, st = math.cos(th), math.sin(th)
    return np.column_stack((x + ct * r[:, 0] - st * r[:, 1], y + st * r[:, 0] + ct * r[:, 1]))


def min_centre_distance(points, occupied, step=0.05):
    """Independent check: smallest distance from route samples to occupied cell centres."""
    centres = (np.argwhere(occupied)[:, ::-1] + 0.5) * CELL  # (x, y)
    best = math.inf
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(2, int(math.dist(a, b) / step) + 1)
        samples = a + np.linspace(0, 1, n)[:, None] * (b - a)
        d = np.hypot(
            samples[:, None, 0] - centres[None, :, 0], samples[:, None, 1] - centres[None, :, 1]
        )
        best = min(best, float(d.min()))
    return best


def passable_cells(points, lethal, step=0.05):
    """Whether every sample of the polyline lies in a cell outside the inflation."""
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(2, int(math.dist(a, b) / step) + 1)
        samples = a + np.linspace(0, 1, n)[:, None] * (b - a)
        rows = np.floor(samples[:, 1] / CELL).astype(int)
        cols = np.floor(samples[:, 0] / CELL).astype(int)
        if lethal[rows, cols].any():
            return False
    return True


def random_window(rng, n_discs=25):
    win = np.zeros((M, M), dtype=np.uint8)
    yy, xx = np.mgrid[0:M, 0:M]
    for _ in range(n_discs):
        cx, cy, r = rng.uniform(0, M), rng.uniform(0, M), rng.uniform(1, 6)
        win[(xx - cx) ** 2 + (yy - cy) ** 2 <= r * r] = 255
    return win


@pytest.mark.parametrize("seed", range(12))
def test_the_route_never_enters_an_inflated_cell(seed):
    rng = np.random.default_rng(seed)
    win = random_window(rng)
    planner = RoutePlanner(RoutePlannerConfig(), CFG.vehicle, CELL, 128)
    occ = win >= 128
    # The impassable cells, computed independently: centre within the lethal radius of
    # an occupied cell's centre.
    centres = (np.argwhere(occ) + 0.5) * CELL
    grid = (np.stack(np.mgrid[0:M, 0:M], axis=-1) + 0.5) * CELL
    lethal = np.zeros((M, M), dtype=bool)
    for c in centres:
        lethal |= np.hypot(*(grid - c).transpose(2, 0, 1)) <= planner.lethal_radius
    free = np.argwhere(~lethal)
    start = tuple((free[rng.integers(len(free))][::-1] + 0.5) * CELL)
    goal = tuple((free[rng.integers(len(free))][::-1] + 0.5) * CELL)
    route = planner.plan(win, start, goal, heading=float(rng.uniform(-3, 3)))
    if route.status != 0:
        assert route.status == 1 and len(route.points) == 0
        return
    assert np.allclose(route.points[0], start) and np.allclose(route.points[-1], goal)
    assert passable_cells(route.points, lethal)
    # So no point of the route comes nearer to an obstacle centre than the contact radius.
    assert min_centre_distance(route.points, occ) > planner.contact_radius


def test_behind_the_start_pose_the_route_keeps_out_of_the_blind_sector():
    # Nothing seen (all 0) and the target behind-left: pulled taut, the route cuts
    # diagonally through the never-seen cells behind the car; with the start pose as
    # blind_from it crosses none of them off the band straight behind the car.
    planner = RoutePlanner(RoutePlannerConfig(), CFG.vehicle, CELL, 128)
    win = np.zeros((M, M), dtype=np.uint8)
    start, goal = (32.2, 32.2), (20.2, 36.2)
    slack = 0.5 * math.sqrt(2) * CELL  # where the cell chain steps out of a region

    def in_blind_sector(route):
        pts = route.points
        t = np.linspace(0.0, 1.0, 41)[None, :, None]
        samples = (pts[:-1, None] + t * (pts[1:] - pts[:-1])[:, None]).reshape(-1, 2)
        dx, dy = (samples - start).T
        behind = dx < -(planner.config.rear_offset + slack)
        off_band = np.abs(dy) > planner.config.blind_band + slack
        near = np.hypot(dx, dy) < planner.config.rear_radius - slack
        return int(np.sum(behind & off_band & near))

    free = planner.plan(win, start, goal, heading=0.0)
    blind = planner.plan(win, start, goal, heading=0.0, blind_from=(*start, 0.0))
    assert free.status == blind.status == 0
    assert in_blind_sector(free) > 0 and in_blind_sector(blind) == 0
    assert np.allclose(blind.points[-1], goal)
    # The start pose far behind the car (it drove forward from there): no blind cost.
    ahead = planner.plan(win, start, goal, heading=0.0, blind_from=(start[0] - 8, start[1], 0.0))
    np.testing.assert_allclose(ahead.points, free.points)


def test_a_new_wall_across_the_route_is_replanned_around_at_once():
    policy = GlobalPotentialFieldPolicy(CFG)
    win = np.zeros((M, M), dtype=np.uint8)
    pose, goal = (32.2, 32.2, 0.0), (52.2, 32.2)
    obs = make_obs(win, pose, goal)
    _, state = policy.predict(obs)
    first = world_route(policy, obs)
    assert policy.last_diagnostics["replanned"] == "first"
    assert len(first) == 2  # free space: straight to the goal
    _, state = policy.predict(obs, state)
    assert policy.last_diagnostics["replanned"] is None  # nothing changed, no replan
    wall = win.copy()
    wall[50:80, 80:82] = 255  # x in [40, 41] m, y in [25, 40] m: across the route
    obs = make_obs(wall, pose, goal)
    _, state = policy.predict(obs, state)
    d = policy.last_diagnostics
    assert d["replanned"] == "blocked"
    second = world_route(policy, obs)
    occ = wall >= 128
    assert min_centre_distance(second, occ) > policy.planner.contact_radius
    assert np.sum(np.hypot(*np.diff(second, axis=0).T)) > 20.5  # a detour round the wall


def ring(win, cx, cy, half):
    """A closed square wall of half-side ``half`` cells round cell (cx, cy)."""
    win[cy - half : cy + half + 1, cx - half] = 255
    win[cy - half : cy + half + 1, cx + half] = 255
    win[cy - half, cx - half : cx + half + 1] = 255
    win[cy + half, cx - half : cx + half + 1] = 255
    return win


def test_an_enclosed_target_reports_no_route_brakes_and_keeps_replanning():
    policy = GlobalPotentialFieldPolicy(CFG)
    dt, a_max = CFG.dt, policy.config.local.a_max
    win = ring(np.zeros((M, M), dtype=np.uint8), 100, 64, 6)
    pose, goal = (32.2, 32.2, 0.0), (50.2, 32.2)
    speed, state = 1.5, None
    replans = []
    for _ in range(30):
        action, state = policy.predict(make_obs(win, pose, goal, speed=speed), state)
        d = policy.last_diagnostics
        assert d["no_route"] and d["route_status"] == "no-route" and len(d["route"]) == 0
        assert d["lookahead"] is None
        new_speed = float(action[0]) * CFG.vehicle.max_speed
        assert new_speed == pytest.approx(max(speed - a_max * dt, 0.0), abs=1e-6)
        assert action[1] == 0.0
        speed = new_speed
        replans.append(d["replanned"])
    assert speed == 0.0
    period = round(policy.config.replan_period / dt)
    assert replans[0] == "first" and replans[period] == "no-route"
    assert sum(r is not None for r in replans) == 1 + (len(replans) - 1) // period
    # The map opens up (a door in the ring): the next replan finds the way in.
    win[64, 94] = 0
    win[63:66, 94] = 0
    for _ in range(period):
        action, state = policy.predict(make_obs(win, pose, goal), state)
    d = policy.last_diagnostics
    assert not d["no_route"] and d["route_status"] == "ok"
    # Straight through the door (in line with the car and the goal), ending at the goal.
    np.testing.assert_allclose(d["route"][-1], (goal[0] - pose[0], goal[1] - pose[1]), atol=1e-5)


def test_a_target_inside_an_obstacle_is_goal_blocked():
    policy = GlobalPotentialFieldPolicy(CFG)
    win = np.zeros((M, M), dtype=np.uint8)
    win[60:70, 95:105] = 255
    action, _ = policy.predict(make_obs(win, (32.2, 32.2, 0.0), (50.2, 32.2), speed=1.0))
    d = policy.last_diagnostics
    assert d["no_route"] and d["route_status"] == "goal-blocked"
    assert action[0] < 0.5  # braking from 1 m/s


def test_a_shifted_window_keeps_the_route_without_a_replan():
    policy = GlobalPotentialFieldPolicy(CFG)
    rng = np.random.default_rng(4)
    win = random_window(rng, 10)
    win[56:72, 56:72] = 0  # keep the car's surroundings free
    pose, goal = (32.3, 32.1, 0.4), (60.0, 50.0)
    obs = make_obs(win, pose, goal)
    _, state = policy.predict(obs)
    before = world_route(policy, obs)
    # The car moves 0.1 m east and the window's corner jumps one cell east, two north:
    # the content moves one cell west, two south, and the pose in the window with it.
    shifted = np.zeros_like(win)
    shifted[:-2, :-1] = win[2:, 1:]
    moved = (pose[0] + 0.1 - CELL, pose[1] - 2 * CELL, pose[2])
    obs = make_obs(shifted, moved, (goal[0] - CELL, goal[1] - 2 * CELL))
    _, state = policy.predict(obs, state)
    assert policy.last_diagnostics["replanned"] is None
    after = world_route(policy, obs) + [CELL, 2 * CELL]
    np.testing.assert_allclose(after[1:], before[1:], atol=1e-9)


def test_predict_batches_validates_and_is_registered():
    policy = make_policy("potential-field-global", CFG)
    assert isinstance(policy, GlobalPotentialFieldPolicy)
    win = random_window(np.random.default_rng(1), 8)
    win[56:72, 56:72] = 0
    a = make_obs(win, (32.2, 32.2, 0.0), (50.0, 40.0), speed=0.5)
    b = make_obs(win, (32.4, 32.3, 1.0), (20.0, 50.0))
    batch = {k: np.stack([a[k], b[k]]) for k in a}
    actions, state = policy.predict(batch, episode_start=np.array([True, True]))
    single_a, _ = policy.predict(a)
    single_b, _ = policy.predict(b)
    assert np.array_equal(actions, np.stack([single_a, single_b]))
    assert state.shape == (2, policy.width)
    with pytest.raises(
        ValueError, match=r"lacks \['map'\].*CarNavConfig\(map=MapObservationConfig"
    ):
        policy.predict({k: v for k, v in a.items() if k != "map"})
    # The env without the map option: the same clear error, naming the config.
    env = gym.make("CarNav-v0", scenario="paper")
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"MapObservationConfig\(\)"):
        policy.predict(obs)
    env.close()
    assert policy_env_config("potential-field-global").map == MapObservationConfig()
    assert policy_env_config("potential-field").map is None
    custom = CarNavConfig(map=MapObservationConfig(size=64))
    assert policy_env_config("potential-field-global", custom) is custom
    with pytest.raises(ValueError, match="map_pose"):
        policy.predict({**a, "map_pose": np.array([np.nan, 0, 0], np.float32)})
    with pytest.raises(ValueError, match="GlobalPolicyConfig.lookahead"):
        GlobalPolicyConfig(lookahead=0.0)
    with pytest.raises(ValueError, match="RoutePlannerConfig.soft_radius"):
        RoutePlannerConfig(soft_radius=-1.0)


# --------------------------------------------------------------------- whole episodes
@dataclass(frozen=True)
class FixedScenario:
    layout: Layout

    def sample(self, rng):
        return self.layout


def drive(scenario, seed=0, steps=1200, scenario_options=None, config=None, env_id="CarNav-v0"):
    env = gym.make(
        env_id,
        scenario=scenario,
        scenario_options=scenario_options,
        max_episode_steps=steps,
        config=policy_env_config("potential-field-global", registered_env_config(env_id)),
    )
    if config is None:
        policy = make_policy("potential-field-global", env.unwrapped.config)
    else:
        policy = GlobalPotentialFieldPolicy(env.unwrapped.config, config)
    obs, info = env.reset(seed=seed)
    layout, veh = env.unwrapped.layout, env.unwrapped.config.vehicle
    clearance = StaticClearance()
    state, clear, speeds, diags = None, math.inf, [], []
    while True:
        action, state = policy.predict(obs, state)
        diags.append(policy.last_diagnostics)
        obs, _, terminated, truncated, info = env.step(action)
        speeds.append(info["speed"])
        clear = min(clear, clearance(info["pose"], layout, veh, layout.walls))
        if terminated or truncated:
            break
    env.close()
    return info, clear, np.array(speeds), diags


def test_paper_is_reached_with_half_a_metre_of_clearance():
    info, clear, _, _ = drive("paper")
    assert info["goal_reached"] and not info["collision"]
    assert clear >= 0.5


@pytest.mark.parametrize(
    "kind, seed", [("pocket", 1), ("wall-gap", 2), ("curtain", 3), ("corridor", 4)]
)
def test_each_trap_kind_is_solved(kind, seed):
    info, clear, _, _ = drive("trap", seed, scenario_options={"kind": kind, "difficulty": 1.0})
    assert info["goal_reached"] and not info["collision"] and clear > 0.0


def test_the_car_reverses_out_of_a_dead_end():
    # The car faces the closed end of a corridor 2.6 m wide (less than its turning
    # circle); the target lies behind it.
    walls = (
        box_polygon(3.5, 1.5, 9.0, 0.4),
        box_polygon(3.5, -1.5, 9.0, 0.4),
        box_polygon(8.2, 0.0, 0.4, 3.4),
    )
    # The laser never saw the corridor's walls behind the car (the map reads them 0, as
    # free): the blind-sector cost keeps the reversal straight until it is out.
    layout = Layout(np.zeros((0, 3)), walls, (4.0, 0.0, 0.0), (-8.0, 4.0), (-16, -10, 12, 10), True)
    info, clear, speeds, _ = drive(FixedScenario(layout), steps=900)
    assert info["goal_reached"] and not info["collision"] and clear > 0.0
    assert speeds.min() < -0.5  # it backed out


def test_without_the_blind_sector_cost_the_reversal_cuts_the_unseen_wall():
    # The same dead end with blind_penalty = 0: the route is pulled taut through the
    # corridor wall the laser never saw, and the car reverses into it.
    walls = (
        box_polygon(3.5, 1.5, 9.0, 0.4),
        box_polygon(3.5, -1.5, 9.0, 0.4),
        box_polygon(8.2, 0.0, 0.4, 3.4),
    )
    layout = Layout(np.zeros((0, 3)), walls, (4.0, 0.0, 0.0), (-8.0, 4.0), (-16, -10, 12, 10), True)
    off = GlobalPolicyConfig(planner=RoutePlannerConfig(blind_penalty=0.0))
    info, _, _, _ = drive(FixedScenario(layout), steps=900, config=off)
    assert info["collision"] and not info["goal_reached"]


def test_an_enclosed_target_in_the_env_stops_the_car():
    ring_walls = (
        box_polygon(15.0, 3.0, 6.4, 0.4),
        box_polygon(15.0, -3.0, 6.4, 0.4),
        box_polygon(12.0, 0.0, 0.4, 6.4),
        box_polygon(18.0, 0.0, 0.4, 6.4),
    )
    layout = Layout(
        np.zeros((0, 3)), ring_walls, (0.0, 0.0, 0.0), (15.0, 0.0), (-10, -15, 30, 15), True
    )
    info, clear, speeds, diags = drive(FixedScenario(layout), steps=800)
    assert not info["collision"] and not info["goal_reached"]
    assert diags[-1]["no_route"] and speeds[-1] == 0.0
    assert np.all(speeds[-20:] == 0.0)


def test_episodes_are_deterministic():
    a = drive("trap", 9, steps=120)
    b = drive("trap", 9, steps=120)
    assert np.array_equal(a[2], b[2]) and np.array_equal(a[0]["pose"], b[0]["pose"])


def test_registered_env_configs_get_the_map_option():
    from carnav_env import FAST_CONFIG

    fast = policy_env_config("potential-field-global", registered_env_config("CarNav-fast-v0"))
    assert fast.decision_hz == FAST_CONFIG["decision_hz"] and fast.map == MapObservationConfig()
    assert registered_env_config("CarNav-v0") == CarNavConfig()


def test_a_moving_target_is_caught_not_trailed():
    # The target walks away at 0.5 m/s; attraction to the route's stale end trailed it at
    # 0.7 m until the time limit.
    info, _, _, _ = drive("moving-target", 200_000, steps=1200)
    assert info["goal_reached"] and not info["collision"] and info["sim_time"] < 20.0


def test_a_movers_trail_is_not_a_wall_and_the_car_yields_to_it():
    from carnav_env.observation import OBSTACLE_INDEX

    config = GlobalPolicyConfig(trail_time=5.0, yield_time=3.0, predict_time=0.0)
    policy = GlobalPotentialFieldPolicy(CFG, config)
    # A mover at (42, 40) [m] walks south at 1 m/s; the hits it left over the last 4 s
    # stand in the map as a wall from y = 40 up to y = 44, across the route 32 -> 52 along
    # y = 42. Seen from the car at (38.7, 42.2), heading east.
    win = np.zeros((M, M), dtype=np.uint8)
    win[80:89, 83:85] = 255  # x in [41.5, 42.5], y in [40, 44.5]
    pose, goal = (38.7, 42.2, 0.0), (52.2, 42.2)
    obs = make_obs(win, pose, goal, speed=2.0)
    row = np.zeros(len(OBSTACLE_FIELDS), np.float32)
    for name, v in {"x": 42.0 - 38.7, "y": 40.0 - 42.2, "vx": 0.0, "vy": -1.0,
                    "radius": 0.6, "valid": 1.0}.items():  # fmt: skip
        row[OBSTACLE_INDEX[name]] = v
    obs["obstacles"][: len(row)] = row
    policy.predict(obs)
    d = policy.last_diagnostics
    assert len(d["route"]) == 2  # straight through the trail: the route sees no wall
    # Moving south at 1 m/s it will not reach y = 42 again: no yield, full speed ahead.
    assert d["speed_limit"] == pytest.approx(CFG.vehicle.max_speed)
    # The same mover walking north crosses the route ahead within 3 s: the car yields.
    obs["obstacles"][OBSTACLE_INDEX["vy"]] = 1.0
    obs["map"][0, 72:81, 83:85] = 255  # its trail now lies south of it
    obs["map"][0, 81:89, 83:85] = 0
    policy.predict(obs)
    d = policy.last_diagnostics
    a_max, margin = policy.config.local.a_max, policy.config.yield_margin
    # The swept cells (centres within 0.6 m of the disc's path: x = 41.75, 42.25) meet the
    # route where it comes within the impassable radius of x = 41.75 (sampled every 1/8 m).
    contact = 41.75 - policy.planner.lethal_radius - pose[0]
    stop = math.sqrt(2 * a_max * (contact - margin))
    assert stop < CFG.vehicle.max_speed
    assert d["speed_limit"] == pytest.approx(stop, abs=0.15)


def test_a_crossing_mover_is_passed_behind_not_in_front():
    # crossing seed 200007: a box walks south across the route at 1.14 m/s (x = 16.57);
    # drawn where it would go over the next second, the route detoured south, in front of
    # it, and it ran into the car. Drawn where it will be when the car can get there, the
    # route passes behind it (north).
    env_id = "CarNav-fast-v0"
    config = policy_env_config("potential-field-global", registered_env_config(env_id))
    env = gym.make(env_id, scenario="crossing", config=config)
    policy = make_policy("potential-field-global", env.unwrapped.config)
    obs, info = env.reset(seed=200_007)
    layout = env.unwrapped.layout
    (mover,) = layout.movers
    x_line, vy = mover.motion.origin[0], mover.motion.velocity_xy[1]
    assert vy < 0  # walks south: behind it is north
    state, gaps = None, []
    while True:
        action, state = policy.predict(obs, state)
        obs, _, terminated, truncated, info = env.step(action)
        x, y = info["pose"][:2]
        if abs(x - x_line) < 1.0:  # the car's centre near the mover's line
            gaps.append(y - layout.mover_centres(info["sim_time"])[0, 1])
        if terminated or truncated:
            break
    env.close()
    assert info["goal_reached"] and not info["collision"]
    # North of the box's centre (behind it) by more than its half length and 1 m.
    assert gaps and min(gaps) > 0.6 + 1.0


def test_movers_are_drawn_where_they_will_be_when_the_car_can_get_there():
    from controllers.movers import mark_conflicts, mark_swept

    car, speed, cell = (10.0, 10.0), 2.0, CELL
    # Next to the car (every earliest arrival within the margin before) and cut at the
    # horizon: the plain sweep.
    near = np.array([[11.0, 10.0, 0.5, 0.0, 1.0]])
    a = np.zeros((M, M), bool)
    b = np.zeros((M, M), bool)
    mark_conflicts(a, near, car, speed, before=2.0, after=1.0, horizon=1.0, cell=cell)
    mark_swept(b, near, 1.0, cell)
    assert a.any() and np.array_equal(a, b)
    # A mover 6 m ahead walking south across the car's line at 1 m/s, 3 m north of it.
    far = np.array([[16.0, 13.0, 0.5, 0.0, -1.0]])
    occ = np.zeros((M, M), bool)
    mark_conflicts(occ, far, car, speed, before=0.5, after=1.0, horizon=4.0, cell=cell)
    col = int(16.0 / cell)
    ys = (np.nonzero(occ[:, col])[0] + 0.5) * cell
    # Where it stands now it will have left before the car (>= 3.2 s away) gets there.
    assert not occ[int(13.0 / cell), col]
    # The car reaches x = 16 after 3 s at the earliest (from 2.5 s with the margin): the
    # mover is then south of y = 10.5 and goes on south, across the car's line.
    assert ys.min() < 10.0 < ys.max() <= 13.0 - 2.5 + 0.5
    # Independent check of every marked cell: the disc covers it within the window.
    rows, cols = np.nonzero(occ)
    px, py = (cols + 0.5) * cell, (rows + 0.5) * cell
    arrival = np.hypot(px - car[0], py - car[1]) / speed
    t = np.arange(0.0, 4.0 + 1e-9, 0.25)[:, None]
    cover = (px - 16.0) ** 2 + (py - (13.0 - t)) ** 2 <= 0.25
    inside = (t >= arrival - 0.5) & (t <= arrival + 1.0)
    assert np.all(np.any(cover & inside, axis=0))
    # And the route planned round it passes behind (north of) it, not in front.
    planner = RoutePlanner(RoutePlannerConfig(), CFG.vehicle, cell, 128)
    route = planner.plan(np.zeros((M, M), np.uint8), car, (30.0, 10.0), (), 0.0, occ)
    crossing = np.interp(16.0, route.points[:, 0], route.points[:, 1])
    assert crossing > 10.0 + 0.5 + planner.lethal_radius
