"""A loopback TCP server that speaks the LMS5xx's SOPAS dialects (PROTOCOLS §1, §7).

It binds only to a loopback address (127.0.0.1 by default, port 0 = ephemeral),
answers the start-up telegrams (``SetAccessMode`` → ``sAN … 1``, ``LMCstartmeas`` →
``sAN … 0``, ``Run`` → ``sAN … 1``, ``sEN LMDscandata`` → ``sEA``, ``sRN LMDscandata``
→ one ``sRA`` scan, ``EIHstCola``; anything else → ``sFA 2``) in the dialect each
client speaks (CoLa A or B, detected per client), and streams ``sSN LMDscandata``
telegrams to subscribed clients whenever :meth:`Lms5xxServer.emit` is called with
ranges (the emulation hub calls it at the scan rate with scans from the plant).

Fault injection: :meth:`drop_clients` (server-side disconnect), ``refuse`` (accept
and close at once, a scanner that is off-line), ``frozen`` (connected but silent),
:meth:`corrupt_next` (flip a byte in the next telegrams).
"""

from __future__ import annotations

import ipaddress
import math
import socket
import threading
from dataclasses import replace

import numpy as np

from hw.protocols import sopas
from hw.protocols.sopas import Channel, Command, ScanGeometry, ScanTelegram, SopasStream

_REPLIES = {
    ("sMN", "SetAccessMode"): Command("sAN", "SetAccessMode", (1,)),
    ("sMN", "LMCstartmeas"): Command("sAN", "LMCstartmeas", (0,)),
    ("sMN", "LMCstopmeas"): Command("sAN", "LMCstopmeas", (0,)),
    ("sMN", "Run"): Command("sAN", "Run", (1,)),
    ("sWN", "EIHstCola"): Command("sWA", "EIHstCola"),
}


def check_loopback(host: str) -> None:
    """Refuse any address that is not a loopback address.

    Raises:
        ValueError: if ``host`` is not 127.0.0.0/8 or ::1 (emulators never listen elsewhere).
    """
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(f"emulators bind to loopback only; host={host!r} is not a loopback IP")


class _Client:
    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.stream = SopasStream(None)
        self.dialect: sopas.Dialect = "B"
        self.subscribed = False
        self.lock = threading.Lock()
        self.alive = True

    def send(self, data: bytes) -> bool:
        try:
            with self.lock:
                self.sock.sendall(data)
            return True
        except OSError:
            self.alive = False
            return False


class Lms5xxServer:
    """The scanner side of the link, for tests and emulation.

    Args:
        geometry: Angular layout and DIST scale of the emitted scans.
        host: Loopback address to bind.
        port: TCP port (0 = pick a free one; see :attr:`port`).
        scan_hz: Scan frequency written into the telegrams [Hz].
    """

    def __init__(
        self,
        geometry: ScanGeometry,
        host: str = "127.0.0.1",
        port: int = 0,
        scan_hz: float = 25.0,
    ) -> None:
        check_loopback(host)
        self.geometry = geometry
        self.scan_hz = scan_hz
        self._srv = socket.create_server((host, port))
        self._srv.settimeout(0.1)
        self.host, self.port = self._srv.getsockname()[:2]
        self._clients: list[_Client] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.refuse = False
        """Accept connections and close them at once (scanner off-line)."""
        self.frozen = False
        """Keep connections open but send no scans (a silent link)."""
        self._corrupt = 0
        self.telegram_counter = 0
        self.scan_counter = 0
        self.telegrams_sent = 0
        self.connections = 0
        self.last_scan: ScanTelegram | None = None
        t = threading.Thread(target=self._accept_loop, name="lms5xx-server", daemon=True)
        t.start()
        self._threads.append(t)

    # ------------------------------------------------------------------ control
    @property
    def subscribed_clients(self) -> int:
        """Connected clients with an active ``LMDscandata`` subscription."""
        with self._lock:
            return sum(1 for c in self._clients if c.alive and c.subscribed)

    def drop_clients(self) -> None:
        """Close every client connection (a server-side disconnect)."""
        with self._lock:
            clients, self._clients = self._clients, []
        for c in clients:
            c.alive = False
            try:
                c.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            c.sock.close()

    def corrupt_next(self, n: int = 1) -> None:
        """Flip one payload byte in each of the next ``n`` streamed telegrams."""
        self._corrupt += n

    def close(self) -> None:
        """Stop accepting, drop clients, join threads."""
        self._stop.set()
        self.drop_clients()
        self._srv.close()
        for t in self._threads:
            t.join(2.0)

    def __enter__(self) -> Lms5xxServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ scans
    def telegram(self, ranges: np.ndarray, t: float, cmd_type: str = "sSN") -> ScanTelegram:
        """The scan telegram for ``ranges`` [m] at time ``t`` (non-finite or > u16 → no echo)."""
        g = self.geometry
        r = np.asarray(ranges, dtype=np.float64)
        if r.shape != (g.n,):
            raise ValueError(f"ranges must have shape ({g.n},), got {r.shape}")
        raw = np.rint(np.where(np.isfinite(r), r, 0.0) * 1000.0 / g.scale)
        raw = np.where((raw <= 0) | (raw > 0xFFFF), 0, raw).astype(np.int64)
        us = int(round(t * 1e6)) % (1 << 32)
        return ScanTelegram(
            cmd_type=cmd_type,
            version=0,
            device_number=1,
            serial_number=0x18110550,
            telegram_counter=self.telegram_counter % 65536,
            scan_counter=self.scan_counter % 65536,
            time_since_startup_us=us,
            time_of_transmission_us=(us + 1000) % (1 << 32),
            scan_frequency=int(round(self.scan_hz * 100)),
            measurement_frequency=max(1, int(round(self.scan_hz * 360.0 / (g.step / 1e4) / 100))),
            channels16=(
                Channel("DIST1", g.scale, 0.0, g.start_angle, g.step, tuple(raw.tolist())),
            ),
        )

    def emit(self, ranges: np.ndarray, t: float) -> int:
        """Stream one scan to every subscribed client; returns how many got it."""
        self.scan_counter += 1
        tel = self.telegram(ranges, t)
        self.last_scan = tel
        if self.frozen:
            return 0
        sent = 0
        with self._lock:
            clients = [c for c in self._clients if c.alive and c.subscribed]
        for c in clients:
            frame = sopas.encode_scan(
                replace(tel, telegram_counter=self.telegram_counter % 65536), c.dialect
            )
            self.telegram_counter += 1
            if self._corrupt > 0:
                self._corrupt -= 1
                b = bytearray(frame)
                b[len(b) // 2] ^= 0x5A
                frame = bytes(b)
            if c.send(frame):
                sent += 1
                self.telegrams_sent += 1
        return sent

    # ------------------------------------------------------------------ threads
    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                sock, _ = self._srv.accept()
            except (TimeoutError, OSError):
                continue
            if self.refuse:
                sock.close()
                continue
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            client = _Client(sock)
            with self._lock:
                self._clients.append(client)
                self.connections += 1
            t = threading.Thread(target=self._serve, args=(client,), daemon=True)
            t.start()
            self._threads = [x for x in self._threads if x.is_alive()] + [t]

    def _serve(self, client: _Client) -> None:
        client.sock.settimeout(0.2)
        while client.alive and not self._stop.is_set():
            try:
                data = client.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                break
            if not data:
                break
            for msg in client.stream.feed(data):
                if client.stream.last_dialect:
                    client.dialect = client.stream.last_dialect
                if isinstance(msg, Command):
                    self._answer(client, msg)
        client.alive = False
        with self._lock:
            if client in self._clients:
                self._clients.remove(client)
        try:
            client.sock.close()
        except OSError:
            pass

    def _answer(self, client: _Client, cmd: Command) -> None:
        key = (cmd.cmd_type, cmd.name)
        if key == ("sEN", "LMDscandata") and cmd.args in ((0,), (1,)):
            client.subscribed = cmd.args == (1,)
            reply: Command | None = Command("sEA", "LMDscandata", cmd.args)
        elif key == ("sRN", "LMDscandata"):
            tel = self.last_scan
            if tel is None:
                reply = Command("sFA", "", (4,))
            else:
                client.send(sopas.encode_scan(replace(tel, cmd_type="sRA"), client.dialect))
                return
        else:
            reply = _REPLIES.get(key, Command("sFA", "", (2,)))
        client.send(sopas.encode_command(reply, client.dialect))


def geometry_for(lidar, scale: float | None = None) -> ScanGeometry:
    """The scanner layout reproducing a :class:`carnav_env.config.LidarConfig`'s beams."""
    g = ScanGeometry.from_ros(
        -0.5 * lidar.fov, lidar.angle_increment, lidar.n_beams, lidar.max_range
    )
    if scale is not None:
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale={scale!r} must be > 0")
        g = replace(g, scale=scale)
    return g
