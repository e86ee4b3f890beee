"""A serial device reader: open with pyserial, read, reopen with backoff (docs/PROTOCOLS.md §3.3).

A serial port gives no disconnect event, so a dead device shows up as silence
(handled by the safety layer's data-age limits) or, for USB adapters and ptys
that vanish, as ``serial.SerialException``/``OSError``, after which the port is
reopened after ``reopen_backoff`` and the device's start-up sequence runs again.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import serial

from hw.config import SerialLink
from hw.drivers.base import LinkError, ReaderThread


class SerialDevice:
    """Owns the port and the reader thread of one serial device.

    Subclasses implement :meth:`on_open` (start-up sequence, may raise
    :class:`LinkError`) and :meth:`feed` (decode received bytes).

    Args:
        link: Port path, baud rate and timeouts.
        name: Thread name.
        opener: Opens the port (default: ``serial.Serial``); tests may inject one.
    """

    def __init__(
        self,
        link: SerialLink,
        name: str,
        opener: Callable[[SerialLink], serial.SerialBase] | None = None,
    ) -> None:
        self.link = link
        self.port: serial.SerialBase | None = None
        self.opens = 0
        self.open_errors = 0
        self.last_error = ""
        self.connected = threading.Event()
        self._opener = opener or _open_serial
        self._write_lock = threading.Lock()
        self._thread = ReaderThread(name, self._run)

    def start(self):
        """Start the reader thread; returns ``self``."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the port."""
        self._thread.stop()
        port = self.port
        if port is not None:
            try:
                port.close()
            except (OSError, serial.SerialException):
                pass

    def write(self, data: bytes) -> None:
        """Send bytes to the device.

        Raises:
            LinkError: if the port is not open or the write fails.
        """
        port = self.port
        if port is None:
            raise LinkError("serial port not open")
        try:
            with self._write_lock:
                port.write(data)
        except (OSError, serial.SerialException) as exc:
            raise LinkError(f"serial write failed: {exc}") from exc

    def read_some(self) -> bytes:
        """Read what is available (blocking up to ``read_timeout``)."""
        port = self.port
        if port is None:
            raise LinkError("serial port not open")
        try:
            first = port.read(1)
            if not first:
                return b""
            waiting = port.in_waiting
            return first + (port.read(waiting) if waiting else b"")
        except (OSError, serial.SerialException, TypeError) as exc:
            raise LinkError(f"serial read failed: {exc}") from exc

    def on_open(self, stop: threading.Event) -> None:
        """Run the device's start-up sequence (override)."""

    def feed(self, data: bytes, host_time: float) -> None:
        """Decode received bytes (override)."""
        raise NotImplementedError

    def now(self) -> float:
        """Host time for stamps (override with the injectable clock)."""
        return time.monotonic()

    def wait_reply(self, match: Callable[[], bool], stop: threading.Event) -> bool:
        """Read and feed until ``match()`` is true or ``reply_timeout`` wall seconds pass."""
        deadline = time.monotonic() + self.link.reply_timeout
        while not stop.is_set() and time.monotonic() < deadline:
            if match():
                return True
            data = self.read_some()
            if data:
                self.feed(data, self.now())
        return match()

    def _run(self, stop: threading.Event) -> None:
        while not stop.is_set():
            try:
                self.port = self._opener(self.link)
                self.opens += 1
                self.on_open(stop)
                self.connected.set()
                while not stop.is_set():
                    data = self.read_some()
                    if data:
                        self.feed(data, self.now())
            except (OSError, serial.SerialException, LinkError) as exc:
                self.open_errors += 1
                self.last_error = str(exc)
            finally:
                self.connected.clear()
                port, self.port = self.port, None
                if port is not None:
                    try:
                        port.close()
                    except (OSError, serial.SerialException):
                        pass
            stop.wait(self.link.reopen_backoff)


def _open_serial(link: SerialLink) -> serial.SerialBase:
    return serial.Serial(link.port, link.baudrate, timeout=link.read_timeout, write_timeout=1.0)
