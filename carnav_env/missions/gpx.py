"""GPX 1.1 missions and driven tracks, read and written with gpxpy.

Reading takes one of: a route (``rte``), the file's waypoints (``wpt``), or a track
(``trk``, all its segments joined and thinned to a spacing, since a logger writes a
point every second). Writing gives a route for the mission and a track for what was
driven, which any GIS opens.

GPX has no acceptance radius, speed limit or fence. Routes written here keep the first
two per point in ``<extensions>`` under :data:`GPX_NAMESPACE` (other tools ignore them);
a fence goes into a TOML mission that names the GPX file (:mod:`.tomlfile`).
gpxpy is imported only when a GPX file is read or written.
"""

from __future__ import annotations

import datetime as dt
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.geodesy import geodetic_to_tangent
from carnav_env.missions import source
from carnav_env.missions.model import DEFAULT_ACCEPTANCE_RADIUS, Mission, MissionError
from carnav_env.validate import check, positive

GPX_NAMESPACE: str = "urn:carnav:gpx:1"
"""XML namespace of the per-point ``acceptance_radius`` and ``speed_limit`` extensions."""
DEFAULT_TRACK_SPACING: float = 10.0
"""Spacing of the waypoints kept from a track [m]."""

GpxSource = Literal["auto", "rte", "wpt", "trk"]


def thin_track(xy: ArrayLike, spacing: float) -> NDArray[np.intp]:
    """Indices of the points kept from a dense track, about ``spacing`` apart.

    Keeps the first point, then each point at least ``spacing`` from the last one kept,
    and always the last point; a last point closer than ``spacing / 2`` to the one kept
    before it replaces that one. So consecutive kept points are at least ``spacing / 2``
    apart (when the track spans that much).

    Args:
        xy: ``(N, 2)`` track in a tangent plane [m].
        spacing: Wanted spacing [m].
    """
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        return np.zeros(0, dtype=np.intp)
    kept = [0]
    for i in range(1, len(p)):
        if math.hypot(*(p[i] - p[kept[-1]])) >= spacing:
            kept.append(i)
    last = len(p) - 1
    if kept[-1] != last:
        if len(kept) > 1 and math.hypot(*(p[last] - p[kept[-1]])) < 0.5 * spacing:
            kept[-1] = last
        else:
            kept.append(last)
    return np.asarray(kept, dtype=np.intp)


def _diagnose(text: str, file: str) -> MissionError | None:
    """Find the point gpxpy refused (it does not say which), by reading the XML plainly."""
    try:
        root = ET.fromstring(text)
    except (ET.ParseError, ValueError):
        return None

    def local(e: ET.Element) -> str:
        return e.tag.rsplit("}", 1)[-1] if isinstance(e.tag, str) else ""

    def children(e: ET.Element, tag: str) -> list[ET.Element]:
        return [c for c in e if local(c) == tag]

    points: list[tuple[str, ET.Element]] = []
    for r, rte in enumerate(children(root, "rte")):
        points += [(f"rte[{r}].rtept[{i}]", p) for i, p in enumerate(children(rte, "rtept"))]
    points += [(f"wpt[{i}]", p) for i, p in enumerate(children(root, "wpt"))]
    for t, trk in enumerate(children(root, "trk")):
        for s, seg in enumerate(children(trk, "trkseg")):
            points += [
                (f"trk[{t}].trkseg[{s}].trkpt[{i}]", p)
                for i, p in enumerate(children(seg, "trkpt"))
            ]
    for base, p in points:
        names = children(p, "name")
        item = source.label(base, names[0].text if names else None)
        for attr, what in (("lat", "latitude"), ("lon", "longitude")):
            value = p.get(attr)
            if value is None:
                return MissionError(f"{what} ({attr}=) is missing", file, item)
            try:
                float(value)
            except ValueError:
                return MissionError(f"{what} {value!r} is not a number", file, item)
        for ele in children(p, "ele"):
            try:
                float(ele.text or "")
            except ValueError:
                return MissionError(f"elevation <ele> {ele.text!r} is not a number", file, item)
    return None


def _parse(text: str, file: str):  # noqa: ANN202 - a gpxpy.gpx.GPX
    import gpxpy
    import gpxpy.gpx

    try:
        return gpxpy.parse(text)
    except gpxpy.gpx.GPXXMLSyntaxException as e:
        raise MissionError(f"malformed XML ({e.__cause__ or e})", file) from None
    except gpxpy.gpx.GPXException as e:
        raise _diagnose(text, file) or MissionError(f"invalid GPX ({e})", file) from None


def _extension(point, file: str, item: str, tag: str) -> float | None:  # noqa: ANN001
    for e in point.extensions:
        if isinstance(e.tag, str) and e.tag == f"{{{GPX_NAMESPACE}}}{tag}":
            try:
                return float(e.text or "")
            except ValueError:
                raise MissionError(f"<{tag}> {e.text!r} is not a number", file, item) from None
    return None


def parse_gpx(
    data: bytes | str,
    *,
    file: str = "<gpx>",
    kind: GpxSource = "auto",
    name: str | None = None,
    spacing: float = DEFAULT_TRACK_SPACING,
    acceptance_radius: float = DEFAULT_ACCEPTANCE_RADIUS,
    speed_limit: float | None = None,
) -> Mission:
    """A mission from GPX text.

    Args:
        data: The file's bytes (UTF-8, or the encoding its XML declaration names) or text.
        file: Its name, for error messages.
        kind: ``"rte"``, ``"wpt"``, ``"trk"``, or ``"auto"``: the route if there is
            one, else the waypoints, else the track.
        name: Name of the route or track to take when the file has several.
        spacing: Spacing of the waypoints kept from a track [m]; at least twice
            ``acceptance_radius``.
        acceptance_radius: Radius of points without the ``acceptance_radius`` extension [m].
        speed_limit: Speed limit of points without the ``speed_limit`` extension [m/s].

    Returns:
        The mission (named after the route or track, else the file's metadata, else
        the file), with its origin at the first point.

    Raises:
        MissionError: naming the file, the item (``rte[0].rtept[3] 'Gate'``) and the problem.
        ValueError: a bad argument.
    """
    o = "parse_gpx"
    check(
        kind in ("auto", "rte", "wpt", "trk"),
        o,
        "kind",
        kind,
        "must be 'auto', 'rte', 'wpt' or 'trk'",
    )
    positive(o, spacing=spacing, acceptance_radius=acceptance_radius)
    check(
        spacing >= 2 * acceptance_radius,
        o,
        "spacing",
        spacing,
        f"must be at least twice acceptance_radius={acceptance_radius}",
    )
    if speed_limit is not None:
        positive(o, speed_limit=speed_limit)
    g = _parse(source.decode(data, file, xml=True), file)

    candidates: dict[str, list] = {
        "rte": [
            (f"rte[{r}]", rte.name, [(f"rte[{r}].rtept[{i}]", p) for i, p in enumerate(rte.points)])
            for r, rte in enumerate(g.routes)
        ],
        "wpt": [("wpt", g.name, [(f"wpt[{i}]", p) for i, p in enumerate(g.waypoints)])],
        "trk": [
            (
                f"trk[{t}]",
                trk.name,
                [
                    (f"trk[{t}].trkseg[{s}].trkpt[{i}]", p)
                    for s, seg in enumerate(trk.segments)
                    for i, p in enumerate(seg.points)
                ],
            )
            for t, trk in enumerate(g.tracks)
        ],
    }
    for k in candidates:
        candidates[k] = [
            c for c in candidates[k] if c[2] and (name is None or k == "wpt" or c[1] == name)
        ]
    kinds = ["rte", "wpt", "trk"] if kind == "auto" else [kind]
    chosen = next((k for k in kinds if candidates[k]), None)
    if chosen is None:
        what = {
            "auto": "route, waypoint or track",
            "rte": "route",
            "wpt": "waypoint",
            "trk": "track",
        }[kind]
        named = f" named {name!r}" if name is not None else ""
        raise MissionError(f"no {what} points{named} (an empty route)", file)
    if len(candidates[chosen]) > 1:
        names = ", ".join(f"{c[0]} {c[1]!r}" for c in candidates[chosen])
        n = len(candidates[chosen])
        raise MissionError(f"has {n} {chosen}s ({names}); pick one by name", file)
    _, mission_name, points = candidates[chosen][0]

    waypoints, labels = [], []
    for item, p in points:
        item = source.label(item, p.name)
        radius = _extension(p, file, item, "acceptance_radius")
        limit = _extension(p, file, item, "speed_limit")
        waypoints.append(
            source.waypoint(
                file,
                item,
                lat=p.latitude,
                lon=p.longitude,
                height=p.elevation,
                acceptance_radius=acceptance_radius if radius is None else radius,
                speed_limit=speed_limit if limit is None else limit,
                name=p.name or "",
            )
        )
        labels.append(item)
    if chosen == "trk":
        w0 = waypoints[0]
        lat = np.array([w.lat for w in waypoints])
        lon = np.array([w.lon for w in waypoints])
        xy = geodetic_to_tangent(lat, lon, 0.0, w0.lat, w0.lon, 0.0, "enu")[:, :2]
        keep = thin_track(xy, spacing)
        waypoints = [waypoints[i] for i in keep]
        labels = [labels[i] for i in keep]
    if not mission_name:
        mission_name = g.name or Path(file).stem
    return source.mission(file, labels, waypoints=tuple(waypoints), name=mission_name)


def load_gpx(path: str | Path, **options: object) -> Mission:
    """A mission from a GPX file; ``options`` as for :func:`parse_gpx`."""
    return parse_gpx(source.read_bytes(path), file=str(path), **options)  # type: ignore[arg-type]


@dataclass(frozen=True, eq=False)
class Track:
    """A driven track in geodetic coordinates, for GPX (``trk``) and the map view.

    Attributes:
        lat: ``(N,)`` latitudes [deg].
        lon: ``(N,)`` longitudes [deg].
        height: ``(N,)`` heights [m], or ``None``.
        time: ``(N,)`` UTC times [s since 1970-01-01], or ``None``.
        name: Track name.
    """

    lat: NDArray[np.float64]
    lon: NDArray[np.float64]
    height: NDArray[np.float64] | None = None
    time: NDArray[np.float64] | None = None
    name: str = "driven"

    def __post_init__(self) -> None:
        n = np.size(self.lat)
        for attr in ("lat", "lon", "height", "time"):
            v = getattr(self, attr)
            if v is None:
                continue
            a = np.asarray(v, dtype=np.float64).reshape(-1)
            if a.shape != (n,):
                raise ValueError(f"Track.{attr} has {a.size} values, lat has {n}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"Track.{attr} must be finite")
            a.flags.writeable = False
            object.__setattr__(self, attr, a)
        if np.any(np.abs(self.lat) > 90) or np.any(np.abs(self.lon) > 180):
            raise ValueError("Track.lat must be in [-90, 90] and Track.lon in [-180, 180]")

    @classmethod
    def from_xy(
        cls,
        mission: Mission,
        xy: ArrayLike,
        time: ArrayLike | None = None,
        name: str = "driven",
    ) -> Track:
        """A track from ``(N, 2)`` tangent-plane positions [m] of ``mission``'s plane."""
        lat, lon, h = mission.to_geodetic(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        return cls(lat, lon, h, None if time is None else np.asarray(time, np.float64), name)


def mission_to_gpx(mission: Mission | None = None, track: Track | None = None) -> str:
    """GPX 1.1 text: the mission as a route, the track as a track (either may be absent).

    The route keeps each waypoint's position, height, name, acceptance radius and speed
    limit (the last two as extensions); the start, origin and fence are not kept.
    """
    import gpxpy.gpx

    g = gpxpy.gpx.GPX()
    g.creator = "carnav"
    if mission is not None:
        g.nsmap["carnav"] = GPX_NAMESPACE
        g.name = mission.name or None
        rte = gpxpy.gpx.GPXRoute(name=mission.name or None)
        for w in mission.waypoints:
            p = gpxpy.gpx.GPXRoutePoint(w.lat, w.lon, elevation=w.height, name=w.name or None)
            extensions = {"acceptance_radius": w.acceptance_radius, "speed_limit": w.speed_limit}
            for tag, value in extensions.items():
                if value is not None:
                    e = ET.Element(f"{{{GPX_NAMESPACE}}}{tag}")
                    e.text = repr(value)
                    p.extensions.append(e)
            rte.points.append(p)
        g.routes.append(rte)
    if track is not None:
        trk = gpxpy.gpx.GPXTrack(name=track.name or None)
        seg = gpxpy.gpx.GPXTrackSegment()
        for k in range(len(track.lat)):
            t = None
            if track.time is not None:
                t = dt.datetime.fromtimestamp(float(track.time[k]), tz=dt.UTC)
            h = None if track.height is None else float(track.height[k])
            seg.points.append(
                gpxpy.gpx.GPXTrackPoint(float(track.lat[k]), float(track.lon[k]), h, t)
            )
        trk.segments.append(seg)
        g.tracks.append(trk)
    return g.to_xml(version="1.1")


def write_gpx(path: str | Path, mission: Mission | None = None, track: Track | None = None) -> None:
    """Write :func:`mission_to_gpx` to ``path`` (UTF-8)."""
    Path(path).write_text(mission_to_gpx(mission, track), encoding="utf-8")


__all__ = [
    "GPX_NAMESPACE",
    "DEFAULT_TRACK_SPACING",
    "GpxSource",
    "thin_track",
    "parse_gpx",
    "load_gpx",
    "Track",
    "mission_to_gpx",
    "write_gpx",
]
