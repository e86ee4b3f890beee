"""The adapter on the emulated vehicle: fault injection with the time to the commanded stop.

Every run here is lock-step on a :class:`hw.clock.ManualClock`: the plant and the
emulators advance to each tick's time, the harness waits until the real drivers have
published what went over the loopback socket and ptys, then the adapter ticks. So the
stop times asserted below are exact tick times, independent of the machine's load.
"""

from contextlib import contextmanager

import numpy as np
import pytest

from carnav_env.scenarios import make_scenario
from controllers import make_policy
from hw.adapter import RealTimeAdapter
from hw.clock import ManualClock, ScaledClock
from hw.config import HwConfig, SafetyConfig
from hw.emulators.vehicle import EmulatedVehicle, EmulationConfig, run_free, run_lockstep
from hw.safety import SafetyState

S = SafetyState
FAULT_K = 60  # inject at t = 3.0 s, while driving at speed
EPS = 1e-9


@contextmanager
def emulated(safety=None, policy=None, clock=None):
    layout = make_scenario("paper").sample(np.random.default_rng(0))
    cfg = HwConfig(target=layout.target, bounds=layout.bounds, safety=safety or SafetyConfig())
    clock = clock or ManualClock()
    veh = EmulatedVehicle(cfg, layout, clock, np.random.default_rng(0))
    try:
        policy = policy or make_policy("potential-field", cfg.env)
        adapter = RealTimeAdapter(veh.config, policy, veh.hub, veh.daq, clock)
        veh.start()
        adapter.fsm.start()
        yield adapter, veh
        assert veh.sync_misses == 0  # lock-step saw everything it emitted arrive
    finally:
        veh.close()


def first_stop(records, t0):
    return next(r for r in records if r.t >= t0 - EPS and r.state in (S.STOPPING, S.FAULT))


def check_ramp(adapter, records, stop):
    """From the stop tick on: steering held, |u1| falls by brake·dt per tick down to 0."""
    dt = adapter.dt
    brake = adapter.config.safety.brake_decel
    after = [r for r in records if r.k >= stop.k - 1]
    prev = after[0]
    assert prev.state == S.ACTIVE and prev.command.speed > 0.5  # it was moving
    zero_at = None
    for r in after[1:]:
        if zero_at is None:
            assert r.command.steer == prev.command.steer
            assert prev.command.speed - r.command.speed == pytest.approx(
                min(brake * dt, prev.command.speed), abs=1e-9
            )
            if r.command.speed == 0.0:
                zero_at = r
        if zero_at is not None and r.state not in (S.STOPPING,):
            break
        prev = r
    assert zero_at is not None
    assert zero_at.t - stop.t <= after[0].command.speed / brake + EPS


def test_scanner_disconnect_mid_run_stops_reconnects_and_resumes():
    with emulated() as (adapter, veh):
        seen = {}

        def inject(k, t):
            if k == FAULT_K:
                seen["last_scan"] = veh.lms.scans.latest().stamp.host_time
                veh.server.refuse = True
                veh.server.drop_clients()
            if k == FAULT_K + 10:  # the scanner comes back 0.5 s later
                veh.server.refuse = False
                assert veh.lms.connected.wait(10.0)
                deadline = 0
                while veh.server.subscribed_clients < 1 and deadline < 2000:
                    deadline += 1
                    veh.lms.connected.wait(0.005)

        res = run_lockstep(adapter, veh, 6.0, on_tick=inject)
        recs = res.records
        stop = first_stop(recs, FAULT_K * adapter.dt)
        cfg = adapter.config.safety
        assert any(i.source == "scan" and i.kind == "stale" for i in stop.issues)
        assert stop.t - seen["last_scan"] <= adapter.dt + cfg.scan_max_age + EPS
        assert stop.t - seen["last_scan"] > cfg.scan_max_age - EPS  # not before it went stale
        check_ramp(adapter, recs, stop)
        assert veh.lms.stats.connects >= 2 and veh.lms.stats.disconnects >= 1
        resumed = [r for r in recs if r.k > stop.k and r.state == S.ACTIVE]
        assert resumed, "the vehicle never resumed after the scanner reconnected"
        assert not any(r.state == S.FAULT for r in recs)
        assert resumed[-1].distance_to_goal < resumed[0].distance_to_goal - 1.0  # moving again
        assert not res.collided


def test_gnss_fix_loss_stops_by_default_and_resumes_when_it_returns():
    with emulated() as (adapter, veh):

        def inject(k, t):
            if k == FAULT_K:
                veh.nmea_pty.fix_lost = True
            if k == FAULT_K + 20:
                veh.nmea_pty.fix_lost = False

        res = run_lockstep(adapter, veh, 6.0, on_tick=inject)
        t_fault = FAULT_K * adapter.dt
        stop = first_stop(res.records, t_fault)
        assert any(i.source == "gnss" for i in stop.issues)
        assert stop.t - t_fault <= adapter.dt + adapter.config.safety.gnss_max_age + EPS
        check_ramp(adapter, res.records, stop)
        assert any(r.state == S.ACTIVE for r in res.records if r.t > t_fault + 1.0)
        assert not any(r.state == S.FAULT for r in res.records)


def test_gnss_fix_loss_degrades_then_stops_when_configured():
    safety = SafetyConfig(gnss_loss="degrade", degraded_speed=0.5, degraded_max_time=1.0)
    with emulated(safety) as (adapter, veh):

        def inject(k, t):
            if k == FAULT_K:
                veh.nmea_pty.fix_lost = True

        res = run_lockstep(adapter, veh, 5.5, on_tick=inject)
        t_fault = FAULT_K * adapter.dt
        degraded = [r for r in res.records if r.gnss_degraded and r.state == S.ACTIVE]
        assert degraded and degraded[0].t == pytest.approx(t_fault)
        assert all(abs(r.command.speed) <= 0.5 + EPS for r in degraded)
        # Dead reckoning keeps the estimated pose moving while the fix is lost.
        p0, p1 = np.array(degraded[0].estimated_pose), np.array(degraded[-1].estimated_pose)
        assert np.hypot(*(p1 - p0)[:2]) > 0.3
        stop = first_stop(res.records, t_fault)
        assert any(i.source == "gnss" for i in stop.issues)
        assert stop.t - t_fault <= safety.degraded_max_time + adapter.dt + EPS
        assert stop.t - t_fault >= safety.degraded_max_time - EPS
        assert res.records[-1].command.speed == 0.0


def test_imu_stale_stops():
    with emulated() as (adapter, veh):
        seen = {}

        def inject(k, t):
            if k == FAULT_K:
                seen["last_imu"] = veh.gx.imu.latest().stamp.host_time
                veh.gx_pty.frozen = True

        res = run_lockstep(adapter, veh, 5.0, on_tick=inject)
        stop = first_stop(res.records, FAULT_K * adapter.dt)
        assert any(i.source == "imu" and i.kind == "stale" for i in stop.issues)
        assert stop.t - seen["last_imu"] <= adapter.dt + adapter.config.safety.imu_max_age + EPS
        check_ramp(adapter, res.records, stop)
        assert res.records[-1].command.speed == 0.0 and res.records[-1].state == S.ARMED


class FailingPolicy:
    """The reference policy, returning NaN (or raising) from decision ``fail_at`` on."""

    def __init__(self, env_config, fail_at, mode):
        self.inner = make_policy("potential-field", env_config)
        self.calls = 0
        self.fail_at = fail_at
        self.mode = mode
        self.last_diagnostics = None

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        self.calls += 1
        action, state = self.inner.predict(obs, state, episode_start, deterministic)
        if self.calls > self.fail_at:
            if self.mode == "raise":
                raise RuntimeError("policy crashed")
            action = np.array([np.nan, 0.0], dtype=np.float32)
        return action, state


@pytest.mark.parametrize("mode", ["nan", "raise"])
def test_bad_policy_output_stops_in_the_same_tick_and_latches_fault(mode):
    env_cfg = HwConfig().env
    policy = FailingPolicy(env_cfg, fail_at=60, mode=mode)  # + 1 warm-up call
    with emulated(policy=policy) as (adapter, veh):
        res = run_lockstep(adapter, veh, 5.0)
        bad = next(r for r in res.records if any(i.source == "policy" for i in r.issues))
        assert bad.state == S.STOPPING and bad.action is None  # the same tick
        assert any(i.latching for i in bad.issues)
        check_ramp(adapter, res.records, bad)
        fault = next(r for r in res.records if r.state == S.FAULT)
        assert all(r.state == S.FAULT for r in res.records if r.k >= fault.k)
        # Drives disabled, nothing written after the fault, heartbeat frozen.
        assert veh.daq.enable_changes[-1][1] is False
        assert veh.daq.enable_changes[-1][0] == pytest.approx(fault.t)
        assert all(w.t < fault.t + EPS for w in veh.daq.writes)
        beats = {r.heartbeat for r in res.records if r.k > fault.k}
        assert len(beats) == 1
        assert veh.daq.heartbeats[-1][0] <= fault.t + EPS


def test_free_running_deadline_loop_on_a_scaled_clock():
    # Real threads and sleeps: 3 s of emulated time at 2x (at 5x a tick's wall budget of
    # 10 ms was missed on a loaded 2-core machine). Lenient bounds (shared CI cores).
    clock = ScaledClock(2.0)
    with emulated(clock=clock) as (adapter, veh):
        res = run_free(adapter, veh, max_time=3.0)
        ticks = res.records
        assert len(ticks) >= 0.5 * 3.0 / adapter.dt
        gaps = np.diff([r.t for r in ticks])
        assert np.median(gaps) == pytest.approx(adapter.dt, rel=0.2)
        assert not any(r.state == S.FAULT for r in ticks)
        assert veh.plant.distance_travelled > 0.5


def test_steering_that_does_not_follow_its_command_latches_a_fault():
    safety = SafetyConfig(steer_tracking_error=0.05, steer_tracking_time=0.2)
    with emulated(safety) as (adapter, veh):

        def inject(k, t):
            if k == FAULT_K:  # the steering jams at the end stop opposite to its command
                p, vp = veh.plant, adapter.config.env.vehicle
                side = -1.0 if adapter.cmd.steer >= 0 else 1.0
                p.state[3] = p.state[2] + side * vp.max_steer
                p.steer_slew = 0.0

        res = run_lockstep(adapter, veh, 5.0, on_tick=inject)
        bad = next(r for r in res.records if any(i.kind == "mismatch" for i in r.issues))
        assert bad.state == S.STOPPING
        assert bad.t == pytest.approx(FAULT_K * adapter.dt + safety.steer_tracking_time)
        assert res.records[-1].state == S.FAULT


@pytest.mark.parametrize(
    "field, value",
    [
        ("scan_hz", 0.0),
        ("nmea_hz", float("nan")),
        ("ahrs_hz", 2.5),
        ("gps_hz", 0),
        ("dialect", "C"),
        ("geoid_sep", float("inf")),
        ("sync_timeout", -1.0),
        ("scan_resolution", 0.3),
        ("dist_scale", 0.0),
    ],
)
def test_emulation_config_names_the_bad_setting(field, value):
    with pytest.raises(ValueError, match=rf"EmulationConfig\.{field}=.* is invalid"):
        EmulationConfig(**{field: value})
    assert EmulationConfig(scan_hz=None, nmea_hz=12.5).nmea_hz == 12.5
