"""SOPAS stream decode cost of a full-resolution LMS5xx scan, as it arrives over TCP.

One telegram of 1 141 beams (25 Hz at 0.1667°, −5° … 185°) with two echoes
(DIST1, DIST2) and their 8-bit remission (RSSI1, RSSI2): about 18 kB in CoLa A and
7 kB in CoLa B. It is fed to a fresh :class:`hw.protocols.sopas.SopasStream` in
1 460-byte reads (one TCP segment's payload), and the time per decoded telegram is
the median over repetitions (reassembly, checksum, decoding; no socket). The
CoLa A 1-byte row shows that reassembly is linear in the reads. A 25 Hz scanner
leaves 40 ms per scan.
"""

from __future__ import annotations

import statistics
import time

SEGMENT = 1460
"""TCP segment payload of a 1 500-byte MTU [bytes]."""


def _telegram():
    import numpy as np

    from hw.protocols.sopas import Channel, ScanTelegram

    rng = np.random.default_rng(0)
    n, step = 1141, 1667

    def chan(name: str, lo: int, hi: int) -> Channel:
        return Channel(name, 1.0, 0.0, -50000, step, tuple(rng.integers(lo, hi, n).tolist()))

    return ScanTelegram(
        channels16=(chan("DIST1", 4096, 65536), chan("DIST2", 4096, 65536)),
        channels8=(chan("RSSI1", 16, 256), chan("RSSI2", 16, 256)),
    )


def _decode_us(frame: bytes, dialect: str, chunk: int, reps: int, expect) -> float:
    """Median time to reassemble and decode ``frame`` fed ``chunk`` bytes at a time [µs]."""
    from hw.protocols.sopas import SopasStream

    pieces = [frame[i : i + chunk] for i in range(0, len(frame), chunk)]
    times = []
    for _ in range(reps):
        s = SopasStream(dialect)
        t0 = time.perf_counter()
        out = [m for p in pieces for m in s.feed(p)]
        times.append(time.perf_counter() - t0)
        if out != [expect]:
            raise RuntimeError(f"CoLa {dialect} stream did not decode the bench telegram")
    return statistics.median(times) * 1e6


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Rows (name, value, unit): CoLa A and B decode time per full-resolution telegram."""
    from hw.protocols import sopas

    tel = _telegram()
    frame_a, frame_b = sopas.encode_scan(tel, "A"), sopas.encode_scan(tel, "B")
    reps = 20 if quick else 200
    return [
        (
            f"CoLa A decode 1141x2 echoes+RSSI {len(frame_a) / 1000:.0f} kB, 1460 B reads",
            _decode_us(frame_a, "A", SEGMENT, reps, tel),
            "us/scan",
        ),
        (
            f"CoLa B decode 1141x2 echoes+RSSI {len(frame_b) / 1000:.0f} kB, 1460 B reads",
            _decode_us(frame_b, "B", SEGMENT, reps, tel),
            "us/scan",
        ),
        (
            "CoLa A decode 1141x2 echoes+RSSI, 1 B reads",
            _decode_us(frame_a, "A", 1, max(3, reps // 20), tel),
            "us/scan",
        ),
    ]


if __name__ == "__main__":
    for name, value, unit in bench(quick=False):
        print(f"{name:<72} {value:>10.4g} {unit}")
