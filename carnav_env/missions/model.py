"""The mission model: GPS waypoints, a geofence and the tangent plane they live in.

A :class:`Mission` keeps what a file gives: WGS-84 latitudes and longitudes [deg] and
optional heights [m]. The env, the planner and the vehicle work in the tangent plane
at the mission's origin (x east, y north [m]; docs/ALGORITHMS.md §1.2–1.3), which the
mission computes once through the project's geodesy (paper Eqns 1–2) and hands out as
read-only arrays.

Every check names what is wrong. Field checks use :mod:`carnav_env.validate`
(``Waypoint.lat=95.0 is invalid: ...``); checks of the whole mission raise
:class:`MissionError`, which the file loaders also raise, naming the file and the item.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.geodesy import (
    MAX_TANGENT_DISTANCE,
    TangentPlane,
    geodetic_to_tangent,
    tangent_to_geodetic,
)
from carnav_env.missions.geofence import Geofence
from carnav_env.validate import check, finite, in_range, is_number, positive

DEFAULT_ACCEPTANCE_RADIUS: float = 2.0
"""Acceptance radius of a waypoint that does not give one [m]."""


class MissionError(ValueError):
    """A bad mission or mission file, naming the file, the item and the reason.

    ``str(error)`` reads ``file: item: reason`` (the parts that are known).

    Attributes:
        reason: What is wrong, in words.
        file: The file it came from, or ``None`` for a mission built in code.
        item: The offending item in the file's own terms (``rte[0].rtept[3]``,
            ``mission.items[4]``, ``waypoints[2]``), or ``None`` for the whole file.
        waypoint: Index into :attr:`Mission.waypoints` of the offending waypoint, if any.
    """

    def __init__(
        self,
        reason: str,
        file: str | Path | None = None,
        item: str | None = None,
        waypoint: int | None = None,
    ) -> None:
        self.reason = reason
        self.file = None if file is None else str(file)
        self.item = item
        self.waypoint = waypoint
        super().__init__(": ".join(p for p in (self.file, item, reason) if p is not None))

    def located(
        self, file: str | Path, labels: Sequence[str] = (), fence: str | None = None
    ) -> MissionError:
        """This error as raised from ``file``, in the file's terms.

        Args:
            file: The file.
            labels: The file's item for each waypoint (replaces ``waypoints[k]``).
            fence: The file's item for the geofence (replaces ``geofence``).
        """
        item = self.item
        if self.waypoint is not None and self.waypoint < len(labels):
            item = labels[self.waypoint]
        elif fence is not None and item is not None and item.startswith("geofence"):
            item = fence + item.removeprefix("geofence")
        return MissionError(self.reason, file, item, self.waypoint)


def _float_or_none(owner: str, name: str, value: object) -> float | None:
    if value is None:
        return None
    finite(owner, **{name: value})
    return float(value)  # type: ignore[arg-type]


@dataclass(frozen=True)
class GeoPoint:
    """A WGS-84 position: latitude, longitude [deg] and an optional height [m].

    The height is used as an ellipsoidal height by the tangent plane; GPX elevations
    and QGroundControl altitudes are usually above mean sea level, which moves a point
    horizontally by about Δh·d/R (under 5 mm for a 30 m geoid offset 1 km from the origin).
    """

    lat: float
    """Latitude [deg], in [-90, 90]."""
    lon: float
    """Longitude [deg], in [-180, 180]."""
    height: float | None = None
    """Height [m]; ``None`` when unknown."""

    def __post_init__(self) -> None:
        _check_position(self, type(self).__name__)


def _check_position(point: GeoPoint | Waypoint, owner: str) -> None:
    """Validate and normalise (to float) the ``lat``, ``lon`` and ``height`` of a point."""
    in_range(owner, "lat", point.lat, -90.0, 90.0)
    in_range(owner, "lon", point.lon, -180.0, 180.0)
    object.__setattr__(point, "lat", float(point.lat))
    object.__setattr__(point, "lon", float(point.lon))
    object.__setattr__(point, "height", _float_or_none(owner, "height", point.height))


@dataclass(frozen=True)
class Waypoint:
    """A mission waypoint: where to go, how close counts, and how fast to get there."""

    lat: float
    """Latitude [deg], in [-90, 90]."""
    lon: float
    """Longitude [deg], in [-180, 180]."""
    height: float | None = None
    """Height [m] (see :class:`GeoPoint`); ``None`` when unknown."""
    acceptance_radius: float = DEFAULT_ACCEPTANCE_RADIUS
    """The waypoint is reached within this horizontal distance [m]."""
    speed_limit: float | None = None
    """Speed limit on the leg that ends here [m/s]; ``None`` for the vehicle's own."""
    name: str = ""
    """Label, from the file if it has one."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        _check_position(self, o)
        positive(o, acceptance_radius=self.acceptance_radius)
        object.__setattr__(self, "acceptance_radius", float(self.acceptance_radius))
        if self.speed_limit is not None:
            positive(o, speed_limit=self.speed_limit)
            object.__setattr__(self, "speed_limit", float(self.speed_limit))
        check(isinstance(self.name, str), o, "name", self.name, "must be a string")


def _readonly(a: NDArray) -> NDArray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class Mission:
    """An ordered list of GPS waypoints with an optional geofence, in one tangent plane.

    The vehicle begins at :attr:`start` (or at the first waypoint when there is none)
    and visits the waypoints in order. The tangent plane is centred on :attr:`origin`,
    which defaults to the start point; heights default to the origin's (0 m if unknown).

    Raises:
        MissionError: no waypoints; a point more than 50 km from the origin (where the
            flat map degrades); two consecutive waypoints closer than the larger of their
            acceptance radii; a geofence that is not a simple polygon or leaves the start
            or a waypoint outside.
        ValueError: a bad field of a point (:class:`Waypoint`, :class:`GeoPoint`).
    """

    waypoints: tuple[Waypoint, ...]
    """The waypoints, in the order to visit them."""
    geofence: tuple[tuple[float, float], ...] | None = None
    """Fence polygon vertices (lat, lon) [deg], not closed; ``None`` for no fence."""
    origin: GeoPoint | None = None
    """Tangent-plane origin; ``None`` for the start point."""
    start: GeoPoint | None = None
    """Where the vehicle begins; ``None`` for the first waypoint."""
    name: str = ""
    """Mission name."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        check(isinstance(self.name, str), o, "name", self.name, "must be a string")
        if isinstance(self.waypoints, (str, bytes)) or not isinstance(self.waypoints, Sequence):
            raise MissionError(f"waypoints must be a sequence of Waypoint, got {self.waypoints!r}")
        wps = tuple(self.waypoints)
        if not wps:
            raise MissionError("no waypoints (an empty route)", item="waypoints")
        for k, w in enumerate(wps):
            if not isinstance(w, Waypoint):
                raise MissionError(f"not a Waypoint: {w!r}", item=f"waypoints[{k}]", waypoint=k)
        object.__setattr__(self, "waypoints", wps)
        for name in ("origin", "start"):
            value = getattr(self, name)
            check(
                value is None or isinstance(value, GeoPoint), o, name, value, "must be a GeoPoint"
            )
        if self.geofence is not None:
            object.__setattr__(self, "geofence", _fence_vertices(self.geofence))
        self._check_distances()
        self._check_legs()
        self._check_fence()

    # -- validation ------------------------------------------------------------------

    def _check_distances(self) -> None:
        far = np.hypot(*self.waypoints_xy.T) > MAX_TANGENT_DISTANCE
        if np.any(far):
            k = int(np.flatnonzero(far)[0])
            raise MissionError(
                f"is {np.hypot(*self.waypoints_xy[k]):.0f} m from the tangent-plane origin, more "
                f"than {MAX_TANGENT_DISTANCE:.0f} m (split the mission or move the origin)",
                item=f"waypoints[{k}]",
                waypoint=k,
            )
        for label, xy in (("start", self.start_xy[None]), ("geofence", self.fence_vertices_xy)):
            if xy is not None and np.any(np.hypot(*xy.T) > MAX_TANGENT_DISTANCE):
                raise MissionError(
                    f"lies more than {MAX_TANGENT_DISTANCE:.0f} m from the tangent-plane origin",
                    item=label,
                )

    def _check_legs(self) -> None:
        xy = self.waypoints_xy
        radii = self.acceptance_radii
        for k in range(1, len(xy)):
            d = float(np.hypot(*(xy[k] - xy[k - 1])))
            r = max(radii[k - 1], radii[k])
            if d < r:
                raise MissionError(
                    f"is {d:.2f} m from the waypoint before, closer than their acceptance radius "
                    f"{r:g} m (merge the two or shrink the radius)",
                    item=f"waypoints[{k}]",
                    waypoint=k,
                )

    def _check_fence(self) -> None:
        fence = self.fence
        if fence is None:
            return
        label = "the start" if self.start is not None else "the start (the first waypoint)"
        c = fence.clearance(*self.start_xy)
        if c < 0:
            raise MissionError(
                f"does not contain {label}: it lies {-c:.2f} m outside", item="geofence"
            )
        clearance = fence.clearances(self.waypoints_xy)
        if np.any(clearance < 0):
            k = int(np.flatnonzero(clearance < 0)[0])
            raise MissionError(
                f"lies outside the geofence ({-clearance[k]:.2f} m beyond it)",
                item=f"waypoints[{k}]",
                waypoint=k,
            )

    # -- the tangent plane -----------------------------------------------------------

    @cached_property
    def start_point(self) -> GeoPoint:
        """Where the vehicle begins: :attr:`start`, or the first waypoint."""
        if self.start is not None:
            return self.start
        w = self.waypoints[0]
        return GeoPoint(w.lat, w.lon, w.height)

    @cached_property
    def origin_point(self) -> GeoPoint:
        """The tangent-plane origin, with a height (the start's, or 0 m)."""
        p = self.origin if self.origin is not None else self.start_point
        return GeoPoint(p.lat, p.lon, 0.0 if p.height is None else p.height)

    @cached_property
    def plane(self) -> TangentPlane:
        """The mission's tangent plane (the GNSS sensor's and pose estimator's origin)."""
        return TangentPlane(*self._origin)

    @property
    def _origin(self) -> tuple[float, float, float]:
        p = self.origin_point
        return p.lat, p.lon, float(p.height)  # type: ignore[arg-type]

    def to_xy(self, lat: ArrayLike, lon: ArrayLike, height: ArrayLike | None = None) -> NDArray:
        """Geodetic [deg, deg, m] → tangent plane (x east, y north) [m], shape ``(..., 2)``.

        Eqns 1–2 (docs/ALGORITHMS.md §1.1–1.2); ``height`` defaults to the origin's.
        """
        h = self._origin[2] if height is None else height
        return geodetic_to_tangent(lat, lon, h, *self._origin, frame="enu")[..., :2]

    def to_geodetic(
        self, xy: ArrayLike, up: ArrayLike | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Tangent plane (x east, y north) [m] → (lat [deg], lon [deg], height [m]).

        The inverse of :meth:`to_xy`; ``up`` is the height above the plane (default 0).
        """
        p = np.asarray(xy, dtype=np.float64)
        u = np.zeros(p.shape[:-1]) if up is None else np.broadcast_to(up, p.shape[:-1])
        return tangent_to_geodetic(np.concatenate([p, u[..., None]], axis=-1), *self._origin, "enu")

    def _points_xy(self, points: Sequence[GeoPoint | Waypoint]) -> NDArray[np.float64]:
        h0 = self._origin[2]
        lat = np.array([p.lat for p in points])
        lon = np.array([p.lon for p in points])
        h = np.array([h0 if p.height is None else p.height for p in points])
        return _readonly(np.ascontiguousarray(self.to_xy(lat, lon, h)))

    @cached_property
    def waypoints_xy(self) -> NDArray[np.float64]:
        """``(n, 2)`` waypoints in the tangent plane (x east, y north) [m]; read-only."""
        return self._points_xy(self.waypoints)

    @cached_property
    def start_xy(self) -> NDArray[np.float64]:
        """``(2,)`` start point in the tangent plane [m]; read-only."""
        return _readonly(self._points_xy([self.start_point])[0].copy())

    @cached_property
    def path_xy(self) -> NDArray[np.float64]:
        """``(m, 2)`` polyline the vehicle drives: the start (if separate), then the waypoints."""
        if self.start is None:
            return self.waypoints_xy
        return _readonly(np.vstack([self.start_xy, self.waypoints_xy]))

    @cached_property
    def fence_vertices_xy(self) -> NDArray[np.float64] | None:
        """``(K, 2)`` geofence vertices in the tangent plane [m], or ``None``."""
        if self.geofence is None:
            return None
        lat, lon = np.array(self.geofence).T
        return _readonly(np.ascontiguousarray(self.to_xy(lat, lon)))

    @cached_property
    def fence(self) -> Geofence | None:
        """The geofence in the tangent plane (containment with a margin), or ``None``."""
        if self.fence_vertices_xy is None:
            return None
        try:
            return Geofence(self.fence_vertices_xy)
        except ValueError as e:
            raise MissionError(str(e).removeprefix("Geofence "), item="geofence") from None

    # -- per-waypoint arrays and lengths ---------------------------------------------

    @cached_property
    def acceptance_radii(self) -> NDArray[np.float64]:
        """``(n,)`` acceptance radius of each waypoint [m]; read-only."""
        return _readonly(np.array([w.acceptance_radius for w in self.waypoints]))

    @cached_property
    def speed_limits(self) -> NDArray[np.float64]:
        """``(n,)`` speed limit of the leg ending at each waypoint [m/s], ``inf`` for none."""
        v = [math.inf if w.speed_limit is None else w.speed_limit for w in self.waypoints]
        return _readonly(np.array(v))

    @cached_property
    def leg_lengths(self) -> NDArray[np.float64]:
        """``(m − 1,)`` straight-line length of each leg of :attr:`path_xy` [m]."""
        return _readonly(np.hypot(*np.diff(self.path_xy, axis=0).T))

    @property
    def length(self) -> float:
        """Total straight-line length of the mission [m]."""
        return float(self.leg_lengths.sum())

    @property
    def initial_course(self) -> float:
        """Course of the first leg, CCW from east [rad] (0 for a single point)."""
        p = self.path_xy
        if len(p) < 2:
            return 0.0
        return math.atan2(p[1, 1] - p[0, 1], p[1, 0] - p[0, 0])

    # -- building ----------------------------------------------------------------------

    @classmethod
    def from_xy(
        cls,
        origin: GeoPoint | tuple[float, float] | tuple[float, float, float],
        waypoints_xy: ArrayLike,
        *,
        start_xy: ArrayLike | None = None,
        fence_xy: ArrayLike | None = None,
        acceptance_radius: float | ArrayLike = DEFAULT_ACCEPTANCE_RADIUS,
        speed_limit: float | None = None,
        name: str = "",
    ) -> Mission:
        """A mission from tangent-plane points [m] about a geodetic ``origin``.

        Args:
            origin: Tangent-plane origin (lat [deg], lon [deg], height [m]); it is kept
                as the mission's origin.
            waypoints_xy: ``(n, 2)`` waypoints (x east, y north) [m].
            start_xy: Start point [m], or ``None`` to start at the first waypoint.
            fence_xy: ``(K, 2)`` geofence vertices [m], or ``None``.
            acceptance_radius: One radius [m] for all waypoints, or one per waypoint.
            speed_limit: Speed limit of every leg [m/s], or ``None``.
            name: Mission name.

        Returns:
            The mission; its :attr:`waypoints_xy` reproduce ``waypoints_xy`` to well
            under a millimetre.
        """
        o = origin if isinstance(origin, GeoPoint) else GeoPoint(*origin)
        o = GeoPoint(o.lat, o.lon, 0.0 if o.height is None else o.height)
        frame = (o.lat, o.lon, float(o.height))  # type: ignore[arg-type]

        def geodetic(points: ArrayLike) -> tuple[NDArray, NDArray]:
            p = np.asarray(points, dtype=np.float64)
            enu = np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], axis=-1)
            lat, lon, _ = tangent_to_geodetic(enu, *frame, "enu")
            return lat, lon

        xy = np.asarray(waypoints_xy, dtype=np.float64).reshape(-1, 2)
        radii = np.broadcast_to(np.asarray(acceptance_radius, dtype=np.float64), len(xy))
        lat, lon = geodetic(xy)
        wps = tuple(
            Waypoint(a, b, None, r, speed_limit)
            for a, b, r in zip(lat.tolist(), lon.tolist(), radii.tolist(), strict=True)
        )
        start = None
        if start_xy is not None:
            s_lat, s_lon = geodetic(np.asarray(start_xy, dtype=np.float64).reshape(2))
            start = GeoPoint(float(s_lat), float(s_lon))
        fence = None
        if fence_xy is not None:
            f_lat, f_lon = geodetic(np.asarray(fence_xy, dtype=np.float64).reshape(-1, 2))
            fence = tuple(zip(f_lat.tolist(), f_lon.tolist(), strict=True))
        return cls(wps, fence, o, start, name)

    def replace(self, **changes: object) -> Mission:
        """A copy with some fields changed (``geofence=...``, ``name=...``), re-validated."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


def _fence_vertices(value: object) -> tuple[tuple[float, float], ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise MissionError(f"must be a list of (lat, lon) vertices, got {value!r}", item="geofence")
    out = []
    for k, v in enumerate(value):
        item = f"geofence[{k}]"
        if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) != 2:
            raise MissionError(f"must be a (lat, lon) pair, got {v!r}", item=item)
        lat, lon = v
        for name, x, lim in (("latitude", lat, 90.0), ("longitude", lon, 180.0)):
            if not (is_number(x) and math.isfinite(x) and -lim <= x <= lim):
                raise MissionError(
                    f"{name} {x!r} must be a number in [-{lim:g}, {lim:g}]", item=item
                )
        out.append((float(lat), float(lon)))
    if len(out) >= 2 and out[0] == out[-1]:
        out.pop()  # a closed ring repeats its first vertex
    if len(out) < 3:
        raise MissionError(f"needs at least 3 vertices, got {len(out)}", item="geofence")
    return tuple(out)


__all__ = [
    "DEFAULT_ACCEPTANCE_RADIUS",
    "MissionError",
    "GeoPoint",
    "Waypoint",
    "Mission",
]
