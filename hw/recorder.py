r"""Raw-byte logging of every device and replay through the same decoders (PROTOCOLS §7).

**File format** (append-only, length-prefixed, little overhead)::

    b"CARNAVRAW1\\n"
    u32 header length, header JSON (config, software version, start wall time, channels)
    records: u8 channel id, f64 host time [s], u32 length, bytes

Channel ids are assigned in order of first use; a definition record (id 255,
payload ``u8 id + name``) precedes the first record of each channel, so a file
cut short by a crash still reads up to its last complete record.

**Replay**: :func:`replay` feeds each device's chunks, at their recorded times,
into fresh (not started) drivers' ``feed`` — the very decoding path of the live
drivers — so parser bugs reproduce bit for bit, and :func:`replay_to_rerun` also
rebuilds the observations with the same perception and logs them to a
:class:`carnav_env.viz.EpisodeRecorder`.
"""

from __future__ import annotations

import json
import math
import struct
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

MAGIC = b"CARNAVRAW1\n"
_REC = struct.Struct("<BdI")
_DEFINE = 255


class RawLogError(ValueError):
    """Not a raw log, or a corrupt header."""


class RawLogWriter:
    """Thread-safe writer; use as the drivers' ``raw_sink`` (``writer(channel, t, data)``).

    Args:
        path: File to create (parents are created).
        header: JSON-serialisable metadata (config, version, calibration).
    """

    def __init__(self, path: str | Path, header: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._lock = threading.Lock()
        self._ids: dict[str, int] = {}
        meta = {"format": 1, "wall_time": time.time(), **(header or {})}
        blob = json.dumps(meta, default=str).encode()
        self._fh.write(MAGIC + struct.pack("<I", len(blob)) + blob)
        self.records = 0
        self.bytes = 0

    def __call__(self, channel: str, host_time: float, data: bytes) -> None:
        """Append one chunk."""
        with self._lock:
            if self._fh.closed:
                return
            cid = self._ids.get(channel)
            if cid is None:
                cid = len(self._ids)
                if cid >= _DEFINE:
                    raise ValueError("too many raw-log channels")
                self._ids[channel] = cid
                name = channel.encode()
                self._fh.write(_REC.pack(_DEFINE, host_time, len(name) + 1) + bytes([cid]) + name)
            self._fh.write(_REC.pack(cid, host_time, len(data)) + data)
            self.records += 1
            self.bytes += len(data)

    def flush(self) -> None:
        """Flush to the OS."""
        with self._lock:
            if not self._fh.closed:
                self._fh.flush()

    def close(self) -> None:
        """Flush and close."""
        with self._lock:
            if not self._fh.closed:
                self._fh.close()

    def __enter__(self) -> RawLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class RawRecord:
    """One logged chunk."""

    channel: str
    host_time: float
    data: bytes


class RawLogReader:
    """Reads a raw log; iteration stops cleanly at a truncated last record.

    Raises:
        RawLogError: if the file does not start with the magic or its header is bad.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        with open(self.path, "rb") as fh:
            if fh.read(len(MAGIC)) != MAGIC:
                raise RawLogError(f"{self.path} is not a carnav raw log")
            (n,) = struct.unpack("<I", fh.read(4))
            try:
                self.header: dict[str, Any] = json.loads(fh.read(n))
            except json.JSONDecodeError as exc:
                raise RawLogError(f"{self.path}: corrupt header: {exc}") from exc
            self._start = fh.tell()
        self.truncated = False

    def __iter__(self) -> Iterator[RawRecord]:
        names: dict[int, str] = {}
        with open(self.path, "rb") as fh:
            fh.seek(self._start)
            while True:
                head = fh.read(_REC.size)
                if len(head) < _REC.size:
                    self.truncated = bool(head)
                    return
                cid, t, n = _REC.unpack(head)
                data = fh.read(n)
                if len(data) < n:
                    self.truncated = True
                    return
                if cid == _DEFINE:
                    names[data[0]] = data[1:].decode()
                    continue
                yield RawRecord(names.get(cid, f"ch{cid}"), t, data)


@dataclass
class ReplayResult:
    """Decoded samples of a replay, per kind, in arrival order."""

    scans: list = field(default_factory=list)
    imu: list = field(default_factory=list)
    gps_fix: list = field(default_factory=list)
    nav_fix: list = field(default_factory=list)
    nmea_fix: list = field(default_factory=list)
    ticks: list[dict] = field(default_factory=list)
    records: int = 0
    stats: dict[str, Any] = field(default_factory=dict)


def _collect(slot, out: list, seen: list[int]) -> None:
    n = slot.count
    if n != seen[0]:
        seen[0] = n
        out.append(slot.latest())


def replay(path: str | Path, config=None) -> ReplayResult:
    """Decode a raw log through the drivers' own ``feed`` paths.

    Args:
        path: The raw log.
        config: The :class:`hw.config.HwConfig` the log was recorded with (dialect,
            range_min); default ``HwConfig()`` with the CoLa dialect detected per frame.

    Returns:
        Every sample the live drivers would have published, plus the tick records.
    """
    from hw.clock import ManualClock
    from hw.config import HwConfig, ScannerLink, SerialLink
    from hw.drivers.gx3_45 import Gx345Driver
    from hw.drivers.lms5xx import Lms5xxDriver
    from hw.drivers.nmea_gnss import NmeaGnssDriver
    from hw.protocols.sopas import SopasStream

    cfg = config or HwConfig()
    clock = ManualClock()
    lms = Lms5xxDriver(
        ScannerLink(
            host="127.0.0.1",
            dialect=cfg.scanner.dialect,
            range_min=cfg.scanner.range_min,
            echo=cfg.scanner.echo,
        ),
        clock,
    )
    if config is None:
        lms._stream = SopasStream(None)
    gx = Gx345Driver(SerialLink(port="replay"), clock)
    nm = NmeaGnssDriver(SerialLink(port="replay"), clock)
    res = ReplayResult()
    seen = {k: [0] for k in ("scans", "imu", "gps", "nav", "nmea")}
    for rec in RawLogReader(path):
        res.records += 1
        if rec.channel == "lms5xx":
            lms.feed(rec.data, rec.host_time)
            _collect(lms.scans, res.scans, seen["scans"])
        elif rec.channel == "gx3_45":
            gx.feed(rec.data, rec.host_time)
            _collect(gx.imu, res.imu, seen["imu"])
            _collect(gx.gps_fix, res.gps_fix, seen["gps"])
            _collect(gx.nav_fix, res.nav_fix, seen["nav"])
        elif rec.channel == "nmea":
            nm.feed(rec.data, rec.host_time)
            _collect(nm.fix, res.nmea_fix, seen["nmea"])
        elif rec.channel == "tick":
            res.ticks.append(json.loads(rec.data))
    res.stats = {
        "lms5xx": lms.stream_stats,
        "gx3_45": gx.stream_stats,
        "nmea": nm.stream_stats,
        "lost_telegrams": lms.stats.lost_telegrams,
    }
    return res


def replay_to_rerun(path: str | Path, recorder, config=None, layout=None) -> int:
    """Replay a raw log and log its observations to an ``EpisodeRecorder``.

    Each decoded scan is combined with the latest fix and attitude recorded before
    it and run through the same :class:`carnav_env.observe.ObservationBuilder` as the
    live adapter; poses are the estimated ones (no ground truth on a vehicle).

    Args:
        path: The raw log.
        recorder: A :class:`carnav_env.viz.EpisodeRecorder`.
        config: The :class:`hw.config.HwConfig` of the recording.
        layout: What to draw as the world (default: an empty arena on ``config.bounds``).

    Returns:
        The number of steps logged.
    """
    import numpy as np

    from carnav_env.observe import ObservationBuilder
    from carnav_env.scenarios import Layout
    from hw.config import HwConfig
    from hw.observation import env_ranges, to_attitude, to_gnss_fix

    cfg = config or HwConfig()
    res = replay(path, config)
    builder = ObservationBuilder(cfg.env, _spec(cfg))
    if layout is None:
        layout = Layout(np.zeros((0, 3)), (), (0.0, 0.0, 0.0), cfg.target, cfg.bounds)
    recorder.begin_episode(layout, cfg.env, builder.spec, title=f"replay {path}")
    fixes = sorted(
        res.nmea_fix + res.gps_fix if cfg.position_source != "mip-nav" else res.nav_fix,
        key=lambda f: f.stamp.host_time,
    )
    imus = res.imu
    fi = ii = 0
    good = None
    steps = 0
    ticks = {round(t["t"], 6): t for t in res.ticks}
    for scan in res.scans:
        t = scan.stamp.host_time
        while fi < len(fixes) and fixes[fi].stamp.host_time <= t:
            if fixes[fi].has_fix:
                good = fixes[fi]
            fi += 1
        while ii + 1 < len(imus) and imus[ii + 1].stamp.host_time <= t:
            ii += 1
        if good is None or not imus or imus[ii].stamp.host_time > t:
            continue
        tick = ticks.get(round(t, 6), {})
        speed = float(tick.get("speed", 0.0) or 0.0)
        steer = float(tick.get("steer", 0.0) or 0.0)
        _, result = builder.observe(
            env_ranges(scan, cfg.env.lidar),
            to_gnss_fix(good, cfg.env.gnss.origin_h),
            to_attitude(imus[ii]),
            target=cfg.target,
            speed=speed,
            steer=steer,
        )
        pose = result.pose
        recorder.log_step(
            steps,
            t,
            pose,
            estimated_pose=pose,
            steer=steer,
            speed=speed,
            distance_to_goal=math.dist(cfg.target, (float(pose[0]), float(pose[1]))),
            scan_points=result.points,
            crop=result.crop,
            grid=builder.perception.grid.probability,
        )
        steps += 1
    recorder.flush()
    return steps


def _spec(cfg):
    from carnav_env.perception import GridSpec

    return GridSpec.covering(cfg.bounds, cfg.env.grid)
