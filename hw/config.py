"""Frozen, validated configuration of the hardware stack, loadable from TOML (PROTOCOLS §7).

Device addresses, ports, baud rates, DAQ scaling (V per rad, V per m/s) and the
safety limits. The vehicle limits, sensor geometry, grid and control rate are the
env's own :class:`carnav_env.config.CarNavConfig` (field ``env``), so the policy
sees on the vehicle exactly what it saw in simulation. Every ``__post_init__``
raises ``ValueError`` naming the bad field and value.

Network safety: the scanner's factory address (192.168.0.1) is only a default
for the vehicle; tests and emulators always pass 127.0.0.1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from carnav_env.config import CarNavConfig, load_toml
from carnav_env.validate import invalid, is_number, positive, positive_or_inf


@dataclass(frozen=True)
class ScannerLink:
    """SICK LMS5xx over TCP (PROTOCOLS §1.1, §1.4, §1.9)."""

    host: str = "192.168.0.1"
    """Scanner address (the LMS5xx factory default; a vehicle setting, never a test target)."""
    port: int = 2112
    """TCP port (2111 or 2112)."""
    dialect: Literal["A", "B"] = "B"
    """CoLa dialect the host port is configured for."""
    login: bool = True
    """Log in as authorized client and send ``LMCstartmeas`` + ``Run`` before subscribing."""
    connect_timeout: float = 2.0
    """TCP connect timeout [s]."""
    recv_timeout: float = 0.1
    """A silent socket for this long counts as a dead link (2–3 scan periods) [s]."""
    reply_timeout: float = 1.0
    """How long to wait for a command reply during start-up [s]."""
    backoff_initial: float = 0.2
    """First reconnect delay [s]; doubles per failure."""
    backoff_max: float = 5.0
    """Largest reconnect delay [s]."""
    range_min: float = 0.0
    """Ranges below this are invalid [m] (LMS511 ≈ 0.7 m; 0 for the emulator)."""
    echo: int = 1
    """Which echo's DIST channel to publish (1–5)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        if not isinstance(self.host, str) or not self.host:
            raise invalid(o, "host", self.host, "must be a non-empty string")
        if not (isinstance(self.port, int) and 0 < self.port < 65536):
            raise invalid(o, "port", self.port, "must be an int in 1..65535")
        if self.dialect not in ("A", "B"):
            raise invalid(o, "dialect", self.dialect, "must be 'A' or 'B'")
        positive(
            o,
            connect_timeout=self.connect_timeout,
            recv_timeout=self.recv_timeout,
            reply_timeout=self.reply_timeout,
            backoff_initial=self.backoff_initial,
            backoff_max=self.backoff_max,
        )
        if self.backoff_max < self.backoff_initial:
            raise invalid(o, "backoff_max", self.backoff_max, "must be >= backoff_initial")
        if not (is_number(self.range_min) and self.range_min >= 0):
            raise invalid(o, "range_min", self.range_min, "must be >= 0")
        if self.echo not in (1, 2, 3, 4, 5):
            raise invalid(o, "echo", self.echo, "must be 1..5")


@dataclass(frozen=True)
class SerialLink:
    """A serial device: the MicroStrain 3DM-GX3-45 or an NMEA receiver (PROTOCOLS §2.1, §3)."""

    port: str = "/dev/ttyACM0"
    """Device path (a pty path for the emulators)."""
    baudrate: int = 115200
    """Baud rate (ignored by ptys)."""
    read_timeout: float = 0.05
    """Serial read timeout [s]."""
    reply_timeout: float = 0.5
    """How long to wait for a command ACK during start-up [s]."""
    reopen_backoff: float = 0.5
    """Delay before reopening a vanished port [s]."""
    configure: bool = True
    """(MIP only) run the idle / format / stream / resume start-up sequence."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        if not isinstance(self.port, str) or not self.port:
            raise invalid(o, "port", self.port, "must be a non-empty device path")
        if not (isinstance(self.baudrate, int) and self.baudrate > 0):
            raise invalid(o, "baudrate", self.baudrate, "must be a positive int")
        positive(
            o,
            read_timeout=self.read_timeout,
            reply_timeout=self.reply_timeout,
            reopen_backoff=self.reopen_backoff,
        )


PositionSource = Literal["nmea", "mip-gps", "mip-nav"]


@dataclass(frozen=True)
class ActuatorConfig:
    """Steering (position mode) and traction (velocity mode) drives behind ±10 V (PROTOCOLS §4)."""

    backend: Literal["daqmx", "fake"] = "daqmx"
    """``daqmx`` (NI PCI-6221) or ``fake`` (the emulator's plant; refused on a vehicle)."""
    device: str = "Dev1"
    """NI-DAQmx device name."""
    steer_ao: str = "ao0"
    """Analog output of the steering position command."""
    drive_ao: str = "ao1"
    """Analog output of the traction velocity command."""
    steer_counter: str = "ctr0"
    """Counter of the steering motor encoder."""
    drive_counter: str = "ctr1"
    """Counter of the traction motor encoder."""
    do_lines: str = "port0/line0:1"
    """Digital outputs: drive enable, watchdog heartbeat."""
    steer_at_10v: float = math.radians(40.0)
    """Steering angle commanded by +10 V (CME 2 scaling) [rad]."""
    speed_at_10v: float = 3.0
    """Drive speed commanded by +10 V (CME 2 scaling) [m/s]."""
    volt_limit: float = 9.5
    """Written voltages are clamped to ±this (headroom below 10 V) [V]."""
    speed_reference: Literal["rear", "front"] = "rear"
    """Which wheel speed the traction drive controls: the rear-wheel-drive ATV's
    ``v_rear = u1·cos φ`` (ALGORITHMS §4.1) or the front-axle speed ``u1``."""
    steer_encoder_ppr: int = 2000
    """Steering encoder pulses per motor revolution."""
    steer_motor_rev_per_rad: float = 10.0
    """Steering motor revolutions per radian of steering angle."""
    drive_encoder_ppr: int = 4096
    """Traction encoder pulses per motor revolution."""
    drive_m_per_rev: float = 0.1
    """Distance the driven wheels roll per traction motor revolution [m]."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        if self.backend not in ("daqmx", "fake"):
            raise invalid(o, "backend", self.backend, "must be 'daqmx' or 'fake'")
        if self.speed_reference not in ("rear", "front"):
            raise invalid(o, "speed_reference", self.speed_reference, "must be 'rear' or 'front'")
        positive(
            o,
            steer_at_10v=self.steer_at_10v,
            speed_at_10v=self.speed_at_10v,
            volt_limit=self.volt_limit,
            steer_motor_rev_per_rad=self.steer_motor_rev_per_rad,
            drive_m_per_rev=self.drive_m_per_rev,
        )
        if self.volt_limit > 10.0:
            raise invalid(o, "volt_limit", self.volt_limit, "must be <= 10 V (the AO range)")
        for name in ("steer_encoder_ppr", "drive_encoder_ppr"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v > 0):
                raise invalid(o, name, v, "must be a positive int")


@dataclass(frozen=True)
class SafetyConfig:
    """Data-age limits, stop behaviour and command limits of the safety layer (PROTOCOLS §6)."""

    scan_max_age: float = 0.15
    """Oldest usable scan [s] (≈ 2.5 periods of a 20–25 Hz scanner)."""
    imu_max_age: float = 0.1
    """Oldest usable attitude [s] (a few periods of a 50 Hz stream)."""
    gnss_max_age: float = 0.6
    """Oldest usable position fix [s] (2–3 periods of a 4–10 Hz receiver)."""
    feedback_max_age: float = 0.2
    """Oldest usable actuator feedback [s]."""
    gnss_loss: Literal["stop", "degrade"] = "stop"
    """On GNSS fix loss: stop at once, or go on with a speed cap for a bounded time."""
    degraded_speed: float = 0.5
    """Speed cap while degraded (fix lost, ``gnss_loss="degrade"``) [m/s]."""
    degraded_max_time: float = 2.0
    """Longest degraded run before stopping [s]."""
    brake_decel: float = 2.0
    """Deceleration of a commanded stop [m/s²] (``inf``: speed command to 0 at once)."""
    max_reverse_speed: float | None = None
    """Reverse speed limit [m/s]; ``None`` = the vehicle's ``max_speed`` (as the env)."""
    max_lateral_accel: float = math.inf
    """Speed-dependent steering limit |φ| ≤ atan(ℓ·a_lat/v²) [m/s²] (``inf``: off, as the env)."""
    resume_ticks: int = 5
    """Consecutive healthy ticks needed before a stop for stale data resumes motion."""
    auto_resume: bool = True
    """Resume by itself after a recoverable stop (stale data, fix loss) once healthy again."""
    max_consecutive_overruns: int = 3
    """Control ticks in a row that may miss their deadline before the vehicle stops."""
    steer_tracking_error: float = math.inf
    """Latch a fault if |φ_cmd − φ_measured| exceeds this for ``steer_tracking_time`` [rad]."""
    steer_tracking_time: float = 0.5
    """See ``steer_tracking_error`` [s]."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        positive(
            o,
            scan_max_age=self.scan_max_age,
            imu_max_age=self.imu_max_age,
            gnss_max_age=self.gnss_max_age,
            feedback_max_age=self.feedback_max_age,
            degraded_speed=self.degraded_speed,
            degraded_max_time=self.degraded_max_time,
            steer_tracking_time=self.steer_tracking_time,
        )
        positive_or_inf(
            o,
            brake_decel=self.brake_decel,
            max_lateral_accel=self.max_lateral_accel,
            steer_tracking_error=self.steer_tracking_error,
        )
        if self.gnss_loss not in ("stop", "degrade"):
            raise invalid(o, "gnss_loss", self.gnss_loss, "must be 'stop' or 'degrade'")
        if self.max_reverse_speed is not None and not (
            is_number(self.max_reverse_speed) and self.max_reverse_speed >= 0
        ):
            raise invalid(o, "max_reverse_speed", self.max_reverse_speed, "must be >= 0 or None")
        for name in ("resume_ticks", "max_consecutive_overruns"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise invalid(o, name, v, "must be an int >= 1")


@dataclass(frozen=True)
class HwConfig:
    """Everything the hardware adapter needs; ``env`` is the simulator's config."""

    env: CarNavConfig = field(default_factory=CarNavConfig)
    scanner: ScannerLink = field(default_factory=ScannerLink)
    imu: SerialLink = field(default_factory=SerialLink)
    gnss: SerialLink = field(default_factory=lambda: SerialLink(port="/dev/ttyUSB0"))
    position_source: PositionSource = "nmea"
    """Where the position fix comes from: the NMEA receiver or the GX3-45's GPS / NAV stream."""
    actuators: ActuatorConfig = field(default_factory=ActuatorConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    target: tuple[float, float] = (30.0, 30.0)
    """Target (x east, y north) in the tangent plane of ``env.gnss``'s origin [m]."""
    bounds: tuple[float, float, float, float] = (-5.0, -5.0, 35.0, 35.0)
    """Workspace (x_min, y_min, x_max, y_max) that the global grid covers [m]."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name, cls in (
            ("env", CarNavConfig),
            ("scanner", ScannerLink),
            ("imu", SerialLink),
            ("gnss", SerialLink),
            ("actuators", ActuatorConfig),
            ("safety", SafetyConfig),
        ):
            if not isinstance(getattr(self, name), cls):
                raise invalid(o, name, getattr(self, name), f"must be a {cls.__name__}")
        if self.position_source not in ("nmea", "mip-gps", "mip-nav"):
            raise invalid(o, "position_source", self.position_source, "nmea, mip-gps or mip-nav")
        t = tuple(self.target)
        if len(t) != 2 or not all(is_number(v) and math.isfinite(v) for v in t):
            raise invalid(o, "target", self.target, "must be two finite numbers")
        b = tuple(self.bounds)
        if len(b) != 4 or not all(is_number(v) and math.isfinite(v) for v in b):
            raise invalid(o, "bounds", self.bounds, "must be four finite numbers")
        if not (b[2] > b[0] and b[3] > b[1]):
            raise invalid(o, "bounds", self.bounds, "must be (x_min, y_min, x_max, y_max)")
        a, v = self.actuators, self.env.vehicle
        if a.steer_at_10v * a.volt_limit / 10.0 < v.max_steer:
            raise invalid(
                "ActuatorConfig",
                "steer_at_10v",
                a.steer_at_10v,
                f"±{a.volt_limit} V must reach the vehicle's max_steer={v.max_steer:.4f} rad",
            )
        if a.speed_at_10v * a.volt_limit / 10.0 < v.max_speed:
            raise invalid(
                "ActuatorConfig",
                "speed_at_10v",
                a.speed_at_10v,
                f"±{a.volt_limit} V must reach the vehicle's max_speed={v.max_speed} m/s",
            )
        object.__setattr__(self, "target", (float(t[0]), float(t[1])))
        object.__setattr__(self, "bounds", tuple(float(v) for v in b))

    @property
    def max_reverse_speed(self) -> float:
        """The reverse limit in force [m/s]."""
        r = self.safety.max_reverse_speed
        return self.env.vehicle.max_speed if r is None else min(r, self.env.vehicle.max_speed)


def load_hw_config(path: str | Path) -> HwConfig:
    """Load an :class:`HwConfig` from TOML (unknown keys are errors)."""
    return load_toml(HwConfig, path)
