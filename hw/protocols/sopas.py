"""SICK LMS5xx SOPAS telegrams: CoLa A (ASCII) and CoLa B (binary) (PROTOCOLS.md §1).

Pure and I/O-free. Three layers:

* framing: :func:`encode_frame` wraps a payload (``STX … ETX`` for CoLa A,
  ``02 02 02 02 len payload xor`` for CoLa B, §1.2), and :class:`SopasStream`
  reassembles frames from an arbitrary byte stream (§1.8 parser outline: restart a
  CoLa A frame on a second STX, bound the CoLa B length, resync byte by byte on a
  bad XOR, and also when a scan telegram that passed the weak XOR does not decode
  to exactly its length);
* commands: :class:`Command` with the argument widths of the commands the driver
  and the emulator use (login, start/stop measurement, run, subscribe, poll,
  ``sFA`` errors; §1.3–1.4);
* scan data: :class:`ScanTelegram` encoder/decoder for ``sRA``/``sSN LMDscandata``
  (§1.5–1.6), walking the counts in the telegram rather than fixed positions, and
  :func:`to_laser_scan` converting it to a ROS-style :class:`hw.types.LaserScan`
  with the −π/2 angle shift of §1.7 and the scale factor always applied.

Every decoder raises only :class:`SopasError` on malformed input.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hw.types import LaserScan, Stamp

Dialect = Literal["A", "B"]

STX = 0x02
ETX = 0x03
COLA_B_HEADER = b"\x02\x02\x02\x02"
MAX_COLA_B_LENGTH = 65536
"""Longest accepted CoLa B payload [bytes] (§1.8: a 5-echo scan is under 20 kB)."""
MAX_COLA_A_LENGTH = 65536
"""Longest accepted CoLa A payload [bytes]."""
MAX_SAMPLES = 10000
"""Largest accepted sample count per channel (the LMS5xx sends at most 1 141)."""
MAX_CHANNELS = 10
"""Largest accepted channel count per block (5 echoes × DIST + RSSI)."""

LOGIN_AUTHORIZED_CLIENT = (3, 0xF4724744)
"""``SetAccessMode`` user level and password hash of "authorized client" (§1.4)."""

ERROR_CODES: dict[int, str] = {
    1: "method access denied",
    2: "unknown method",
    3: "unknown variable",
    4: "local condition failed",
    5: "invalid data",
    10: "variable write access denied",
    12: "unknown CoLa command",
    13: "server busy",
}
"""``sFA`` error codes (sick_scan_xd SopasBase.cpp, §1.3)."""


class SopasError(ValueError):
    """A malformed or unsupported SOPAS telegram."""


# ---------------------------------------------------------------------------
# framing


def encode_frame(payload: bytes, dialect: Dialect) -> bytes:
    """Wrap a telegram payload in its CoLa A or CoLa B frame.

    Raises:
        SopasError: a CoLa A payload with non-printable bytes, or an over-long payload.
    """
    if dialect == "A":
        if len(payload) > MAX_COLA_A_LENGTH or not _printable(payload):
            raise SopasError(f"CoLa A payload must be printable ASCII ≤ 64 KiB: {payload[:40]!r}")
        return bytes([STX]) + payload + bytes([ETX])
    if dialect == "B":
        if len(payload) > MAX_COLA_B_LENGTH:
            raise SopasError(f"CoLa B payload too long: {len(payload)} bytes")
        return COLA_B_HEADER + struct.pack(">I", len(payload)) + payload + bytes([xor(payload)])
    raise SopasError(f"dialect must be 'A' or 'B', got {dialect!r}")


def xor(payload: bytes) -> int:
    """CoLa B checksum: XOR of all payload bytes."""
    out = 0
    for b in payload:
        out ^= b
    return out


def _printable(data: bytes) -> bool:
    return all(0x20 <= b <= 0x7E for b in data)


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


class SopasStream:
    """Reassemble and decode telegrams from a TCP byte stream (§1.8, §1.9).

    ``feed`` never raises: malformed input is counted in :attr:`stats` and skipped.
    Each call does work bounded by the bytes held, so it cannot hang.

    Args:
        dialect: accept only this dialect, or ``None`` to detect it per frame
            (``02 02 02 02`` = CoLa B, a single ``02`` = CoLa A).
    """

    def __init__(self, dialect: Dialect | None = None) -> None:
        if dialect not in (None, "A", "B"):
            raise ValueError(f"dialect must be None, 'A' or 'B', got {dialect!r}")
        self.dialect = dialect
        self.stats = StreamStats()
        self._buf = bytearray()
        self.last_dialect: Dialect | None = None
        """Dialect of the last decoded frame."""

    def reset(self) -> None:
        """Drop buffered bytes (after a reconnect)."""
        self._buf.clear()

    def feed(self, data: bytes) -> list[Command | ScanTelegram]:
        """Add received bytes; return every telegram completed by them."""
        self.stats.bytes_in += len(data)
        self._buf += data
        out: list[Command | ScanTelegram] = []
        while True:
            item = self._next()
            if item is None:
                return out
            if item is not _SKIP:
                out.append(item)

    def _drop(self, n: int) -> None:
        del self._buf[:n]

    def _next(self) -> Command | ScanTelegram | object | None:
        """Try to take one frame off the buffer; ``None`` = need more bytes."""
        buf = self._buf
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
        return self._next_a()

    def _next_b(self) -> Command | ScanTelegram | object | None:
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
            msg = decode_payload(payload, "B")
        except SopasError as exc:
            # The XOR is weak (§1.2): a frame with a wrong length can pass it. Treat a
            # telegram that does not decode to exactly its length as a framing error.
            self.stats.decode_errors += 1
            self.stats.last_error = str(exc)
            self._resync()
            return _SKIP
        self._drop(total)
        self.stats.frames += 1
        self.last_dialect = "B"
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

    def _next_a(self) -> Command | ScanTelegram | object | None:
        buf = self._buf
        for i in range(1, len(buf)):
            b = buf[i]
            if b == ETX:
                payload = bytes(buf[1:i])
                self._drop(i + 1)
                try:
                    msg = decode_payload(payload, "A")
                except SopasError as exc:
                    self.stats.decode_errors += 1
                    self.stats.last_error = str(exc)
                    return _SKIP
                self.stats.frames += 1
                self.last_dialect = "A"
                return msg
            if b == STX:
                # A second STX before the ETX: the first frame was cut short.
                self.stats.garbage_bytes += i
                self._drop(i)
                return _SKIP
            if i > MAX_COLA_A_LENGTH:
                self.stats.oversize += 1
                self.stats.garbage_bytes += i
                self._drop(i)
                return _SKIP
        return None


_SKIP = object()


# ---------------------------------------------------------------------------
# field readers and writers shared by both dialects

_HEX = re.compile(rb"[0-9A-Fa-f]{1,8}")
_DEC = re.compile(rb"[+-][0-9]{1,10}")
_NAME = re.compile(rb"[A-Za-z][A-Za-z0-9_]{0,63}")
_CMD_TYPES = frozenset({"sRN", "sRA", "sWN", "sWA", "sMN", "sAN", "sEN", "sEA", "sSN", "sFA"})


class _Reader:
    """Sequential reader of typed parameters (either dialect)."""

    def u8(self) -> int: ...
    def u16(self) -> int: ...
    def u32(self) -> int: ...
    def i32(self) -> int: ...
    def f32(self) -> float: ...
    def text(self, n: int) -> str: ...
    def flexstring(self) -> str: ...
    def samples(self, n: int, width: int) -> tuple[int, ...]: ...
    def at_end(self) -> bool: ...


class _BinReader(_Reader):
    def __init__(self, data: bytes, pos: int = 0) -> None:
        self.data = data
        self.pos = pos

    def _take(self, fmt: str, n: int) -> tuple:
        if self.pos + n > len(self.data):
            raise SopasError(f"telegram ends early at byte {self.pos} (need {n} more)")
        out = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += n
        return out

    def u8(self) -> int:
        return self._take(">B", 1)[0]

    def u16(self) -> int:
        return self._take(">H", 2)[0]

    def u32(self) -> int:
        return self._take(">I", 4)[0]

    def i32(self) -> int:
        return self._take(">i", 4)[0]

    def f32(self) -> float:
        return self._take(">f", 4)[0]

    def text(self, n: int) -> str:
        raw = self._take(f">{n}s", n)[0]
        return raw.decode("latin-1")

    def flexstring(self) -> str:
        return self.text(self.u16())

    def samples(self, n: int, width: int) -> tuple[int, ...]:
        return self._take(f">{n}{'H' if width == 16 else 'B'}", n * width // 8)

    def at_end(self) -> bool:
        return self.pos == len(self.data)


class _AsciiReader(_Reader):
    def __init__(self, data: bytes, pos: int = 0) -> None:
        self.data = data
        self.pos = pos

    def token(self) -> bytes:
        if self.pos >= len(self.data):
            raise SopasError("telegram ends early (missing token)")
        end = self.data.find(b" ", self.pos)
        if end < 0:
            end = len(self.data)
        tok = self.data[self.pos : end]
        if not tok:
            raise SopasError(f"empty token at byte {self.pos}")
        self.pos = end + 1 if end < len(self.data) else end
        return tok

    def _uint(self, bits: int) -> int:
        tok = self.token()
        if _HEX.fullmatch(tok):
            value = int(tok, 16)
        elif _DEC.fullmatch(tok):
            value = int(tok)
        else:
            raise SopasError(f"bad number token {tok[:20]!r}")
        if not 0 <= value < (1 << bits):
            raise SopasError(f"value {tok[:20]!r} does not fit {bits} bits")
        return value

    def u8(self) -> int:
        return self._uint(8)

    def u16(self) -> int:
        return self._uint(16)

    def u32(self) -> int:
        return self._uint(32)

    def i32(self) -> int:
        tok = self.token()
        if _HEX.fullmatch(tok):
            value = int(tok, 16)
            return value - (1 << 32) if value >= 1 << 31 else value
        if _DEC.fullmatch(tok):
            value = int(tok)
            if -(1 << 31) <= value < (1 << 31):
                return value
        raise SopasError(f"bad int32 token {tok[:20]!r}")

    def f32(self) -> float:
        tok = self.token()
        if not _HEX.fullmatch(tok):
            raise SopasError(f"bad float token {tok[:20]!r}")
        return struct.unpack(">f", struct.pack(">I", int(tok, 16)))[0]

    def text(self, n: int) -> str:
        tok = self.token()
        if len(tok) != n:
            raise SopasError(f"expected a {n}-character token, got {tok[:20]!r}")
        return tok.decode("ascii")

    def flexstring(self) -> str:
        n = self._uint(16)
        if n == 0:
            return ""  # the length token's separator was the only space
        if self.pos + n > len(self.data):
            raise SopasError("string runs past the telegram end")
        raw = self.data[self.pos : self.pos + n]
        self.pos += n
        if self.pos < len(self.data):
            if self.data[self.pos : self.pos + 1] != b" ":
                raise SopasError("string not followed by a space")
            self.pos += 1
        return raw.decode("ascii")

    def samples(self, n: int, width: int) -> tuple[int, ...]:
        if n * 2 > len(self.data) - self.pos + 1:
            raise SopasError(f"{n} samples cannot fit in the remaining telegram")
        read = self.u16 if width == 16 else self.u8
        return tuple(read() for _ in range(n))

    def at_end(self) -> bool:
        return self.pos >= len(self.data)


class _Writer:
    def u8(self, v: int) -> None: ...
    def u16(self, v: int) -> None: ...
    def u32(self, v: int) -> None: ...
    def i32(self, v: int) -> None: ...
    def f32(self, v: float) -> None: ...
    def text(self, s: str) -> None: ...
    def flexstring(self, s: str) -> None: ...
    def samples(self, values: tuple[int, ...], width: int) -> None: ...
    def getvalue(self) -> bytes: ...


def _check_range(v: int, lo: int, hi: int, what: str) -> int:
    if not isinstance(v, (int, np.integer)) or not lo <= int(v) <= hi:
        raise SopasError(f"{what}={v!r} is outside [{lo}, {hi}]")
    return int(v)


class _BinWriter(_Writer):
    def __init__(self) -> None:
        self.parts: list[bytes] = []

    def u8(self, v: int) -> None:
        self.parts.append(struct.pack(">B", _check_range(v, 0, 0xFF, "u8")))

    def u16(self, v: int) -> None:
        self.parts.append(struct.pack(">H", _check_range(v, 0, 0xFFFF, "u16")))

    def u32(self, v: int) -> None:
        self.parts.append(struct.pack(">I", _check_range(v, 0, 0xFFFFFFFF, "u32")))

    def i32(self, v: int) -> None:
        self.parts.append(struct.pack(">i", _check_range(v, -(1 << 31), (1 << 31) - 1, "i32")))

    def f32(self, v: float) -> None:
        self.parts.append(struct.pack(">f", v))

    def text(self, s: str) -> None:
        self.parts.append(s.encode("latin-1"))

    def flexstring(self, s: str) -> None:
        raw = s.encode("latin-1")
        self.u16(len(raw))
        self.parts.append(raw)

    def samples(self, values: tuple[int, ...], width: int) -> None:
        hi = 0xFFFF if width == 16 else 0xFF
        arr = np.asarray(values, dtype=np.int64)
        if arr.size and (arr.min() < 0 or arr.max() > hi):
            raise SopasError(f"samples must be in [0, {hi}]")
        self.parts.append(arr.astype(">u2" if width == 16 else "u1").tobytes())

    def getvalue(self) -> bytes:
        return b"".join(self.parts)


class _AsciiWriter(_Writer):
    def __init__(self) -> None:
        self.tokens: list[str] = []

    def u8(self, v: int) -> None:
        self.tokens.append(f"{_check_range(v, 0, 0xFF, 'u8'):X}")

    def u16(self, v: int) -> None:
        self.tokens.append(f"{_check_range(v, 0, 0xFFFF, 'u16'):X}")

    def u32(self, v: int) -> None:
        self.tokens.append(f"{_check_range(v, 0, 0xFFFFFFFF, 'u32'):X}")

    def i32(self, v: int) -> None:
        v = _check_range(v, -(1 << 31), (1 << 31) - 1, "i32")
        self.tokens.append(f"{v & 0xFFFFFFFF:X}")

    def f32(self, v: float) -> None:
        self.tokens.append(f"{struct.unpack('>I', struct.pack('>f', v))[0]:08X}")

    def text(self, s: str) -> None:
        if not s or " " in s or not _printable(s.encode("latin-1")):
            raise SopasError(f"token {s!r} must be non-empty printable ASCII without spaces")
        self.tokens.append(s)

    def flexstring(self, s: str) -> None:
        raw = s.encode("latin-1")
        if not _printable(raw):
            raise SopasError(f"string {s!r} must be printable ASCII")
        self.tokens.append(f"{len(raw):X}")
        if raw:
            self.tokens.append(s)

    def samples(self, values: tuple[int, ...], width: int) -> None:
        hi = 0xFFFF if width == 16 else 0xFF
        for v in values:
            self.tokens.append(f"{_check_range(v, 0, hi, 'sample'):X}")

    def getvalue(self) -> bytes:
        return " ".join(self.tokens).encode("ascii")


def _reader(data: bytes, dialect: Dialect, pos: int) -> _Reader:
    return _BinReader(data, pos) if dialect == "B" else _AsciiReader(data, pos)


def _writer(dialect: Dialect) -> _Writer:
    return _BinWriter() if dialect == "B" else _AsciiWriter()


# ---------------------------------------------------------------------------
# commands

ArgType = Literal["u8", "u16", "u32", "i32"]

COMMAND_ARGS: dict[tuple[str, str], tuple[ArgType, ...]] = {
    ("sMN", "SetAccessMode"): ("u8", "u32"),
    ("sAN", "SetAccessMode"): ("u8",),
    ("sMN", "LMCstartmeas"): (),
    ("sAN", "LMCstartmeas"): ("u8",),
    ("sMN", "LMCstopmeas"): (),
    ("sAN", "LMCstopmeas"): ("u8",),
    ("sMN", "Run"): (),
    ("sAN", "Run"): ("u8",),
    ("sEN", "LMDscandata"): ("u8",),
    ("sEA", "LMDscandata"): ("u8",),
    ("sRN", "LMDscandata"): (),
    ("sWN", "EIHstCola"): ("u8",),
    ("sWA", "EIHstCola"): (),
}
"""Argument widths of the commands this package speaks (§1.3–1.4)."""

_A_PADDING: dict[tuple[str, str], tuple[int, ...]] = {("sMN", "SetAccessMode"): (2, 8)}
"""CoLa A zero-padding of arguments, as SICK's examples write them (``03 F4724744``)."""

_REPLY_TYPES = frozenset({"sRA", "sWA", "sAN", "sEA", "sSN"})


@dataclass(frozen=True)
class Command:
    """A non-scan telegram: request, reply, event or ``sFA`` error.

    ``sFA`` errors have ``name == ""`` and ``args == (code,)``. Telegrams whose
    argument layout is not in :data:`COMMAND_ARGS` keep their raw parameter bytes.
    """

    cmd_type: str
    name: str
    args: tuple[int, ...] = ()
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
        return ERROR_CODES.get(self.args[0], f"error code {self.args[0]}")


def encode_command(cmd: Command, dialect: Dialect) -> bytes:
    """Encode a :class:`Command` to a complete frame.

    Raises:
        SopasError: an unknown command layout, a wrong argument count or range.
    """
    if cmd.cmd_type == "sFA":
        if len(cmd.args) != 1:
            raise SopasError("sFA needs exactly one error code")
        w = _writer(dialect)
        w.u16(cmd.args[0])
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
    w = _writer(dialect)
    for t, v in zip(types, cmd.args, strict=True):
        getattr(w, t)(v)
    if dialect == "A" and key in _A_PADDING:
        toks = [t.rjust(p, "0") for t, p in zip(w.tokens, _A_PADDING[key], strict=True)]  # type: ignore[attr-defined]
        body = " ".join(toks).encode("ascii")
    else:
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
    if dialect == "A" and not _printable(payload):
        raise SopasError("CoLa A telegram holds non-printable bytes")
    cmd_type, name, pos = _split_head(payload)
    if name == "LMDscandata" and cmd_type in ("sRA", "sSN") and pos < len(payload):
        return _decode_scan(payload, dialect, cmd_type, pos)
    if cmd_type == "sFA":
        r = _reader(payload, dialect, pos)
        code = r.u16()
        if not r.at_end():
            raise SopasError("data left over after the sFA code")
        return Command("sFA", "", (code,))
    types = COMMAND_ARGS.get((cmd_type, name))
    if types is None:
        return Command(cmd_type, name, (), payload[pos:])
    r = _reader(payload, dialect, pos)
    args = tuple(getattr(r, t)() for t in types)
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


# ---------------------------------------------------------------------------
# scan data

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
    w = _writer(dialect)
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


def _flag(r: _Reader) -> bool:
    v = r.u16()
    if v > 1:
        raise SopasError(f"flag must be 0 or 1, got {v}")
    return v == 1


def _decode_scan(payload: bytes, dialect: Dialect, cmd_type: str, pos: int) -> ScanTelegram:
    r = _reader(payload, dialect, pos)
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
    """Angular layout of the scans an emulator sends, in scanner units (§1.6)."""

    start_angle: int = 0
    """Start angle [1/10000 deg], scanner convention (0 = right, 90° ahead)."""
    step: int = 10000
    """Angular step [1/10000 deg]."""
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
