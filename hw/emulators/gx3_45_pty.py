"""A 3DM-GX3-45 on a pty: answers MIP commands, streams AHRS/GPS/NAV packets (docs/PROTOCOLS.md §2).

Commands: ping, idle (stops streaming), resume, get base rate (replies with the
0x83/0x84/0x8A rate field), message format (stores the decimation), stream
enable, poll, filter initialise and communication mode are ACKed; unknown
commands are NACKed (code 3). Like a device powered up with saved settings it
streams from the start unless told to idle.

:meth:`Gx345Pty.poll` emits every packet due up to time ``t`` from the values the
hub passes in (attitude in NED Euler angles, geodetic fix, NED velocity).
Fault injection: ``frozen`` (silent), ``fix_lost`` (GPS fix type "none", NAV
"GPS unavailable"), :meth:`corrupt_next`.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from hw.emulators.pty_device import PtyDevice
from hw.protocols import mip
from hw.protocols.mip import MipField, MipStream

BASE_RATES = {"ahrs": 100, "gps": 4, "nav": 100}
"""Base rates of the emulated device [Hz] (docs/PROTOCOLS.md §2.3)."""


@dataclass(frozen=True)
class InsValues:
    """One instant of the values the emulated INS reports."""

    t: float
    """Time [s]."""
    roll: float
    pitch: float
    yaw: float
    """NED Euler angles [rad]."""
    lat: float
    lon: float
    h: float
    """Geodetic position of the antenna [deg, deg, m ellipsoidal]."""
    vel_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Velocity [m/s] north, east, down."""
    yaw_rate: float = 0.0
    """Body rate about the down axis [rad/s]."""
    geoid_sep: float = 0.0
    """Geoid separation [m] (MSL height = h − this)."""


class Gx345Pty(PtyDevice):
    """The emulated GX3-45.

    Args:
        rates: Base rates [Hz] for ``ahrs``, ``gps`` and ``nav``.
        autostart: Stream at power-up (saved settings) with decimation 1.
    """

    def __init__(self, rates: dict[str, int] | None = None, autostart: bool = True) -> None:
        self.base_rates = {**BASE_RATES, **(rates or {})}
        self.decimation = {"ahrs": 1, "gps": 1, "nav": 1}
        self.enabled = {"ahrs": True, "gps": True, "nav": True}
        self.streaming = autostart
        self.fix_lost = False
        self.commands_seen: list[tuple[int, int]] = []
        self._parser = MipStream()
        self._next = {k: 0.0 for k in self.base_rates}
        self._ticks = 0
        super().__init__("gx3_45-pty")

    # ------------------------------------------------------------------ commands
    def on_bytes(self, data: bytes) -> None:
        """Answer every complete command packet."""
        for pkt in self._parser.feed(data):
            for f in pkt.fields:
                self.commands_seen.append((pkt.descriptor_set, f.descriptor))
                self.write(self._answer(pkt.descriptor_set, f))

    def _answer(self, dset: int, f: MipField) -> bytes:
        desc = f.descriptor
        if dset == mip.SET_BASE and desc in (mip.CMD_PING, mip.CMD_IDLE, mip.CMD_RESUME):
            if desc == mip.CMD_IDLE:
                self.streaming = False
            elif desc == mip.CMD_RESUME:
                self.streaming = True
            return mip.ack(dset, desc)
        if dset == mip.SET_3DM:
            for kind, cmd in mip.CMD_BASE_RATE.items():
                if desc == cmd:
                    rate = MipField(
                        mip.BASE_RATE_REPLY[kind], struct.pack(">H", self.base_rates[kind])
                    )
                    return mip.ack(dset, desc, 0, (rate,))
            for kind, cmd in mip.CMD_FORMAT.items():
                if desc == cmd:
                    if len(f.data) < 2 or len(f.data) != 2 + 3 * f.data[1]:
                        return mip.ack(dset, desc, 3)
                    decs = [
                        int.from_bytes(f.data[3 + 3 * i : 5 + 3 * i], "big")
                        for i in range(f.data[1])
                    ]
                    if f.data[0] == 1 and decs:
                        self.decimation[kind] = max(1, min(decs))
                    return mip.ack(dset, desc)
            if desc == mip.CMD_STREAM and len(f.data) == 3:
                for kind, sid in mip.STREAM_ID.items():
                    if sid == f.data[1]:
                        self.enabled[kind] = bool(f.data[2])
                        return mip.ack(dset, desc)
            if desc in mip.CMD_POLL.values() or desc == 0x64:
                return mip.ack(dset, desc)
        if (dset, desc) in ((mip.SET_FILTER_CMD, 0x04), (mip.SET_SYSTEM, 0x10)):
            return mip.ack(dset, desc)
        return mip.ack(dset, desc, 3)

    # ------------------------------------------------------------------ streaming
    def period(self, kind: str) -> float:
        """Output period of a stream [s]."""
        return self.decimation[kind] / self.base_rates[kind]

    def due(self, kind: str, t: float) -> bool:
        """Whether a packet of ``kind`` is due at time ``t`` (advances the schedule)."""
        if t + 1e-9 < self._next[kind]:
            return False
        p = self.period(kind)
        self._next[kind] = (math.floor(t / p + 1e-6) + 1) * p
        return True

    def emit_ahrs(self, v: InsValues) -> None:
        """One 0x80 packet: accel, gyro, Euler, timestamp."""
        ticks = int(round(v.t / 16e-6)) % (1 << 32)
        data = mip.AhrsData(
            accel=mip.Vec3(0.0, 0.0, -1.0),
            gyro=mip.Vec3(0.0, 0.0, v.yaw_rate),
            euler=mip.Euler(v.roll, v.pitch, v.yaw),
            timestamp=ticks,
        )
        self._send(mip.encode_data(data))

    def emit_gps(self, v: InsValues) -> None:
        """One 0x81 packet: LLH, NED velocity, fix info."""
        lost = self.fix_lost
        vn, ve, vd = v.vel_ned
        speed = math.hypot(vn, ve)
        data = mip.GpsData(
            llh=mip.GpsLlh(v.lat, v.lon, v.h, v.h - v.geoid_sep, 1.5, 3.0, 0 if lost else 0x1F),
            vel=mip.GpsVel(
                vn,
                ve,
                vd,
                math.hypot(speed, vd),
                speed,
                math.degrees(math.atan2(ve, vn)) % 360.0,
                0.1,
                5.0,
                0 if lost else 1,
            ),
            fix=mip.GpsFixInfo(mip.FIX_NONE if lost else mip.FIX_3D, 0 if lost else 9, 0, 0x07),
        )
        self._send(mip.encode_data(data))

    def emit_nav(self, v: InsValues) -> None:
        """One 0x82 packet: status, LLH, velocity, Euler, 1σ, rate."""
        flags = mip.NAV_FLAG_GPS_UNAVAILABLE if self.fix_lost else 0
        data = mip.NavData(
            status=mip.NavStatus(2, 2, flags),
            llh=mip.NavLlh(v.lat, v.lon, v.h, 1),
            vel=mip.NavVec3(*v.vel_ned, 1),
            euler=mip.NavVec3(v.roll, v.pitch, v.yaw, 1),
            pos_sigma=mip.NavVec3(0.5, 0.5, 1.0, 1),
            att_sigma=mip.NavVec3(0.01, 0.01, 0.02, 1),
            ang_rate=mip.NavVec3(0.0, 0.0, v.yaw_rate, 1),
        )
        self._send(mip.encode_data(data))

    def _send(self, packet: bytes) -> None:
        if not self.frozen:
            self.write(packet)

    def poll(self, v: InsValues) -> list[str]:
        """Emit every stream due at ``v.t``; returns the kinds emitted."""
        out = []
        if not self.streaming:
            return out
        for kind, emit in (
            ("ahrs", self.emit_ahrs),
            ("gps", self.emit_gps),
            ("nav", self.emit_nav),
        ):
            if self.enabled[kind] and self.due(kind, v.t):
                emit(v)
                if not self.frozen:
                    out.append(kind)
        return out
