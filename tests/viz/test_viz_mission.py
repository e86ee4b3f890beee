"""A mission in the recording: waypoints, legs, fence (world and map), progress, geo track."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pymap3d
from viz_fixtures import Recording

import carnav_env  # noqa: F401
from carnav_env.missions import Mission
from carnav_env.viz import RecordEpisode

ORIGIN = (60.1699, 24.9384, 15.0)


def test_mission_entities_and_progress_columns(tmp_path):
    m = Mission.from_xy(
        ORIGIN,
        [(12.0, 0.0), (20.0, 10.0)],
        start_xy=(0.0, 0.0),
        fence_xy=[(-6, -6), (30, -6), (30, 20), (-6, 20)],
        name="yard",
    )
    env = gym.make(
        "CarNav-v0",
        scenario="mission",
        scenario_options={"mission": m, "clutter": None},
        max_episode_steps=-1,
    )
    path = tmp_path / "m.rrd"
    env = RecordEpisode(env, path)
    obs, info = env.reset(seed=0)
    infos = [info]
    for _ in range(400):  # straight on: past waypoint 1 (12, 0), then out of the fence
        obs, _, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        infos.append(info)
        if term or trunc:
            break
    env.close()
    assert info["geofence_breach"] and info["waypoint_index"] == 1
    r = Recording(path)
    wp = r.column("/world/mission/waypoints", "Points2D:positions")[2][0]
    np.testing.assert_allclose(wp, m.waypoints_xy, atol=1e-4)
    legs = r.column("/world/mission/legs", "LineStrips2D:strips")[2][0][0]
    np.testing.assert_allclose(legs, m.path_xy, atol=1e-4)
    fence = np.array(r.column("/world/mission/geofence", "LineStrips2D:strips")[2][0][0])
    np.testing.assert_allclose(fence[:-1], m.fence_vertices_xy, atol=1e-4)
    geo = np.array(r.column("/map/mission/waypoints", "GeoPoints:positions")[2][0])
    np.testing.assert_allclose(geo, [(w.lat, w.lon) for w in m.waypoints], atol=1e-9)
    # progress: the active waypoint and the distance left of every step
    steps, _, prog = r.column("/plots/mission", "Scalars:scalars")
    assert steps == list(range(len(infos)))
    assert [p[0] for p in prog] == [i["waypoint_index"] for i in infos]
    np.testing.assert_allclose([p[1] for p in prog], [i["distance_left"] for i in infos])
    # the car on the map: lat/lon of the true pose, against pymap3d's inverse ENU
    _, _, car = r.column("/map/car", "GeoPoints:positions")
    e, n = infos[-1]["pose"][:2]
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *ORIGIN)
    np.testing.assert_allclose(car[-1][0], (lat, lon), atol=1e-8)
