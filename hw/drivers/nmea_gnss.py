"""Generic NMEA 0183 GNSS receiver over serial (docs/PROTOCOLS.md §3, §5.3).

Publishes a :class:`hw.types.NavSatFix` for every GGA (status from the fix
quality: 0 → NO_FIX, 1 → FIX, 2/4/5 → GBAS_FIX, anything else NO_FIX; altitude =
MSL + geoid separation, the ellipsoidal height), and a NO_FIX sample for an RMC
with status ``V``. RMC/VTG speed and course and HDT heading go to
:attr:`NmeaGnssDriver.velocity` and :attr:`NmeaGnssDriver.heading`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import serial

from hw.clock import Clock
from hw.config import SerialLink
from hw.drivers.base import LatestSlot, RawSink
from hw.drivers.serial_port import SerialDevice
from hw.protocols.nmea import GgaFix, HdtHeading, NmeaStream, RmcFix, VtgVelocity
from hw.types import FIX, GBAS_FIX, NO_FIX, NavSatFix, Stamp

_QUALITY_STATUS = {1: FIX, 2: GBAS_FIX, 4: GBAS_FIX, 5: GBAS_FIX}
UERE = 5.0
"""User-equivalent range error used to turn HDOP into a covariance [m] ([K])."""


@dataclass(frozen=True)
class GroundVelocity:
    """Speed over ground [m/s] and course over ground [deg true]."""

    stamp: Stamp
    speed: float
    course_deg: float


@dataclass(frozen=True)
class Heading:
    """True heading [deg] (HDT)."""

    stamp: Stamp
    heading_deg: float


class NmeaGnssDriver(SerialDevice):
    """Threaded NMEA reader publishing the latest fix, ground velocity and heading.

    Args:
        link: Serial port settings.
        clock: Time source for sample stamps.
        raw_sink: Receives every chunk of received bytes (``channel="nmea"``).
        opener: Optional port opener (tests).
    """

    channel = "nmea"

    def __init__(
        self,
        link: SerialLink,
        clock: Clock,
        raw_sink: RawSink | None = None,
        opener: Callable[[SerialLink], serial.SerialBase] | None = None,
    ) -> None:
        super().__init__(link, "nmea-reader", opener)
        self.clock = clock
        self.raw_sink = raw_sink
        self.fix: LatestSlot[NavSatFix] = LatestSlot()
        self.velocity: LatestSlot[GroundVelocity] = LatestSlot()
        self.heading: LatestSlot[Heading] = LatestSlot()
        self._stream = NmeaStream()
        self._seq = 0

    def now(self) -> float:
        """Host time from the injected clock."""
        return self.clock.now()

    def on_open(self, stop) -> None:
        """Nothing to configure: a receiver streams on its own."""
        self._stream.reset()

    def feed(self, data: bytes, host_time: float) -> None:
        """Process received bytes (also the replay entry point): log, decode, publish."""
        if self.raw_sink is not None:
            self.raw_sink(self.channel, host_time, data)
        for msg in self._stream.feed(data):
            if isinstance(msg, GgaFix):
                self._on_gga(msg, host_time)
            elif isinstance(msg, RmcFix):
                if not msg.valid:
                    self.fix.publish(
                        NavSatFix(
                            self._stamp(host_time, None),
                            NO_FIX,
                            math.nan,
                            math.nan,
                            math.nan,
                            source="nmea",
                        )
                    )
                elif msg.speed_mps is not None and msg.course_deg is not None:
                    self.velocity.publish(
                        GroundVelocity(self._stamp(host_time, None), msg.speed_mps, msg.course_deg)
                    )
            elif isinstance(msg, VtgVelocity):
                if msg.speed_mps is not None and msg.course_deg is not None:
                    self.velocity.publish(
                        GroundVelocity(self._stamp(host_time, None), msg.speed_mps, msg.course_deg)
                    )
            elif isinstance(msg, HdtHeading) and msg.heading_deg is not None:
                self.heading.publish(Heading(self._stamp(host_time, None), msg.heading_deg))

    def _stamp(self, host_time: float, device: float | None) -> Stamp:
        self._seq += 1
        return Stamp(host_time, self._seq - 1, device)

    def _on_gga(self, msg: GgaFix, host_time: float) -> None:
        status = _QUALITY_STATUS.get(msg.quality, NO_FIX) if msg.has_fix else NO_FIX
        ok = status != NO_FIX
        device = None
        if msg.time is not None:
            t = msg.time
            device = t.hour * 3600 + t.minute * 60 + t.second + t.microsecond * 1e-6
        alt = msg.alt_ellipsoid
        cov, ctype = (0.0,) * 9, 0
        if ok and msg.hdop is not None:
            h2 = (msg.hdop * UERE) ** 2
            cov, ctype = (h2, 0.0, 0.0, 0.0, h2, 0.0, 0.0, 0.0, 4 * h2), 1
        self.fix.publish(
            NavSatFix(
                self._stamp(host_time, device),
                status,
                msg.lat if ok else math.nan,  # type: ignore[arg-type]
                msg.lon if ok else math.nan,  # type: ignore[arg-type]
                alt if ok and alt is not None else math.nan,
                cov,
                ctype,
                "nmea",
            )
        )

    @property
    def stream_stats(self):
        """Line and error counters."""
        return self._stream.stats
