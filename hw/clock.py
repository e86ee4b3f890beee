"""Injectable time sources and device-tick helpers (docs/PROTOCOLS.md §1.7, §7).

Every part of ``hw/`` that needs the time takes a :class:`Clock`, so tests run on a
:class:`ManualClock` (deterministic, no sleeping) and the emulated vehicle can run
faster than real time on a :class:`ScaledClock`. Times are float seconds on the
clock's own monotonic time line, starting near 0.

:class:`TickUnwrapper` undoes the wrap of the SICK 32-bit µs counters (every
2³² µs ≈ 71.6 min) and :class:`OffsetEstimator` keeps the "software PLL" estimate
of host − device time as the minimum over a window (§1.7).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """A monotonic time source that can also wait."""

    def now(self) -> float:
        """Current time [s]."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return once ``now() >= t`` (at once if already past)."""
        ...

    @property
    def rate(self) -> float:
        """Clock seconds per wall second (1 for real time, ``inf`` for a manual clock)."""
        ...


class MonotonicClock:
    """Real time from ``time.monotonic_ns``, zero at construction."""

    def __init__(self) -> None:
        self._t0 = time.monotonic_ns()

    @property
    def rate(self) -> float:
        """1: one clock second per wall second."""
        return 1.0

    def now(self) -> float:
        """Seconds since construction."""
        return (time.monotonic_ns() - self._t0) * 1e-9

    def sleep_until(self, t: float) -> None:
        """Sleep until the absolute time ``t``."""
        while True:
            dt = t - self.now()
            if dt <= 0:
                return
            time.sleep(dt)


class ScaledClock:
    """Real time sped up by ``rate`` (2 = twice as fast as the wall clock).

    Raises:
        ValueError: if ``rate`` is not a finite number > 0.
    """

    def __init__(self, rate: float) -> None:
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise ValueError(f"ScaledClock rate={rate!r} must be a finite number > 0")
        self._rate = float(rate)
        self._t0 = time.monotonic_ns()

    @property
    def rate(self) -> float:
        """Clock seconds per wall second."""
        return self._rate

    def now(self) -> float:
        """Scaled seconds since construction."""
        return (time.monotonic_ns() - self._t0) * 1e-9 * self._rate

    def sleep_until(self, t: float) -> None:
        """Sleep (in wall time) until the scaled time reaches ``t``."""
        while True:
            dt = t - self.now()
            if dt <= 0:
                return
            time.sleep(dt / self._rate)


class ManualClock:
    """A clock that moves only when told to (tests, lock-step emulation).

    ``sleep_until`` jumps the time forward, so a loop on absolute deadlines runs
    as fast as the CPU allows and stays exactly on its deadlines.
    """

    def __init__(self, t0: float = 0.0) -> None:
        self._t = float(t0)
        self._lock = threading.Lock()

    @property
    def rate(self) -> float:
        """``inf``: no relation to the wall clock."""
        return math.inf

    def now(self) -> float:
        """The current manual time [s]."""
        with self._lock:
            return self._t

    def advance(self, dt: float) -> float:
        """Move forward by ``dt`` ≥ 0 seconds; return the new time.

        Raises:
            ValueError: if ``dt`` is negative or not finite.
        """
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"ManualClock.advance dt={dt!r} must be finite and >= 0")
        with self._lock:
            self._t += dt
            return self._t

    def set(self, t: float) -> None:
        """Jump to ``t`` (never backwards).

        Raises:
            ValueError: if ``t`` is before the current time.
        """
        with self._lock:
            if not t >= self._t:
                raise ValueError(f"ManualClock.set t={t!r} is before now={self._t!r}")
            self._t = float(t)

    def sleep_until(self, t: float) -> None:
        """Jump to ``t`` if it is in the future."""
        with self._lock:
            if t > self._t:
                self._t = float(t)


class TickUnwrapper:
    """Unwrap a wrapping unsigned device counter into a monotonic integer.

    Args:
        bits: Counter width (32 for the SICK µs counters, 16 for telegram counters).
    """

    def __init__(self, bits: int = 32) -> None:
        if not (isinstance(bits, int) and 1 <= bits <= 64):
            raise ValueError(f"TickUnwrapper bits={bits!r} must be an int in [1, 64]")
        self._mod = 1 << bits
        self._last: int | None = None
        self._offset = 0

    def unwrap(self, raw: int) -> int:
        """The unwrapped value of a raw reading (a step back by more than half the range wraps).

        Raises:
            ValueError: if ``raw`` is outside the counter's range.
        """
        if not 0 <= raw < self._mod:
            raise ValueError(f"counter value {raw!r} outside [0, {self._mod})")
        if self._last is not None:
            delta = raw - self._last
            if delta < -self._mod // 2:
                self._offset += self._mod
            elif delta > self._mod // 2 and self._offset >= self._mod:
                self._offset -= self._mod  # a late sample from before the wrap
        self._last = raw
        return raw + self._offset

    def reset(self) -> None:
        """Forget the history (after a device restart)."""
        self._last = None
        self._offset = 0


class OffsetEstimator:
    """Host − device time offset as the minimum over the last ``window`` samples.

    Transport delay only ever adds to host − device, so the minimum tracks the
    true offset plus the smallest delay seen (docs/PROTOCOLS.md §1.7, "software PLL").
    """

    def __init__(self, window: int = 100) -> None:
        if not (isinstance(window, int) and window >= 1):
            raise ValueError(f"OffsetEstimator window={window!r} must be an int >= 1")
        self._diffs: deque[float] = deque(maxlen=window)

    def update(self, device_time: float, host_time: float) -> float:
        """Add a (device, host) pair and return the current offset estimate [s]."""
        self._diffs.append(host_time - device_time)
        return min(self._diffs)

    @property
    def offset(self) -> float | None:
        """Current estimate, ``None`` before the first sample."""
        return min(self._diffs) if self._diffs else None

    def to_host(self, device_time: float) -> float:
        """Map a device time to host time.

        Raises:
            RuntimeError: before the first sample.
        """
        if not self._diffs:
            raise RuntimeError("OffsetEstimator has no samples yet")
        return device_time + min(self._diffs)
