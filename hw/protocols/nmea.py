"""NMEA 0183 GGA/RMC/VTG/HDT: a thin layer over pynmea2, sentence builders (docs/PROTOCOLS.md §3).

Pure and I/O-free. Decoding goes through ``pynmea2.parse(line, check=True)``
after the pitfalls of §3.2 are handled: the line is cut at its last ``$`` (junk
before it after a dropped byte), empty position fields map to "unknown" rather
than (0, 0), and the string-typed fields (``num_sats``, HDOP, geoid separation) are
converted explicitly. Sentences are matched on their type, never the talker.
The builders (what the emulator sends) write their own checksum.

Every decoder raises only :class:`NmeaError`; :class:`NmeaStream` never raises.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

import pynmea2

MAX_LINE = 120
"""Longest line accepted by :class:`NmeaStream` (the standard says 82; some receivers exceed it)."""

KNOT = 1852.0 / 3600.0
"""One knot [m/s]."""


class NmeaError(ValueError):
    """A malformed, unsupported or checksum-failing NMEA sentence."""


def checksum(body: str) -> str:
    """Two uppercase hex digits: XOR of every character between ``$`` and ``*``."""
    out = 0
    for ch in body.encode("ascii"):
        out ^= ch
    return f"{out:02X}"


def sentence(talker: str, kind: str, fields: list[str]) -> bytes:
    r"""Build ``$<talker><kind>,<fields>*HH\\r\\n``.

    Raises:
        NmeaError: a field holding ``$``, ``*``, ``,`` or a non-printable character.
    """
    for f in fields:
        if any(c in f for c in "$*,\r\n") or not f.isascii():
            raise NmeaError(f"illegal character in field {f!r}")
    body = ",".join([talker + kind, *fields])
    return f"${body}*{checksum(body)}\r\n".encode("ascii")


def _deg_to_ddmm(value: float, lon: bool, decimals: int) -> tuple[str, str]:
    if not math.isfinite(value):
        return "", ""
    hemi = ("E" if value >= 0 else "W") if lon else ("N" if value >= 0 else "S")
    scale = 10**decimals
    total = round(abs(value) * 60.0 * scale)  # in units of 10^-decimals minutes
    deg, minutes = divmod(total, 60 * scale)
    width = 3 if lon else 2
    whole, frac = divmod(minutes, scale)
    return f"{deg:0{width}d}{whole:02d}.{frac:0{decimals}d}", hemi


def _utc(t: float) -> str:
    """hhmmss.ss of a time of day given in seconds."""
    t = t % 86400.0
    cs = round(t * 100) % 8640000
    h, rem = divmod(cs, 360000)
    m, rem = divmod(rem, 6000)
    s, c = divmod(rem, 100)
    return f"{h:02d}{m:02d}{s:02d}.{c:02d}"


def build_gga(
    time_of_day: float,
    lat: float,
    lon: float,
    quality: int,
    num_sats: int = 8,
    hdop: float = 0.9,
    alt_msl: float = 0.0,
    geoid_sep: float = 0.0,
    talker: str = "GP",
    decimals: int = 6,
) -> bytes:
    """A GGA sentence; ``nan`` lat/lon (or ``quality == 0``) gives empty position fields."""
    no_fix = quality == 0 or not (math.isfinite(lat) and math.isfinite(lon))
    la, ns = ("", "") if no_fix else _deg_to_ddmm(lat, False, decimals)
    lo, ew = ("", "") if no_fix else _deg_to_ddmm(lon, True, decimals)
    fields = [
        _utc(time_of_day),
        la,
        ns,
        lo,
        ew,
        str(0 if no_fix else int(quality)),
        f"{num_sats:02d}",
        "" if no_fix else f"{hdop:.1f}",
        "" if no_fix else f"{alt_msl:.3f}",
        "M",
        f"{geoid_sep:.3f}",
        "M",
        "",
        "",
    ]
    return sentence(talker, "GGA", fields)


def build_rmc(
    time_of_day: float,
    date: dt.date,
    lat: float,
    lon: float,
    valid: bool,
    speed_mps: float = 0.0,
    course_deg: float = 0.0,
    talker: str = "GP",
    decimals: int = 6,
) -> bytes:
    """An RMC sentence (status A/V, speed over ground in knots, course true)."""
    la, ns = _deg_to_ddmm(lat, False, decimals) if valid else ("", "")
    lo, ew = _deg_to_ddmm(lon, True, decimals) if valid else ("", "")
    fields = [
        _utc(time_of_day),
        "A" if valid else "V",
        la,
        ns,
        lo,
        ew,
        f"{speed_mps / KNOT:.3f}" if valid else "",
        f"{course_deg % 360.0:.2f}" if valid else "",
        date.strftime("%d%m%y"),
        "",
        "",
        "A" if valid else "N",
    ]
    return sentence(talker, "RMC", fields)


def build_vtg(course_deg: float, speed_mps: float, talker: str = "GP") -> bytes:
    """A VTG sentence (course true, speed in knots and km/h)."""
    fields = [
        f"{course_deg % 360.0:.2f}",
        "T",
        "",
        "M",
        f"{speed_mps / KNOT:.3f}",
        "N",
        f"{speed_mps * 3.6:.3f}",
        "K",
        "A",
    ]
    return sentence(talker, "VTG", fields)


def build_hdt(heading_deg: float, talker: str = "HE") -> bytes:
    """An HDT sentence (true heading [deg])."""
    return sentence(talker, "HDT", [f"{heading_deg % 360.0:.2f}", "T"])


@dataclass(frozen=True)
class GgaFix:
    """Decoded GGA: position and fix quality; ``None`` fields are unknown."""

    time: dt.time | None
    lat: float | None
    """[deg], + north."""
    lon: float | None
    """[deg], + east."""
    quality: int
    """0 none, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, 6 dead reckoning."""
    num_sats: int | None
    hdop: float | None
    alt_msl: float | None
    """Altitude above mean sea level [m]."""
    geoid_sep: float | None
    """Geoid separation [m] (ellipsoidal height = MSL + this)."""

    @property
    def has_fix(self) -> bool:
        """Quality > 0 and a position present."""
        return self.quality > 0 and self.lat is not None and self.lon is not None

    @property
    def alt_ellipsoid(self) -> float | None:
        """Height above the WGS-84 ellipsoid [m], if both parts are known."""
        if self.alt_msl is None or self.geoid_sep is None:
            return None
        return self.alt_msl + self.geoid_sep


@dataclass(frozen=True)
class RmcFix:
    """Decoded RMC: validity, position, speed over ground and course."""

    time: dt.time | None
    valid: bool
    lat: float | None
    lon: float | None
    speed_mps: float | None
    course_deg: float | None
    date: dt.date | None


@dataclass(frozen=True)
class VtgVelocity:
    """Decoded VTG: course true [deg] and speed [m/s]."""

    course_deg: float | None
    speed_mps: float | None


@dataclass(frozen=True)
class HdtHeading:
    """Decoded HDT: true heading [deg]."""

    heading_deg: float | None


NmeaMessage = GgaFix | RmcFix | VtgVelocity | HdtHeading


def _opt_float(value: object, what: str) -> float | None:
    if value is None or value == "":
        return None
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise NmeaError(f"bad {what} field {value!r}") from exc
    if not math.isfinite(out):
        raise NmeaError(f"non-finite {what} field {value!r}")
    return out


def _opt_int(value: object, what: str) -> int | None:
    if value is None or value == "":
        return None
    try:
        return int(str(value))
    except ValueError as exc:
        raise NmeaError(f"bad {what} field {value!r}") from exc


def _ddmm(value: str, hemi: str, lon: bool) -> float | None:
    if value == "" and hemi == "":
        return None
    if hemi not in (("E", "W") if lon else ("N", "S")):
        raise NmeaError(f"bad hemisphere {hemi!r}")
    v = _opt_float(value, "coordinate")
    if v is None or v < 0:
        raise NmeaError(f"bad coordinate {value!r}")
    deg = int(v // 100)
    minutes = v - 100 * deg
    if minutes >= 60.0 or deg > (180 if lon else 90):
        raise NmeaError(f"coordinate out of range {value!r}")
    out = deg + minutes / 60.0
    if out > (180.0 if lon else 90.0):
        raise NmeaError(f"coordinate out of range {value!r}")
    return -out if hemi in ("S", "W") else out


def parse_line(line: str | bytes) -> NmeaMessage:
    """Decode one sentence (GGA, RMC, VTG or HDT, any talker).

    Raises:
        NmeaError: a bad checksum, missing checksum, garbage, an unsupported type,
            or a field that does not convert.
    """
    if isinstance(line, bytes):
        try:
            line = line.decode("ascii")
        except UnicodeDecodeError as exc:
            raise NmeaError(f"non-ASCII bytes in {line[:40]!r}") from exc
    line = line.strip("\r\n")
    start = line.rfind("$")
    if start < 0:
        raise NmeaError(f"no '$' in {line[:40]!r}")
    line = line[start:]
    if len(line) > MAX_LINE:
        raise NmeaError(f"line longer than {MAX_LINE} characters")
    if not line.isprintable():
        raise NmeaError(f"non-printable characters in {line[:40]!r}")
    try:
        msg = pynmea2.parse(line, check=True)
    except pynmea2.ParseError as exc:
        raise NmeaError(str(exc)) from exc
    except (ValueError, TypeError, AttributeError, IndexError, KeyError) as exc:
        raise NmeaError(f"unparseable sentence {line[:40]!r}: {exc}") from exc
    try:
        return _convert(msg)
    except NmeaError:
        raise
    except (ValueError, TypeError, AttributeError, IndexError, KeyError) as exc:
        raise NmeaError(f"bad field in {line[:40]!r}: {exc}") from exc


def _convert(msg: pynmea2.NMEASentence) -> NmeaMessage:
    kind = getattr(msg, "sentence_type", "")
    if kind == "GGA":
        quality = _opt_int(msg.gps_qual, "quality")
        return GgaFix(
            time=msg.timestamp if isinstance(msg.timestamp, dt.time) else None,
            lat=_ddmm(msg.lat, msg.lat_dir, False),
            lon=_ddmm(msg.lon, msg.lon_dir, True),
            quality=0 if quality is None else quality,
            num_sats=_opt_int(msg.num_sats, "num_sats"),
            hdop=_opt_float(msg.horizontal_dil, "hdop"),
            alt_msl=_opt_float(msg.altitude, "altitude"),
            geoid_sep=_opt_float(msg.geo_sep, "geoid separation"),
        )
    if kind == "RMC":
        if msg.status not in ("A", "V"):
            raise NmeaError(f"bad RMC status {msg.status!r}")
        speed = _opt_float(msg.spd_over_grnd, "speed")
        date = msg.datestamp if isinstance(getattr(msg, "datestamp", None), dt.date) else None
        return RmcFix(
            time=msg.timestamp if isinstance(msg.timestamp, dt.time) else None,
            valid=msg.status == "A",
            lat=_ddmm(msg.lat, msg.lat_dir, False),
            lon=_ddmm(msg.lon, msg.lon_dir, True),
            speed_mps=None if speed is None else speed * KNOT,
            course_deg=_opt_float(msg.true_course, "course"),
            date=date,
        )
    if kind == "VTG":
        knots = _opt_float(msg.spd_over_grnd_kts, "speed")
        return VtgVelocity(
            course_deg=_opt_float(msg.true_track, "course"),
            speed_mps=None if knots is None else knots * KNOT,
        )
    if kind == "HDT":
        return HdtHeading(heading_deg=_opt_float(msg.heading, "heading"))
    raise NmeaError(f"unsupported sentence type {kind!r}")


@dataclass
class NmeaStreamStats:
    """Counters of an :class:`NmeaStream`."""

    sentences: int = 0
    bytes_in: int = 0
    errors: int = 0
    overlong: int = 0
    last_error: str = ""


class NmeaStream:
    """Split a serial byte stream into lines and decode them; ``feed`` never raises."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.stats = NmeaStreamStats()

    def reset(self) -> None:
        """Drop buffered bytes."""
        self._buf.clear()

    def feed(self, data: bytes) -> list[NmeaMessage]:
        """Add received bytes; return the decoded sentences completed by them."""
        self.stats.bytes_in += len(data)
        buf = self._buf
        buf += data
        out: list[NmeaMessage] = []
        while True:
            nl = buf.find(b"\n")
            if nl < 0:
                if len(buf) > MAX_LINE + 2:
                    self.stats.overlong += 1
                    buf.clear()
                return out
            line = bytes(buf[:nl])
            del buf[: nl + 1]
            line = line.rstrip(b"\r")
            if not line.strip():
                continue
            try:
                out.append(parse_line(line))
            except NmeaError as exc:
                self.stats.errors += 1
                self.stats.last_error = str(exc)
                continue
            self.stats.sentences += 1
