"""MicroStrain 3DM-GX3-45 MIP packets: framing, Fletcher checksum, fields (PROTOCOLS.md §2).

Pure and I/O-free.

* Packet: ``75 65 <set> <L> <fields…> <ck_a> <ck_b>``, each field
  ``[len][desc][data]`` with ``len`` counting its own two header bytes, all numbers
  big-endian (§2.2). The checksum is the Fletcher-style pair of 8-bit running sums
  over everything from the first sync byte to the last payload byte.
* :class:`MipStream` reassembles packets from serial reads (§2.6 parser outline:
  search for the sync pair, drop *one* byte on a checksum mismatch; in a packet
  whose checksum passes, a field whose length is < 2 or runs past the payload is
  rejected with the fields after it, the fields before it are kept, and the packet
  is consumed whole).
* Typed data sets used by the vehicle (§2.4): :class:`AhrsData` (0x80: accel,
  gyro, mag, Euler, timestamp), :class:`GpsData` (0x81: LLH, NED velocity, fix
  info) and :class:`NavData` (0x82: filter status, LLH, velocity, Euler, 1σ,
  compensated rate). Unknown descriptors are skipped; a known descriptor with the
  wrong length is an error.
* Command builders and ACK/NACK replies for the start-up sequence (§2.3, §2.5).

Every decoder raises only :class:`MipError` on malformed input.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, fields, replace
from typing import NamedTuple

SYNC = b"\x75\x65"
SET_BASE = 0x01
SET_3DM = 0x0C
SET_FILTER_CMD = 0x0D
SET_SYSTEM = 0x7F
SET_AHRS = 0x80
SET_GPS = 0x81
SET_NAV = 0x82
ACK_FIELD = 0xF1

CMD_PING = 0x01
CMD_IDLE = 0x02
CMD_RESUME = 0x06
CMD_POLL = {"ahrs": 0x01, "gps": 0x02, "nav": 0x03}
CMD_FORMAT = {"ahrs": 0x08, "gps": 0x09, "nav": 0x0A}
CMD_BASE_RATE = {"ahrs": 0x06, "gps": 0x07, "nav": 0x0B}
BASE_RATE_REPLY = {"ahrs": 0x83, "gps": 0x84, "nav": 0x8A}
CMD_STREAM = 0x11
STREAM_ID = {"ahrs": 1, "gps": 2, "nav": 3}
DATA_SET = {"ahrs": SET_AHRS, "gps": SET_GPS, "nav": SET_NAV}

NAV_FLAG_GPS_UNAVAILABLE = 0x0002
FIX_3D, FIX_2D, FIX_TIME_ONLY, FIX_NONE, FIX_INVALID = 0, 1, 2, 3, 4


class MipError(ValueError):
    """A malformed MIP packet or field."""


def fletcher(data: bytes) -> bytes:
    """MIP checksum (two bytes, ``a`` first) of ``data`` (§2.2)."""
    a = b = 0
    for byte in data:
        a = (a + byte) & 0xFF
        b = (b + a) & 0xFF
    return bytes((a, b))


@dataclass(frozen=True)
class MipField:
    """One field: descriptor and raw data (without the two header bytes)."""

    descriptor: int
    data: bytes = b""


@dataclass(frozen=True)
class MipPacket:
    """One packet: descriptor set and its fields, in order."""

    descriptor_set: int
    fields: tuple[MipField, ...]


def encode_packet(packet: MipPacket) -> bytes:
    """Frame a packet (sync, header, fields, checksum).

    Raises:
        MipError: a field over 253 data bytes, a payload over 255 bytes or a bad descriptor.
    """
    if not 0 <= packet.descriptor_set <= 0xFF:
        raise MipError(f"descriptor set {packet.descriptor_set!r} out of range")
    body = bytearray()
    for f in packet.fields:
        if not 0 <= f.descriptor <= 0xFF or len(f.data) > 253:
            raise MipError(f"bad field descriptor {f.descriptor!r} or length {len(f.data)}")
        body += bytes((len(f.data) + 2, f.descriptor)) + f.data
    if len(body) > 255:
        raise MipError(f"payload of {len(body)} bytes exceeds 255")
    head = SYNC + bytes((packet.descriptor_set, len(body))) + bytes(body)
    return head + fletcher(head)


def split_fields(payload: bytes) -> tuple[tuple[MipField, ...], str]:
    """Walk a packet payload's fields up to the first malformed one (§2.6).

    Returns the fields before the first bad one and why the walk stopped ("" when
    every field is well formed). A field is bad when its header is cut off, its
    ``len`` is below 2 or it runs past the payload.
    """
    out = []
    pos = 0
    while pos < len(payload):
        if pos + 2 > len(payload):
            return tuple(out), f"truncated field header at payload byte {pos}"
        flen, desc = payload[pos], payload[pos + 1]
        if flen < 2 or pos + flen > len(payload):
            return tuple(out), f"field 0x{desc:02X} length {flen} invalid at payload byte {pos}"
        out.append(MipField(desc, bytes(payload[pos + 2 : pos + flen])))
        pos += flen
    return tuple(out), ""


def decode_packet(frame: bytes) -> MipPacket:
    """Decode exactly one framed packet, verifying sync, length and checksum.

    Raises:
        MipError: on any framing, checksum or field-structure error.
    """
    if len(frame) < 6 or frame[:2] != SYNC:
        raise MipError(f"not a MIP packet: {frame[:8]!r}")
    length = frame[3]
    if len(frame) != length + 6:
        raise MipError(f"length byte {length} does not match {len(frame)} bytes")
    if fletcher(frame[:-2]) != frame[-2:]:
        raise MipError(f"checksum {frame[-2:].hex()} != {fletcher(frame[:-2]).hex()}")
    fields_, error = split_fields(frame[4:-2])
    if error:
        raise MipError(error)
    return MipPacket(frame[2], fields_)


@dataclass
class MipStreamStats:
    """Counters of a :class:`MipStream`."""

    packets: int = 0
    bytes_in: int = 0
    garbage_bytes: int = 0
    bad_checksums: int = 0
    bad_fields: int = 0
    """Verified packets whose field walk stopped at a malformed field."""
    last_error: str = ""


class MipStream:
    """Reassemble packets from a serial byte stream; ``feed`` never raises.

    A packet whose checksum passes is consumed whole: the checksum proves the
    framing, so a malformed field rejects only itself and what follows it (the fields
    before it are kept, ``bad_fields`` counts it), and the stream never rescans
    inside a verified packet, where a ``75 65`` pair in float data could fake a frame.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.stats = MipStreamStats()

    def reset(self) -> None:
        """Drop buffered bytes."""
        self._buf.clear()

    def feed(self, data: bytes) -> list[MipPacket]:
        """Add received bytes; return every complete, valid packet."""
        self.stats.bytes_in += len(data)
        buf = self._buf
        buf += data
        out: list[MipPacket] = []
        while True:
            start = buf.find(SYNC)
            if start < 0:
                keep = 1 if buf.endswith(SYNC[:1]) else 0
                self.stats.garbage_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                return out
            if start:
                self.stats.garbage_bytes += start
                del buf[:start]
            if len(buf) < 4:
                return out
            total = buf[3] + 6
            if len(buf) < total:
                return out
            frame = bytes(buf[:total])
            if fletcher(frame[:-2]) != frame[-2:]:
                self.stats.bad_checksums += 1
                self.stats.garbage_bytes += 1
                del buf[:1]
                continue
            fields_, error = split_fields(frame[4:-2])
            if error:
                self.stats.bad_fields += 1
                self.stats.last_error = error
            del buf[:total]
            self.stats.packets += 1
            out.append(MipPacket(frame[2], fields_))


# ---------------------------------------------------------------------------
# typed data fields


class Vec3(NamedTuple):
    """Three floats (x, y, z) in the sensor frame."""

    x: float
    y: float
    z: float


class Euler(NamedTuple):
    """3-2-1 Euler angles relative to NED [rad]."""

    roll: float
    pitch: float
    yaw: float


class GpsLlh(NamedTuple):
    """0x81/03: position [deg, m] and accuracies [m]."""

    lat: float
    lon: float
    h_ell: float
    h_msl: float
    h_acc: float
    v_acc: float
    valid: int


class GpsVel(NamedTuple):
    """0x81/05: NED velocity [m/s], heading [deg]."""

    north: float
    east: float
    down: float
    speed: float
    ground_speed: float
    heading_deg: float
    speed_acc: float
    heading_acc: float
    valid: int


class GpsFixInfo(NamedTuple):
    """0x81/0B: fix type (0 3-D, 1 2-D, 2 time, 3 none, 4 invalid), satellites, flags."""

    fix_type: int
    num_sv: int
    fix_flags: int
    valid: int


class NavLlh(NamedTuple):
    """0x82/01: filtered position [deg, m ellipsoidal]."""

    lat: float
    lon: float
    h_ell: float
    valid: int


class NavVec3(NamedTuple):
    """0x82 triple with a valid flag (velocity, Euler, 1σ, rates)."""

    a: float
    b: float
    c: float
    valid: int


class NavStatus(NamedTuple):
    """0x82/10: filter state, dynamics mode, status flags."""

    filter_state: int
    dynamics_mode: int
    flags: int


_LAYOUT: dict[int, dict[str, tuple[int, str, type]]] = {
    SET_AHRS: {
        "accel": (0x04, ">3f", Vec3),
        "gyro": (0x05, ">3f", Vec3),
        "mag": (0x06, ">3f", Vec3),
        "euler": (0x0C, ">3f", Euler),
        "timestamp": (0x0E, ">I", int),
    },
    SET_GPS: {
        "llh": (0x03, ">4d2fH", GpsLlh),
        "vel": (0x05, ">8fH", GpsVel),
        "fix": (0x0B, ">BBHH", GpsFixInfo),
    },
    SET_NAV: {
        "status": (0x10, ">3H", NavStatus),
        "llh": (0x01, ">3dH", NavLlh),
        "vel": (0x02, ">3fH", NavVec3),
        "euler": (0x05, ">3fH", NavVec3),
        "pos_sigma": (0x08, ">3fH", NavVec3),
        "att_sigma": (0x0A, ">3fH", NavVec3),
        "ang_rate": (0x0E, ">3fH", NavVec3),
    },
}
"""Per data set: attribute → (descriptor, struct format, value type), in encoding order."""


@dataclass(frozen=True)
class AhrsData:
    """0x80 IMU/AHRS data set (units per §2.4: g, rad/s, gauss, rad, ticks)."""

    accel: Vec3 | None = None
    gyro: Vec3 | None = None
    mag: Vec3 | None = None
    euler: Euler | None = None
    timestamp: int | None = None
    """Internal timestamp [ticks of 16 µs]."""


@dataclass(frozen=True)
class GpsData:
    """0x81 GPS receiver data set."""

    llh: GpsLlh | None = None
    vel: GpsVel | None = None
    fix: GpsFixInfo | None = None


@dataclass(frozen=True)
class NavData:
    """0x82 navigation-filter data set."""

    status: NavStatus | None = None
    llh: NavLlh | None = None
    vel: NavVec3 | None = None
    euler: NavVec3 | None = None
    pos_sigma: NavVec3 | None = None
    att_sigma: NavVec3 | None = None
    ang_rate: NavVec3 | None = None


_DATA_CLASS = {SET_AHRS: AhrsData, SET_GPS: GpsData, SET_NAV: NavData}
_SET_OF_CLASS = {v: k for k, v in _DATA_CLASS.items()}


def encode_data(data: AhrsData | GpsData | NavData) -> bytes:
    """Encode a data set to a framed packet (fields in :data:`_LAYOUT` order).

    Raises:
        MipError: a value that does not fit its field.
    """
    dset = _SET_OF_CLASS[type(data)]
    out = []
    for name, (desc, fmt, _) in _LAYOUT[dset].items():
        value = getattr(data, name)
        if value is None:
            continue
        values = (value,) if isinstance(value, int) else tuple(value)
        try:
            out.append(MipField(desc, struct.pack(fmt, *values)))
        except struct.error as exc:
            raise MipError(f"{type(data).__name__}.{name}={value!r} does not fit {fmt}") from exc
    return encode_packet(MipPacket(dset, tuple(out)))


def decode_data(packet: MipPacket) -> AhrsData | GpsData | NavData:
    """Decode the known fields of a 0x80/0x81/0x82 packet, skipping unknown ones.

    Raises:
        MipError: not a data set, or a known field with the wrong length.
    """
    layout = _LAYOUT.get(packet.descriptor_set)
    if layout is None:
        raise MipError(f"descriptor set 0x{packet.descriptor_set:02X} is not a data set")
    by_desc = {desc: (name, fmt, kind) for name, (desc, fmt, kind) in layout.items()}
    kwargs = {}
    for f in packet.fields:
        entry = by_desc.get(f.descriptor)
        if entry is None:
            continue  # unknown descriptor: skip (§2.8)
        name, fmt, kind = entry
        if len(f.data) != struct.calcsize(fmt):
            raise MipError(
                f"field 0x{packet.descriptor_set:02X}/{f.descriptor:02X} has {len(f.data)} "
                f"data bytes, expected {struct.calcsize(fmt)}"
            )
        values = struct.unpack(fmt, f.data)
        kwargs[name] = values[0] if kind is int else kind(*values)
    return _DATA_CLASS[packet.descriptor_set](**kwargs)


def merge(old: AhrsData | GpsData | NavData, new: AhrsData | GpsData | NavData):
    """Fields of ``new`` over those of ``old`` (same class), keeping old ones not in ``new``."""
    if type(old) is not type(new):
        raise MipError(f"cannot merge {type(old).__name__} with {type(new).__name__}")
    upd = {f.name: getattr(new, f.name) for f in fields(new) if getattr(new, f.name) is not None}
    return replace(old, **upd)


# ---------------------------------------------------------------------------
# commands and replies


def command(descriptor_set: int, descriptor: int, data: bytes = b"") -> bytes:
    """A framed single-field command packet."""
    return encode_packet(MipPacket(descriptor_set, (MipField(descriptor, data),)))


def ping() -> bytes:
    """01/01 ping."""
    return command(SET_BASE, CMD_PING)


def set_idle() -> bytes:
    """01/02 set to idle (stops streaming)."""
    return command(SET_BASE, CMD_IDLE)


def resume() -> bytes:
    """01/06 resume streaming."""
    return command(SET_BASE, CMD_RESUME)


def message_format(kind: str, entries: list[tuple[int, int]], function: int = 1) -> bytes:
    """0C/08, 0C/09 or 0C/0A message format: (field descriptor, rate decimation) pairs.

    Raises:
        MipError: an unknown ``kind`` or out-of-range values.
    """
    if kind not in CMD_FORMAT:
        raise MipError(f"kind must be one of {sorted(CMD_FORMAT)}, got {kind!r}")
    try:
        body = struct.pack(">BB", function, len(entries)) + b"".join(
            struct.pack(">BH", d, dec) for d, dec in entries
        )
    except struct.error as exc:
        raise MipError(f"bad message-format entries {entries!r}") from exc
    return command(SET_3DM, CMD_FORMAT[kind], body)


def stream_enable(kind: str, enable: bool = True, function: int = 1) -> bytes:
    """0C/11 continuous data stream on/off for ``ahrs``, ``gps`` or ``nav``."""
    if kind not in STREAM_ID:
        raise MipError(f"kind must be one of {sorted(STREAM_ID)}, got {kind!r}")
    return command(SET_3DM, CMD_STREAM, bytes((function, STREAM_ID[kind], int(enable))))


def get_base_rate(kind: str) -> bytes:
    """0C/06, 0C/07 or 0C/0B: get the AHRS/GPS/NAV base rate."""
    if kind not in CMD_BASE_RATE:
        raise MipError(f"kind must be one of {sorted(CMD_BASE_RATE)}, got {kind!r}")
    return command(SET_3DM, CMD_BASE_RATE[kind])


def ack(descriptor_set: int, cmd_descriptor: int, code: int = 0, extra=()) -> bytes:
    """A reply packet: the ACK/NACK field ``[F1][cmd][code]`` plus optional fields."""
    f = MipField(ACK_FIELD, bytes((cmd_descriptor & 0xFF, code & 0xFF)))
    return encode_packet(MipPacket(descriptor_set, (f, *extra)))


def acks(packet: MipPacket) -> list[tuple[int, int]]:
    """(echoed command descriptor, error code) of every ACK/NACK field in a reply.

    Raises:
        MipError: an ACK field with the wrong length.
    """
    out = []
    for f in packet.fields:
        if f.descriptor == ACK_FIELD:
            if len(f.data) != 2:
                raise MipError(f"ACK field with {len(f.data)} data bytes, expected 2")
            out.append((f.data[0], f.data[1]))
    return out
