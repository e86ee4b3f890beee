"""SOPAS framing primitives and typed parameter readers/writers of both CoLa dialects.

The bottom layer of :mod:`hw.protocols.sopas` (docs/PROTOCOLS.md §1.2–1.3): the
frame of each dialect (``STX … ETX`` for CoLa A, ``02 02 02 02 len payload xor``
for CoLa B), the XOR checksum, and one reader and one writer per dialect that
share an interface, so every telegram layout is written once and serves both.

CoLa A numbers are uppercase hex without leading zeros (a reader also accepts
signed decimal, ``+2500``), signed 32-bit values are two's complement, floats are
the 8 hex digits of their IEEE-754 bits, FlexStrings are a hex length token and
exactly that many characters (which may hold spaces). CoLa B numbers are
big-endian and fixed width, FlexStrings a u16 length and the bytes.

Every reader raises only :class:`SopasError` on malformed input.
"""

from __future__ import annotations

import re
import struct
from typing import Literal

import numpy as np

Dialect = Literal["A", "B"]

STX = 0x02
ETX = 0x03
COLA_B_HEADER = b"\x02\x02\x02\x02"
MAX_COLA_B_LENGTH = 65536
"""Longest accepted CoLa B payload [bytes] (§1.8: a 5-echo scan is under 20 kB)."""
MAX_COLA_A_LENGTH = 65536
"""Longest accepted CoLa A payload [bytes]."""


class SopasError(ValueError):
    """A malformed or unsupported SOPAS telegram."""


def xor(payload: bytes) -> int:
    """CoLa B checksum: XOR of all payload bytes."""
    if not payload:
        return 0
    return int(np.bitwise_xor.reduce(np.frombuffer(payload, dtype=np.uint8)))


def printable(data: bytes) -> bool:
    """Whether every byte is printable ASCII (0x20–0x7E), as CoLa A requires."""
    return _PRINTABLE.fullmatch(data) is not None


_PRINTABLE = re.compile(rb"[\x20-\x7e]*")


def encode_frame(payload: bytes, dialect: Dialect) -> bytes:
    """Wrap a telegram payload in its CoLa A or CoLa B frame.

    Raises:
        SopasError: a CoLa A payload with non-printable bytes, or an over-long payload.
    """
    if dialect == "A":
        if len(payload) > MAX_COLA_A_LENGTH or not printable(payload):
            raise SopasError(f"CoLa A payload must be printable ASCII ≤ 64 KiB: {payload[:40]!r}")
        return bytes([STX]) + payload + bytes([ETX])
    if dialect == "B":
        if len(payload) > MAX_COLA_B_LENGTH:
            raise SopasError(f"CoLa B payload too long: {len(payload)} bytes")
        return COLA_B_HEADER + struct.pack(">I", len(payload)) + payload + bytes([xor(payload)])
    raise SopasError(f"dialect must be 'A' or 'B', got {dialect!r}")


def check_range(v: int, lo: int, hi: int, what: str) -> int:
    """``v`` as an int if it is an integer in ``[lo, hi]``.

    Raises:
        SopasError: otherwise.
    """
    if not isinstance(v, (int, np.integer)) or not lo <= int(v) <= hi:
        raise SopasError(f"{what}={v!r} is outside [{lo}, {hi}]")
    return int(v)


# ---------------------------------------------------------------------------
# readers

_HEX = re.compile(rb"[0-9A-Fa-f]{1,8}")
_DEC = re.compile(rb"[+-][0-9]{1,10}")
_HEX_RUN = re.compile(rb"[0-9A-Fa-f]{1,8}(?: [0-9A-Fa-f]{1,8})*")


class FieldReader:
    """Sequential reader of typed parameters (either dialect).

    Each read raises :class:`SopasError` when the telegram ends early or the value
    is malformed.
    """

    def u8(self) -> int:
        """The next unsigned 8-bit integer."""
        raise NotImplementedError

    def u16(self) -> int:
        """The next unsigned 16-bit integer."""
        raise NotImplementedError

    def u32(self) -> int:
        """The next unsigned 32-bit integer."""
        raise NotImplementedError

    def i32(self) -> int:
        """The next signed 32-bit integer."""
        raise NotImplementedError

    def f32(self) -> float:
        """The next IEEE-754 single."""
        raise NotImplementedError

    def text(self, n: int) -> str:
        """The next fixed-length text of ``n`` characters."""
        raise NotImplementedError

    def flexstring(self) -> str:
        """The next FlexString (length, then exactly that many characters)."""
        raise NotImplementedError

    def samples(self, n: int, width: int) -> tuple[int, ...]:
        """The next ``n`` channel samples of ``width`` (8 or 16) bits."""
        raise NotImplementedError

    def at_end(self) -> bool:
        """Whether every parameter byte was read."""
        raise NotImplementedError


class _BinReader(FieldReader):
    """CoLa B parameters: big-endian, fixed width."""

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


class _AsciiReader(FieldReader):
    """CoLa A parameters: space-separated tokens (hex, or signed decimal)."""

    def __init__(self, data: bytes, pos: int = 0) -> None:
        self.data = data
        self.pos = pos

    def token(self) -> bytes:
        """The next space-delimited token."""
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
        if n == 0:
            return ()
        # Fast path: a run of n hex tokens, split and checked in C (one regex match).
        parts = self.data[self.pos :].split(b" ", n)
        if len(parts) >= n:
            run = parts[:n]
            size = sum(map(len, run)) + n - 1
            if _HEX_RUN.fullmatch(self.data, self.pos, self.pos + size):
                values = tuple(int(t, 16) for t in run)
                if max(values) <= (0xFFFF if width == 16 else 0xFF):
                    end = self.pos + size
                    self.pos = end + 1 if end < len(self.data) else end
                    return values
        read = self.u16 if width == 16 else self.u8
        return tuple(read() for _ in range(n))

    def at_end(self) -> bool:
        return self.pos >= len(self.data)


def reader(data: bytes, dialect: Dialect, pos: int = 0) -> FieldReader:
    """A parameter reader for ``data`` from byte ``pos`` in the given dialect."""
    return _BinReader(data, pos) if dialect == "B" else _AsciiReader(data, pos)


# ---------------------------------------------------------------------------
# writers


def sample_array(values: tuple[int, ...], width: int) -> np.ndarray:
    """Channel samples as an int64 array, checked against the channel width.

    Raises:
        SopasError: a non-integer sample or one outside ``[0, 2**width - 1]``.
    """
    arr = np.asarray(values)
    if arr.size == 0:
        return np.zeros(0, np.int64)
    hi = 0xFFFF if width == 16 else 0xFF
    if arr.ndim != 1 or arr.dtype.kind not in "iu" or arr.min() < 0 or arr.max() > hi:
        raise SopasError(f"samples must be integers in [0, {hi}]")
    return arr.astype(np.int64)


class FieldWriter:
    """Sequential writer of typed parameters (either dialect).

    Each write raises :class:`SopasError` for a value outside its type's range.
    """

    def u8(self, v: int) -> None:
        """Append an unsigned 8-bit integer."""
        raise NotImplementedError

    def u16(self, v: int) -> None:
        """Append an unsigned 16-bit integer."""
        raise NotImplementedError

    def u32(self, v: int) -> None:
        """Append an unsigned 32-bit integer."""
        raise NotImplementedError

    def i32(self, v: int) -> None:
        """Append a signed 32-bit integer."""
        raise NotImplementedError

    def f32(self, v: float) -> None:
        """Append an IEEE-754 single."""
        raise NotImplementedError

    def text(self, s: str) -> None:
        """Append fixed-length text (CoLa A: one token without spaces)."""
        raise NotImplementedError

    def flexstring(self, s: str) -> None:
        """Append a FlexString (length, then the characters)."""
        raise NotImplementedError

    def samples(self, values: tuple[int, ...], width: int) -> None:
        """Append channel samples of ``width`` (8 or 16) bits."""
        raise NotImplementedError

    def zero_pad(self, widths: tuple[int, ...]) -> None:
        """CoLa A: left-pad the tokens written so far with zeros to these widths.

        SICK's examples write ``03 F4724744``. CoLa B: nothing to do.
        """

    def getvalue(self) -> bytes:
        """The parameter bytes written so far."""
        raise NotImplementedError


class _BinWriter(FieldWriter):
    """CoLa B parameters: big-endian, fixed width."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []

    def u8(self, v: int) -> None:
        self.parts.append(struct.pack(">B", check_range(v, 0, 0xFF, "u8")))

    def u16(self, v: int) -> None:
        self.parts.append(struct.pack(">H", check_range(v, 0, 0xFFFF, "u16")))

    def u32(self, v: int) -> None:
        self.parts.append(struct.pack(">I", check_range(v, 0, 0xFFFFFFFF, "u32")))

    def i32(self, v: int) -> None:
        self.parts.append(struct.pack(">i", check_range(v, -(1 << 31), (1 << 31) - 1, "i32")))

    def f32(self, v: float) -> None:
        self.parts.append(struct.pack(">f", v))

    def text(self, s: str) -> None:
        self.parts.append(s.encode("latin-1"))

    def flexstring(self, s: str) -> None:
        raw = s.encode("latin-1")
        self.u16(len(raw))
        self.parts.append(raw)

    def samples(self, values: tuple[int, ...], width: int) -> None:
        arr = sample_array(values, width)
        self.parts.append(arr.astype(">u2" if width == 16 else "u1").tobytes())

    def getvalue(self) -> bytes:
        return b"".join(self.parts)


class _AsciiWriter(FieldWriter):
    """CoLa A parameters: uppercase hex tokens without leading zeros."""

    def __init__(self) -> None:
        self.tokens: list[str] = []

    def u8(self, v: int) -> None:
        self.tokens.append(f"{check_range(v, 0, 0xFF, 'u8'):X}")

    def u16(self, v: int) -> None:
        self.tokens.append(f"{check_range(v, 0, 0xFFFF, 'u16'):X}")

    def u32(self, v: int) -> None:
        self.tokens.append(f"{check_range(v, 0, 0xFFFFFFFF, 'u32'):X}")

    def i32(self, v: int) -> None:
        v = check_range(v, -(1 << 31), (1 << 31) - 1, "i32")
        self.tokens.append(f"{v & 0xFFFFFFFF:X}")

    def f32(self, v: float) -> None:
        self.tokens.append(f"{struct.unpack('>I', struct.pack('>f', v))[0]:08X}")

    def text(self, s: str) -> None:
        if not s or " " in s or not printable(s.encode("latin-1")):
            raise SopasError(f"token {s!r} must be non-empty printable ASCII without spaces")
        self.tokens.append(s)

    def flexstring(self, s: str) -> None:
        raw = s.encode("latin-1")
        if not printable(raw):
            raise SopasError(f"string {s!r} must be printable ASCII")
        self.tokens.append(f"{len(raw):X}")
        if raw:
            self.tokens.append(s)

    def samples(self, values: tuple[int, ...], width: int) -> None:
        arr = sample_array(values, width)
        self.tokens.extend(f"{v:X}" for v in arr.tolist())

    def zero_pad(self, widths: tuple[int, ...]) -> None:
        if len(widths) != len(self.tokens):
            raise SopasError(f"{len(widths)} paddings for {len(self.tokens)} tokens")
        self.tokens = [t.rjust(w, "0") for t, w in zip(self.tokens, widths, strict=True)]

    def getvalue(self) -> bytes:
        return " ".join(self.tokens).encode("ascii")


def writer(dialect: Dialect) -> FieldWriter:
    """A parameter writer for the given dialect."""
    return _BinWriter() if dialect == "B" else _AsciiWriter()
