"""SICK LMS5xx scan data: the ``LMDscandata`` telegram, its ROS conversion and the scan modes.

* :class:`ScanTelegram` encoder/decoder for ``sRA``/``sSN LMDscandata``
  (docs/PROTOCOLS.md §1.5–1.6), walking the counts in the telegram rather than
  fixed positions;
* :func:`to_laser_scan` converting it to a ROS-style :class:`hw.types.LaserScan`
  with the −π/2 angle shift of §1.7 and the scale factor always applied;
* :class:`ScanMode` and :data:`LMS5XX_MODES`: the device's scan frequency /
  angular resolution modes and the beam grid each one lays over the 190° aperture
  (§1.4, §1.6), and :class:`ScanGeometry`, the angular layout one telegram carries.

Every decoder raises only :class:`hw.protocols.sopas_codec.SopasError`.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from hw.protocols.sopas_codec import (
    Dialect,
    FieldReader,
    SopasError,
    encode_frame,
    reader,
    writer,
)
from hw.types import LaserScan, Stamp

MAX_SAMPLES = 10000
"""Largest accepted sample count per channel (the LMS5xx sends at most 1 141)."""
MAX_CHANNELS = 10
"""Largest accepted channel count per block (5 echoes × DIST + RSSI)."""

_CONTENT = re.compile(r"(DIST|RSSI)[1-5]")


@dataclass(frozen=True)
class Channel:
    """One channel block of a scan telegram (§1.6)."""

    content: str
    """``DIST1``…``DIST5`` or ``RSSI1``…``RSSI5``."""
    scale: float
    """Scale factor (distance in mm = raw × scale)."""
    offset: float
    """Scale offset (0 on the LMS)."""
    start_angle: int
    """Start angle [1/10000 deg], scanner convention (90° = ahead)."""
    step: int
    """Angular step [1/10000 deg]."""
    data: tuple[int, ...]
    """Raw samples (u16 or u8)."""


@dataclass(frozen=True)
class ScanTelegram:
    """A decoded ``LMDscandata`` telegram (§1.5); fields in telegram order."""

    cmd_type: str = "sSN"
    version: int = 1
    device_number: int = 1
    serial_number: int = 0
    device_status: tuple[int, int] = (0, 0)
    telegram_counter: int = 0
    scan_counter: int = 0
    time_since_startup_us: int = 0
    time_of_transmission_us: int = 0
    inputs: tuple[int, int] = (0, 0)
    outputs: tuple[int, int] = (0, 0)
    reserved: int = 0
    scan_frequency: int = 2500
    """Scan frequency [1/100 Hz]."""
    measurement_frequency: int = 360
    """Measurement frequency [100 Hz]."""
    encoders: tuple[tuple[int, int], ...] = ()
    """(position ticks u32, speed u16) per encoder."""
    channels16: tuple[Channel, ...] = ()
    channels8: tuple[Channel, ...] = ()
    position: tuple[float, float, float, float, float, float, int] | None = None
    name: str | None = None
    comment: str | None = None
    timestamp: tuple[int, int, int, int, int, int, int] | None = None
    """(year, month, day, hour, minute, second, microsecond)."""
    event: tuple[str, int, int, int] | None = None
    """(``FDIN``, encoder position, event time µs, angle 1/10000°)."""

    def channel(self, content: str) -> Channel | None:
        """The channel with this content name, if present."""
        for ch in (*self.channels16, *self.channels8):
            if ch.content == content:
                return ch
        return None


def encode_scan(tel: ScanTelegram, dialect: Dialect) -> bytes:
    """Encode a scan telegram to a complete frame.

    Raises:
        SopasError: a value outside its field's range or an invalid channel.
    """
    if tel.cmd_type not in ("sRA", "sSN"):
        raise SopasError(f"scan cmd_type must be sRA or sSN, got {tel.cmd_type!r}")
    w = writer(dialect)
    w.u16(tel.version)
    w.u16(tel.device_number)
    w.u32(tel.serial_number)
    w.u8(tel.device_status[0])
    w.u8(tel.device_status[1])
    w.u16(tel.telegram_counter)
    w.u16(tel.scan_counter)
    w.u32(tel.time_since_startup_us)
    w.u32(tel.time_of_transmission_us)
    for v in (*tel.inputs, *tel.outputs):
        w.u8(v)
    w.u16(tel.reserved)
    w.u32(tel.scan_frequency)
    w.u32(tel.measurement_frequency)
    w.u16(len(tel.encoders))
    for pos, speed in tel.encoders:
        w.u32(pos)
        w.u16(speed)
    for width, chans in ((16, tel.channels16), (8, tel.channels8)):
        w.u16(len(chans))
        for ch in chans:
            if not _CONTENT.fullmatch(ch.content):
                raise SopasError(f"bad channel content {ch.content!r}")
            w.text(ch.content)
            w.f32(ch.scale)
            w.f32(ch.offset)
            w.i32(ch.start_angle)
            w.u16(ch.step)
            w.u16(len(ch.data))
            w.samples(ch.data, width)
    w.u16(0 if tel.position is None else 1)
    if tel.position is not None:
        for v in tel.position[:6]:
            w.f32(v)
        w.u8(tel.position[6])
    for s in (tel.name, tel.comment):
        w.u16(0 if s is None else 1)
        if s is not None:
            w.flexstring(s)
    w.u16(0 if tel.timestamp is None else 1)
    if tel.timestamp is not None:
        year, *rest, usec = tel.timestamp
        w.u16(year)
        for v in rest:
            w.u8(v)
        w.u32(usec)
    w.u16(0 if tel.event is None else 1)
    if tel.event is not None:
        fdin, pos, t_us, angle = tel.event
        if len(fdin) != 4:
            raise SopasError(f"event tag must have 4 characters, got {fdin!r}")
        w.text(fdin)
        w.u32(pos)
        w.u32(t_us)
        w.i32(angle)
    head = f"{tel.cmd_type} LMDscandata ".encode("ascii")
    return encode_frame(head + w.getvalue(), dialect)


def _flag(r: FieldReader) -> bool:
    v = r.u16()
    if v > 1:
        raise SopasError(f"flag must be 0 or 1, got {v}")
    return v == 1


def decode_scan(payload: bytes, dialect: Dialect, cmd_type: str, pos: int) -> ScanTelegram:
    """Decode the parameters of an ``sRA``/``sSN LMDscandata`` payload from byte ``pos``.

    Raises:
        SopasError: on any malformed content, including data left over.
    """
    r = reader(payload, dialect, pos)
    version, device, serial = r.u16(), r.u16(), r.u32()
    status = (r.u8(), r.u8())
    counter, scan_counter = r.u16(), r.u16()
    t_scan, t_tx = r.u32(), r.u32()
    inputs = (r.u8(), r.u8())
    outputs = (r.u8(), r.u8())
    reserved = r.u16()
    scan_freq, meas_freq = r.u32(), r.u32()
    n_enc = r.u16()
    if n_enc > 16:
        raise SopasError(f"implausible encoder count {n_enc}")
    encoders = tuple((r.u32(), r.u16()) for _ in range(n_enc))
    blocks: list[tuple[Channel, ...]] = []
    for width in (16, 8):
        n_ch = r.u16()
        if n_ch > MAX_CHANNELS:
            raise SopasError(f"implausible channel count {n_ch}")
        chans = []
        for _ in range(n_ch):
            content = r.text(5)
            if not _CONTENT.fullmatch(content):
                raise SopasError(f"bad channel content {content!r}")
            scale, offset = r.f32(), r.f32()
            start, step, n = r.i32(), r.u16(), r.u16()
            if n > MAX_SAMPLES:
                raise SopasError(f"implausible sample count {n}")
            chans.append(Channel(content, scale, offset, start, step, r.samples(n, width)))
        blocks.append(tuple(chans))
    position = None
    if _flag(r):
        position = (r.f32(), r.f32(), r.f32(), r.f32(), r.f32(), r.f32(), r.u8())
    name = r.flexstring() if _flag(r) else None
    comment = r.flexstring() if _flag(r) else None
    timestamp = None
    if _flag(r):
        timestamp = (r.u16(), r.u8(), r.u8(), r.u8(), r.u8(), r.u8(), r.u32())
    event = None
    if _flag(r):
        event = (r.text(4), r.u32(), r.u32(), r.i32())
    if not r.at_end():
        raise SopasError("data left over after the scan telegram")
    return ScanTelegram(
        cmd_type,
        version,
        device,
        serial,
        status,
        counter,
        scan_counter,
        t_scan,
        t_tx,
        inputs,
        outputs,
        reserved,
        scan_freq,
        meas_freq,
        encoders,
        blocks[0],
        blocks[1],
        position,
        name,
        comment,
        timestamp,
        event,
    )


def to_laser_scan(
    tel: ScanTelegram,
    stamp: Stamp,
    range_min: float = 0.0,
    range_max: float = math.inf,
    echo: int = 1,
) -> LaserScan:
    """Convert a scan telegram to a ROS-style LaserScan (§1.6, §1.7, §5.3).

    Distance = raw · scale / 1000 + offset [m], raw 0 → ``+inf`` (no echo). Angles
    are shifted by −π/2 so that 0 rad points forward (scanner mounted upright).

    Raises:
        SopasError: no ``DIST<echo>`` channel, inconsistent channels, or a bad scale.
    """
    dist = tel.channel(f"DIST{echo}")
    if dist is None:
        raise SopasError(f"scan has no DIST{echo} channel")
    if not (math.isfinite(dist.scale) and dist.scale > 0 and math.isfinite(dist.offset)):
        raise SopasError(f"bad scale factor {dist.scale!r} / offset {dist.offset!r}")
    if dist.step <= 0:
        raise SopasError(f"angular step must be > 0, got {dist.step}")
    raw = np.asarray(dist.data, dtype=np.float64)
    ranges = raw * (dist.scale / 1000.0) + dist.offset
    ranges[raw == 0] = np.inf
    rssi = tel.channel(f"RSSI{echo}")
    intensities = np.zeros(0, np.float32)
    if rssi is not None:
        if (rssi.start_angle, rssi.step, len(rssi.data)) != (
            dist.start_angle,
            dist.step,
            len(dist.data),
        ):
            raise SopasError("RSSI and DIST channels disagree on start, step or count")
        intensities = np.asarray(rssi.data, dtype=np.float32)
    meas = tel.measurement_frequency
    if meas > 10000:  # firmware quirk handled by sick_scan_xd (§1.5)
        meas = meas / 100.0
    ranges32 = ranges.astype(np.float32)
    ranges32.setflags(write=False)
    intensities.setflags(write=False)
    return LaserScan(
        stamp=stamp,
        angle_min=math.radians(dist.start_angle / 10000.0) - math.pi / 2,
        angle_increment=math.radians(dist.step / 10000.0),
        time_increment=1.0 / (meas * 100.0) if meas else 0.0,
        scan_time=100.0 / tel.scan_frequency if tel.scan_frequency else 0.0,
        range_min=range_min,
        range_max=range_max,
        ranges=ranges32,
        intensities=intensities,
        degraded=tel.device_status != (0, 0),
        telegram_counter=tel.telegram_counter,
        scan_counter=tel.scan_counter,
    )


@dataclass(frozen=True)
class ScanGeometry:
    """Angular layout and DIST scale of the scans one telegram carries, in scanner units (§1.6)."""

    start_angle: int = 0
    """Start angle [1/10000 deg], scanner convention (0 = right, 90° ahead)."""
    step: int = 10000
    """Angular step as the telegram writes it [1/10000 deg]."""
    n: int = 181
    """Number of samples."""
    scale: float = 1.0
    """DIST scale factor (2.0 lets a u16 reach 131 m)."""

    @classmethod
    def from_ros(cls, angle_min: float, angle_increment: float, n: int, max_range: float):
        """Scanner layout for ROS-convention angles, rounded to 1/10000°.

        Raises:
            ValueError: if the angles are not representable within 1e-4°.
        """
        start = (math.degrees(angle_min) + 90.0) * 10000.0
        step = math.degrees(angle_increment) * 10000.0
        if abs(start - round(start)) > 1e-3 or abs(step - round(step)) > 1e-3 or step < 1:
            raise ValueError(
                f"angles not representable in 1/10000°: start {start!r}, step {step!r}"
            )
        scale = 1.0 if max_range <= 65.0 else math.ceil(max_range / 65.0)
        return cls(round(start), round(step), n, float(scale))


# ---------------------------------------------------------------------------
# scan modes

APERTURE = (-50000, 1850000)
"""The LMS5xx aperture, first and last beam [1/10000 deg]: −5° … 185° (§1.6)."""

EXACT_STEP: dict[int, Fraction] = {
    1667: Fraction(10000, 6),
    2500: Fraction(2500),
    3333: Fraction(10000, 3),
    5000: Fraction(5000),
    6667: Fraction(20000, 3),
    10000: Fraction(10000),
}
"""The angular step each telegram step value stands for [1/10000 deg]: the LMS5xx
writes 1/6° as 1667, so 1 141 beams at "0.1667°" span exactly 190° (the captured
``LMPoutputRange`` reads 1667, −50 000 … +1 850 000)."""

MAX_MEASUREMENT_RATE = 54000
"""Measurements per second the LMS5xx makes at most [1/s]: 25 Hz × 360°/(1/6°), the
rate the captured LMS511 reports (``21C`` = 540 × 100 Hz)."""


@dataclass(frozen=True)
class ScanMode:
    """A scan frequency and angular resolution and the beam grid over an aperture.

    Beam ``i`` lies at ``start + i · exact_step``; a telegram writes the step rounded
    to 1/10000° (:attr:`resolution`).
    """

    frequency: int = 2500
    """Scan frequency [1/100 Hz]."""
    resolution: int = 1667
    """Angular step as the device writes it [1/10000 deg]."""
    start: int = APERTURE[0]
    """First beam [1/10000 deg], scanner convention."""
    stop: int = APERTURE[1]
    """Last beam [1/10000 deg], scanner convention."""

    def __post_init__(self) -> None:
        if not (isinstance(self.frequency, int) and self.frequency > 0):
            raise ValueError(f"ScanMode.frequency={self.frequency!r} must be a positive int")
        if not (isinstance(self.resolution, int) and self.resolution > 0):
            raise ValueError(f"ScanMode.resolution={self.resolution!r} must be a positive int")
        span = (self.stop - self.start) / self.exact_step
        if self.stop <= self.start or span.denominator != 1:
            raise ValueError(
                f"ScanMode start={self.start}, stop={self.stop} must span a whole number of "
                f"{float(self.exact_step)}/10000° steps"
            )

    @property
    def exact_step(self) -> Fraction:
        """The true angular step [1/10000 deg]."""
        return EXACT_STEP.get(self.resolution, Fraction(self.resolution))

    @functools.cached_property
    def n(self) -> int:
        """Number of beams from :attr:`start` to :attr:`stop`."""
        return int((self.stop - self.start) / self.exact_step) + 1

    @property
    def hz(self) -> float:
        """Scan frequency [Hz]."""
        return self.frequency / 100.0

    @functools.cached_property
    def measurement_frequency(self) -> int:
        """The telegram's measurement frequency [100 Hz]: scans/s × beams per turn."""
        return round(Fraction(self.frequency, 100) * 3600000 / self.exact_step / 100)

    def beam_angle(self, i: int) -> Fraction:
        """Angle of beam ``i`` [1/10000 deg], exact."""
        return self.start + i * self.exact_step

    def window(self, start: int, stop: int) -> tuple[int, int]:
        """First and last beam index inside ``[start, stop]`` [1/10000 deg].

        Raises:
            ValueError: a range outside the aperture, or one holding no beam.
        """
        if not (self.start <= start < stop <= self.stop):
            raise ValueError(
                f"output range {start} … {stop} must lie in {self.start} … {self.stop} "
                "with start < stop"
            )
        i0 = math.ceil((start - self.start) / self.exact_step)
        i1 = math.floor((stop - self.start) / self.exact_step)
        if i1 < i0:
            raise ValueError(f"output range {start} … {stop} holds no beam")
        return i0, i1

    @functools.lru_cache(maxsize=64)  # noqa: B019 - modes are few, immutable and module-lived
    def geometry(self, i0: int, i1: int, scale: float = 1.0) -> ScanGeometry:
        """The telegram layout of beams ``i0`` … ``i1``."""
        return ScanGeometry(round(self.beam_angle(i0)), self.resolution, i1 - i0 + 1, scale)


def _lms5xx_modes() -> tuple[ScanMode, ...]:
    out = []
    for f in (2500, 3500, 5000, 7500, 10000):
        for res in (1667, 2500, 3333, 5000, 6667, 10000):
            mode = ScanMode(f, res)
            if mode.measurement_frequency * 100 <= MAX_MEASUREMENT_RATE:
                out.append(mode)
    return tuple(out)


LMS5XX_MODES: tuple[ScanMode, ...] = _lms5xx_modes()
"""The LMS5xx PRO's non-interlaced modes over its full aperture: 25, 35, 50, 75 and
100 Hz, each with every resolution of 0.1667° … 1° whose measurement rate is within
:data:`MAX_MEASUREMENT_RATE` (25 Hz: 0.1667° and up; 35 Hz: 0.25°; 50 Hz: 0.3333°;
75 Hz: 0.5°; 100 Hz: 0.6667°). The frequencies and resolutions are the operating
instructions'; the pairing is derived from the 54 kHz of the 25 Hz / 0.1667° mode
(check on the device)."""

DEFAULT_MODE = LMS5XX_MODES[0]
"""25 Hz at 0.1667°: 1 141 beams from −5° to 185° (the captured LMS511's mode)."""


def lms5xx_mode(hz: float, resolution_deg: float) -> ScanMode:
    """The LMS5xx mode with this scan frequency [Hz] and angular resolution [deg].

    Raises:
        ValueError: if the pair is not an LMS5xx mode (the message lists the modes).
    """
    for mode in LMS5XX_MODES:
        if abs(mode.hz - hz) < 1e-6 and abs(mode.resolution / 1e4 - resolution_deg) < 1e-3:
            return mode
    modes = ", ".join(f"{m.hz:g} Hz/{m.resolution / 1e4:g}°" for m in LMS5XX_MODES)
    raise ValueError(f"{hz!r} Hz at {resolution_deg!r}° is not an LMS5xx scan mode: {modes}")
