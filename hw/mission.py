"""GPS waypoint missions on the vehicle: the config they imply, and the driven track.

A mission sets what a hand-written :class:`hw.config.HwConfig` would otherwise fix
(docs/ALGORITHMS.md §5.5): the GNSS tangent plane's origin (``env.gnss``), the workspace
the global grid covers (``bounds``: the route and the fence plus a margin) and the first
target. The adapter (:class:`hw.adapter.RealTimeAdapter` with ``mission=``) then moves
the target from waypoint to waypoint and latches a fault on a geofence breach
(docs/PROTOCOLS.md §6). :func:`track_from_records` and :func:`write_track` turn the ticks' pose
estimates into a GPX track that any GIS opens.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from carnav_env.missions import Mission, Track, write_gpx
from carnav_env.scenarios import mission_bounds
from hw.config import HwConfig


def mission_hw_config(
    config: HwConfig,
    mission: Mission,
    bounds: tuple[float, float, float, float] | None = None,
    margin: float = 5.0,
) -> HwConfig:
    """``config`` with the mission's tangent-plane origin, workspace and first target.

    Args:
        config: The vehicle's config (links, limits, the policy's env config).
        mission: The mission.
        bounds: The workspace, or ``None`` for the route and fence plus ``margin`` [m].
        margin: See ``bounds`` [m].
    """
    o = mission.origin_point
    gnss = dataclasses.replace(
        config.env.gnss, origin_lat_deg=o.lat, origin_lon_deg=o.lon, origin_h=o.height
    )
    env = dataclasses.replace(config.env, gnss=gnss)
    x, y = mission.waypoints_xy[0].tolist()
    return dataclasses.replace(
        config,
        env=env,
        target=(x, y),
        bounds=mission_bounds(mission, margin) if bounds is None else bounds,
    )


def track_from_records(
    records: Iterable, mission: Mission, start_utc: float | None = None, name: str = "driven"
) -> Track:
    """The estimated poses of tick records (or replayed tick dicts) as a geodetic track.

    Ticks without a pose estimate are left out. With ``start_utc`` (UTC seconds since
    1970 of the first tick) the points carry times; without, none.
    """
    xy, t = [], []
    for r in records:
        pose = r.get("pose") if isinstance(r, dict) else r.estimated_pose
        if pose is None:
            continue
        xy.append(pose[:2])
        t.append(r["t"] if isinstance(r, dict) else r.t)
    if not xy:
        return Track(np.zeros(0), np.zeros(0), name=name)
    times = None
    if start_utc is not None:
        times = np.asarray(t, dtype=np.float64) - t[0] + start_utc
    return Track.from_xy(mission, np.asarray(xy, dtype=np.float64), times, name)


def track_path(raw_log: str | Path) -> Path:
    """Where the GPX track of a raw log goes: next to it, suffix ``.gpx``."""
    return Path(raw_log).with_suffix(".gpx")


def write_track(
    path: str | Path, mission: Mission, records: Iterable, start_utc: float | None = None
) -> Path:
    """Write the mission (as a route) and the driven track to a GPX file; returns the path."""
    track = track_from_records(records, mission, start_utc)
    write_gpx(path, mission, track)
    return Path(path)


__all__ = ["mission_hw_config", "track_from_records", "track_path", "write_track"]
