"""The safety layer: freshness monitor, command conditioner, latched state machine, heartbeat.

docs/PROTOCOLS.md §6. Software stops are a convenience; the hardware e-stop chain and
the external watchdog relay (fed by :class:`Heartbeat`) are the safety function.

**Freshness** (:class:`FreshnessMonitor`): every tick each sensor's age
(``now − stamp.host_time``) is checked against its limit in
:class:`hw.config.SafetyConfig`; a missing, stale, invalid (NaN, device-flagged)
or degraded sample is an :class:`Issue`. GNSS fix loss (or a silent receiver)
stops by default; with ``gnss_loss="degrade"`` it is tolerated for
``degraded_max_time`` under a speed cap ``degraded_speed``, then it stops.

**Conditioning** (:class:`CommandConditioner`), in this order: NaN check →
saturate (|φ| ≤ φ_max, −v_rev ≤ u1 ≤ v_max, degraded cap) → rate limits
(|Δφ| ≤ φ̇_max·dt, |Δu1| ≤ a_max·dt) → speed-dependent steering limit
|φ| ≤ atan(ℓ·a_lat/u1²). The stop command ramps u1 to 0 at ``brake_decel`` and
holds the steering. Volts are clamped by the backend's scaling.

**States** (:class:`SafetyStateMachine`)::

    DISARMED --arm, healthy--> ARMED --start (go), healthy N ticks--> ACTIVE
    ACTIVE --recoverable issue / stop request--> STOPPING --speed 0--> ARMED
    any --latching fault (NaN or exception from the policy, actuator fault)--> STOPPING
          --speed 0--> FAULT (latched; drives disabled)
    any --e-stop--> FAULT at once (0 V, disabled)
    FAULT --reset (operator)--> DISARMED

A recoverable stop (stale or invalid sensor data, fix loss, overruns) resumes by
itself once every check has passed for ``resume_ticks`` ticks in a row, if
``auto_resume`` is set and the operator's "go" still stands. The first tick that
sees a problem is already a STOPPING tick, so a commanded stop follows bad data
within one control period of its detection (a data-age limit after the last
good sample at most).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from carnav_env.config import VehicleParams
from hw.config import SafetyConfig
from hw.types import ActuatorFeedback, Imu, InsStatus, LaserScan, NavSatFix


class SafetyState(Enum):
    """States the operator sees."""

    DISARMED = "disarmed"
    ARMED = "armed"
    ACTIVE = "active"
    STOPPING = "stopping"
    FAULT = "fault"


@dataclass(frozen=True)
class Issue:
    """One problem found in a tick."""

    source: str
    """``scan``, ``imu``, ``gnss``, ``ins``, ``feedback``, ``policy``, ``perception``,
    ``actuator``, ``overrun`` or ``operator``."""
    kind: str
    """``missing``, ``stale``, ``invalid``, ``degraded``, ``no_fix``, ``nan``, ``exception``, …"""
    detail: str = ""
    latching: bool = False
    """Leads to the latched FAULT state instead of a recoverable stop."""

    def __str__(self) -> str:
        return f"{self.source}:{self.kind}" + (f" ({self.detail})" if self.detail else "")


@dataclass(frozen=True)
class SensorSnapshot:
    """The latest sample of every input at one tick (``None`` = never received)."""

    scan: LaserScan | None = None
    imu: Imu | None = None
    fix: NavSatFix | None = None
    ins: InsStatus | None = None
    feedback: ActuatorFeedback | None = None


@dataclass(frozen=True)
class Health:
    """Result of the freshness checks at one tick."""

    issues: tuple[Issue, ...] = ()
    ages: dict[str, float] = field(default_factory=dict)
    """Age of each present sample [s]."""
    gnss_degraded: bool = False
    """The fix is lost but tolerated (``gnss_loss="degrade"``, within its time)."""

    @property
    def ok(self) -> bool:
        """No issue at all."""
        return not self.issues

    @property
    def latching(self) -> bool:
        """Any issue that must latch a fault."""
        return any(i.latching for i in self.issues)


class FreshnessMonitor:
    """Per-sensor data-age, validity and GNSS-loss checks.

    Args:
        cfg: Limits and the GNSS-loss policy.
        require_ins: Also require a valid INS filter status (position from ``mip-nav``).
    """

    def __init__(self, cfg: SafetyConfig, require_ins: bool = False) -> None:
        self.cfg = cfg
        self.require_ins = require_ins
        self._gnss_bad_since: float | None = None

    def reset(self) -> None:
        """Forget the GNSS-loss timer."""
        self._gnss_bad_since = None

    def check(self, snap: SensorSnapshot, now: float) -> Health:
        """All checks for the snapshot at time ``now``."""
        cfg = self.cfg
        issues: list[Issue] = []
        ages: dict[str, float] = {}

        def age_of(name: str, sample, limit: float) -> bool:
            if sample is None:
                issues.append(Issue(name, "missing"))
                return False
            age = now - sample.stamp.host_time
            ages[name] = age
            if not age <= limit:
                issues.append(Issue(name, "stale", f"age {age:.3f} s > {limit} s"))
                return False
            return True

        if age_of("scan", snap.scan, cfg.scan_max_age) and snap.scan.degraded:
            issues.append(Issue("scan", "degraded", "device status not OK"))
        if age_of("imu", snap.imu, cfg.imu_max_age):
            imu = snap.imu
            if not (imu.valid and all(math.isfinite(v) for v in (imu.roll, imu.pitch, imu.yaw))):
                issues.append(Issue("imu", "invalid", "attitude flagged invalid or NaN"))
        age_of("feedback", snap.feedback, cfg.feedback_max_age)
        if snap.feedback is not None and not (
            math.isfinite(snap.feedback.steering_angle) and math.isfinite(snap.feedback.speed)
        ):
            issues.append(Issue("feedback", "invalid", "NaN encoder reading", latching=True))
        if self.require_ins:
            ins = snap.ins
            if ins is None or not ins.valid:
                issues.append(Issue("ins", "invalid", "nav filter not running valid"))

        gnss_problem = None
        fix = snap.fix
        if fix is None:
            gnss_problem = Issue("gnss", "missing")
        else:
            age = now - fix.stamp.host_time
            ages["gnss"] = age
            if not age <= cfg.gnss_max_age:
                gnss_problem = Issue("gnss", "stale", f"age {age:.3f} s > {cfg.gnss_max_age} s")
            elif not fix.has_fix:
                gnss_problem = Issue("gnss", "no_fix", f"status {fix.status}")
        degraded = False
        if gnss_problem is None:
            self._gnss_bad_since = None
        else:
            if self._gnss_bad_since is None:
                self._gnss_bad_since = now
            lost_for = now - self._gnss_bad_since
            if (
                cfg.gnss_loss == "degrade"
                and snap.fix is not None
                and lost_for <= cfg.degraded_max_time
            ):
                degraded = True
            else:
                issues.append(gnss_problem)
        return Health(tuple(issues), ages, degraded)


@dataclass(frozen=True)
class Command:
    """A conditioned drive command."""

    steer: float
    """Steering angle φ [rad]."""
    speed: float
    """Front-axle speed u1 [m/s]."""


class CommandConditioner:
    """Saturation and rate limits applied to every command (see the module docstring).

    Args:
        vehicle: The env's vehicle limits.
        cfg: Safety settings (reverse limit, lateral acceleration, braking).
        max_reverse: Reverse speed limit in force [m/s].
    """

    def __init__(self, vehicle: VehicleParams, cfg: SafetyConfig, max_reverse: float) -> None:
        self.vehicle = vehicle
        self.cfg = cfg
        self.max_reverse = max_reverse

    def condition(
        self, steer: float, speed: float, prev: Command, dt: float, speed_cap: float | None = None
    ) -> Command:
        """Condition a target (φ, u1) given the previous command.

        Raises:
            ValueError: on NaN or infinite inputs (callers treat that as a fault).
        """
        if not (math.isfinite(steer) and math.isfinite(speed)):
            raise ValueError(f"command steer={steer!r}, speed={speed!r} is not finite")
        veh = self.vehicle
        hi = veh.max_speed if speed_cap is None else min(veh.max_speed, speed_cap)
        lo = -self.max_reverse if speed_cap is None else -min(self.max_reverse, speed_cap)
        phi = min(max(steer, -veh.max_steer), veh.max_steer)
        v = min(max(speed, lo), hi)
        dphi = veh.max_steer_rate * dt
        phi = min(max(phi, prev.steer - dphi), prev.steer + dphi)
        if math.isfinite(veh.max_accel):
            dv = veh.max_accel * dt
            v = min(max(v, prev.speed - dv), prev.speed + dv)
        phi = self._lateral_limit(phi, v)
        return Command(phi, v)

    def _lateral_limit(self, phi: float, v: float) -> float:
        a_lat = self.cfg.max_lateral_accel
        if math.isfinite(a_lat) and v != 0.0:
            lim = math.atan(self.vehicle.wheelbase * a_lat / (v * v))
            phi = min(max(phi, -lim), lim)
        return phi

    def stop(self, prev: Command, dt: float) -> Command:
        """Ramp the speed to 0 at ``brake_decel`` and hold the steering."""
        b = self.cfg.brake_decel
        if not math.isfinite(b):
            return Command(prev.steer, 0.0)
        dv = b * dt
        v = prev.speed
        v = 0.0 if abs(v) <= dv + 1e-9 else v - math.copysign(dv, v)
        return Command(prev.steer, v)


class SafetyStateMachine:
    """The latched operator state machine (see the module docstring).

    Args:
        cfg: Resume behaviour.
    """

    def __init__(self, cfg: SafetyConfig) -> None:
        self.cfg = cfg
        self.state = SafetyState.DISARMED
        self.reason: tuple[Issue, ...] = ()
        """Why the last stop or fault happened."""
        self.go = False
        """The operator's standing request to drive."""
        self._latch = False
        self._healthy = 0
        self._arm_req = False
        self._reset_req = False
        self._estop = False
        self.transitions: list[tuple[float, SafetyState, str]] = []

    # operator requests ------------------------------------------------------
    def arm(self) -> None:
        """Ask to arm (takes effect on the next healthy tick)."""
        self._arm_req = True

    def start(self) -> None:
        """Ask to drive (arms first if needed)."""
        self._arm_req = True
        self.go = True

    def stop(self) -> None:
        """Ask for a normal stop (clears "go")."""
        self.go = False

    def reset(self) -> None:
        """Operator reset of a latched fault."""
        self._reset_req = True

    def estop(self) -> None:
        """Software e-stop: latch FAULT at once."""
        self._estop = True

    # -----------------------------------------------------------------------
    def _to(self, state: SafetyState, t: float, why: str) -> None:
        if state != self.state:
            self.state = state
            self.transitions.append((t, state, why))

    def update(
        self, t: float, health: Health, extra: tuple[Issue, ...], speed: float
    ) -> SafetyState:
        """Advance one tick.

        Args:
            t: Tick time [s].
            health: Freshness result of this tick.
            extra: Issues found outside the monitor this tick (policy, perception, overrun).
            speed: Speed command written on the previous tick [m/s].

        Returns:
            The state for this tick's command.
        """
        issues = health.issues + extra
        latching = any(i.latching for i in issues)
        S = SafetyState
        if self._estop:
            self._estop = False
            self.go = False
            self.reason = (Issue("operator", "estop", latching=True),)
            self._to(S.FAULT, t, "e-stop")
            return self.state
        self._healthy = 0 if issues else self._healthy + 1
        st = self.state
        if st == S.FAULT:
            if self._reset_req:
                self._reset_req = False
                self._latch = False
                self._to(S.DISARMED, t, "reset")
            return self.state
        self._reset_req = False
        if latching and st in (S.ARMED, S.ACTIVE, S.STOPPING):
            self._latch = True
            self.go = False
            self.reason = tuple(i for i in issues if i.latching)
            if st != S.STOPPING:
                self._to(S.STOPPING, t, "; ".join(map(str, self.reason)))
            st = self.state
        if st == S.DISARMED:
            if self._arm_req and not issues:
                self._arm_req = False
                self._to(S.ARMED, t, "armed")
            return self.state
        if st == S.ACTIVE:
            if issues:
                self.reason = issues
                self._to(S.STOPPING, t, "; ".join(map(str, issues)))
            elif not self.go:
                self.reason = (Issue("operator", "stop"),)
                self._to(S.STOPPING, t, "stop requested")
            return self.state
        if st == S.STOPPING:
            if speed == 0.0:
                if self._latch:
                    self._to(S.FAULT, t, "; ".join(map(str, self.reason)))
                else:
                    if not self.cfg.auto_resume:
                        self.go = False
                    self._to(S.ARMED, t, "stopped")
            return self.state
        if st == S.ARMED:
            self._arm_req = False
            if self.go and self._healthy >= self.cfg.resume_ticks:
                self._to(S.ACTIVE, t, "go")
        return self.state


class Heartbeat:
    """The watchdog line: toggles once per tick while the controller is healthy."""

    def __init__(self) -> None:
        self.level = False

    def tick(self, alive: bool) -> bool:
        """Toggle (``alive``) or hold the line; returns the level to write."""
        if alive:
            self.level = not self.level
        return self.level
