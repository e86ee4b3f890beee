"""The whole hardware stack against the simulated plant (PROTOCOLS §7, "emulated" mode).

:class:`EmulatedVehicle` builds the :class:`~hw.emulators.plant.SimPlant`, the
scanner's TCP server on 127.0.0.1 (ephemeral port), the GX3-45 and NMEA ptys and
the fake DAQ, then the *real* drivers pointed at them, so every byte the adapter
acts on went through a socket or a pty and the production decoders.

Two ways to run it:

* **lock-step** (:func:`run_lockstep`): a :class:`hw.clock.ManualClock`; each tick
  the plant is integrated to ``t_k`` (emitting every sensor message due on the way,
  at the physics rate), the harness waits until the drivers have published what was
  emitted, then calls ``adapter.step()``. Deterministic and as fast as the CPU allows.
* **free-running** (:meth:`EmulatedVehicle.start_free_running` + ``adapter.run``): an
  emulation thread steps the plant on the clock while the adapter keeps its own
  deadlines, as on the vehicle; with a :class:`hw.clock.ScaledClock` faster than real time.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from carnav_env.config import LidarConfig
from carnav_env.scenarios import Layout
from carnav_env.validate import check, finite, integer, invalid, positive
from hw.adapter import RealTimeAdapter, SensorHub, TickRecord
from hw.clock import Clock
from hw.config import HwConfig
from hw.drivers.base import LatestSlot, RawSink
from hw.drivers.gx3_45 import Gx345Driver
from hw.drivers.lms5xx import Lms5xxDriver
from hw.drivers.nmea_gnss import NmeaGnssDriver
from hw.emulators.fake_daq import FakeDaq
from hw.emulators.gx3_45_pty import Gx345Pty, InsValues
from hw.emulators.lms5xx_server import Lms5xxServer, device_lidar
from hw.emulators.nmea_pty import NmeaPty
from hw.emulators.plant import SimPlant
from hw.protocols.sopas import DEFAULT_MODE, lms5xx_mode
from hw.safety import SafetyState


@dataclass(frozen=True)
class EmulationConfig:
    """Rates and wire settings of the emulated devices."""

    scan_hz: float | None = None
    """Scanner rate [Hz]: an LMS5xx scan frequency (25, 35, 50, 75, 100); ``None`` = 25 Hz."""
    nmea_hz: float | None = None
    """NMEA rate [Hz]; ``None`` = the decision rate (the env's GNSS: a fresh fix per decision)."""
    ahrs_hz: int = 100
    """GX3-45 AHRS and NAV base rate [Hz] (streamed at decimation 1)."""
    gps_hz: int = 4
    """GX3-45 GPS base rate [Hz]."""
    dialect: str = "B"
    """CoLa dialect the driver uses."""
    geoid_sep: float = -26.5
    """Geoid separation written by the emulated receivers [m]."""
    recv_timeout: float = 10.0
    """Scanner silence [wall s] before the driver reconnects; loose, because lock-step and
    sped-up runs have no fixed relation to wall time (staleness is judged on the clock)."""
    sync_timeout: float = 10.0
    """Lock-step: longest wait for the drivers to publish what was emitted [wall s]."""
    connect_timeout: float = 10.0
    """Longest wait for every driver to connect at start-up [wall s]."""
    scan_resolution: float = 0.1667
    """Angular resolution of the scanner's mode [deg] (0.1667, 0.25, 0.3333, 0.5, 0.6667 or
    1; with ``scan_hz`` an LMS5xx mode, see ``hw.protocols.sopas.LMS5XX_MODES``). The
    simulator ray-casts every beam of the mode over the 190° aperture."""
    dist_scale: float | None = None
    """DIST scale factor of the emulated scanner; ``None`` = 1.0 while the env's
    ``max_range`` fits 65.535 m, else dialect-aware (``hw.emulators.lms5xx_server``)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name in ("scan_hz", "nmea_hz"):
            v = getattr(self, name)
            if v is not None:
                positive(o, **{name: v})
        integer(o, "ahrs_hz", self.ahrs_hz, 1)
        integer(o, "gps_hz", self.gps_hz, 1)
        check(self.dialect in ("A", "B"), o, "dialect", self.dialect, "must be 'A' or 'B'")
        finite(o, geoid_sep=self.geoid_sep)
        positive(
            o,
            recv_timeout=self.recv_timeout,
            sync_timeout=self.sync_timeout,
            connect_timeout=self.connect_timeout,
        )
        try:
            lms5xx_mode(self.scan_hz or DEFAULT_MODE.hz, self.scan_resolution)
        except ValueError as e:
            raise invalid(o, "scan_resolution", self.scan_resolution, str(e)) from None
        if self.dist_scale is not None:
            positive(o, dist_scale=self.dist_scale)


class EmulatedVehicle:
    """Plant + protocol emulators + real drivers + fake DAQ (see the module docstring).

    Args:
        config: Hardware config (``env`` is the simulated vehicle's config; device
            addresses are replaced by the emulators' loopback port and pty paths).
        layout: The simulated world.
        clock: Shared time source (manual for lock-step).
        rng: Source of every sensor noise draw.
        emulation: Device rates.
        raw_sink: Receives every byte the drivers read.
    """

    def __init__(
        self,
        config: HwConfig,
        layout: Layout,
        clock: Clock,
        rng: np.random.Generator,
        emulation: EmulationConfig | None = None,
        raw_sink: RawSink | None = None,
    ) -> None:
        self.emu = emu = emulation or EmulationConfig()
        env = config.env
        self.clock = clock
        self.layout = layout
        self.plant = SimPlant(env, layout, rng)
        self.nmea_hz = emu.nmea_hz or env.decision_hz
        mode = lms5xx_mode(emu.scan_hz or DEFAULT_MODE.hz, emu.scan_resolution)
        self.server = Lms5xxServer(mode, max_range=env.lidar.max_range, dist_scale=emu.dist_scale)
        self._cast = (mode, device_lidar(mode, env.lidar))
        self.gx_pty = Gx345Pty(rates={"ahrs": emu.ahrs_hz, "nav": emu.ahrs_hz, "gps": emu.gps_hz})
        self.nmea_pty = NmeaPty(rate_hz=self.nmea_hz, geoid_sep=emu.geoid_sep)
        self.config = replace(
            config,
            scanner=replace(
                config.scanner,
                host="127.0.0.1",
                port=self.server.port,
                dialect=emu.dialect,
                backoff_initial=min(config.scanner.backoff_initial, 0.05),
                recv_timeout=emu.recv_timeout,
            ),
            imu=replace(config.imu, port=self.gx_pty.path),
            gnss=replace(config.gnss, port=self.nmea_pty.path),
            actuators=replace(config.actuators, backend="fake"),
        )
        c = self.config
        self.daq = FakeDaq(c.actuators, self.plant, clock)
        self.lms = Lms5xxDriver(c.scanner, clock, raw_sink)
        self.gx = Gx345Driver(
            c.imu,
            clock,
            raw_sink,
            rates={"ahrs": emu.ahrs_hz, "nav": emu.ahrs_hz, "gps": emu.gps_hz},
        )
        self.nmea = NmeaGnssDriver(c.gnss, clock, raw_sink)
        fix_slot = {"nmea": self.nmea.fix, "mip-gps": self.gx.gps_fix, "mip-nav": self.gx.nav_fix}[
            c.position_source
        ]
        self.hub = SensorHub(self.lms.scans, self.gx.imu, fix_slot, self.gx.ins)
        self._next_scan = 0.0
        watched = (self.lms.scans, self.gx.imu, self.gx.gps_fix, self.gx.nav_fix, self.nmea.fix)
        self._slots: dict[int, LatestSlot] = {id(s): s for s in watched}
        self._expect: dict[int, int] = {id(s): s.count for s in watched}
        self.sync_misses = 0
        """Lock-step waits that timed out (something emitted was never published)."""
        self._free: threading.Thread | None = None
        self._stop = threading.Event()
        self.emitted = {"scan": 0, "ahrs": 0, "gps": 0, "nav": 0, "nmea": 0}

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> EmulatedVehicle:
        """Start the drivers and wait until each has connected and configured its device.

        Raises:
            TimeoutError: if a driver did not connect within ``connect_timeout``.
        """
        for d in (self.lms, self.gx, self.nmea):
            d.start()
        deadline = time.monotonic() + self.emu.connect_timeout
        for name, d in (("lms5xx", self.lms), ("gx3_45", self.gx), ("nmea", self.nmea)):
            if not d.connected.wait(max(0.0, deadline - time.monotonic())):
                err = getattr(d, "last_error", "") or getattr(
                    getattr(d, "stats", None), "last_error", ""
                )
                raise TimeoutError(f"{name} driver did not connect: {err}")
        while self.server.subscribed_clients < 1 and time.monotonic() < deadline:
            time.sleep(0.005)
        return self

    def close(self) -> None:
        """Stop everything (threads, sockets, ptys)."""
        self._stop.set()
        if self._free is not None:
            self._free.join(2.0)
        for d in (self.lms, self.gx, self.nmea):
            d.stop()
        self.server.close()
        self.gx_pty.close()
        self.nmea_pty.close()

    def __enter__(self) -> EmulatedVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def scan_hz(self) -> float:
        """The scanner's current scan frequency [Hz] (a client may change its mode)."""
        return self.server.mode.hz

    def scan_lidar(self) -> LidarConfig:
        """The simulator lidar casting every beam of the scanner's current mode."""
        mode = self.server.mode
        if self._cast[0] != mode:
            self._cast = (mode, device_lidar(mode, self.config.env.lidar))
        return self._cast[1]

    # ------------------------------------------------------------------ emission
    def _expect_more(self, slot: LatestSlot, n: int) -> None:
        # The baseline of every slot is taken in __init__, before anything is emitted: a
        # driver may publish before this line runs, so reading slot.count here would race.
        self._expect[id(slot)] += n

    def emit_at(self, t: float) -> None:
        """Emit every sensor message due at plant time ``t`` (plant already at ``t``)."""
        p = self.plant
        fix = p.gnss()
        att = p.attitude()
        ve, vn = p.velocity_enu()
        if t + 1e-9 >= self._next_scan:
            period = 1.0 / self.scan_hz
            self._next_scan = (math.floor(t / period + 1e-6) + 1) * period
            ranges = p.scan(self.scan_lidar()).astype(np.float64)
            ranges[ranges >= self.config.env.lidar.max_range] = np.inf
            corrupt = self.server.corrupt_pending
            sent = self.server.emit(ranges, t)
            self.emitted["scan"] += 1
            if sent and not corrupt:
                self._expect_more(self.lms.scans, 1)
        values = InsValues(
            t,
            att.roll,
            att.pitch,
            att.yaw,
            fix.lat_deg,
            fix.lon_deg,
            fix.h,
            (vn, ve, 0.0),
            -p.yaw_rate(),
            self.emu.geoid_sep,
        )
        corrupt = self.gx_pty._corrupt > 0
        for kind in self.gx_pty.poll(values):
            self.emitted[kind] += 1
            if not corrupt:
                slot = {"ahrs": self.gx.imu, "gps": self.gx.gps_fix, "nav": self.gx.nav_fix}[kind]
                self._expect_more(slot, 1)
        heading = math.degrees(att.yaw) % 360.0
        course = math.degrees(math.atan2(ve, vn)) % 360.0
        corrupt = self.nmea_pty._corrupt > 0
        if self.nmea_pty.poll(
            t, fix.lat_deg, fix.lon_deg, fix.h, math.hypot(ve, vn), course, heading
        ):
            self.emitted["nmea"] += 1
            if not corrupt:
                self._expect_more(self.nmea.fix, 2 if self.nmea_pty.fix_lost else 1)

    def advance_to(self, t: float) -> None:
        """Integrate the plant to ``t`` at the physics rate, emitting on the way."""
        dt = self.config.env.physics_dt
        while self.plant.time + 0.5 * dt <= t:
            self.plant.advance_to(self.plant.time + dt)
            self.emit_at(self.plant.time)
        if self.plant.time == 0.0 and t == 0.0 and self.emitted["scan"] == 0:
            self.emit_at(0.0)

    def wait_delivered(self, timeout: float | None = None) -> bool:
        """Block until the drivers published everything emitted so far (lock-step)."""
        timeout = self.emu.sync_timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        ok = True
        for key, n in list(self._expect.items()):
            slot = self._slots[key]
            if not slot.wait_for_count(n, max(0.0, deadline - time.monotonic())):
                ok = False
                self.sync_misses += 1
                self._expect[key] = slot.count  # lost on the wire: do not wait for it again
        return ok

    def start_free_running(self) -> None:
        """Step the plant on the clock in a background thread (free-running mode)."""

        def loop() -> None:
            dt = self.config.env.physics_dt
            while not self._stop.is_set():
                nxt = self.plant.time + dt
                self.clock.sleep_until(nxt)
                self.advance_to(nxt)

        self.emit_at(0.0)
        self._free = threading.Thread(target=loop, name="emulation", daemon=True)
        self._free.start()


@dataclass
class RunResult:
    """Outcome of an emulated run."""

    reached: bool
    """The true car centre ended within the goal tolerance of the target."""
    collided: bool
    final_distance: float
    """True distance car centre → target at the end [m]."""
    sim_time: float
    """Simulated time of the run [s] (from the first tick)."""
    ticks: int
    wall_time: float
    sync_misses: int
    records: list[TickRecord]


def run_lockstep(
    adapter: RealTimeAdapter,
    vehicle: EmulatedVehicle,
    max_time: float,
    until=None,
    on_tick=None,
) -> RunResult:
    """Drive the adapter tick by tick on a manual clock (see the module docstring).

    Stops at ``max_time`` [s], on a collision, once the goal is reached and the car
    stopped, or when ``until(record)`` is true. ``on_tick(k, t)`` runs before each
    tick (fault injection).
    """
    clock = adapter.clock
    dt = adapter.dt
    wall0 = time.monotonic()
    k = 0
    while True:
        t = k * dt
        if hasattr(clock, "set"):
            clock.set(t)
        if on_tick is not None:
            on_tick(k, t)
        vehicle.advance_to(t)
        vehicle.wait_delivered()
        rec = adapter.step()
        k += 1
        if until is not None and until(rec):
            break
        if vehicle.plant.collided or t >= max_time:
            break
        if rec.goal_reached and rec.state == SafetyState.ARMED and rec.command.speed == 0.0:
            break
    return _result(adapter, vehicle, time.monotonic() - wall0)


def _result(
    adapter: RealTimeAdapter, vehicle: EmulatedVehicle, wall: float, t0: float = 0.0
) -> RunResult:
    p = vehicle.plant
    d = p.distance_to_target()
    return RunResult(
        reached=d <= adapter.config.env.goal_tolerance and not p.collided,
        collided=p.collided,
        final_distance=d,
        sim_time=p.time - t0,
        ticks=adapter.k,
        wall_time=wall,
        sync_misses=vehicle.sync_misses,
        records=list(adapter.records),
    )


def run_free(adapter: RealTimeAdapter, vehicle: EmulatedVehicle, max_time: float) -> RunResult:
    """Free-running: plant thread + the adapter's own deadline loop (``adapter.run``)."""
    wall0 = time.monotonic()
    t0 = vehicle.clock.now()
    vehicle.start_free_running()

    def done(rec: TickRecord) -> bool:
        if vehicle.plant.collided:
            return True
        return rec.goal_reached and rec.state == SafetyState.ARMED and rec.command.speed == 0.0

    adapter.run(max_time=max_time, until=done)
    return _result(adapter, vehicle, time.monotonic() - wall0, t0)
