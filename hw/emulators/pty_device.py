"""A pseudo-terminal pair standing in for a serial device (docs/PROTOCOLS.md §3.3).

The driver opens :attr:`PtyDevice.path` exactly like a real port; the emulator
reads from and writes to the master side. The slave is put in raw mode at once
(no echo, no line discipline, no CR/LF mapping) and kept open by the emulator so
that the driver may close and reopen it. Writes to the master never block: if
nobody reads, bytes are dropped and counted, like a serial line into a closed port.
"""

from __future__ import annotations

import errno
import os
import select
import threading
import tty


class PtyDevice:
    """Master side of a raw pty, with a reader thread calling :meth:`on_bytes`."""

    def __init__(self, name: str) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self._master)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        """Device path for the driver to open."""
        self.bytes_written = 0
        self.bytes_dropped = 0
        self.frozen = False
        """Emit nothing (a device that stopped talking)."""
        self._corrupt = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read_loop, name=name, daemon=True)
        self._thread.start()

    def corrupt_next(self, n: int = 1) -> None:
        """Flip a byte in each of the next ``n`` writes."""
        self._corrupt += n

    @property
    def corrupt_pending(self) -> bool:
        """Whether the next write will be corrupted."""
        return self._corrupt > 0

    def write(self, data: bytes) -> int:
        """Write without blocking; returns the bytes accepted (the rest is dropped)."""
        if self._corrupt > 0 and data:
            self._corrupt -= 1
            b = bytearray(data)
            b[len(b) // 2] ^= 0x5A
            data = bytes(b)
        with self._lock:
            try:
                n = os.write(self._master, data)
            except BlockingIOError:
                n = 0
            except OSError as exc:
                if exc.errno not in (errno.EIO, errno.EBADF):
                    raise
                n = 0
        self.bytes_written += n
        self.bytes_dropped += len(data) - n
        return n

    def on_bytes(self, data: bytes) -> None:
        """Handle bytes the driver wrote (override)."""

    def _read_loop(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.1)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                # EIO while no process has the slave open: wait and retry.
                self._stop.wait(0.05)
                continue
            if data:
                self.on_bytes(data)

    def close(self) -> None:
        """Stop the reader and close both ends."""
        self._stop.set()
        self._thread.join(2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
