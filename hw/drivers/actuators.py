"""The actuator backend interface and the backend factory (PROTOCOLS §4).

:class:`ActuatorBackend` is what the adapter drives: ``enable``, ``disable``,
``write(steer, speed)`` (steering-position and drive-velocity commands in SI
units), ``heartbeat(level)`` (the DO line that retriggers an external watchdog
relay), ``read_feedback`` and ``close``. Backends: NI-DAQmx analog outputs
(:mod:`hw.drivers.daq_analog`) on the vehicle, the emulator's fake DAQ
(:mod:`hw.emulators.fake_daq`) in emulation; a CANopen CiA 402 backend can be
added behind the same protocol.

The volt scaling of the commands is a protocol of its own
(:mod:`hw.protocols.analog`).
"""

from __future__ import annotations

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
