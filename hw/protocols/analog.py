"""The ±10 V analog command of the Copley drives: typed commands ↔ volts (PROTOCOLS §4.4).

Pure and I/O-free, like the other protocols. The drives read their analog input
with a configured scaling (the command at +10 V, CME 2), so our side of the map is
``v = clamp(cmd / cmd_at_10V · 10, ±v_lim)`` and the drives do the inverse. The
steering drive runs in position mode (φ [rad]); the traction drive in velocity mode,
for the rear-wheel-drive ATV on the rear-axle speed ``v_rear = u1·cos φ``
(ALGORITHMS §4.1) or, with ``speed_reference="front"``, on u1 itself.
"""

from __future__ import annotations

import math

from hw.config import ActuatorConfig

MIN_COS_STEER = 1e-6
"""Below this |cos φ| a rear-axle speed no longer gives a front-axle speed (φ near ±90°)."""


def command_to_volts(steer: float, speed: float, cfg: ActuatorConfig) -> tuple[float, float]:
    """Steering and drive voltages for a command (clamped to ±``volt_limit``).

    Args:
        steer: Steering angle φ [rad].
        speed: Front-axle speed u1 [m/s].
        cfg: Scaling (``steer_at_10v``, ``speed_at_10v``), ``volt_limit`` and speed reference.

    Returns:
        ``(v_steer, v_drive)`` [V].

    Raises:
        ValueError: on a non-finite command (the safety layer never sends one).
    """
    if not (math.isfinite(steer) and math.isfinite(speed)):
        raise ValueError(f"command steer={steer!r}, speed={speed!r} must be finite")
    drive = speed * math.cos(steer) if cfg.speed_reference == "rear" else speed
    lim = cfg.volt_limit
    v_steer = min(max(steer / cfg.steer_at_10v * 10.0, -lim), lim)
    v_drive = min(max(drive / cfg.speed_at_10v * 10.0, -lim), lim)
    return v_steer, v_drive


def volts_to_command(v_steer: float, v_drive: float, cfg: ActuatorConfig) -> tuple[float, float]:
    """Inverse of :func:`command_to_volts` (what the drives make of the voltages).

    Returns:
        ``(steer [rad], front-axle speed [m/s])``; with the rear speed reference a
        steering angle with ``|cos φ| <= MIN_COS_STEER`` gives speed 0.
    """
    steer = v_steer / 10.0 * cfg.steer_at_10v
    drive = v_drive / 10.0 * cfg.speed_at_10v
    if cfg.speed_reference == "rear":
        c = math.cos(steer)
        return steer, drive / c if c > MIN_COS_STEER else 0.0
    return steer, drive
