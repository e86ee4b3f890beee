"""MicroStrain 3DM-GX3-45 serial MIP client (docs/PROTOCOLS.md §2.3–2.5, §2.7, §5.3).

Start-up (``configure``): set to idle, ping, read the AHRS/GPS/NAV base rates,
write the message formats (AHRS {04, 05, 0C, 0E}, GPS {03, 05, 0B}, NAV
{10, 01, 02, 05, 08, 0A, 0E}) with decimations for the requested rates, enable
the three streams and resume; every command must be ACKed (a NACK or silence
reopens the port). Then it publishes

* :attr:`Gx345Driver.imu`: :class:`hw.types.Imu` from 0x80 (NED Euler angles as the
  device reports them, rates and accelerations converted FRD → FLU, g → m/s²);
* :attr:`Gx345Driver.gps_fix`: :class:`hw.types.NavSatFix` from 0x81/03 + 0x81/0B;
* :attr:`Gx345Driver.nav_fix`, :attr:`Gx345Driver.ins`: the INS solution 0x82/01 and
  the filter status 0x82/10 (a fix only while the filter state is 2 and GPS is available).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import serial

from hw.clock import Clock, TickUnwrapper
from hw.config import SerialLink
from hw.drivers.base import LatestSlot, LinkError, RawSink
from hw.drivers.serial_port import SerialDevice
from hw.protocols import mip
from hw.protocols.mip import MipError, MipPacket, MipStream
from hw.types import FIX, GBAS_FIX, NO_FIX, SBAS_FIX, Imu, InsStatus, NavSatFix, Stamp

G = 9.80665
"""Standard gravity [m/s²]."""
TICK = 16e-6
"""GX3-class internal timestamp tick [s] (docs/PROTOCOLS.md §2.4, [K])."""

AHRS_FIELDS = (0x04, 0x05, 0x0C, 0x0E)
GPS_FIELDS = (0x03, 0x05, 0x0B)
NAV_FIELDS = (0x10, 0x01, 0x02, 0x05, 0x08, 0x0A, 0x0E)


@dataclass
class ImuStats:
    """Health counters of the MIP link."""

    packets: int = 0
    bad_packets: int = 0
    nacks: int = 0
    last_error: str = ""


class Gx345Driver(SerialDevice):
    """Threaded GX3-45 reader publishing attitude, GPS fix and INS solution.

    Args:
        link: Serial port settings (``configure`` runs the start-up sequence).
        clock: Time source for sample stamps.
        raw_sink: Receives every chunk of received bytes (``channel="gx3_45"``).
        rates: Requested output rates [Hz] for ``ahrs``, ``gps`` and ``nav``.
        opener: Optional port opener (tests).
    """

    channel = "gx3_45"

    def __init__(
        self,
        link: SerialLink,
        clock: Clock,
        raw_sink: RawSink | None = None,
        rates: dict[str, float] | None = None,
        opener: Callable[[SerialLink], serial.SerialBase] | None = None,
    ) -> None:
        super().__init__(link, "gx3_45-reader", opener)
        self.clock = clock
        self.raw_sink = raw_sink
        self.rates = {"ahrs": 50.0, "gps": 4.0, "nav": 50.0, **(rates or {})}
        self.imu: LatestSlot[Imu] = LatestSlot()
        self.gps_fix: LatestSlot[NavSatFix] = LatestSlot()
        self.nav_fix: LatestSlot[NavSatFix] = LatestSlot()
        self.ins: LatestSlot[InsStatus] = LatestSlot()
        self.stats = ImuStats()
        self.base_rates: dict[str, int] = {}
        self._stream = MipStream()
        self._replies: list[MipPacket] = []
        self._ticks = TickUnwrapper(32)
        self._gps = mip.GpsData()
        self._seq = {"imu": 0, "gps": 0, "nav": 0, "ins": 0}

    def now(self) -> float:
        """Host time from the injected clock."""
        return self.clock.now()

    # ------------------------------------------------------------------ start-up
    def _command(self, packet: bytes, stop: threading.Event) -> MipPacket:
        sent = mip.decode_packet(packet)
        dset, desc = sent.descriptor_set, sent.fields[0].descriptor
        self._replies.clear()
        self.write(packet)

        def acked() -> bool:
            return any(
                p.descriptor_set == dset and any(c == desc for c, _ in _safe_acks(p))
                for p in self._replies
            )

        if not self.wait_reply(acked, stop):
            raise LinkError(f"no ACK for MIP command 0x{dset:02X}/0x{desc:02X}")
        reply = next(
            p
            for p in self._replies
            if p.descriptor_set == dset and any(c == desc for c, _ in _safe_acks(p))
        )
        codes = [code for c, code in _safe_acks(reply) if c == desc]
        if codes and codes[0] != 0:
            self.stats.nacks += 1
            raise LinkError(f"MIP command 0x{dset:02X}/0x{desc:02X} NACK {codes[0]}")
        return reply

    def on_open(self, stop: threading.Event) -> None:
        """Idle, ping, formats, streams, resume (docs/PROTOCOLS.md §2.5)."""
        self._stream.reset()
        if not self.link.configure:
            return
        self._command(mip.set_idle(), stop)
        self._command(mip.ping(), stop)
        fields = {"ahrs": AHRS_FIELDS, "gps": GPS_FIELDS, "nav": NAV_FIELDS}
        for kind in ("ahrs", "gps", "nav"):
            reply = self._command(mip.get_base_rate(kind), stop)
            rate = next(
                (
                    int.from_bytes(f.data[:2], "big")
                    for f in reply.fields
                    if f.descriptor == mip.BASE_RATE_REPLY[kind] and len(f.data) >= 2
                ),
                0,
            )
            if rate <= 0:
                raise LinkError(f"no {kind} base rate in the reply")
            self.base_rates[kind] = rate
            dec = max(1, round(rate / self.rates[kind]))
            self._command(mip.message_format(kind, [(d, dec) for d in fields[kind]]), stop)
        for kind in ("ahrs", "gps", "nav"):
            self._command(mip.stream_enable(kind, True), stop)
        self._command(mip.resume(), stop)

    # ------------------------------------------------------------------ decoding
    def feed(self, data: bytes, host_time: float) -> None:
        """Process received bytes (also the replay entry point): log, decode, publish."""
        if self.raw_sink is not None:
            self.raw_sink(self.channel, host_time, data)
        for pkt in self._stream.feed(data):
            if pkt.descriptor_set not in (mip.SET_AHRS, mip.SET_GPS, mip.SET_NAV):
                self._replies.append(pkt)
                del self._replies[:-32]
                continue
            try:
                decoded = mip.decode_data(pkt)
            except MipError as exc:
                self.stats.bad_packets += 1
                self.stats.last_error = str(exc)
                continue
            self.stats.packets += 1
            if isinstance(decoded, mip.AhrsData):
                self._on_ahrs(decoded, host_time)
            elif isinstance(decoded, mip.GpsData):
                self._on_gps(decoded, host_time)
            else:
                self._on_nav(decoded, host_time)

    def _stamp(self, key: str, host_time: float, device: float | None) -> Stamp:
        seq = self._seq[key]
        self._seq[key] = seq + 1
        return Stamp(host_time, seq, device)

    def _on_ahrs(self, d: mip.AhrsData, host_time: float) -> None:
        if d.euler is None:
            return
        device = None if d.timestamp is None else self._ticks.unwrap(d.timestamp) * TICK
        gyro = (math.nan,) * 3 if d.gyro is None else (d.gyro.x, -d.gyro.y, -d.gyro.z)
        acc = (
            (math.nan,) * 3 if d.accel is None else (d.accel.x * G, -d.accel.y * G, -d.accel.z * G)
        )
        r, p, y = d.euler
        valid = all(math.isfinite(v) for v in (r, p, y))
        self.imu.publish(Imu(self._stamp("imu", host_time, device), r, p, y, gyro, acc, valid))

    def _on_gps(self, d: mip.GpsData, host_time: float) -> None:
        self._gps = mip.merge(self._gps, d)
        llh, fix = self._gps.llh, self._gps.fix
        if llh is None:
            return
        status = NO_FIX
        if fix is not None and fix.fix_type in (mip.FIX_3D, mip.FIX_2D) and llh.valid & 0x01:
            status = GBAS_FIX if fix.fix_flags & 2 else SBAS_FIX if fix.fix_flags & 1 else FIX
        ok = status != NO_FIX
        cov, ctype = (0.0,) * 9, 0
        if llh.valid & 0x18 == 0x18:
            h2, v2 = llh.h_acc**2, llh.v_acc**2
            cov, ctype = (h2, 0.0, 0.0, 0.0, h2, 0.0, 0.0, 0.0, v2), 2
        self.gps_fix.publish(
            NavSatFix(
                self._stamp("gps", host_time, None),
                status,
                llh.lat if ok else math.nan,
                llh.lon if ok else math.nan,
                llh.h_ell if ok and llh.valid & 0x02 else math.nan,
                cov,
                ctype,
                "mip-gps",
            )
        )

    def _on_nav(self, d: mip.NavData, host_time: float) -> None:
        if d.status is not None:
            self.ins.publish(
                InsStatus(self._stamp("ins", host_time, None), *d.status)  # type: ignore[arg-type]
            )
        if d.llh is None:
            return
        ins = self.ins.latest()
        ok = bool(d.llh.valid) and ins is not None and ins.valid
        cov, ctype = (0.0,) * 9, 0
        if d.pos_sigma is not None and d.pos_sigma.valid:
            sn, se, sd = d.pos_sigma.a, d.pos_sigma.b, d.pos_sigma.c
            cov, ctype = (se * se, 0.0, 0.0, 0.0, sn * sn, 0.0, 0.0, 0.0, sd * sd), 2
        self.nav_fix.publish(
            NavSatFix(
                self._stamp("nav", host_time, None),
                FIX if ok else NO_FIX,
                d.llh.lat if ok else math.nan,
                d.llh.lon if ok else math.nan,
                d.llh.h_ell if ok else math.nan,
                cov,
                ctype,
                "mip-nav",
            )
        )

    @property
    def stream_stats(self) -> mip.MipStreamStats:
        """Framing counters."""
        return self._stream.stats


def _safe_acks(packet: MipPacket) -> list[tuple[int, int]]:
    try:
        return mip.acks(packet)
    except MipError:
        return []
