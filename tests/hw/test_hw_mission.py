"""Missions on the emulated vehicle: completion, the env's track, the geofence fault, replay.

Lock-step runs on a :class:`hw.clock.ManualClock` (exact tick times). The mission's
tangent plane lies far from the config's default origin, so every check here also shows
that the emulated receivers, the drivers and the perception all use the mission's plane.
"""

from __future__ import annotations

import dataclasses
import math
from contextlib import contextmanager
from dataclasses import dataclass

import gpxpy
import gymnasium as gym
import numpy as np
import pytest
from shapely.geometry import LineString

import carnav_env  # noqa: F401
from carnav_env.missions import Mission
from carnav_env.scenarios import Layout, MissionScenario
from controllers import make_policy
from controllers.mission_evaluation import run_mission
from controllers.registry import policy_env_config
from hw.adapter import RealTimeAdapter
from hw.clock import ManualClock
from hw.config import HwConfig
from hw.emulators.vehicle import EmulatedVehicle, run_lockstep
from hw.mission import mission_hw_config, track_from_records, write_track
from hw.recorder import RawLogWriter, replay
from hw.safety import SafetyState

S = SafetyState
ORIGIN = (-33.8568, 151.2153, 5.0)  # far from the default GNSS origin


def mission(fence=True) -> Mission:
    wps = [(25.0, 0.0), (45.0, 15.0), (40.0, 40.0)]
    fence_xy = [(-10.0, -10.0), (60.0, -10.0), (60.0, 55.0), (-10.0, 55.0)] if fence else None
    return Mission.from_xy(ORIGIN, wps, start_xy=(0.0, 0.0), fence_xy=fence_xy, name="square")


@dataclass(frozen=True)
class Fixed:
    layout: Layout

    def sample(self, rng):
        return self.layout


@contextmanager
def emulated(m, layout, policy=None, log=None, name="potential-field"):
    clock = ManualClock()
    hw = HwConfig()
    hw = dataclasses.replace(hw, env=policy_env_config(name, hw.env))
    cfg = mission_hw_config(hw, m, bounds=layout.bounds)
    veh = EmulatedVehicle(cfg, layout, clock, np.random.default_rng(0), raw_sink=log)
    try:
        policy = policy or make_policy(name, cfg.env)
        adapter = RealTimeAdapter(veh.config, policy, veh.hub, veh.daq, clock, log=log, mission=m)
        veh.start()
        adapter.fsm.start()
        yield adapter, veh
        assert veh.sync_misses == 0
    finally:
        veh.close()


@pytest.mark.parametrize("name", ["potential-field", "potential-field-global"])
def test_emulated_mission_completes_on_the_env_track(tmp_path, name):
    m = mission()
    layout = MissionScenario(m).sample(np.random.default_rng(3))  # clutter along the legs
    assert len(layout.circles) + len(layout.polygons) > 0
    raw = RawLogWriter(tmp_path / "run.raw", {"mission": "square"})
    with emulated(m, layout, log=raw, name=name) as (adapter, veh):
        res = run_lockstep(adapter, veh, layout.time_limit)
        records = list(adapter.records)
    raw.close()
    assert res.reached and not res.collided
    assert adapter.progress.complete and adapter.progress.index == 3
    assert res.final_distance <= m.acceptance_radii[-1]
    wp = [r.waypoint for r in records]
    assert (
        wp[0] == 0
        and wp[-1] == 3
        and all(b - a in (0, 1) for a, b in zip(wp, wp[1:], strict=False))
    )

    # the GPX track of the pose estimates, read back by gpxpy, maps onto the env's track
    path = write_track(tmp_path / "run.gpx", m, records)
    g = gpxpy.parse(path.read_text())
    pts = g.tracks[0].segments[0].points
    hw_xy = m.to_xy([p.latitude for p in pts], [p.longitude for p in pts])
    assert len(g.routes[0].points) == 3
    config = policy_env_config(name)
    env = gym.make("CarNav-v0", scenario=Fixed(layout), config=config, max_episode_steps=-1)
    sim = run_mission(env, make_policy(name, env.unwrapped.config), 0, keep_track=True)
    assert sim.complete
    gap = LineString(np.array(sim.track)).hausdorff_distance(LineString(hw_xy))
    assert gap < 3.0, f"emulated and simulated tracks differ by up to {gap:.2f} m"

    # replay: the mission events and the waypoint progress of the ticks come back
    rep = replay(tmp_path / "run.raw", adapter.config)
    assert [e["waypoint"] for e in rep.mission_events] == [1, 2, 3]
    assert [e["of"] for e in rep.mission_events] == [3, 3, 3]
    assert [t["wp"] for t in rep.ticks] == wp
    again = track_from_records(rep.ticks, m)
    np.testing.assert_allclose(again.lat, [p.latitude for p in pts], atol=1e-9)


def test_a_leg_speed_limit_caps_the_vehicle_speed_command():
    m = Mission.from_xy(ORIGIN, [(25.0, 0.0), (45.0, 15.0)], start_xy=(0.0, 0.0), speed_limit=0.8)
    layout = MissionScenario(m, clutter=None).sample(np.random.default_rng(0))
    with emulated(m, layout) as (adapter, veh):
        res = run_lockstep(adapter, veh, layout.time_limit)
        speeds = np.abs([r.command.speed for r in adapter.records])
    assert res.reached and adapter.progress.complete
    assert speeds.max() <= 0.8 + 1e-12 and speeds.max() >= 0.79


class Straight:
    """Full speed, wheels straight: out through the fence."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.array([1.0, 0.0], np.float32), state


def test_geofence_breach_stops_within_a_period_plus_the_data_age_limit():
    wps = [(30.0, 0.0), (30.0, 30.0)]
    m = Mission.from_xy(
        ORIGIN, wps, start_xy=(0.0, 0.0), fence_xy=[(-5, -5), (40, -5), (40, 35), (-5, 35)]
    )
    layout = MissionScenario(m, clutter=None).sample(np.random.default_rng(0))
    truth = {}
    with emulated(m, layout, policy=Straight()) as (adapter, veh):
        margin = adapter.config.safety.fence_margin

        def watch(k, t):  # the first tick time at which the truth is within the margin
            if "t" not in truth and m.fence.clearance(*veh.plant.pose[:2]) < margin:
                truth["t"] = t

        res = run_lockstep(adapter, veh, 60.0, on_tick=watch)
        records = list(adapter.records)
    assert not res.collided and not adapter.progress.complete
    stop = next(r for r in records if r.state in (S.STOPPING, S.FAULT))
    assert any(i.source == "geofence" and i.kind == "breach" for i in stop.issues)
    dt, age = adapter.dt, adapter.config.safety.gnss_max_age
    assert truth["t"] - dt <= stop.t <= truth["t"] + dt + age + 1e-9
    after = [r for r in records if r.k >= stop.k]
    assert all(r.state in (S.STOPPING, S.FAULT) for r in after)  # never active again
    assert after[-1].state == S.FAULT and after[-1].command.speed == 0.0  # latched, stopped
    assert all(b.command.speed <= a.command.speed for a, b in zip(after, after[1:], strict=False))
    assert math.dist(veh.plant.pose[:2], stop.estimated_pose[:2]) < 2.0  # braked at 2 m/s²
