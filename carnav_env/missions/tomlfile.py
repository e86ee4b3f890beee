"""TOML missions: a waypoint list, or a GPX route plus what GPX cannot say (the fence).

The format (every key but the waypoints optional; unknown keys are errors)::

    name = "Campus loop"
    acceptance_radius = 2.0        # default for waypoints that give none [m]
    speed_limit = 1.5              # default speed limit [m/s]
    origin = { lat = 14.0360, lon = 100.7280, height = 2.0 }   # default: the start
    start = { lat = 14.0360, lon = 100.7280 }                  # default: waypoints[0]
    geofence = [[14.0350, 100.7270], [14.0350, 100.7300], [14.0380, 100.7300]]

    [[waypoints]]
    lat = 14.0361
    lon = 100.7281
    height = 2.5                   # optional [m]
    acceptance_radius = 3.0        # optional [m]
    speed_limit = 1.0              # optional [m/s]
    name = "gate"                  # optional

Instead of ``[[waypoints]]``, ``route = "campus.gpx"`` takes the waypoints from a GPX
file (a path relative to the TOML file; ``spacing`` thins a track, as in
:func:`~carnav_env.missions.gpx.parse_gpx`). :func:`mission_to_toml` writes every field,
so a mission survives the trip through TOML exactly.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from carnav_env.missions import source
from carnav_env.missions.gpx import DEFAULT_TRACK_SPACING, load_gpx
from carnav_env.missions.model import DEFAULT_ACCEPTANCE_RADIUS, GeoPoint, Mission, MissionError

_TOP_KEYS = {
    "name",
    "acceptance_radius",
    "speed_limit",
    "origin",
    "start",
    "geofence",
    "waypoints",
    "route",
    "spacing",
}
_POINT_KEYS = {"lat", "lon", "height"}
_WAYPOINT_KEYS = _POINT_KEYS | {"acceptance_radius", "speed_limit", "name"}


def _keys(table: dict, allowed: set[str], file: str, item: str | None) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise MissionError(
            f"unknown key {unknown[0]!r}; known: {', '.join(sorted(allowed))}", file, item
        )


def _table(value: object, file: str, item: str) -> dict:
    if not isinstance(value, dict):
        raise MissionError(f"must be a table, got {value!r}", file, item)
    return value


def _point(value: object, file: str, item: str, keys: set[str]) -> dict:
    t = _table(value, file, item)
    _keys(t, keys, file, item)
    out = {
        "lat": source.number(t.get("lat"), file, item, "lat"),
        "lon": source.number(t.get("lon"), file, item, "lon"),
        "height": source.number(t.get("height"), file, item, "height", optional=True),
    }
    return out


def _string(value: object, file: str, item: str) -> str:
    if not isinstance(value, str):
        raise MissionError(f"must be a string, got {value!r}", file, item)
    return value


def parse_toml(
    data: bytes | str, *, file: str = "<toml>", base_dir: str | Path | None = None
) -> Mission:
    """A mission from TOML text (the format in the module docstring).

    Args:
        data: The file's bytes (UTF-8) or text.
        file: Its name, for error messages.
        base_dir: Folder that a ``route`` path is relative to (default: the file's).

    Raises:
        MissionError: naming the file, the item (``waypoints[2]``) and the problem.
    """
    text = source.decode(data, file)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MissionError(f"malformed TOML ({e})", file) from None
    except RecursionError:
        raise MissionError("malformed TOML (nested too deeply)", file) from None
    _keys(doc, _TOP_KEYS, file, None)
    name = _string(doc.get("name", Path(file).stem), file, "name")
    radius = source.number(
        doc.get("acceptance_radius", DEFAULT_ACCEPTANCE_RADIUS), file, "acceptance_radius", "value"
    )
    limit = source.number(doc.get("speed_limit"), file, "speed_limit", "value", optional=True)
    origin = start = fence = None
    if "origin" in doc:
        origin = source.geopoint(
            file, "origin", **_point(doc["origin"], file, "origin", _POINT_KEYS)
        )
    if "start" in doc:
        start = source.geopoint(file, "start", **_point(doc["start"], file, "start", _POINT_KEYS))
    if "geofence" in doc:
        vertices = doc["geofence"]
        if not isinstance(vertices, list):
            raise MissionError(
                f"must be an array of [lat, lon], got {vertices!r}", file, "geofence"
            )
        fence = tuple(source.latlon(v, file, f"geofence[{k}]") for k, v in enumerate(vertices))

    if "route" in doc:
        if "waypoints" in doc:
            raise MissionError("give either route or [[waypoints]], not both", file, "route")
        route = Path(_string(doc["route"], file, "route"))
        spacing = source.number(doc.get("spacing", DEFAULT_TRACK_SPACING), file, "spacing", "value")
        base = Path(file).parent if base_dir is None else Path(base_dir)
        options = {"spacing": spacing, "acceptance_radius": radius, "speed_limit": limit}
        try:
            waypoints = load_gpx(
                route if route.is_absolute() else base / route, **options
            ).waypoints
        except MissionError:  # the GPX file's own errors name the GPX file
            raise
        except ValueError as e:  # a spacing, radius or speed the GPX loader refuses
            raise MissionError(str(e), file, "route") from None
        labels = [f"{route} waypoint {k}" for k in range(len(waypoints))]
    else:
        if "spacing" in doc:
            raise MissionError("spacing applies to a route only", file, "spacing")
        table = doc.get("waypoints")
        if not isinstance(table, list):
            raise MissionError(
                'no waypoints: give [[waypoints]] tables or route = "file.gpx"', file, "waypoints"
            )
        waypoints, labels = [], []
        for k, w in enumerate(table):
            item = f"waypoints[{k}]"
            p = _point(w, file, item, _WAYPOINT_KEYS)
            p["acceptance_radius"] = source.number(
                w.get("acceptance_radius", radius), file, item, "acceptance_radius"
            )
            p["speed_limit"] = source.number(
                w.get("speed_limit", limit), file, item, "speed_limit", optional=True
            )
            p["name"] = _string(w.get("name", ""), file, f"{item}.name")
            waypoints.append(source.waypoint(file, source.label(item, p["name"]), **p))
            labels.append(source.label(item, p["name"]))
    return source.mission(
        file,
        labels,
        waypoints=tuple(waypoints),
        geofence=fence,
        origin=origin,
        start=start,
        name=name,
    )


def load_toml(path: str | Path) -> Mission:
    """A mission from a TOML file (:func:`parse_toml`)."""
    return parse_toml(source.read_bytes(path), file=str(path))


def _string_literal(s: str) -> str:
    # A JSON string is a TOML basic string, except that TOML also escapes DEL.
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _inline(p: GeoPoint) -> str:
    parts = [f"lat = {p.lat!r}", f"lon = {p.lon!r}"]
    if p.height is not None:
        parts.append(f"height = {p.height!r}")
    return "{ " + ", ".join(parts) + " }"


def mission_to_toml(mission: Mission) -> str:
    """TOML text holding every field of ``mission`` (:func:`parse_toml` reads it back equal)."""
    lines = [f"name = {_string_literal(mission.name)}"]
    if mission.origin is not None:
        lines.append(f"origin = {_inline(mission.origin)}")
    if mission.start is not None:
        lines.append(f"start = {_inline(mission.start)}")
    if mission.geofence is not None:
        lines.append("geofence = [")
        lines += [f"    [{lat!r}, {lon!r}]," for lat, lon in mission.geofence]
        lines.append("]")
    for w in mission.waypoints:
        lines += ["", "[[waypoints]]", f"lat = {w.lat!r}", f"lon = {w.lon!r}"]
        if w.height is not None:
            lines.append(f"height = {w.height!r}")
        lines.append(f"acceptance_radius = {w.acceptance_radius!r}")
        if w.speed_limit is not None:
            lines.append(f"speed_limit = {w.speed_limit!r}")
        if w.name:
            lines.append(f"name = {_string_literal(w.name)}")
    return "\n".join(lines) + "\n"


def write_toml(path: str | Path, mission: Mission) -> None:
    """Write :func:`mission_to_toml` to ``path``."""
    Path(path).write_text(mission_to_toml(mission), encoding="utf-8")


__all__ = ["parse_toml", "load_toml", "mission_to_toml", "write_toml"]
