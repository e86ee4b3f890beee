"""QGroundControl ``.plan`` missions (JSON), read and written.

A plan holds ``mission.items`` (MAVLink mission items as ``SimpleItem`` objects, and
``ComplexItem`` patterns such as surveys that store their generated ``SimpleItem`` list
in ``TransectStyleComplexItem.Items``), ``mission.plannedHomePosition`` ``[lat, lon,
alt]`` and ``geoFence.polygons`` (``{"polygon": [[lat, lon], ...], "inclusion": true}``).

Read: every ``MAV_CMD_NAV_WAYPOINT`` (16) becomes a waypoint (``params`` 5–7 are latitude,
longitude and altitude, ``params[1]`` the acceptance radius, 0 for the default), in
order, complex items expanded in place; ``MAV_CMD_DO_CHANGE_SPEED`` (178) sets the speed
limit of the waypoints after it (−1: no change, −2: back to the default). Other
commands (take-off, camera, ...) are skipped. The planned home becomes the mission's
start (unless it lies on the first waypoint). Altitudes count as heights only in the
absolute frames ``MAV_FRAME_GLOBAL`` (0) and ``MAV_FRAME_GLOBAL_INT`` (5); relative or
terrain altitudes are no heights and are dropped.
The one inclusion polygon becomes the geofence; exclusion polygons and circles are
refused rather than silently ignored.
"""

from __future__ import annotations

import json
from pathlib import Path

from carnav_env.missions import source
from carnav_env.missions.model import DEFAULT_ACCEPTANCE_RADIUS, Mission, MissionError
from carnav_env.validate import positive

NAV_WAYPOINT: int = 16
"""MAV_CMD_NAV_WAYPOINT."""
DO_CHANGE_SPEED: int = 178
"""MAV_CMD_DO_CHANGE_SPEED."""
ABSOLUTE_FRAMES: frozenset[int] = frozenset({0, 5})
"""MAV_FRAME_GLOBAL and MAV_FRAME_GLOBAL_INT: altitude above mean sea level."""
MAV_TYPE_GROUND_ROVER: int = 10
"""The vehicle type written into plans."""


def _object(value: object, file: str, item: str) -> dict:
    if not isinstance(value, dict):
        raise MissionError(f"must be a JSON object, got {type(value).__name__}", file, item)
    return value


def _list(value: object, file: str, item: str) -> list:
    if not isinstance(value, list):
        raise MissionError(f"must be a JSON array, got {type(value).__name__}", file, item)
    return value


def _simple_items(items: list, file: str) -> list[tuple[str, dict]]:
    """``(label, SimpleItem)`` in mission order, complex items expanded in place."""
    out = []
    for j, it in enumerate(items):
        item = f"mission.items[{j}]"
        it = _object(it, file, item)
        kind = it.get("type")
        if kind == "SimpleItem":
            out.append((item, it))
        elif kind == "ComplexItem":
            inner = it.get("TransectStyleComplexItem")
            stored = inner.get("Items") if isinstance(inner, dict) else None
            if not isinstance(stored, list):
                raise MissionError(
                    f"ComplexItem {it.get('complexItemType')!r} stores no "
                    "TransectStyleComplexItem.Items; open and save the plan in QGroundControl "
                    "to generate them",
                    file,
                    item,
                )
            for m, sub in enumerate(stored):
                label = f"{item}.TransectStyleComplexItem.Items[{m}]"
                sub = _object(sub, file, label)
                if sub.get("type", "SimpleItem") != "SimpleItem":
                    raise MissionError(
                        f"type {sub.get('type')!r} must be 'SimpleItem'", file, label
                    )
                out.append((label, sub))
        else:
            raise MissionError(
                f"type {kind!r} is unknown (expected 'SimpleItem' or 'ComplexItem')", file, item
            )
    return out


def _fence(doc: dict, file: str) -> tuple[tuple[tuple[float, float], ...] | None, str | None]:
    """The inclusion polygon's vertices and its label, or ``(None, None)``."""
    if doc.get("geoFence") is None:
        return None, None
    gf = _object(doc["geoFence"], file, "geoFence")
    circles = gf.get("circles")
    if circles:
        raise MissionError(
            "circular fences are not supported; draw the fence as a polygon",
            file,
            "geoFence.circles",
        )
    polygons = []
    if gf.get("polygon"):  # version 1: one inclusion polygon
        polygons.append(("geoFence.polygon", _list(gf["polygon"], file, "geoFence.polygon")))
    for i, pg in enumerate(_list(gf.get("polygons", []), file, "geoFence.polygons")):
        item = f"geoFence.polygons[{i}]"
        pg = _object(pg, file, item)
        inclusion = pg.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise MissionError(f"inclusion must be true or false, got {inclusion!r}", file, item)
        if not inclusion:
            raise MissionError("exclusion (keep-out) polygons are not supported", file, item)
        polygons.append((f"{item}.polygon", _list(pg.get("polygon"), file, f"{item}.polygon")))
    if not polygons:
        return None, None
    if len(polygons) > 1:
        raise MissionError(
            f"only one inclusion polygon is supported, got {len(polygons)}", file, "geoFence"
        )
    label, vertices = polygons[0]
    return tuple(source.latlon(v, file, f"{label}[{k}]") for k, v in enumerate(vertices)), label


def parse_plan(
    data: bytes | str,
    *,
    file: str = "<plan>",
    acceptance_radius: float = DEFAULT_ACCEPTANCE_RADIUS,
    speed_limit: float | None = None,
) -> Mission:
    """A mission from QGroundControl plan JSON.

    Args:
        data: The file's bytes (UTF-8) or text.
        file: Its name, for error messages.
        acceptance_radius: Radius of waypoints whose ``params[1]`` is 0 or null [m].
        speed_limit: Speed limit before any ``DO_CHANGE_SPEED`` [m/s], or ``None``.

    Returns:
        The mission, named after the file, starting at the planned home position
        when the plan has one.

    Raises:
        MissionError: naming the file, the item (``mission.items[4]``) and the problem.
        ValueError: a bad argument.
    """
    positive("parse_plan", acceptance_radius=acceptance_radius)
    if speed_limit is not None:
        positive("parse_plan", speed_limit=speed_limit)
    text = source.decode(data, file)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise MissionError(
            f"malformed JSON ({e.msg}, line {e.lineno} column {e.colno})", file
        ) from None
    except RecursionError:
        raise MissionError("malformed JSON (nested too deeply)", file) from None
    doc = _object(doc, file, "the plan")
    if doc.get("fileType") != "Plan":
        raise MissionError(f"is {doc.get('fileType')!r}, expected 'Plan'", file, "fileType")
    plan = _object(doc.get("mission"), file, "mission")
    items = _list(plan.get("items"), file, "mission.items")

    start = None
    home = plan.get("plannedHomePosition")
    if home is not None:
        item = "mission.plannedHomePosition"
        lat, lon = source.latlon(home, file, item)
        alt = (
            source.number(home[2], file, item, "altitude", optional=True) if len(home) > 2 else None
        )
        start = source.geopoint(file, item, lat=lat, lon=lon, height=alt)

    waypoints, labels = [], []
    speed = speed_limit
    for item, it in _simple_items(items, file):
        command = it.get("command")
        if not isinstance(command, int) or isinstance(command, bool):
            raise MissionError(f"command must be an integer, got {command!r}", file, item)
        if command not in (NAV_WAYPOINT, DO_CHANGE_SPEED):
            continue
        params = _list(it.get("params"), file, f"{item}.params")
        if len(params) != 7:
            raise MissionError(f"must hold 7 values, got {len(params)}", file, f"{item}.params")
        if command == DO_CHANGE_SPEED:
            v = source.number(params[1], file, item, "speed (params[1])")
            if v == -2:
                speed = speed_limit
            elif v > 0:  # type: ignore[operator]
                speed = v
            elif v != -1:
                raise MissionError(
                    f"speed (params[1]) {v!r} must be > 0, -1 (no change) or -2 (default)",
                    file,
                    item,
                )
            continue
        lat = source.number(params[4], file, item, "latitude (params[4])")
        lon = source.number(params[5], file, item, "longitude (params[5])")
        alt = source.number(params[6], file, item, "altitude (params[6])", optional=True)
        radius = source.number(
            params[1], file, item, "acceptance radius (params[1])", optional=True
        )
        frame = it.get("frame")
        if not isinstance(frame, int) or isinstance(frame, bool):
            raise MissionError(f"frame must be an integer, got {frame!r}", file, item)
        waypoints.append(
            source.waypoint(
                file,
                item,
                lat=lat,
                lon=lon,
                height=alt if frame in ABSOLUTE_FRAMES else None,
                acceptance_radius=acceptance_radius if not radius else radius,
                speed_limit=speed,
            )
        )
        labels.append(item)
    if not waypoints:
        raise MissionError(
            f"no NAV_WAYPOINT (command {NAV_WAYPOINT}) items (an empty route)",
            file,
            "mission.items",
        )
    if start is not None and (start.lat, start.lon) == (waypoints[0].lat, waypoints[0].lon):
        start = None  # a home on the first waypoint is no separate start
    fence, fence_label = _fence(doc, file)
    return source.mission(
        file,
        labels,
        fence_label,
        waypoints=tuple(waypoints),
        geofence=fence,
        start=start,
        name=Path(file).stem,
    )


def load_plan(path: str | Path, **options: object) -> Mission:
    """A mission from a QGroundControl ``.plan`` file; ``options`` as for :func:`parse_plan`."""
    return parse_plan(source.read_bytes(path), file=str(path), **options)  # type: ignore[arg-type]


def mission_to_plan(mission: Mission, cruise_speed: float = 1.0) -> str:
    """QGroundControl plan JSON for a ground rover: waypoints, speed changes, home, fence.

    The start point becomes the planned home; waypoints with a height are written in
    ``MAV_FRAME_GLOBAL``, the others in ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` at 0 m. The
    origin (when it is not the start) and the waypoint names are not kept.

    Args:
        mission: The mission.
        cruise_speed: The plan's ``cruiseSpeed`` [m/s] (QGroundControl's default speed).
    """
    positive("mission_to_plan", cruise_speed=cruise_speed)
    items: list[dict] = []
    speed: float | None = None

    def add(command: int, frame: int, params: list) -> None:
        items.append(
            {
                "autoContinue": True,
                "command": command,
                "doJumpId": len(items) + 1,
                "frame": frame,
                "params": params,
                "type": "SimpleItem",
            }
        )

    for w in mission.waypoints:
        if w.speed_limit != speed:
            add(
                DO_CHANGE_SPEED,
                2,
                [1, -2 if w.speed_limit is None else w.speed_limit, -1, 0, 0, 0, 0],
            )
            speed = w.speed_limit
        absolute = w.height is not None
        params = [0, w.acceptance_radius, 0, None, w.lat, w.lon, w.height if absolute else 0]
        add(NAV_WAYPOINT, 0 if absolute else 3, params)
    s = mission.start_point
    home_height = mission.origin_point.height if s.height is None else s.height
    polygons = []
    if mission.geofence is not None:
        polygons.append(
            {"inclusion": True, "polygon": [list(v) for v in mission.geofence], "version": 1}
        )
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": polygons, "version": 2},
        "groundStation": "carnav",
        "mission": {
            "cruiseSpeed": cruise_speed,
            "firmwareType": 0,
            "hoverSpeed": cruise_speed,
            "items": items,
            "plannedHomePosition": [s.lat, s.lon, home_height],
            "vehicleType": MAV_TYPE_GROUND_ROVER,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(doc, indent=4, allow_nan=False) + "\n"


def write_plan(path: str | Path, mission: Mission, cruise_speed: float = 1.0) -> None:
    """Write :func:`mission_to_plan` to ``path``."""
    Path(path).write_text(mission_to_plan(mission, cruise_speed), encoding="utf-8")


__all__ = [
    "NAV_WAYPOINT",
    "DO_CHANGE_SPEED",
    "ABSOLUTE_FRAMES",
    "MAV_TYPE_GROUND_ROVER",
    "parse_plan",
    "load_plan",
    "mission_to_plan",
    "write_plan",
]
