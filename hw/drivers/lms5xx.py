"""SICK LMS5xx TCP client: connect, log in, subscribe, decode, reconnect (PROTOCOLS §1.4, §1.9, §6).

The reader thread connects to the configured address, runs the start-up
sequence (``SetAccessMode`` → ``LMCstartmeas`` → ``Run`` when ``login`` is set,
then ``sEN LMDscandata 1``), and publishes every decoded scan as a
:class:`hw.types.LaserScan` in :attr:`Lms5xxDriver.scans`. A closed socket, a
socket silent for ``recv_timeout``, an ``sFA`` during start-up or any ``OSError``
drops the link; it reconnects after an exponential backoff (``backoff_initial`` →
``backoff_max``, :class:`hw.drivers.base.Backoff`) and subscribes again (the
subscription does not survive a reconnect). The backoff starts over only after a
link stayed up for ``backoff_max`` seconds, so a scanner that refuses every
handshake or drops every client at once is retried ever more slowly, never in a
tight loop; each drop is logged (``hw.drivers.lms5xx``, warning) with its reason and
the delay. Telegram-counter gaps count as lost telegrams. Every received chunk goes
to the raw sink before decoding.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from dataclasses import dataclass

from hw.clock import Clock, TickUnwrapper
from hw.config import ScannerLink
from hw.drivers.base import Backoff, LatestSlot, LinkError, RawSink, ReaderThread
from hw.protocols import sopas
from hw.protocols.sopas import Command, ScanTelegram, SopasError, SopasStream
from hw.types import LaserScan, Stamp

log = logging.getLogger(__name__)


@dataclass
class ScannerStats:
    """Health counters of the scanner link."""

    connects: int = 0
    disconnects: int = 0
    scans: int = 0
    lost_telegrams: int = 0
    bad_scans: int = 0
    last_error: str = ""
    reconnect_delay: float = 0.0
    """The delay waited before the latest reconnect attempt [s]."""


class Lms5xxDriver:
    """Threaded LMS5xx client publishing the latest scan.

    Args:
        link: Address, dialect, timeouts and backoff.
        clock: Time source for sample stamps.
        raw_sink: Receives every chunk of received bytes (``channel="lms5xx"``).
    """

    channel = "lms5xx"

    def __init__(self, link: ScannerLink, clock: Clock, raw_sink: RawSink | None = None) -> None:
        self.link = link
        self.clock = clock
        self.raw_sink = raw_sink
        self.scans: LatestSlot[LaserScan] = LatestSlot()
        self.stats = ScannerStats()
        self.connected = threading.Event()
        """Set while subscribed and streaming."""
        self._stream = SopasStream(link.dialect)
        self._replies: list[Command] = []
        self._ticks = TickUnwrapper(32)
        self._last_counter: int | None = None
        self._sock: socket.socket | None = None
        self._thread = ReaderThread("lms5xx-reader", self._run)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> Lms5xxDriver:
        """Start the reader thread; returns ``self``."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the reader thread and close the socket."""
        self._thread.stopping.set()
        sock = self._sock
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._thread.stop()

    # ------------------------------------------------------------------ thread
    def _run(self, stop: threading.Event) -> None:
        link = self.link
        backoff = Backoff(link.backoff_initial, link.backoff_max)
        while not stop.is_set():
            up_since = None
            try:
                sock = socket.create_connection(
                    (link.host, link.port), timeout=link.connect_timeout
                )
            except OSError as exc:
                self._wait(stop, backoff.next(), f"connect: {exc}")
                continue
            self._sock = sock
            self.stats.connects += 1
            try:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self._stream.reset()
                self._replies.clear()
                self._last_counter = None
                self._handshake(sock, stop)
                self.connected.set()
                up_since = time.monotonic()
                sock.settimeout(link.recv_timeout)
                while not stop.is_set():
                    self._receive(sock)
            except (OSError, LinkError) as exc:
                self.stats.last_error = str(exc) or type(exc).__name__
            finally:
                self.connected.clear()
                self.stats.disconnects += 1
                self._sock = None
                try:
                    sock.close()
                except OSError:
                    pass
            if up_since is not None and time.monotonic() - up_since >= link.backoff_max:
                backoff.reset()  # the link proved healthy: reconnect quickly
            if not stop.is_set():
                self._wait(stop, backoff.next(), self.stats.last_error)

    def _wait(self, stop: threading.Event, delay: float, reason: str) -> None:
        """Record and log why the link dropped, then wait ``delay`` before reconnecting."""
        self.stats.last_error = reason
        self.stats.reconnect_delay = delay
        log.warning(
            "lms5xx %s:%d: %s; reconnecting in %.2f s",
            self.link.host,
            self.link.port,
            reason,
            delay,
        )
        stop.wait(delay)

    def _receive(self, sock: socket.socket) -> None:
        try:
            data = sock.recv(65536)
        except TimeoutError as exc:
            raise LinkError(f"no data for {self.link.recv_timeout} s") from exc
        if not data:
            raise LinkError("connection closed by the scanner")
        self.feed(data, self.clock.now())

    def _send(self, sock: socket.socket, cmd: Command) -> None:
        sock.sendall(sopas.encode_command(cmd, self.link.dialect))

    def _request(
        self, sock: socket.socket, cmd: Command, reply_type: str, stop: threading.Event
    ) -> Command:
        self._send(sock, cmd)
        sock.settimeout(self.link.reply_timeout)
        deadline = time.monotonic() + self.link.reply_timeout  # I/O timeouts are wall time
        while not stop.is_set():
            for i, r in enumerate(self._replies):
                if r.is_error:
                    raise LinkError(f"{cmd.cmd_type} {cmd.name} refused: sFA {r.error_text}")
                if r.cmd_type == reply_type and r.name == cmd.name:
                    del self._replies[: i + 1]
                    return r
            try:
                self._receive(sock)
            except LinkError as exc:
                raise LinkError(f"no reply to {cmd.cmd_type} {cmd.name}: {exc}") from exc
            if time.monotonic() > deadline:
                raise LinkError(f"no reply to {cmd.cmd_type} {cmd.name}")
        raise LinkError("stopping")

    def _handshake(self, sock: socket.socket, stop: threading.Event) -> None:
        if self.link.login:
            r = self._request(
                sock, Command("sMN", "SetAccessMode", sopas.LOGIN_AUTHORIZED_CLIENT), "sAN", stop
            )
            if r.args != (1,):
                raise LinkError(f"login refused: {r}")
            r = self._request(sock, Command("sMN", "LMCstartmeas"), "sAN", stop)
            if r.args != (0,):
                raise LinkError(f"LMCstartmeas failed: {r}")
            r = self._request(sock, Command("sMN", "Run"), "sAN", stop)
            if r.args != (1,):
                raise LinkError(f"Run failed: {r}")
        r = self._request(sock, Command("sEN", "LMDscandata", (1,)), "sEA", stop)
        if r.args != (1,):
            raise LinkError(f"subscription refused: {r}")

    # ------------------------------------------------------------------ decoding
    def feed(self, data: bytes, host_time: float) -> None:
        """Process received bytes (also the replay entry point): log, decode, publish."""
        if self.raw_sink is not None:
            self.raw_sink(self.channel, host_time, data)
        for msg in self._stream.feed(data):
            if isinstance(msg, ScanTelegram):
                self._publish(msg, host_time)
            else:
                self._replies.append(msg)
                del self._replies[:-16]

    def _publish(self, tel: ScanTelegram, host_time: float) -> None:
        if self._last_counter is not None:
            gap = (tel.telegram_counter - self._last_counter - 1) % 65536
            self.stats.lost_telegrams += gap
        self._last_counter = tel.telegram_counter
        device = self._ticks.unwrap(tel.time_since_startup_us) * 1e-6
        stamp = Stamp(host_time, self.stats.scans, device)
        try:
            scan = sopas.to_laser_scan(
                tel, stamp, self.link.range_min, float("inf"), echo=self.link.echo
            )
        except SopasError as exc:
            self.stats.bad_scans += 1
            self.stats.last_error = str(exc)
            return
        self.stats.scans += 1
        self.scans.publish(scan)

    @property
    def stream_stats(self) -> sopas.StreamStats:
        """Framing counters (garbage, bad checksums, decode errors)."""
        return self._stream.stats
