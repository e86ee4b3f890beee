"""What every device driver shares: the latest-value slot, raw-byte sink and a reader thread.

PROTOCOLS §7: one reader thread per device decodes into typed samples and puts
them in a "latest value" slot (a lock plus the sample, which carries its host
time and sequence number). The control loop only ever reads slots, so no
decoding happens on its thread.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")

RawSink = Callable[[str, float, bytes], None]
"""``sink(channel, host_time, data)``: called with every chunk of bytes received."""


class LinkError(Exception):
    """The device link failed (closed, silent, refused, bad handshake): reconnect."""


class Backoff:
    """Reconnect delays growing geometrically (×2) from ``initial`` to ``maximum`` [s].

    :meth:`next` hands out the delay to wait before the next attempt. A link earns a
    :meth:`reset` only by staying up long enough (the caller decides; the scanner
    driver asks for ``maximum`` seconds), so a device that fails every connection
    right after it is made, e.g. one refusing each handshake with ``sFA``, is retried
    ever more slowly up to ``maximum`` and never in a tight loop.

    Raises:
        ValueError: unless ``0 < initial <= maximum`` (finite).
    """

    def __init__(self, initial: float, maximum: float) -> None:
        if not (0 < initial <= maximum < float("inf")):
            raise ValueError(f"backoff needs 0 < initial={initial!r} <= maximum={maximum!r}")
        self.initial = initial
        self.maximum = maximum
        self._delay = initial

    def next(self) -> float:
        """The delay before the next attempt [s]; the one after doubles (capped)."""
        delay = self._delay
        self._delay = min(2.0 * delay, self.maximum)
        return delay

    def reset(self) -> None:
        """Start again from ``initial`` (after a link that proved healthy)."""
        self._delay = self.initial


class LatestSlot(Generic[T]):
    """Thread-safe holder of the newest sample, with a publish counter to wait on."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._value: T | None = None
        self._count = 0

    def publish(self, value: T) -> None:
        """Replace the held sample and wake waiters."""
        with self._cond:
            self._value = value
            self._count += 1
            self._cond.notify_all()

    def latest(self) -> T | None:
        """The newest sample, or ``None`` before the first."""
        with self._cond:
            return self._value

    @property
    def count(self) -> int:
        """Samples published so far."""
        with self._cond:
            return self._count

    def wait_for_count(self, n: int, timeout: float) -> bool:
        """Block until at least ``n`` samples were published or ``timeout`` wall seconds pass."""
        with self._cond:
            return self._cond.wait_for(lambda: self._count >= n, timeout)


class ReaderThread:
    """Owns one daemon thread running ``target(stop_event)``; ``stop`` joins it."""

    def __init__(self, name: str, target: Callable[[threading.Event], None]) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=target, args=(self._stop,), name=name, daemon=True)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    @property
    def stopping(self) -> threading.Event:
        """Set once :meth:`stop` was called."""
        return self._stop

    def stop(self, timeout: float = 2.0) -> None:
        """Ask the thread to stop and wait for it (wall seconds)."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        """Whether the thread is running."""
        return self._thread.is_alive()
