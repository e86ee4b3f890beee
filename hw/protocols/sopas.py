"""SICK LMS5xx SOPAS telegrams: CoLa A (ASCII) and CoLa B (binary) (docs/PROTOCOLS.md §1).

Pure and I/O-free. Three layers:

* framing (:mod:`hw.protocols.sopas_codec`): :func:`encode_frame` wraps a payload,
  and :class:`SopasStream` reassembles frames from an arbitrary byte stream (§1.8
  parser outline: restart a CoLa A frame on a second STX, bound the CoLa B length,
  resync byte by byte on a bad XOR, and also when a scan telegram that passed the
  weak XOR does not decode to exactly its length). Its work is linear in the bytes
  fed, however they are chunked;
* commands: :class:`Command` with the parameter layouts (:data:`COMMAND_ARGS`) of
  the requests a SOPAS client sends an LMS5xx and of the device's replies, as SICK's
  own driver (sick_scan_xd) sends them and real LMS511 captures answer them:
  login, start/stop measurement, run, subscriptions, the device information and
  configuration variables, ``sFA`` errors (§1.3–1.4a);
* scan data (:mod:`hw.protocols.sopas_scan`): :class:`ScanTelegram` for
  ``sRA``/``sSN LMDscandata`` (§1.5–1.6), :func:`to_laser_scan`, the scan modes.

Every decoder raises only :class:`SopasError` on malformed input.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from typing import Literal

from hw.protocols.sopas_codec import (
    COLA_B_HEADER,
    ETX,
    MAX_COLA_A_LENGTH,
    MAX_COLA_B_LENGTH,
    STX,
    Dialect,
    SopasError,
    encode_frame,
    printable,
    reader,
    writer,
    xor,
)
from hw.protocols.sopas_scan import (
    DEFAULT_MODE,
    LMS5XX_MODES,
    MAX_CHANNELS,
    MAX_SAMPLES,
    Channel,
    ScanGeometry,
    ScanMode,
    ScanTelegram,
    decode_scan,
    encode_scan,
    lms5xx_mode,
    to_laser_scan,
)

__all__ = [
    "COLA_B_HEADER",
    "COMMAND_ARGS",
    "DEFAULT_MODE",
    "ERROR_CODES",
    "ETX",
    "FIELD_COUNT",
    "LMS5XX_MODES",
    "LOGIN_AUTHORIZED_CLIENT",
    "MAX_CHANNELS",
    "MAX_COLA_A_LENGTH",
    "MAX_COLA_B_LENGTH",
    "MAX_SAMPLES",
    "STX",
    "Channel",
    "Command",
    "Dialect",
    "Frame",
    "ScanGeometry",
    "ScanMode",
    "ScanTelegram",
    "SopasError",
    "SopasStream",
    "StreamStats",
    "decode_frame",
    "decode_payload",
    "encode_command",
    "encode_frame",
    "encode_scan",
    "lms5xx_mode",
    "to_laser_scan",
    "xor",
]

LOGIN_AUTHORIZED_CLIENT = (3, 0xF4724744)
"""``SetAccessMode`` user level and password hash of "authorized client" (§1.4)."""

ERROR_CODES: dict[int, str] = {
    1: "method access denied",
    2: "unknown method",
    3: "unknown variable",
    4: "local condition failed",
    5: "invalid data",
    6: "unknown error",
    7: "buffer overflow",
    8: "buffer underflow",
    9: "unknown type",
    10: "variable write access denied",
    11: "unknown command for name server",
    12: "unknown CoLa command",
    13: "server busy",
    14: "flex array out of bounds",
    15: "unknown event",
    16: "CoLa A value overflow",
    17: "CoLa A invalid character",
}
"""``sFA`` error codes (sick_scan_xd ``SopasBase.cpp``, §1.3)."""


@dataclass(frozen=True)
class Frame:
    """One framed telegram payload and its dialect."""

    dialect: Dialect
    payload: bytes


@dataclass
class StreamStats:
    """Counters of a :class:`SopasStream` (mutable, for health reporting)."""

    frames: int = 0
    """Frames that decoded to a telegram."""
    bytes_in: int = 0
    """Bytes fed."""
    garbage_bytes: int = 0
    """Bytes skipped while searching for a frame start."""
    bad_checksums: int = 0
    """CoLa B frames whose XOR did not match."""
    oversize: int = 0
    """Frames rejected for their length."""
    decode_errors: int = 0
    """Frames that framed correctly but did not decode."""
    last_error: str = ""


_DELIMITERS = re.compile(rb"[\x02\x03]")


class SopasStream:
    """Reassemble and decode telegrams from a TCP byte stream (§1.8, §1.9).

    ``feed`` never raises: malformed input is counted in :attr:`stats` and skipped.
    The work is linear in the bytes fed: a CoLa A frame in progress remembers how far
    it was searched for its ETX, so a 16 kB telegram arriving one byte per read costs
    no more than one arriving whole.

    Args:
        dialect: accept only this dialect, or ``None`` to detect it per frame
            (``02 02 02 02`` = CoLa B, a single ``02`` = CoLa A).
        decode: ``False`` returns each frame's payload as a :class:`Frame` without
            decoding it (a server answers undecodable requests itself).
    """

    def __init__(self, dialect: Dialect | None = None, decode: bool = True) -> None:
        if dialect not in (None, "A", "B"):
            raise ValueError(f"dialect must be None, 'A' or 'B', got {dialect!r}")
        self.dialect = dialect
        self.decode = decode
        self.stats = StreamStats()
        self._buf = bytearray()
        self._a_scanned = 0
        """Bytes of the CoLa A frame at the buffer start already searched (0 = none)."""
        self.last_dialect: Dialect | None = None
        """Dialect of the last decoded frame."""

    def reset(self) -> None:
        """Drop buffered bytes (after a reconnect)."""
        self._buf.clear()
        self._a_scanned = 0

    def feed(self, data: bytes) -> list[Command | ScanTelegram | Frame]:
        """Add received bytes; return every telegram completed by them."""
        self.stats.bytes_in += len(data)
        if (
            self._a_scanned
            and _DELIMITERS.search(data) is None
            and len(self._buf) + len(data) <= MAX_COLA_A_LENGTH + 1
        ):
            # A CoLa A frame in progress and no STX/ETX in the new bytes: nothing completes.
            self._buf += data
            self._a_scanned = len(self._buf)
            return []
        self._buf += data
        out: list[Command | ScanTelegram | Frame] = []
        while True:
            item = self._next()
            if item is None:
                return out
            if item is not _SKIP:
                out.append(item)

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self._a_scanned = 0

    def _next(self) -> Command | ScanTelegram | Frame | object | None:
        """Try to take one frame off the buffer; ``None`` = need more bytes."""
        buf = self._buf
        if self._a_scanned:
            return self._next_a()
        start = buf.find(STX)
        if start < 0:
            self.stats.garbage_bytes += len(buf)
            buf.clear()
            return None
        if start:
            self.stats.garbage_bytes += start
            self._drop(start)
        # Now buf[0] == STX.
        head = bytes(buf[:4])
        could_be_b = COLA_B_HEADER.startswith(head)
        if self.dialect != "A" and could_be_b:
            if len(head) < 4:
                return None  # wait: maybe a CoLa B header
            return self._next_b()
        if self.dialect == "B":
            self.stats.garbage_bytes += 1
            self._drop(1)
            return _SKIP
        self._a_scanned = 1
        return self._next_a()

    def _finish(self, payload: bytes, dialect: Dialect) -> Command | ScanTelegram | Frame:
        self.stats.frames += 1
        self.last_dialect = dialect
        if not self.decode:
            return Frame(dialect, payload)
        return decode_payload(payload, dialect)

    def _next_b(self) -> Command | ScanTelegram | Frame | object | None:
        buf = self._buf
        if len(buf) < 8:
            return None
        (length,) = struct.unpack_from(">I", buf, 4)
        if length > MAX_COLA_B_LENGTH or length < 3:
            self.stats.oversize += 1
            self._resync()
            return _SKIP
        total = 8 + length + 1
        if len(buf) < total:
            return None
        payload = bytes(buf[8 : 8 + length])
        if xor(payload) != buf[8 + length]:
            self.stats.bad_checksums += 1
            self._resync()
            return _SKIP
        try:
            msg = self._finish(payload, "B")
        except SopasError as exc:
            # The XOR is weak (§1.2): a frame with a wrong length can pass it. Treat a
            # telegram that does not decode to exactly its length as a framing error.
            self.stats.frames -= 1
            self.stats.decode_errors += 1
            self.stats.last_error = str(exc)
            self._resync()
            return _SKIP
        self._drop(total)
        return msg

    def _resync(self) -> None:
        """Drop one byte and search for the next CoLa B header."""
        self._drop(1)
        nxt = self._buf.find(COLA_B_HEADER)
        if nxt < 0:
            # Keep a possible partial header at the end.
            keep = 0
            for k in (3, 2, 1):
                if self._buf.endswith(COLA_B_HEADER[:k]):
                    keep = k
                    break
            skipped = len(self._buf) - keep
            self.stats.garbage_bytes += skipped + 1
            self._drop(skipped)
        else:
            self.stats.garbage_bytes += nxt + 1
            self._drop(nxt)

    def _next_a(self) -> Command | ScanTelegram | Frame | object | None:
        buf = self._buf
        limit = MAX_COLA_A_LENGTH + 2  # the ETX may follow a payload of MAX bytes
        m = _DELIMITERS.search(buf, self._a_scanned, limit)
        if m is None:
            if len(buf) >= limit:
                self.stats.oversize += 1
                self.stats.garbage_bytes += limit - 1
                self._drop(limit - 1)
                return _SKIP
            self._a_scanned = max(1, len(buf))
            return None
        i = m.start()
        if buf[i] == STX:
            # A second STX before the ETX: the first frame was cut short.
            self.stats.garbage_bytes += i
            self._drop(i)
            return _SKIP
        payload = bytes(buf[1:i])
        self._drop(i + 1)
        try:
            return self._finish(payload, "A")
        except SopasError as exc:
            self.stats.frames -= 1
            self.stats.decode_errors += 1
            self.stats.last_error = str(exc)
            return _SKIP


_SKIP = object()


# ---------------------------------------------------------------------------
# commands

ArgType = Literal["u8", "u16", "u32", "i32", "flex"]
"""Parameter types: unsigned/signed integers and FlexStrings (u16 length + text)."""

FIELD_COUNT = 30
"""Evaluation fields an LMS5xx has, ``field000`` … ``field029`` (§1.4a)."""

_U8, _U16, _U32, _I32, _FLEX = "u8", "u16", "u32", "i32", "flex"

_SCANDATACFG: tuple[ArgType, ...] = (_U8,) * 11 + (_U16,)
"""``LMDscandatacfg``: output channel (2 × u8, echo bit mask first), remission on/off,
remission resolution (0 = 8 bit), unit, encoder (2 × u8), position, device name,
comment, time (flags, u8 each), output interval (every n-th scan, u16): the 13 bytes
of sick_scan_xd's CoLa B request and 12 tokens of its CoLa A one (§1.4)."""

_OUTPUT_RANGE: tuple[ArgType, ...] = (_U16, _U32, _I32, _I32)
"""``LMPoutputRange``: number of ranges (1), step, start, stop [1/10000 deg]."""

_SCANCFG: tuple[ArgType, ...] = (_U32, _U16, _U32, _I32, _I32)
"""``LMPscancfg``: frequency [1/100 Hz], sectors (1), step, start, stop [1/10000 deg]."""

_INPUTSTATE: tuple[ArgType, ...] = (_U16, _U32) + (_U8,) * 4 + (_U16, _U16) + (_U8,) * 5 + (_U32,)
"""``LIDinputstate``: version, system counter, 4 input states, time flag (1), then
year, month, day, hour, minute, second, µs (the captured LMS511 reply, 23 bytes)."""

_VARIABLES: dict[str, tuple[ArgType, ...]] = {
    "SCdevicestate": (_U8,),
    "FirmwareVersion": (_FLEX,),
    "DeviceIdent": (_FLEX, _FLEX),
    "SerialNumber": (_FLEX,),
    "LocationName": (_FLEX,),
    "ODoprh": (_U32,),
    "ODpwrc": (_U32,),
    "EIHstCola": (_U8,),
    "LMPoutputRange": _OUTPUT_RANGE,
    "LMPscancfg": _SCANCFG,
    "LMDscandatacfg": _SCANDATACFG,
    "FREchoFilter": (_U8,),
    "LIDinputstate": _INPUTSTATE,
    **{f"field{i:03d}": (_U8,) for i in range(FIELD_COUNT)},
}
"""Variables: the ``sRA`` reply layout, also the ``sWN`` request layout of writable ones.
A field that is not configured reads as one u8 0 (the captured LMS511's field010+)."""

_EVENTS = ("LMDscandata", "LFErec", "LIDoutputstate", "LIDinputstate")

COMMAND_ARGS: dict[tuple[str, str], tuple[ArgType, ...]] = {
    ("sMN", "SetAccessMode"): (_U8, _U32),
    ("sAN", "SetAccessMode"): (_U8,),
    ("sMN", "LMCstartmeas"): (),
    ("sAN", "LMCstartmeas"): (_U8,),
    ("sMN", "LMCstopmeas"): (),
    ("sAN", "LMCstopmeas"): (_U8,),
    ("sMN", "Run"): (),
    ("sAN", "Run"): (_U8,),
    ("sMN", "mEEwriteall"): (),
    ("sAN", "mEEwriteall"): (_U8,),
    ("sMN", "mLMPsetscancfg"): _SCANCFG,
    ("sAN", "mLMPsetscancfg"): (_U8, *_SCANCFG),
    ("sRN", "LMDscandata"): (),
    **{("sRN", name): () for name in _VARIABLES},
    **{("sRA", name): layout for name, layout in _VARIABLES.items()},
    **{("sWN", name): layout for name, layout in _VARIABLES.items()},
    **{("sWA", name): () for name in _VARIABLES},
    **{("sEN", name): (_U8,) for name in _EVENTS},
    **{("sEA", name): (_U8,) for name in _EVENTS},
}
"""Parameter layouts of the requests and replies this package speaks (§1.3–1.4a)."""

_A_PADDING: dict[tuple[str, str], tuple[int, ...]] = {("sMN", "SetAccessMode"): (2, 8)}
"""CoLa A zero-padding of arguments, as SICK's examples write them (``03 F4724744``)."""

_REPLY_TYPES = frozenset({"sRA", "sWA", "sAN", "sEA", "sSN"})
_NAME = re.compile(rb"[A-Za-z][A-Za-z0-9_]{0,63}")
_CMD_TYPES = frozenset({"sRN", "sRA", "sWN", "sWA", "sMN", "sAN", "sEN", "sEA", "sSN", "sFA"})


@dataclass(frozen=True)
class Command:
    """A non-scan telegram: request, reply, event or ``sFA`` error.

    ``sFA`` errors have ``name == ""`` and ``args == (code,)``. FlexString parameters
    are ``str``. Telegrams whose layout is not in :data:`COMMAND_ARGS` keep their raw
    parameter bytes.
    """

    cmd_type: str
    name: str
    args: tuple[int | str, ...] = ()
    raw: bytes = b""

    @property
    def is_error(self) -> bool:
        """True for an ``sFA`` error reply."""
        return self.cmd_type == "sFA"

    @property
    def error_text(self) -> str:
        """Readable meaning of an ``sFA`` code ("" for other telegrams)."""
        if not self.is_error or not self.args:
            return ""
        return ERROR_CODES.get(self.args[0], f"error code {self.args[0]}")  # type: ignore[arg-type]


def encode_command(cmd: Command, dialect: Dialect) -> bytes:
    """Encode a :class:`Command` to a complete frame.

    Raises:
        SopasError: an unknown command layout, a wrong argument count or range.
    """
    if cmd.cmd_type == "sFA":
        if len(cmd.args) != 1:
            raise SopasError("sFA needs exactly one error code")
        w = writer(dialect)
        w.u16(cmd.args[0])  # type: ignore[arg-type]
        if dialect == "B":
            return encode_frame(b"sFA" + w.getvalue(), "B")
        return encode_frame(b"sFA " + w.getvalue(), "A")
    key = (cmd.cmd_type, cmd.name)
    if key not in COMMAND_ARGS:
        raise SopasError(f"no argument layout for {cmd.cmd_type} {cmd.name}")
    types = COMMAND_ARGS[key]
    if len(cmd.args) != len(types):
        raise SopasError(f"{cmd.cmd_type} {cmd.name} takes {len(types)} args, got {cmd.args}")
    head = f"{cmd.cmd_type} {cmd.name}".encode("ascii")
    w = writer(dialect)
    for t, v in zip(types, cmd.args, strict=True):
        if (t == _FLEX) != isinstance(v, str):
            raise SopasError(f"{cmd.cmd_type} {cmd.name}: {v!r} is not a {t}")
        getattr(w, "flexstring" if t == _FLEX else t)(v)
    if key in _A_PADDING:
        w.zero_pad(_A_PADDING[key])
    body = w.getvalue()
    if types or (dialect == "B" and cmd.cmd_type in _REPLY_TYPES):
        return encode_frame(head + b" " + body, dialect)
    return encode_frame(head, dialect)


def _split_head(payload: bytes) -> tuple[str, str, int]:
    """Command type, name and the offset of the parameters."""
    if len(payload) < 3:
        raise SopasError(f"telegram too short: {payload!r}")
    try:
        cmd_type = payload[:3].decode("ascii")
    except UnicodeDecodeError as exc:
        raise SopasError(f"bad command type {payload[:3]!r}") from exc
    if cmd_type not in _CMD_TYPES:
        raise SopasError(f"unknown command type {cmd_type!r}")
    if cmd_type == "sFA":
        pos = 3
        if payload[3:4] == b" ":
            pos = 4
        return cmd_type, "", pos
    if payload[3:4] != b" ":
        raise SopasError(f"no space after {cmd_type!r}")
    end = payload.find(b" ", 4)
    if end < 0:
        end = len(payload)
    name_b = payload[4:end]
    if not _NAME.fullmatch(name_b):
        raise SopasError(f"bad command name {name_b[:30]!r}")
    return cmd_type, name_b.decode("ascii"), min(end + 1, len(payload))


def decode_payload(payload: bytes, dialect: Dialect) -> Command | ScanTelegram:
    """Decode one telegram payload (the bytes inside the frame).

    Raises:
        SopasError: on any malformed content, including data left over.
    """
    if dialect == "A" and not printable(payload):
        raise SopasError("CoLa A telegram holds non-printable bytes")
    cmd_type, name, pos = _split_head(payload)
    if name == "LMDscandata" and cmd_type in ("sRA", "sSN") and pos < len(payload):
        return decode_scan(payload, dialect, cmd_type, pos)
    if cmd_type == "sFA":
        r = reader(payload, dialect, pos)
        code = r.u16()
        if not r.at_end():
            raise SopasError("data left over after the sFA code")
        return Command("sFA", "", (code,))
    types = COMMAND_ARGS.get((cmd_type, name))
    if types is None:
        return Command(cmd_type, name, (), payload[pos:])
    r = reader(payload, dialect, pos)
    args = tuple(getattr(r, "flexstring" if t == _FLEX else t)() for t in types)
    if not r.at_end():
        raise SopasError(f"data left over after {cmd_type} {name}")
    return Command(cmd_type, name, args)


def decode_frame(frame: bytes) -> Command | ScanTelegram:
    """Decode exactly one complete frame of either dialect.

    Raises:
        SopasError: a bad frame (framing, checksum, length) or a bad telegram.
    """
    if frame[:4] == COLA_B_HEADER:
        if len(frame) < 9:
            raise SopasError("CoLa B frame too short")
        (length,) = struct.unpack_from(">I", frame, 4)
        if length > MAX_COLA_B_LENGTH or len(frame) != 8 + length + 1:
            raise SopasError(f"CoLa B length field {length} does not match {len(frame)} bytes")
        payload = frame[8 : 8 + length]
        if xor(payload) != frame[-1]:
            raise SopasError(f"CoLa B checksum {frame[-1]:02X} != {xor(payload):02X}")
        return decode_payload(payload, "B")
    if len(frame) >= 2 and frame[0] == STX and frame[-1] == ETX:
        return decode_payload(frame[1:-1], "A")
    raise SopasError(f"not a CoLa A or B frame: {frame[:8]!r}")
