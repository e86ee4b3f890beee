"""A loopback TCP server that answers like an LMS5xx, in CoLa A and CoLa B (docs/PROTOCOLS.md §1).

It binds only to a loopback address (127.0.0.1 by default, port 0 = ephemeral) and
answers, in the dialect of each request, what a real LMS5xx answers SICK's own
driver (sick_scan_xd; the sequence of §1.4a), with the device's reply layouts
(:data:`hw.protocols.sopas.COMMAND_ARGS`):

* login (``SetAccessMode`` → ``sAN … 1``, 0 for a wrong password), ``Run`` (→ 1,
  and logs out), ``LMCstartmeas``/``LMCstopmeas`` (→ 0), ``mLMPsetscancfg`` (picks
  an LMS5xx mode), ``mEEwriteall``;
* the variables ``SCdevicestate``, ``FirmwareVersion``, ``DeviceIdent``,
  ``SerialNumber``, ``LocationName``, ``ODoprh``, ``ODpwrc``, ``EIHstCola``,
  ``LMPscancfg``, ``LMPoutputRange`` and ``LMDscandatacfg`` (read and write),
  ``FREchoFilter``, ``LIDinputstate`` and the evaluation fields ``field000`` …
  ``field029`` (not configured: one u8 0, as the captured LMS511 answers);
* the events ``LMDscandata``, ``LFErec``, ``LIDoutputstate``, ``LIDinputstate``
  (acknowledged; only scans are streamed);
* ``sFA`` as the device uses it: 1 method access denied and 10 variable write
  access denied before login, 2 unknown method, 3 unknown variable, 15 unknown
  event, 5 invalid data (a parameter out of range, or one that does not decode),
  12 a command type a device does not take, 4 a poll before the first scan.

Scans: :meth:`Lms5xxServer.emit` takes the ranges of every beam of the current
scan mode (:class:`hw.protocols.sopas.ScanMode`, default 25 Hz at 0.1667°: 1 141
beams from −5° to 185°) and streams ``sSN LMDscandata`` to subscribed clients. The
telegram carries the beams of the output range (``LMPoutputRange``), the channels
``LMDscandatacfg`` asks for (DIST of each selected echo: the simulator has one echo
per beam, so echoes 2–5 read 0 = none; 8-bit RSSI when remission is on; the time
block when time is on; every n-th scan), the device's integer serial number and
its measurement frequency. Settings take effect at once (a real device applies some
on ``Run``).

DIST scale factor: 1.0 whenever the configured ``max_range`` fits a u16 in mm
(65.535 m), as the real LMS511 sends. Beyond that it depends on the dialect: CoLa B
uses the smallest integer factor that covers ``max_range`` (2.0 for 80 m), which
every CoLa B parser applies (sick_scan_xd's and this package's); CoLa A keeps 1.0
because sick_scan_xd's CoLa A parser ignores the factor (2.0 would halve every range
for it), so a CoLa A return beyond 65.535 m is sent as "no echo".

Fault injection: :meth:`drop_clients` (server-side disconnect), ``refuse`` (accept
and close at once, a scanner that is off-line), ``frozen`` (connected but silent),
:meth:`corrupt_next` (flip a byte in the next telegrams).
"""

from __future__ import annotations

import collections
import datetime as dt
import ipaddress
import math
import socket
import threading
from dataclasses import dataclass, field, replace

import numpy as np

from carnav_env.config import LidarConfig
from hw.protocols import sopas
from hw.protocols.sopas import (
    DEFAULT_MODE,
    LMS5XX_MODES,
    Channel,
    Command,
    Frame,
    ScanGeometry,
    ScanMode,
    ScanTelegram,
    SopasError,
    SopasStream,
)

U16_RANGE_M = 65.535
"""Longest range a u16 holds in mm at scale factor 1.0 [m]."""

PASSWORDS = {3: 0xF4724744, 4: 0x81BE23AA}
"""``SetAccessMode`` user levels and password hashes: authorized client, service."""

DEFAULT_SCANDATACFG = (1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1)
"""``LMDscandatacfg`` before a client writes it: echo 1, no remission, no name,
comment or time, every scan."""

_REQUESTS = frozenset({"sRN", "sWN", "sMN", "sEN"})
_WRITABLE = frozenset(
    {"LocationName", "EIHstCola", "LMPoutputRange", "LMDscandatacfg", "FREchoFilter"}
)
_PROTECTED_METHODS = frozenset({"LMCstartmeas", "LMCstopmeas", "mLMPsetscancfg", "mEEwriteall"})
_EVENTS = frozenset({"LMDscandata", "LFErec", "LIDoutputstate", "LIDinputstate"})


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


@dataclass(frozen=True)
class DeviceInfo:
    """What the emulated scanner says about itself (in the formats of a real LMS511)."""

    name: str = "LMS511-10100 PRO"
    """``DeviceIdent`` name."""
    version: str = "V1.80"
    """``DeviceIdent`` version."""
    firmware: str = "V1.80    "
    """``FirmwareVersion`` (the LMS511 pads it to 9 characters)."""
    serial: int = 18110550
    """Serial number: a u32 in each scan telegram, its decimal digits in ``SerialNumber``."""
    location: str = "carnav emulator"
    """``LocationName`` at power-up (a FlexString; may hold spaces)."""
    operating_hours: int = 1195
    """``ODoprh`` [0.1 h]."""
    power_on_count: int = 99
    """``ODpwrc``."""
    remission: int = 200
    """8-bit RSSI of a beam with an echo (0 without)."""


@dataclass
class Exchange:
    """One request the server answered (for tests and diagnostics)."""

    dialect: str
    request: str
    """``"<type> <name>"`` of the request, or the undecodable payload's start."""
    reply: str
    """Reply command type (``sFA`` for errors)."""
    error: int = 0
    """``sFA`` code (0 = none)."""


@dataclass(eq=False)
class _Client:
    sock: socket.socket
    stream: SopasStream = field(default_factory=lambda: SopasStream(None, decode=False))
    dialect: sopas.Dialect = "B"
    subscribed: bool = False
    events: set[str] = field(default_factory=set)
    authorized: bool = False
    sent: int = 0
    """Scan telegrams sent to this client."""
    alive: bool = True
    lock: threading.Lock = field(default_factory=threading.Lock)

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
        mode: The scan mode (an LMS5xx mode, see :data:`hw.protocols.sopas.LMS5XX_MODES`),
            or a fixed :class:`~hw.protocols.sopas.ScanGeometry` (a layout no LMS5xx
            has, kept for tests: its beams and DIST scale in both dialects, no modes).
        host: Loopback address to bind.
        port: TCP port (0 = pick a free one; see :attr:`port`).
        scan_hz: Scan frequency of a fixed geometry [Hz] (a mode brings its own).
        max_range: Longest range the simulator reports [m]; sets the DIST scale.
        dist_scale: Force this DIST scale factor in both dialects (``None`` = as above).
        device: Identity strings and counters.

    Raises:
        ValueError: a non-loopback host, a bad scale, or ``scan_hz`` contradicting the mode.
    """

    def __init__(
        self,
        mode: ScanMode | ScanGeometry = DEFAULT_MODE,
        host: str = "127.0.0.1",
        port: int = 0,
        scan_hz: float | None = None,
        *,
        max_range: float = U16_RANGE_M,
        dist_scale: float | None = None,
        device: DeviceInfo | None = None,
    ) -> None:
        check_loopback(host)
        if dist_scale is not None and not (math.isfinite(dist_scale) and dist_scale > 0):
            raise ValueError(f"dist_scale={dist_scale!r} must be > 0")
        self.fixed_modes = isinstance(mode, ScanGeometry)
        """A fixed geometry: ``mLMPsetscancfg`` cannot change it."""
        if isinstance(mode, ScanGeometry):
            g = mode
            hz = 25.0 if scan_hz is None else scan_hz
            mode = ScanMode(
                round(hz * 100), g.step, g.start_angle, g.start_angle + g.step * (g.n - 1)
            )
            dist_scale = g.scale if dist_scale is None else dist_scale
        elif scan_hz is not None and abs(scan_hz - mode.hz) > 1e-9:
            raise ValueError(f"scan_hz={scan_hz!r} contradicts the {mode.hz} Hz mode")
        self.device = device or DeviceInfo()
        self.max_range = max_range
        self.dist_scale = dist_scale
        self._lock = threading.Lock()
        self.mode: ScanMode = mode
        self.window: tuple[int, int] = (0, mode.n - 1)
        """First and last beam of the output range (``LMPoutputRange``)."""
        self.scandatacfg: tuple[int, ...] = DEFAULT_SCANDATACFG
        self.echo_filter = 2
        """``FREchoFilter``: 0 first, 1 all, 2 last echo."""
        self.host_cola = 1
        """``EIHstCola`` (recorded; the server answers each request in its own dialect)."""
        self.location = self.device.location
        self.exchanges: collections.deque[Exchange] = collections.deque(maxlen=4096)
        """The last requests answered, oldest first."""
        self._srv = socket.create_server((host, port))
        self._srv.settimeout(0.1)
        self.host, self.port = self._srv.getsockname()[:2]
        self._clients: list[_Client] = []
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
        self._last: tuple[np.ndarray, float] | None = None
        t = threading.Thread(target=self._accept_loop, name="lms5xx-server", daemon=True)
        t.start()
        self._threads.append(t)

    # ------------------------------------------------------------------ control
    @property
    def subscribed_clients(self) -> int:
        """Connected clients with an active ``LMDscandata`` subscription."""
        with self._lock:
            return sum(1 for c in self._clients if c.alive and c.subscribed)

    @property
    def last_scan(self) -> ScanTelegram | None:
        """The telegram of the last emitted scan, as a CoLa B client gets it."""
        last = self._last
        return None if last is None else self.telegram(last[0], last[1])

    @property
    def sent_per_client(self) -> list[int]:
        """Scan telegrams sent to each connected client, in the order they connected."""
        with self._lock:
            return [c.sent for c in self._clients if c.alive]

    @property
    def corrupt_pending(self) -> bool:
        """Whether the next streamed telegram will be corrupted."""
        return self._corrupt > 0

    @property
    def geometry(self) -> ScanGeometry:
        """The layout of the scans sent now, with the CoLa B scale factor."""
        return self.mode.geometry(*self.window, self.scale_for("B"))

    def scale_for(self, dialect: sopas.Dialect) -> float:
        """The DIST scale factor sent to a client of this dialect (module docstring)."""
        if self.dist_scale is not None:
            return self.dist_scale
        if self.max_range <= U16_RANGE_M or dialect == "A":
            return 1.0
        return float(math.ceil(self.max_range / U16_RANGE_M))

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
    def telegram(
        self, ranges: np.ndarray, t: float, cmd_type: str = "sSN", dialect: sopas.Dialect = "B"
    ) -> ScanTelegram:
        """The scan telegram for ``ranges`` [m] of every beam of the mode, at time ``t`` [s].

        A non-finite range, or one the u16 cannot hold at the dialect's scale, is sent
        as 0 (no echo).

        Raises:
            ValueError: ``ranges`` not of the mode's beam count.
        """
        mode, (i0, i1), cfg = self.mode, self.window, self.scandatacfg
        r = np.asarray(ranges, dtype=np.float64)
        if r.shape != (mode.n,):
            raise ValueError(f"ranges must have shape ({mode.n},), got {r.shape}")
        scale = self.scale_for(dialect)
        g = mode.geometry(i0, i1, scale)
        r = r[i0 : i1 + 1]
        raw = np.rint(np.where(np.isfinite(r), r, 0.0) * 1000.0 / scale)
        raw = np.where((raw <= 0) | (raw > 0xFFFF), 0, raw).astype(np.int64)
        echoes = [e for e in range(1, 6) if cfg[0] >> (e - 1) & 1] or [1]
        if self.echo_filter != 1:
            echoes = echoes[:1]  # first or last echo: one channel
        zeros = np.zeros_like(raw)
        dist = tuple(
            Channel(
                f"DIST{e}",
                scale,
                0.0,
                g.start_angle,
                g.step,
                tuple((raw if e == 1 else zeros).tolist()),
            )
            for e in echoes
        )
        rssi: tuple[Channel, ...] = ()
        if cfg[2]:
            hit = np.where(raw > 0, self.device.remission, 0).tolist()
            rssi = tuple(
                Channel(
                    f"RSSI{e}",
                    1.0,
                    0.0,
                    g.start_angle,
                    g.step,
                    tuple(hit if e == 1 else zeros.tolist()),
                )
                for e in echoes
            )
        us = int(round(t * 1e6)) % (1 << 32)
        stamp = None
        if cfg[10]:
            d = dt.datetime(1970, 1, 1) + dt.timedelta(microseconds=round(t * 1e6))
            stamp = (d.year, d.month, d.day, d.hour, d.minute, d.second, d.microsecond)
        return ScanTelegram(
            cmd_type=cmd_type,
            version=0,
            device_number=1,
            serial_number=self.device.serial,
            telegram_counter=self.telegram_counter % 65536,
            scan_counter=self.scan_counter % 65536,
            time_since_startup_us=us,
            time_of_transmission_us=(us + 1000) % (1 << 32),
            scan_frequency=mode.frequency,
            measurement_frequency=mode.measurement_frequency,
            channels16=dist,
            channels8=rssi,
            position=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0) if cfg[7] else None,
            name=self.location if cfg[8] else None,
            comment="" if cfg[9] else None,
            timestamp=stamp,
        )

    def emit(self, ranges: np.ndarray, t: float) -> int:
        """Stream one scan to every subscribed client; returns how many got it.

        Args:
            ranges: Range of every beam of :attr:`mode` [m] (no echo: ``inf``).
            t: Time of the scan [s] (the device's µs counter).
        """
        with self._lock:
            self.scan_counter += 1
            r = np.array(ranges, dtype=np.float64)
            if r.shape != (self.mode.n,):
                raise ValueError(f"ranges must have shape ({self.mode.n},), got {r.shape}")
            self._last = (r, t)
            interval = max(1, self.scandatacfg[11])
            clients = [c for c in self._clients if c.alive and c.subscribed]
            tels = {d: self.telegram(r, t, dialect=d) for d in {c.dialect for c in clients}}
        if self.frozen or (self.scan_counter - 1) % interval:
            return 0
        sent = 0
        for c in clients:
            with self._lock:
                counter = self.telegram_counter % 65536
                self.telegram_counter += 1
            frame = sopas.encode_scan(replace(tels[c.dialect], telegram_counter=counter), c.dialect)
            if self._corrupt > 0:
                self._corrupt -= 1
                b = bytearray(frame)
                b[len(b) // 2] ^= 0x5A
                frame = bytes(b)
            if c.send(frame):
                sent += 1
                c.sent += 1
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
            for frame in client.stream.feed(data):
                if isinstance(frame, Frame):
                    client.dialect = frame.dialect
                    self._answer(client, frame)
        client.alive = False
        with self._lock:
            if client in self._clients:
                self._clients.remove(client)
        try:
            client.sock.close()
        except OSError:
            pass

    # ------------------------------------------------------------------ requests
    def _answer(self, client: _Client, frame: Frame) -> None:
        head = frame.payload[:40].split(b" ")[:2]
        label = b" ".join(head).decode("latin-1")
        try:
            msg = sopas.decode_payload(frame.payload, frame.dialect)
        except SopasError:
            code = 5 if frame.payload[:3].decode("latin-1") in _REQUESTS else 12
            reply: Command | bytes = Command("sFA", "", (code,))
        else:
            if isinstance(msg, ScanTelegram) or msg.cmd_type not in _REQUESTS:
                reply = Command("sFA", "", (12,))
            else:
                with self._lock:
                    reply = self._reply(client, msg, frame.dialect)
        if isinstance(reply, Command):
            code = reply.args[0] if reply.is_error else 0
            self.exchanges.append(Exchange(frame.dialect, label, reply.cmd_type, int(code)))
            client.send(sopas.encode_command(reply, frame.dialect))
        else:
            self.exchanges.append(Exchange(frame.dialect, label, "sRA"))
            client.send(reply)

    def _reply(self, client: _Client, cmd: Command, dialect: sopas.Dialect) -> Command | bytes:
        kind, name = cmd.cmd_type, cmd.name
        known = (kind, name) in sopas.COMMAND_ARGS
        if kind == "sRN" and name == "LMDscandata":
            if self._last is None:
                return Command("sFA", "", (4,))
            r, t = self._last
            return sopas.encode_scan(self.telegram(r, t, "sRA", dialect), dialect)
        if kind == "sMN":
            return self._method(client, cmd) if known else Command("sFA", "", (2,))
        if kind == "sEN":
            if name not in _EVENTS:
                return Command("sFA", "", (15,))
            if cmd.args not in ((0,), (1,)):
                return Command("sFA", "", (5,))
            if name == "LMDscandata":
                client.subscribed = cmd.args == (1,)
            elif cmd.args == (1,):
                client.events.add(name)
            else:
                client.events.discard(name)
            return Command("sEA", name, cmd.args)
        if not known:
            return Command("sFA", "", (3,))
        if kind == "sRN":
            return Command("sRA", name, self._read(name))
        if not client.authorized or name not in _WRITABLE:
            return Command("sFA", "", (10,))
        return self._write(cmd)

    def _method(self, client: _Client, cmd: Command) -> Command:
        name = cmd.name
        if name == "SetAccessMode":
            level, password = cmd.args
            client.authorized = PASSWORDS.get(level) == password  # type: ignore[arg-type]
            return Command("sAN", name, (int(client.authorized),))
        if name == "Run":
            client.authorized = False  # Run leaves the user level
            return Command("sAN", name, (1,))
        if not client.authorized:
            return Command("sFA", "", (1,))
        if name == "mLMPsetscancfg":
            return Command("sAN", name, self._set_scan_config(*cmd.args))  # type: ignore[arg-type]
        return Command("sAN", name, (1,) if name == "mEEwriteall" else (0,))

    def _set_scan_config(self, freq: int, sectors: int, res: int, start: int, stop: int):
        """``mLMPsetscancfg``: status (0 ok, 1 frequency, 2 resolution, 5 other), config.

        Returns the status and the configuration in force. The LMS500 takes no
        start/stop angle here (its manual says so); the output range resets to the
        whole aperture.
        """
        status = 0
        if self.fixed_modes or sectors != 1:
            status = 5
        elif all(m.frequency != freq for m in LMS5XX_MODES):
            status = 1
        else:
            match = [m for m in LMS5XX_MODES if (m.frequency, m.resolution) == (freq, res)]
            if match:
                self.mode, self.window = match[0], (0, match[0].n - 1)
            else:
                status = 2
        m = self.mode
        return (status, m.frequency, 1, m.resolution, m.start, m.stop)

    def _read(self, name: str) -> tuple[int | str, ...]:
        info, m, (i0, i1) = self.device, self.mode, self.window
        if name.startswith("field"):
            return (0,)  # evaluation field not configured
        values: dict[str, tuple[int | str, ...]] = {
            "SCdevicestate": (1,),  # 0 busy, 1 ready, 2 error
            "FirmwareVersion": (info.firmware,),
            "DeviceIdent": (info.name, info.version),
            "SerialNumber": (str(info.serial),),
            "LocationName": (self.location,),
            "ODoprh": (info.operating_hours,),
            "ODpwrc": (info.power_on_count,),
            "EIHstCola": (self.host_cola,),
            "LMPoutputRange": (1, m.resolution, round(m.beam_angle(i0)), round(m.beam_angle(i1))),
            "LMPscancfg": (m.frequency, 1, m.resolution, m.start, m.stop),
            "LMDscandatacfg": self.scandatacfg,
            "FREchoFilter": (self.echo_filter,),
        }
        if name == "LIDinputstate":
            t = 0.0 if self._last is None else self._last[1]
            d = dt.datetime(1970, 1, 1) + dt.timedelta(microseconds=round(t * 1e6))
            counter = round(t * 1e6) % (1 << 32)
            return (
                0,
                counter,
                0,
                0,
                0,
                0,
                1,
                d.year,
                d.month,
                d.day,
                d.hour,
                d.minute,
                d.second,
                d.microsecond,
            )
        return values[name]

    def _write(self, cmd: Command) -> Command:
        name, args = cmd.name, cmd.args
        ok = True
        if name == "LMPoutputRange":
            count, step, start, stop = args
            try:
                window = self.mode.window(start, stop)  # type: ignore[arg-type]
            except ValueError:
                ok = False
            else:
                ok = count == 1 and step == self.mode.resolution
                if ok:
                    self.window = window
        elif name == "LMDscandatacfg":
            ok = args[11] >= 1  # type: ignore[operator]
            if ok:
                self.scandatacfg = tuple(int(v) for v in args)  # type: ignore[arg-type]
        elif name == "FREchoFilter":
            ok = args[0] in (0, 1, 2)
            if ok:
                self.echo_filter = int(args[0])  # type: ignore[arg-type]
        elif name == "EIHstCola":
            ok = args[0] in (0, 1)
            if ok:
                self.host_cola = int(args[0])  # type: ignore[arg-type]
        elif name == "LocationName":
            self.location = str(args[0])
        return Command("sWA", name) if ok else Command("sFA", "", (5,))


def device_lidar(mode: ScanMode, lidar: LidarConfig) -> LidarConfig:
    """The simulator lidar that ray-casts every beam of a scan mode.

    The mode's beams, −5° … 185° in scanner angles, are −95° … +95° about the
    vehicle's heading: the same symmetric fan as ``LidarConfig``'s, with ``n`` beams.
    Where the env's own beams lie on the mode's grid (the default 181 beams at 1°
    over 180° lie on every 6th beam of the 0.1667° grid) the adapter reads back the
    env's rays exactly; elsewhere its nearest-beam resampling is off by at most half
    the mode's step.

    Raises:
        ValueError: a mode whose aperture is not symmetric about straight ahead.
    """
    if mode.start + mode.stop != 1_800_000:
        raise ValueError(f"mode {mode} is not symmetric about 90° (straight ahead)")
    fov = math.radians((mode.stop - mode.start) / 1e4)
    return replace(lidar, n_beams=mode.n, fov=fov)


def geometry_for(lidar: LidarConfig, scale: float | None = None) -> ScanGeometry:
    """A fixed layout reproducing a :class:`carnav_env.config.LidarConfig`'s beams one to one.

    Not an LMS5xx mode (the env's default, 181 beams at 1° over 180°, is none); for
    tests and benchmarks that want the env's beams on the wire.
    """
    g = ScanGeometry.from_ros(
        -0.5 * lidar.fov, lidar.angle_increment, lidar.n_beams, lidar.max_range
    )
    if scale is not None:
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale={scale!r} must be > 0")
        g = replace(g, scale=scale)
    return g
