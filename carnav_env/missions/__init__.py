"""GPS waypoint missions: the model, its files (GPX, QGroundControl plan, TOML), geofences.

* :mod:`.model`: :class:`Mission` (waypoints in latitude/longitude, a fence, a tangent-plane
  origin) and :class:`MissionError`, the one error every loader raises.
* :mod:`.geofence`: :class:`Geofence`, signed clearance and containment with a margin.
"""

from __future__ import annotations

from carnav_env.missions.geofence import Geofence
from carnav_env.missions.model import (
    DEFAULT_ACCEPTANCE_RADIUS,
    GeoPoint,
    Mission,
    MissionError,
    Waypoint,
)

__all__ = [
    "DEFAULT_ACCEPTANCE_RADIUS",
    "GeoPoint",
    "Geofence",
    "Mission",
    "MissionError",
    "Waypoint",
]
