"""What every mission loader shares: reading the file and naming what is wrong in it.

A loader reads bytes with :func:`read_bytes`, builds each point with :func:`waypoint` or
:func:`geopoint` (which turn a bad field into a :class:`MissionError` naming the item), and
the mission with :func:`mission`, which names a waypoint-level error by the file's item.
No parser's own exception leaves a loader.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path

from carnav_env.missions.model import GeoPoint, Mission, MissionError, Waypoint
from carnav_env.validate import is_number


def read_bytes(path: str | Path) -> bytes:
    """The file's bytes, or a :class:`MissionError` saying why it cannot be read."""
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError as e:
        raise MissionError(f"cannot read the file: {e.strerror or e}", path) from None


_XML_ENCODING = re.compile(rb"""^\s*<\?xml[^>]*?encoding\s*=\s*["']([A-Za-z0-9._-]{1,40})["']""")


def decode(data: bytes | str, file: str, xml: bool = False) -> str:
    """Text from bytes: UTF-8 (a BOM allowed) or, for XML, the encoding it declares."""
    if isinstance(data, str):
        return data
    encoding = "utf-8-sig"
    if xml and (m := _XML_ENCODING.match(data)):
        encoding = m.group(1).decode("ascii")
    try:
        return data.decode(encoding)
    except LookupError:
        raise MissionError(f"unknown text encoding {encoding!r}", file) from None
    except UnicodeDecodeError as e:
        raise MissionError(f"not {encoding} text (byte {e.start}: {e.reason})", file) from None


def number(value: object, file: str, item: str, what: str, optional: bool = False) -> float | None:
    """``value`` as a finite float (``None`` allowed when ``optional``), else a MissionError."""
    if value is None and optional:
        return None
    if value is None:
        raise MissionError(f"{what} is missing", file, item)
    if not is_number(value):
        raise MissionError(f"{what} must be a number, got {value!r}", file, item)
    if not math.isfinite(value):  # type: ignore[arg-type]
        raise MissionError(f"{what} must be finite, got {value!r}", file, item)
    return float(value)  # type: ignore[arg-type]


def latlon(value: object, file: str, item: str) -> tuple[float, float]:
    """A ``[lat, lon]`` (or ``[lat, lon, ...]``) pair in range, else a MissionError."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) < 2:
        raise MissionError(f"must be a [latitude, longitude] pair, got {value!r}", file, item)
    lat = number(value[0], file, item, "latitude")
    lon = number(value[1], file, item, "longitude")
    if not -90.0 <= lat <= 90.0:  # type: ignore[operator]
        raise MissionError(f"latitude {lat!r} is outside [-90, 90]", file, item)
    if not -180.0 <= lon <= 180.0:  # type: ignore[operator]
        raise MissionError(f"longitude {lon!r} is outside [-180, 180]", file, item)
    return lat, lon  # type: ignore[return-value]


def waypoint(file: str, item: str, **fields: object) -> Waypoint:
    """A :class:`Waypoint`, its field errors raised as a MissionError naming ``item``."""
    try:
        return Waypoint(**fields)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise MissionError(str(e), file, item) from None


def geopoint(file: str, item: str, **fields: object) -> GeoPoint:
    """A :class:`GeoPoint`, its field errors raised as a MissionError naming ``item``."""
    try:
        return GeoPoint(**fields)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise MissionError(str(e), file, item) from None


def mission(
    file: str, labels: Sequence[str], fence: str | None = None, **fields: object
) -> Mission:
    """A :class:`Mission`, its errors naming ``file``, ``labels[waypoint]`` and the ``fence``."""
    try:
        return Mission(**fields)  # type: ignore[arg-type]
    except MissionError as e:
        raise e.located(file, labels, fence) from None
    except (TypeError, ValueError) as e:
        raise MissionError(str(e), file) from None


def label(base: str, name: str | None) -> str:
    """An item label with the item's own name, if it has one: ``rte[0].rtept[3] 'Gate'``."""
    return f"{base} {name!r}" if name else base


__all__ = ["read_bytes", "decode", "number", "latlon", "waypoint", "geopoint", "mission", "label"]
