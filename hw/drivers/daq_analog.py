"""NI-DAQmx backend: 2 analog outputs, 2 encoder counters, enable + heartbeat (PROTOCOLS §4.1–4.3).

On an NI PCI-6221: AO0 = steering position command, AO1 = traction velocity
command (±10 V, on-demand writes), ctr0/ctr1 = steering and traction motor
encoders (X4 angular encoders), port0/line0 = drive enable, line1 = watchdog
heartbeat. An AO channel *holds* its last value when the task stops or the
process dies, so :meth:`DaqmxBackend.close` writes 0 V first and the external
relay chain (fed by the heartbeat) is the real safety function.

``nidaqmx`` imports without the NI runtime and fails lazily; :func:`probe_daqmx`
turns that into a clear ``(False, reason)`` (§4.2).
"""

from __future__ import annotations

import math

from hw.clock import Clock
from hw.config import ActuatorConfig
from hw.protocols.analog import MIN_COS_STEER, command_to_volts
from hw.types import ActuatorFeedback, Stamp


def probe_daqmx() -> tuple[bool, str]:
    """Return ``(available, reason)`` for the NI-DAQmx package and runtime. Never raises."""
    try:
        import nidaqmx
        import nidaqmx.system
        from nidaqmx.errors import DaqNotFoundError
        from nidaqmx.errors import Error as DaqBaseError
    except ImportError as exc:
        return False, f"nidaqmx package missing: {exc}"
    try:
        version = nidaqmx.system.System.local().driver_version
    except DaqNotFoundError as exc:
        return False, f"NI-DAQmx runtime not installed: {exc}"
    except DaqBaseError as exc:
        return False, f"NI-DAQmx error: {exc}"
    except Exception as exc:  # noqa: BLE001 - a broken install must not crash the probe
        return False, f"NI-DAQmx probe failed: {type(exc).__name__}: {exc}"
    return True, f"NI-DAQmx {version.major_version}.{version.minor_version}"


class DaqmxBackend:
    """:class:`hw.drivers.actuators.ActuatorBackend` on an NI M-series DAQ.

    Args:
        cfg: Device, channel names, volt scaling and encoder gearing.
        clock: Time source for feedback stamps and speed differencing.
    """

    def __init__(self, cfg: ActuatorConfig, clock: Clock) -> None:
        import nidaqmx
        from nidaqmx.constants import AngleUnits, EncoderType, LineGrouping

        self.cfg = cfg
        self.clock = clock
        dev = cfg.device
        self._tasks = []
        self.ao = nidaqmx.Task("carnav_ao")
        self._tasks.append(self.ao)
        self.ao.ao_channels.add_ao_voltage_chan(
            f"{dev}/{cfg.steer_ao}", min_val=-10.0, max_val=10.0
        )
        self.ao.ao_channels.add_ao_voltage_chan(
            f"{dev}/{cfg.drive_ao}", min_val=-10.0, max_val=10.0
        )
        self.encoders = []
        for ctr, ppr in (
            (cfg.steer_counter, cfg.steer_encoder_ppr),
            (cfg.drive_counter, cfg.drive_encoder_ppr),
        ):
            task = nidaqmx.Task(f"carnav_{ctr}")
            self._tasks.append(task)
            task.ci_channels.add_ci_ang_encoder_chan(
                f"{dev}/{ctr}",
                decoding_type=EncoderType.X_4,
                units=AngleUnits.DEGREES,
                pulses_per_rev=ppr,
                initial_angle=0.0,
            )
            task.start()
            self.encoders.append(task)
        self.do = nidaqmx.Task("carnav_do")
        self._tasks.append(self.do)
        self.do.do_channels.add_do_chan(
            f"{dev}/{cfg.do_lines}", line_grouping=LineGrouping.CHAN_PER_LINE
        )
        self._enabled = False
        self._beat = False
        self._last_pos: tuple[float, float] | None = None
        self._speed = 0.0
        self.ao.write([0.0, 0.0], auto_start=True)
        self.do.write([False, False], auto_start=True)

    def enable(self) -> None:
        """Raise the drive-enable line."""
        self._enabled = True
        self.do.write([True, self._beat])

    def disable(self) -> None:
        """Write 0 V and drop the drive-enable line."""
        self.ao.write([0.0, 0.0])
        self._enabled = False
        self.do.write([False, self._beat])

    def write(self, steer: float, speed: float) -> tuple[float, float]:
        """Write the two command voltages (on demand)."""
        volts = command_to_volts(steer, speed, self.cfg)
        self.ao.write(list(volts))
        return volts

    def heartbeat(self, level: bool) -> None:
        """Set the heartbeat line (toggled every tick by the adapter)."""
        self._beat = bool(level)
        self.do.write([self._enabled, self._beat])

    def read_feedback(self) -> ActuatorFeedback:
        """Steering angle from ctr0, speed by differencing ctr1 (low-pass filtered)."""
        cfg = self.cfg
        t = self.clock.now()
        steer_deg, drive_deg = (float(task.read()) for task in self.encoders)
        steer = steer_deg / 360.0 / cfg.steer_motor_rev_per_rad
        pos = drive_deg / 360.0 * cfg.drive_m_per_rev
        if self._last_pos is not None and t > self._last_pos[0]:
            raw = (pos - self._last_pos[1]) / (t - self._last_pos[0])
            self._speed += 0.3 * (raw - self._speed)
        self._last_pos = (t, pos)
        speed = self._speed
        if cfg.speed_reference == "rear":
            c = math.cos(steer)
            speed = speed / c if c > MIN_COS_STEER else 0.0
        return ActuatorFeedback(Stamp(t, 0), steer, speed, self._enabled)

    def close(self) -> None:
        """0 V, disabled, tasks closed."""
        try:
            self.disable()
        finally:
            for task in self._tasks:
                task.close()
