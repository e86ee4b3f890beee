"""RealTimeAdapter: sensors → env observation → policy → safety → actuators (docs/PROTOCOLS.md §7).

Every tick ``k`` at time ``t_k`` (:meth:`RealTimeAdapter.step`):

1. snapshot the latest samples of every driver and read the actuator feedback;
2. freshness and validity checks (:class:`hw.safety.FreshnessMonitor`);
3. build the observation with the env's own builder
   (:class:`carnav_env.observe.ObservationBuilder`: the same perception, the same
   observation dict) from the samples in the env's types (:mod:`hw.observation`);
   a scan is integrated into the grid only once, and only with a valid fix;
4. advance the latched state machine; only in ACTIVE is ``policy.predict`` called,
   and a NaN/inf/ill-shaped action or an exception latches a fault in the same tick;
5. decode the normalised action with the env's decoder
   (:func:`carnav_env.action.decode_action`: ``u1 = a₀·v_max``, ``φ̇ = a₁·φ̇_max``),
   integrate φ̇ into the steering-position command ``φ_k = φ_{k−1} + φ̇·dt`` and
   condition both (saturation, rate limits, speed cap while GNSS-degraded; a ramp
   to zero while STOPPING);
6. write the command, toggle the heartbeat (not in FAULT), log the tick.

:meth:`RealTimeAdapter.run` calls ``step`` on absolute deadlines (``next += dt`` on
the injectable clock), never drifting, and counts overruns; too many in a row
stop the vehicle. Tests drive ``step`` directly on a manual clock.

With a ``mission`` (docs/ALGORITHMS.md §5.5) the target is the active waypoint of a
:class:`carnav_env.missions.progress.MissionProgress` fed with the pose estimate: a
waypoint reached moves the target on (and starts a new leg for the policy, SB3's
``episode_start``), logs the progress (waypoint k of n, distance left) to the
``mission`` channel of the raw log and to :mod:`logging`, and the last one stops the
vehicle. A pose estimate less than ``safety.fence_margin`` inside the geofence is a
latching ``geofence:breach`` issue: a commanded stop in the same tick, then FAULT
(docs/PROTOCOLS.md §6).

While the fix is lost the position is dead-reckoned from the last estimate with
the measured speed and steering and the IMU heading, and handed to the perception
as a not-valid fix (the grid is not updated, the pose keeps moving).
"""

from __future__ import annotations

import json
import logging
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from carnav_env.action import decode_action
from carnav_env.missions import Mission
from carnav_env.missions.progress import MissionProgress
from carnav_env.observe import ObservationBuilder
from carnav_env.perception import GridSpec, PerceptionResult
from carnav_env.sensors import (
    Attitude,
    GnssFix,
    antenna_position,
    tangent_plane,
    yaw_to_heading,
)
from hw.clock import Clock
from hw.config import HwConfig
from hw.drivers.actuators import ActuatorBackend
from hw.drivers.base import LatestSlot
from hw.observation import env_ranges, to_attitude, to_gnss_fix
from hw.safety import (
    Command,
    CommandConditioner,
    FreshnessMonitor,
    Health,
    Heartbeat,
    Issue,
    SafetyState,
    SafetyStateMachine,
    SensorSnapshot,
)
from hw.types import Imu, InsStatus, LaserScan, NavSatFix

log = logging.getLogger(__name__)


@dataclass
class SensorHub:
    """The latest-value slots the adapter reads (one per input)."""

    scan: LatestSlot[LaserScan]
    imu: LatestSlot[Imu]
    fix: LatestSlot[NavSatFix]
    ins: LatestSlot[InsStatus] | None = None

    def snapshot(self, feedback=None) -> SensorSnapshot:
        """The newest sample of every slot."""
        return SensorSnapshot(
            scan=self.scan.latest(),
            imu=self.imu.latest(),
            fix=self.fix.latest(),
            ins=None if self.ins is None else self.ins.latest(),
            feedback=feedback,
        )


@dataclass(frozen=True)
class Observed:
    """One tick's observation and what produced it."""

    obs: dict[str, np.ndarray]
    result: PerceptionResult
    distance_to_goal: float
    """Distance from the *estimated* car centre to the target [m]."""


@dataclass(frozen=True)
class TickRecord:
    """What happened in one tick (also logged as JSON to the raw log's ``tick`` channel)."""

    k: int
    t: float
    state: SafetyState
    command: Command
    volts: tuple[float, float] | None
    action: tuple[float, float] | None
    issues: tuple[Issue, ...]
    estimated_pose: tuple[float, float, float] | None
    distance_to_goal: float | None
    goal_reached: bool
    gnss_degraded: bool
    heartbeat: bool
    overrun: bool
    waypoint: int | None = None
    """Active waypoint of a mission (the number of waypoints once complete), else None."""
    distance_left: float | None = None
    """Distance left along a mission from the pose estimate [m], else None."""

    def to_json(self) -> str:
        """Compact JSON of the record (with ``wp`` and ``left`` on a mission)."""
        doc = {
            "k": self.k,
            "t": round(self.t, 6),
            "state": self.state.value,
            "steer": self.command.steer,
            "speed": self.command.speed,
            "volts": self.volts,
            "action": self.action,
            "issues": [str(i) for i in self.issues],
            "pose": self.estimated_pose,
            "dist": self.distance_to_goal,
            "goal": self.goal_reached,
            "degraded": self.gnss_degraded,
            "hb": self.heartbeat,
            "overrun": self.overrun,
        }
        if self.waypoint is not None:
            doc["wp"] = self.waypoint
            doc["left"] = self.distance_left
        return json.dumps(doc, separators=(",", ":"))


class RealTimeAdapter:
    """The fixed-rate control loop of the vehicle (see the module docstring).

    Args:
        config: Hardware config; ``config.env`` is the policy's env config.
        policy: Anything with SB3's ``predict``.
        hub: Driver slots.
        actuators: The actuator backend.
        clock: Time source (a :class:`hw.clock.ManualClock` in tests).
        log: Optional ``log(channel, t, data)`` sink for the per-tick JSON (the raw log).
        viz: Optional :class:`carnav_env.viz.EpisodeRecorder` (``begin_episode`` already called).
        truth_pose: Optional callable giving the true pose to draw (emulation only).
        history: Ticks kept in :attr:`records`.
        warm_up: Run perception and the policy once at construction, so JIT compilation
            and first-call costs never land in a control tick.
        mission: A GPS waypoint mission in ``config.env.gnss``'s tangent plane (see
            :func:`hw.mission.mission_hw_config`), or ``None`` for ``config.target``.
    """

    def __init__(
        self,
        config: HwConfig,
        policy: Any,
        hub: SensorHub,
        actuators: ActuatorBackend,
        clock: Clock,
        log: Callable[[str, float, bytes], None] | None = None,
        viz: Any = None,
        truth_pose: Callable[[], np.ndarray] | None = None,
        history: int = 100_000,
        warm_up: bool = True,
        mission: Mission | None = None,
    ) -> None:
        self.config = config
        env = config.env
        self.policy = policy
        self.hub = hub
        self.actuators = actuators
        self.clock = clock
        self.log = log
        self.viz = viz
        self.truth_pose = truth_pose
        self.dt = env.dt
        self.spec = GridSpec.covering(config.bounds, env.grid)
        self.builder = ObservationBuilder(env, self.spec)
        self.target: tuple[float, float] = config.target
        """Target (x east, y north) in the tangent plane [m]; a mission moves it."""
        self.progress: MissionProgress | None = None
        """The mission's progress (``None`` without a mission)."""
        if mission is not None:
            self.progress = MissionProgress(mission, config.safety.fence_margin)
            self.target = self.progress.target
        self.monitor = FreshnessMonitor(
            config.safety, require_ins=config.position_source == "mip-nav"
        )
        self.conditioner = CommandConditioner(env.vehicle, config.safety, config.max_reverse_speed)
        self.fsm = SafetyStateMachine(config.safety)
        self.heartbeat = Heartbeat()
        self.records: deque[TickRecord] = deque(maxlen=history)
        self.cmd = Command(0.0, 0.0)
        self.k = 0
        self.goal_reached = False
        self.overruns = 0
        self.consecutive_overruns = 0
        self._enabled = False
        self._policy_state: Any = None
        self._episode_start = True
        self._last_scan_seq: int | None = None
        self._good_fix: GnssFix | None = None
        self._est_pose: np.ndarray | None = None
        self._est_time: float | None = None
        self._plane = tangent_plane(env.gnss)
        self._stop_loop = False
        self._track_bad_since: float | None = None
        if warm_up:
            self.warm_up()

    def warm_up(self) -> None:
        """Run perception and ``policy.predict`` once on a dummy input, then reset the map."""
        env = self.config.env
        lat, lon, h = env.gnss.origin_lat_deg, env.gnss.origin_lon_deg, env.gnss.origin_h
        ranges = np.full(env.lidar.n_beams, env.lidar.max_range, dtype=np.float32)
        obs, _ = self.builder.observe(
            ranges,
            GnssFix(lat, lon, h, 0.0, True),
            Attitude(0.0, 0.0, 0.0),
            target=self.target,
            speed=0.0,
            steer=0.0,
        )
        try:
            self.policy.predict(obs, state=None, episode_start=np.array([True]), deterministic=True)
        except Exception:  # noqa: BLE001 - a failing policy is caught again in the first tick
            pass
        self.builder.reset()

    # ------------------------------------------------------------------ helpers
    def _position_fix(self, snap: SensorSnapshot, health: Health, t: float) -> GnssFix | None:
        """A fix for the perception: the current one, or dead reckoning while it is lost."""
        fix = snap.fix
        stale = any(i.source == "gnss" for i in health.issues) or health.gnss_degraded
        if fix is not None and fix.has_fix and not stale:
            g = to_gnss_fix(fix, self.config.env.gnss.origin_h)
            self._good_fix = g
            return g
        if self._est_pose is None or self._good_fix is None or snap.imu is None:
            return None
        # Dead reckoning from the last estimate (rear-axle speed along the IMU heading).
        fb = snap.feedback
        v = 0.0 if fb is None else fb.speed * math.cos(fb.steering_angle)
        th = yaw_to_heading(snap.imu.yaw)
        dt = max(0.0, t - (self._est_time if self._est_time is not None else t))
        x = float(self._est_pose[0]) + v * math.cos(th) * dt
        y = float(self._est_pose[1]) + v * math.sin(th) * dt
        e, n, u = antenna_position(np.array([x, y, th]), self.config.env.gnss)
        lat, lon, h = self._plane.from_enu(e, n, u)
        return GnssFix(lat, lon, h, t, False)

    def _observe(
        self, snap: SensorSnapshot, health: Health, t: float, extra: list[Issue]
    ) -> Observed | None:
        if snap.scan is None or snap.imu is None or not snap.imu.valid:
            return None
        fix = self._position_fix(snap, health, t)
        if fix is None:
            return None
        scan_fresh = not any(i.source == "scan" for i in health.issues)
        new_scan = snap.scan.stamp.seq != self._last_scan_seq
        steer = snap.feedback.steering_angle if snap.feedback is not None else self.cmd.steer
        try:
            obs, result = self.builder.observe(
                env_ranges(snap.scan, self.config.env.lidar),
                fix,
                to_attitude(snap.imu),
                target=self.target,
                speed=self.cmd.speed,
                steer=steer,
                integrate=new_scan and scan_fresh,
            )
        except ValueError as exc:
            extra.append(Issue("perception", "invalid", str(exc)))
            return None
        self._last_scan_seq = snap.scan.stamp.seq
        self._est_pose = result.pose
        self._est_time = t
        distance = math.dist(self.target, (float(result.pose[0]), float(result.pose[1])))
        return Observed(obs, result, distance)

    def _tracking_issue(self, feedback, t: float) -> Issue | None:
        """Steering encoder vs command error over its limit too long (docs/PROTOCOLS.md §6)."""
        cfg = self.config.safety
        if feedback is None or not math.isfinite(cfg.steer_tracking_error) or not self._enabled:
            self._track_bad_since = None
            return None
        err = abs(feedback.steering_angle - self.cmd.steer)
        if err <= cfg.steer_tracking_error:
            self._track_bad_since = None
            return None
        if self._track_bad_since is None:
            self._track_bad_since = t
        if t - self._track_bad_since >= cfg.steer_tracking_time:
            return Issue("actuator", "mismatch", f"steering error {err:.3f} rad", latching=True)
        return None

    def _decide(
        self, observed: Observed
    ) -> tuple[tuple[float, float] | None, tuple[float, float] | None, Issue | None]:
        """``(action, (u1, φ̇), None)`` from the policy, or ``(None, None, issue)``."""
        try:
            action, self._policy_state = self.policy.predict(
                observed.obs,
                state=self._policy_state,
                episode_start=np.array([self._episode_start]),
                deterministic=True,
            )
        except Exception as exc:  # noqa: BLE001 - any policy failure must stop the car
            return None, None, Issue("policy", "exception", f"{type(exc).__name__}: {exc}", True)
        self._episode_start = False
        try:
            drive = decode_action(action, self.config.env.vehicle)
        except (TypeError, ValueError) as exc:  # ill-shaped, NaN, inf or not numbers
            return None, None, Issue("policy", "invalid", str(exc), True)
        a = np.asarray(action, dtype=np.float64)
        return (float(a[0]), float(a[1])), drive, None

    # ------------------------------------------------------------------ the tick
    def step(self, overrun: bool = False) -> TickRecord:
        """One control tick at the clock's current time."""
        t = self.clock.now()
        env = self.config.env
        extra: list[Issue] = []
        try:
            feedback = self.actuators.read_feedback()
        except Exception as exc:  # noqa: BLE001 - a dead actuator chain is a fault
            feedback = None
            extra.append(Issue("actuator", "exception", str(exc), latching=True))
        snap = self.hub.snapshot(feedback)
        health = self.monitor.check(snap, t)
        if overrun:
            self.consecutive_overruns += 1
            self.overruns += 1
        else:
            self.consecutive_overruns = 0
        mismatch = self._tracking_issue(feedback, t)
        if mismatch is not None:
            extra.append(mismatch)
        if self.consecutive_overruns > self.config.safety.max_consecutive_overruns:
            extra.append(Issue("overrun", "late", f"{self.consecutive_overruns} ticks late"))
        observed = self._observe(snap, health, t, extra)
        if observed is not None and self.progress is not None:
            observed = self._mission_step(observed, t, extra)
        elif observed is not None and self.fsm.state == SafetyState.ACTIVE:
            if observed.distance_to_goal <= env.goal_tolerance:
                self.goal_reached = True
                self.fsm.stop()
        state = self.fsm.update(t, health, tuple(extra), self.cmd.speed)

        action = drive = None
        if state == SafetyState.ACTIVE:
            issue = None
            if observed is None:
                issue = Issue("perception", "missing", "no observation")
            else:
                action, drive, issue = self._decide(observed)
            if issue is not None:
                extra.append(issue)
                state = self.fsm.update(t, Health(health.issues), (issue,), self.cmd.speed)

        if state == SafetyState.ACTIVE and drive is not None:
            u1, phidot = drive
            if self.progress is not None:  # the active leg's speed limit
                u1 = self.progress.limit_speed(u1)
            cap = self.config.safety.degraded_speed if health.gnss_degraded else None
            cmd = self.conditioner.condition(
                self.cmd.steer + phidot * self.dt, u1, self.cmd, self.dt, cap
            )
        elif state == SafetyState.STOPPING:
            cmd = self.conditioner.stop(self.cmd, self.dt)
        else:
            cmd = Command(self.cmd.steer, 0.0)

        volts = None
        if state in (SafetyState.FAULT, SafetyState.DISARMED):
            if self._enabled or self.k == 0:
                self.actuators.disable()
                self._enabled = False
        else:
            if not self._enabled:
                self.actuators.enable()
                self._enabled = True
            volts = self.actuators.write(cmd.steer, cmd.speed)
        beat = self.heartbeat.tick(alive=state != SafetyState.FAULT)
        self.actuators.heartbeat(beat)
        self.cmd = cmd

        pose = None if observed is None else tuple(float(v) for v in observed.result.pose)
        rec = TickRecord(
            self.k,
            t,
            state,
            cmd,
            volts,
            action,
            health.issues + tuple(extra),
            pose,  # type: ignore[arg-type]
            None if observed is None else observed.distance_to_goal,
            self.goal_reached,
            health.gnss_degraded,
            beat,
            overrun,
            *self._progress_fields(observed),
        )
        self.records.append(rec)
        if self.log is not None:
            self.log("tick", t, rec.to_json().encode())
        if self.viz is not None and observed is not None:
            self._log_viz(rec, observed, snap)
        self.k += 1
        return rec

    def _mission_step(self, observed: Observed, t: float, extra: list[Issue]) -> Observed:
        """Waypoint arrivals and the geofence on the pose estimate (module docstring)."""
        progress = self.progress
        x, y = float(observed.result.pose[0]), float(observed.result.pose[1])
        if progress.breached(x, y):
            c = progress.clearance(x, y)
            where = f"{c:.2f} m inside" if c >= 0 else f"{-c:.2f} m outside"
            detail = f"pose ({x:.2f}, {y:.2f}) {where} the fence, margin {progress.fence_margin} m"
            extra.append(Issue("geofence", "breach", detail, latching=True))
            return observed
        if self.fsm.state != SafetyState.ACTIVE or not progress.update(x, y, t):
            return observed
        k, n = progress.index, progress.n
        left = progress.distance_left(x, y)
        log.info("waypoint %d of %d reached at t=%.2f s, %.1f m left", k, n, t, left)
        if self.log is not None:
            event = {"t": round(t, 6), "reached": k - 1, "waypoint": k, "of": n, "left": left}
            self.log("mission", t, json.dumps(event, separators=(",", ":")).encode())
        if progress.complete:
            self.goal_reached = True
            self.fsm.stop()
            return observed
        self.target = progress.target
        self._episode_start = True  # a new leg: the policy's memory belongs to the old goal
        return self._observe_again(observed)

    def _observe_again(self, observed: Observed) -> Observed:
        """``observed`` with the goal of the new target (same scan, same pose)."""
        result = observed.result
        obs = self.builder.retarget(observed.obs, result.pose, self.target)
        distance = math.dist(self.target, (float(result.pose[0]), float(result.pose[1])))
        return Observed(obs, result, distance)

    def _progress_fields(self, observed: Observed | None) -> tuple[int | None, float | None]:
        if self.progress is None:
            return None, None
        if observed is None:
            return self.progress.index, None
        x, y = float(observed.result.pose[0]), float(observed.result.pose[1])
        return self.progress.index, self.progress.distance_left(x, y)

    def _viz_progress(self, pose: np.ndarray) -> dict[str, Any]:
        """A mission's ``waypoint``, ``distance_left`` and geodetic position for the recorder."""
        if self.progress is None:
            return {}
        lat, lon, _ = self.progress.mission.to_geodetic(np.asarray(pose, dtype=np.float64)[:2])
        x, y = float(pose[0]), float(pose[1])
        return {
            "waypoint": self.progress.index,
            "distance_left": self.progress.distance_left(x, y),
            "geo": (float(lat), float(lon)),
        }

    def _log_viz(self, rec: TickRecord, observed: Observed, snap: SensorSnapshot) -> None:
        est = observed.result.pose
        truth = est if self.truth_pose is None else self.truth_pose()
        steer = snap.feedback.steering_angle if snap.feedback is not None else rec.command.steer
        self.viz.log_step(
            rec.k,
            rec.t,
            truth,
            estimated_pose=est,
            steer=steer,
            speed=rec.command.speed,
            distance_to_goal=observed.distance_to_goal,
            scan_points=observed.result.points,
            crop=observed.result.crop,
            grid=self.builder.perception.grid.probability,
            **self._viz_progress(truth),
        )
        if rec.action is not None:
            diag = getattr(self.policy, "last_diagnostics", None)
            if diag is not None:
                self.viz.log_diagnostics(diag, rec.k)

    # ------------------------------------------------------------------ the loop
    def request_stop_loop(self) -> None:
        """Make :meth:`run` return after the current tick."""
        self._stop_loop = True

    def run(
        self,
        max_time: float | None = None,
        until: Callable[[TickRecord], bool] | None = None,
    ) -> TickRecord | None:
        """Tick on absolute deadlines until ``until(record)``, ``max_time`` or a stop request.

        Returns:
            The last tick's record.
        """
        clock = self.clock
        t0 = next_t = clock.now()
        last = None
        overrun = False
        self._stop_loop = False
        while not self._stop_loop:
            clock.sleep_until(next_t)
            last = self.step(overrun)
            next_t += self.dt
            now = clock.now()
            overrun = now > next_t
            if overrun:  # skip the deadlines already missed, never drift
                next_t += math.ceil((now - next_t) / self.dt) * self.dt
            if until is not None and until(last):
                break
            if max_time is not None and now - t0 >= max_time:
                break
        return last
