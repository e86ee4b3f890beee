"""A generic NMEA GNSS receiver on a pty: GGA, RMC, VTG, HDT at a fixed rate (docs/PROTOCOLS.md §3).

Fault injection: ``fix_lost`` (GGA quality 0 with empty position fields, RMC
status ``V``, no VTG), ``frozen`` (silent), :meth:`corrupt_next`.
"""

from __future__ import annotations

import datetime as dt
import math

from hw.emulators.pty_device import PtyDevice
from hw.protocols import nmea


class NmeaPty(PtyDevice):
    """The emulated receiver.

    Args:
        rate_hz: Output rate of each sentence group [Hz].
        date: UTC date written into RMC.
        day_offset: UTC time of day at emulation time 0 [s].
        geoid_sep: Geoid separation written into GGA [m] (MSL = ellipsoidal − this).
    """

    def __init__(
        self,
        rate_hz: float = 10.0,
        date: dt.date = dt.date(2026, 12, 12),
        day_offset: float = 3 * 3600.0,
        geoid_sep: float = -26.5,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"NmeaPty rate_hz={rate_hz!r} must be > 0")
        self.rate_hz = rate_hz
        self.date = date
        self.day_offset = day_offset
        self.geoid_sep = geoid_sep
        self.fix_lost = False
        self._next = 0.0
        super().__init__("nmea-pty")

    def due(self, t: float) -> bool:
        """Whether a sentence group is due at ``t`` (advances the schedule)."""
        if t + 1e-9 < self._next:
            return False
        p = 1.0 / self.rate_hz
        self._next = (math.floor(t / p + 1e-6) + 1) * p
        return True

    def sentences(
        self,
        t: float,
        lat: float,
        lon: float,
        h: float,
        speed: float,
        course_deg: float,
        heading_deg: float,
    ) -> bytes:
        """The GGA/RMC/VTG/HDT group for one epoch."""
        tod = self.day_offset + t
        if self.fix_lost:
            return (
                nmea.build_gga(tod, math.nan, math.nan, 0, 0)
                + nmea.build_rmc(tod, self.date, math.nan, math.nan, False)
                + nmea.build_hdt(heading_deg)
            )
        return (
            nmea.build_gga(tod, lat, lon, 1, 9, 0.9, h - self.geoid_sep, self.geoid_sep)
            + nmea.build_rmc(tod, self.date, lat, lon, True, speed, course_deg)
            + nmea.build_vtg(course_deg, speed)
            + nmea.build_hdt(heading_deg)
        )

    def poll(
        self,
        t: float,
        lat: float,
        lon: float,
        h: float,
        speed: float = 0.0,
        course_deg: float = 0.0,
        heading_deg: float = 0.0,
    ) -> bool:
        """Emit one group if due at ``t``; returns whether a fix (GGA) was sent."""
        if not self.due(t):
            return False
        if not self.frozen:
            self.write(self.sentences(t, lat, lon, h, speed, course_deg, heading_deg))
            return True
        return False
