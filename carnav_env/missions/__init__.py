"""GPS waypoint missions: the model, its files (GPX, QGroundControl plan, TOML), geofences.

* :mod:`.model`: :class:`Mission` (waypoints in latitude/longitude, a fence, a tangent-plane
  origin) and :class:`MissionError`, the one error every loader raises.
* :mod:`.geofence`: :class:`Geofence`, signed clearance and containment with a margin.
* :mod:`.gpx`, :mod:`.qgc`, :mod:`.tomlfile`: the loaders and writers;
  :func:`load_mission` picks one by the file's suffix.
* :mod:`.generate`: seeded random missions and clutter along their legs.

Importing this package does not import gpxpy (the GPX functions do, when called).
"""

from __future__ import annotations

from pathlib import Path

from carnav_env.missions.generate import PAPER_ORIGIN, Clutter, MissionGenerator
from carnav_env.missions.geofence import Geofence
from carnav_env.missions.gpx import Track, load_gpx, mission_to_gpx, parse_gpx, write_gpx
from carnav_env.missions.model import (
    DEFAULT_ACCEPTANCE_RADIUS,
    GeoPoint,
    Mission,
    MissionError,
    Waypoint,
)
from carnav_env.missions.qgc import load_plan, mission_to_plan, parse_plan, write_plan
from carnav_env.missions.tomlfile import load_toml, mission_to_toml, parse_toml, write_toml

SUFFIXES: dict[str, str] = {".gpx": "GPX", ".plan": "QGroundControl plan", ".toml": "TOML"}
"""File suffixes :func:`load_mission` reads, and their formats."""


def load_mission(path: str | Path) -> Mission:
    """A mission from a ``.gpx``, ``.plan`` or ``.toml`` file (default loader options).

    Raises:
        MissionError: an unknown suffix, or any error of the loader.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".gpx":
        return load_gpx(path)
    if suffix == ".plan":
        return load_plan(path)
    if suffix == ".toml":
        return load_toml(path)
    known = ", ".join(f"{s} ({f})" for s, f in SUFFIXES.items())
    raise MissionError(f"unknown mission file type {suffix!r}; known: {known}", path)


__all__ = [
    "DEFAULT_ACCEPTANCE_RADIUS",
    "PAPER_ORIGIN",
    "SUFFIXES",
    "Clutter",
    "GeoPoint",
    "Geofence",
    "Mission",
    "MissionError",
    "MissionGenerator",
    "Track",
    "Waypoint",
    "load_gpx",
    "load_mission",
    "load_plan",
    "load_toml",
    "mission_to_gpx",
    "mission_to_plan",
    "mission_to_toml",
    "parse_gpx",
    "parse_plan",
    "parse_toml",
    "write_gpx",
    "write_plan",
    "write_toml",
]
