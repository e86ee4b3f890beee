"""A fake NI DAQ: the :class:`hw.drivers.actuators.ActuatorBackend` of the emulated vehicle.

It converts the commands to volts exactly like the real backend
(:func:`hw.protocols.analog.command_to_volts`, clamping included), hands what the
drives would make of those volts to the :class:`hw.emulators.plant.SimPlant`, and
reads the "encoders" back from the plant's truth. It records every write, enable
change and heartbeat edge for the tests.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from hw.clock import Clock
from hw.config import ActuatorConfig
from hw.emulators.plant import SimPlant
from hw.protocols.analog import command_to_volts, volts_to_command
from hw.types import ActuatorFeedback, Stamp


@dataclass(frozen=True)
class WriteRecord:
    """One write: time, commanded φ and u1, and the volts on the wire."""

    t: float
    steer: float
    speed: float
    v_steer: float
    v_drive: float


class FakeDaq:
    """Emulated AO/CI/DO backed by the simulated plant.

    Args:
        cfg: Volt scaling and speed reference (as for the real DAQ).
        plant: The simulated vehicle.
        clock: Time source for the records and feedback stamps.
        history: How many writes and heartbeat edges to keep.
    """

    def __init__(self, cfg: ActuatorConfig, plant: SimPlant, clock: Clock, history: int = 100_000):
        self.cfg = cfg
        self.plant = plant
        self.clock = clock
        self.enabled = False
        self.writes: deque[WriteRecord] = deque(maxlen=history)
        self.heartbeats: deque[tuple[float, bool]] = deque(maxlen=history)
        self.enable_changes: deque[tuple[float, bool]] = deque(maxlen=history)
        self.closed = False
        self._seq = 0
        self._beat: bool | None = None

    def enable(self) -> None:
        """Raise the enable line."""
        if not self.enabled:
            self.enable_changes.append((self.clock.now(), True))
        self.enabled = True
        self.plant.set_enabled(True)

    def disable(self) -> None:
        """0 V and drop the enable line."""
        if self.enabled:
            self.enable_changes.append((self.clock.now(), False))
        self.enabled = False
        self.plant.set_command(*volts_to_command(0.0, 0.0, self.cfg))
        self.plant.set_enabled(False)

    def write(self, steer: float, speed: float) -> tuple[float, float]:
        """Convert to volts, record, and pass what the drives see on to the plant."""
        volts = command_to_volts(steer, speed, self.cfg)
        self.writes.append(WriteRecord(self.clock.now(), steer, speed, *volts))
        self.plant.set_command(*volts_to_command(*volts, self.cfg))
        return volts

    def heartbeat(self, level: bool) -> None:
        """Record heartbeat edges."""
        level = bool(level)
        if level != self._beat:
            self.heartbeats.append((self.clock.now(), level))
        self._beat = level

    def read_feedback(self) -> ActuatorFeedback:
        """The plant's true steering angle and speed (perfect encoders)."""
        self._seq += 1
        return ActuatorFeedback(
            Stamp(self.clock.now(), self._seq - 1), self.plant.steer, self.plant.speed, self.enabled
        )

    def close(self) -> None:
        """Disable and mark closed."""
        self.disable()
        self.closed = True
