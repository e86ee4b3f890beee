"""The ``mission`` scenario in CarNav-v0: waypoint order, the goal, the fence, time, geodesy."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401
from carnav_env.missions import Mission, MissionError, MissionGenerator
from carnav_env.missions.progress import MissionProgress
from carnav_env.observation import STATE_INDEX, goal_in_body_frame
from carnav_env.scenarios import MissionScenario
from controllers import make_policy

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
ORIGIN = (47.3769, 8.5417, 408.0)  # far from the config's default GNSS origin


def small_mission(fence: bool = True, **kw) -> Mission:
    """Three waypoints on a 60 m dog-leg, a fence 8 m round it."""
    wps = [(20.0, 0.0), (40.0, 10.0), (50.0, 30.0)]
    fence_xy = [(-8.0, -8.0), (58.0, -8.0), (58.0, 38.0), (-8.0, 38.0)] if fence else None
    return Mission.from_xy(ORIGIN, wps, start_xy=(0.0, 0.0), fence_xy=fence_xy, **kw)


def make_env(mission, **options):
    return gym.make(
        "CarNav-v0",
        scenario="mission",
        scenario_options={"mission": mission, "clutter": None, **options},
        max_episode_steps=-1,
    )


def drive(env, policy, seed=0, limit=20_000):
    obs, info = env.reset(seed=seed)
    infos, rewards, goal_terms = [info], [], []
    for _ in range(limit):
        action, _ = policy.predict(obs, deterministic=True)
        obs, r, term, trunc, info = env.step(action)
        infos.append(info)
        rewards.append(r)
        goal_terms.append(info["reward_terms"]["goal"])
        if term or trunc:
            return obs, infos, rewards, goal_terms, term, trunc
    raise AssertionError("episode did not end")


def test_potential_field_visits_the_waypoints_in_order_and_completes():
    m = small_mission()
    env = make_env(m)
    policy = make_policy("potential-field", env.unwrapped.config)
    _, infos, _, goal_terms, term, trunc = drive(env, policy)
    assert term and not trunc
    last = infos[-1]
    assert last["mission_complete"] and last["goal_reached"] and not last["collision"]
    assert not last["geofence_breach"] and last["waypoints"] == 3
    idx = [i["waypoint_index"] for i in infos]
    assert idx[0] == 0 and idx[-1] == 3 and np.all(np.diff(idx) >= 0)
    assert sorted(set(idx)) == [0, 1, 2, 3]  # one at a time, none skipped
    assert sum(goal_terms) == 3.0  # the goal term is paid once per waypoint
    # each switch happens inside that waypoint's acceptance radius
    for k in range(3):
        j = idx.index(k + 1)
        d = math.dist(infos[j]["pose"][:2], m.waypoints_xy[k])
        assert d <= m.acceptance_radii[k] + 1e-9
        assert infos[j - 1]["waypoint_index"] == k
    along = np.array([i["distance_along"] for i in infos])
    assert along[0] == pytest.approx(0.0, abs=1e-9) and along[-1] == pytest.approx(m.length)
    assert last["distance_left"] == 0.0


def test_a_leg_speed_limit_caps_the_speed_command():
    free = small_mission()
    slow = small_mission(speed_limit=0.8)
    speeds = {}
    for name, m in (("free", free), ("slow", slow)):
        env = make_env(m)
        policy = make_policy("potential-field", env.unwrapped.config)
        _, infos, _, _, term, _ = drive(env, policy)
        assert term and infos[-1]["mission_complete"]
        speeds[name] = np.abs([i["speed"] for i in infos])
    assert speeds["free"].max() > 1.5  # the planner drives faster where it may
    assert speeds["slow"].max() <= 0.8 + 1e-12
    assert speeds["slow"].max() >= 0.79  # the limit is reached, not a stop


def test_observation_goal_is_the_active_waypoint():
    m = small_mission()
    env = make_env(m)
    policy = make_policy("potential-field", env.unwrapped.config)
    obs, info = env.reset(seed=0)
    gx, gy = STATE_INDEX["goal_x"], STATE_INDEX["goal_y"]
    seen = set()
    for _ in range(3000):
        k = info["waypoint_index"]
        if k < 3:
            seen.add(k)
            want = goal_in_body_frame(info["estimated_pose"], m.waypoints_xy[k])
            np.testing.assert_allclose(obs["state"][[gx, gy]], want, rtol=1e-6, atol=1e-4)
            np.testing.assert_array_equal(info["target"], m.waypoints_xy[k])
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    assert seen == {0, 1, 2}


def test_gnss_tangent_plane_comes_from_the_mission():
    m = small_mission()
    env = make_env(m)
    obs, info = env.reset(seed=0)
    gnss = env.unwrapped.observer.config.gnss
    assert (gnss.origin_lat_deg, gnss.origin_lon_deg, gnss.origin_h) == m._origin
    # noise-free sensors: the estimate, made from lat/lon through the mission's plane,
    # equals the truth; with the default origin it would be kilometres off.
    for _ in range(5):
        obs, *_, info = env.step(np.array([1.0, 0.0], np.float32))
    np.testing.assert_allclose(info["estimated_pose"][:2], info["pose"][:2], atol=1e-6)
    assert env.unwrapped.config.gnss.origin_lat_deg != ORIGIN[0]  # the user's config stays


def test_leaving_the_fence_terminates_as_a_breach():
    m = small_mission()
    env = make_env(m, fence_margin=1.0)
    obs, info = env.reset(seed=0)
    for _ in range(2000):  # full speed straight east: past waypoint 0, out of the east side
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term or trunc:
            break
    assert term and info["geofence_breach"] and not info["collision"]
    assert not info["mission_complete"] and info["waypoint_index"] == 1
    c = m.fence.clearance(*info["estimated_pose"][:2])
    assert 0.0 < c < 1.0  # ended at the first decision less than the margin inside
    progress = MissionProgress(m, fence_margin=1.0)
    assert progress.breached(*info["estimated_pose"][:2])


def test_no_fence_never_breaches():
    env = make_env(small_mission(fence=False))
    env.reset(seed=0)
    for _ in range(300):
        *_, term, trunc, info = env.step(np.array([1.0, 1.0], np.float32))
        assert not info["geofence_breach"]
        if term or trunc:
            break


def test_time_limit_scales_with_the_mission_length():
    m = small_mission()
    env = make_env(m, time_limit_speed=2.0, time_limit_slack=1.0)
    layout_limit = m.length / 2.0 + 1.0
    env.reset(seed=0)
    assert env.unwrapped.layout.time_limit == pytest.approx(layout_limit)
    steps = 0
    while True:
        *_, term, trunc, info = env.step(np.array([0.0, 0.0], np.float32))  # stand still
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and info["sim_time"] == pytest.approx(layout_limit, abs=0.05)
    long = small_mission().from_xy(ORIGIN, [(100.0, 0.0), (300.0, 0.0)], start_xy=(0, 0))
    assert MissionScenario(long).sample(np.random.default_rng(0)).time_limit > layout_limit


def test_start_on_the_first_waypoint_counts_it_reached():
    m = Mission.from_xy(ORIGIN, [(0.0, 0.0), (15.0, 0.0), (15.0, 15.0)])  # no separate start
    env = make_env(m)
    obs, info = env.reset(seed=0)
    assert info["waypoint_index"] == 1 and info["distance_to_goal"] == pytest.approx(15.0)
    assert env.unwrapped.layout.start[2] == pytest.approx(0.0, abs=1e-9)  # along leg 1


def test_generated_missions_are_seeded_and_in_range():
    env = gym.make("CarNav-v0", scenario="mission", max_episode_steps=-1)
    _, a = env.reset(seed=4)
    la = env.unwrapped.layout
    _, b = env.reset(seed=4)
    lb = env.unwrapped.layout
    assert la.mission == lb.mission and np.array_equal(la.circles, lb.circles)
    assert 5 <= a["waypoints"] <= 10 and 300 <= la.mission.length <= 1000
    assert len(la.circles) + len(la.polygons) > 0  # clutter along the legs
    env.reset(seed=5)
    assert env.unwrapped.layout.mission != la.mission
    x0, y0, x1, y1 = la.bounds
    fx0, fy0, fx1, fy1 = la.mission.fence.bounds
    assert x0 < fx0 and y0 < fy0 and x1 > fx1 and y1 > fy1


@pytest.mark.parametrize("name", ["campus_loop.gpx", "campus_loop.toml", "campus_loop.plan"])
def test_mission_files_load_as_scenarios(name):
    s = MissionScenario(str(EXAMPLES / name))
    assert isinstance(s.mission, Mission) and len(s.mission.waypoints) == 9
    layout = s.sample(np.random.default_rng(0))
    assert layout.mission is s.mission and layout.target == tuple(s.mission.waypoints_xy[0])


def test_bad_scenario_settings_name_the_problem(tmp_path):
    with pytest.raises(MissionError, match="nope.gpx"):
        MissionScenario(str(tmp_path / "nope.gpx"))
    with pytest.raises(ValueError, match=r"MissionScenario.mission=3 is invalid"):
        MissionScenario(3)
    with pytest.raises(ValueError, match=r"MissionScenario.clutter=.*is invalid"):
        MissionScenario(clutter={"bogus": 1})
    with pytest.raises(ValueError, match=r"Clutter.density=-1"):
        MissionScenario(clutter={"density": -1})
    with pytest.raises(ValueError, match=r"MissionScenario.time_limit_speed=0"):
        MissionScenario(time_limit_speed=0)
    s = MissionScenario(generator={"min_waypoints": 2, "max_waypoints": 2})
    assert s.generator == MissionGenerator(min_waypoints=2, max_waypoints=2)


def test_single_target_info_reads_as_a_one_waypoint_mission():
    env = gym.make("CarNav-v0", scenario="experiment-box")
    _, info = env.reset(seed=0)
    assert (info["waypoint_index"], info["waypoints"]) == (0, 1)
    assert not info["mission_complete"] and not info["geofence_breach"]
