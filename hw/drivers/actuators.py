"""The actuator backend interface, the volt scaling and the backend factory (PROTOCOLS §4).

:class:`ActuatorBackend` is what the adapter drives: ``enable``, ``disable``,
``write(steer, speed)`` (steering-position and drive-velocity commands in SI
units), ``heartbeat(level)`` (the DO line that retriggers an external watchdog
relay), ``read_feedback`` and ``close``. Backends: NI-DAQmx analog outputs
(:mod:`hw.drivers.daq_analog`) on the vehicle, the emulator's fake DAQ
(:mod:`hw.emulators.fake_daq`) in emulation; a CANopen CiA 402 backend can be
added behind the same protocol.

Scaling (Copley analog command, §4.4): ``v = clamp(cmd / cmd_at_10V · 10, ±v_lim)``.
For the rear-wheel-drive ATV the traction drive gets the rear-axle speed
``v_rear = u1·cos φ`` (ALGORITHMS §4.1).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

from hw.clock import Clock
from hw.config import ActuatorConfig
from hw.types import ActuatorFeedback


class BackendUnavailable(RuntimeError):
    """The requested actuator backend cannot run here (e.g. no NI-DAQmx runtime)."""


@runtime_checkable
class ActuatorBackend(Protocol):
    """Steering and traction drives plus the enable and heartbeat lines."""

    def enable(self) -> None:
        """Enable both drives."""
        ...

    def disable(self) -> None:
        """Disable both drives and write 0 V."""
        ...

    def write(self, steer: float, speed: float) -> tuple[float, float]:
        """Command steering angle φ [rad] and front-axle speed u1 [m/s]; return the volts."""
        ...

    def heartbeat(self, level: bool) -> None:
        """Set the watchdog heartbeat line."""
        ...

    def read_feedback(self) -> ActuatorFeedback:
        """Measured steering angle and speed."""
        ...

    def close(self) -> None:
        """Write 0 V, disable and release the hardware."""
        ...


def _clamp(v: float, lim: float) -> float:
    return min(max(v, -lim), lim)


def command_to_volts(steer: float, speed: float, cfg: ActuatorConfig) -> tuple[float, float]:
    """Steering and drive voltages for a command (clamped to ±``volt_limit``).

    Raises:
        ValueError: on a non-finite command (the safety layer never sends one).
    """
    if not (math.isfinite(steer) and math.isfinite(speed)):
        raise ValueError(f"command steer={steer!r}, speed={speed!r} must be finite")
    drive = speed * math.cos(steer) if cfg.speed_reference == "rear" else speed
    v_steer = _clamp(steer / cfg.steer_at_10v * 10.0, cfg.volt_limit)
    v_drive = _clamp(drive / cfg.speed_at_10v * 10.0, cfg.volt_limit)
    return v_steer, v_drive


def volts_to_command(v_steer: float, v_drive: float, cfg: ActuatorConfig) -> tuple[float, float]:
    """Inverse of :func:`command_to_volts` (what the drives do with the voltages)."""
    steer = v_steer / 10.0 * cfg.steer_at_10v
    drive = v_drive / 10.0 * cfg.speed_at_10v
    if cfg.speed_reference == "rear":
        c = math.cos(steer)
        return steer, drive / c if c > 1e-6 else 0.0
    return steer, drive


def make_backend(cfg: ActuatorConfig, clock: Clock) -> ActuatorBackend:
    """Build the configured real backend.

    Raises:
        BackendUnavailable: ``daqmx`` without the NI-DAQmx package or runtime (the
            reason says which), or ``fake`` outside emulation.
    """
    if cfg.backend == "daqmx":
        from hw.drivers.daq_analog import DaqmxBackend, probe_daqmx

        ok, reason = probe_daqmx()
        if not ok:
            raise BackendUnavailable(
                f"actuator backend 'daqmx' unavailable: {reason}. Install the NI-DAQmx "
                "runtime on the vehicle PC, or run `carnav hw --emulate`."
            )
        return DaqmxBackend(cfg, clock)
    raise BackendUnavailable(
        f"actuator backend {cfg.backend!r} only exists in emulation (`carnav hw --emulate`)"
    )
