"""Safety layer units: freshness, conditioning, the latched state machine, heartbeat."""

import math

import numpy as np
import pytest

from carnav_env.config import VehicleParams
from hw.config import ActuatorConfig, HwConfig, SafetyConfig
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
from hw.types import FIX, NO_FIX, ActuatorFeedback, Imu, LaserScan, NavSatFix, Stamp

S = SafetyState


def snap(t_scan=0.0, t_imu=0.0, t_fix=0.0, t_fb=0.0, fix_status=FIX, imu_yaw=0.0, degraded=False):
    st = lambda t: Stamp(t, 0)  # noqa: E731
    return SensorSnapshot(
        scan=LaserScan(
            st(t_scan), -1.0, 0.1, 0.0, 0.05, 0.0, 80.0, np.ones(3, np.float32), degraded=degraded
        ),
        imu=Imu(st(t_imu), 0.0, 0.0, imu_yaw),
        fix=NavSatFix(
            st(t_fix),
            fix_status,
            14.0 if fix_status >= 0 else math.nan,
            100.0 if fix_status >= 0 else math.nan,
            2.0,
        ),
        feedback=ActuatorFeedback(st(t_fb), 0.0, 0.0, True),
    )


def test_freshness_limits_are_inclusive_and_name_the_sensor():
    cfg = SafetyConfig(scan_max_age=0.15, imu_max_age=0.1, gnss_max_age=0.6)
    m = FreshnessMonitor(cfg)
    # Limits are inclusive: exactly the limit is still fresh; only the IMU is too old here.
    h = m.check(snap(t_scan=1.0, t_imu=0.89, t_fix=1.0, t_fb=1.0), 1.0)
    assert [str(i.source) + ":" + i.kind for i in h.issues] == ["imu:stale"]
    h = m.check(snap(t_scan=0.84, t_imu=1.0, t_fix=1.0, t_fb=1.0), 1.0)
    assert [i.source for i in h.issues] == ["scan"]
    assert m.check(snap(t_scan=0.875, t_imu=0.9375, t_fix=0.5, t_fb=1.0), 1.0).ok


def test_missing_invalid_and_degraded_inputs():
    m = FreshnessMonitor(SafetyConfig())
    h = m.check(SensorSnapshot(), 0.0)
    assert {i.source for i in h.issues} == {"scan", "imu", "gnss", "feedback"}
    assert all(i.kind == "missing" for i in h.issues)
    assert [i.kind for i in m.check(snap(imu_yaw=math.nan), 0.0).issues] == ["invalid"]
    assert [i.kind for i in m.check(snap(degraded=True), 0.0).issues] == ["degraded"]
    assert [i.kind for i in m.check(snap(fix_status=NO_FIX), 0.0).issues] == ["no_fix"]


def test_gnss_degrade_is_bounded_in_time():
    m = FreshnessMonitor(SafetyConfig(gnss_loss="degrade", degraded_max_time=2.0))
    for t in (0.0, 1.0, 2.0):
        h = m.check(snap(t, t, t, t, fix_status=NO_FIX), t)
        assert h.ok and h.gnss_degraded
    h = m.check(snap(2.05, 2.05, 2.05, 2.05, fix_status=NO_FIX), 2.05)
    assert not h.ok and not h.gnss_degraded
    assert m.check(snap(3, 3, 3, 3), 3.0).ok  # the fix is back: timer reset
    assert m.check(snap(4, 4, 4, 4, fix_status=NO_FIX), 4.0).gnss_degraded


def test_conditioner_saturates_then_rate_limits():
    veh = VehicleParams(max_accel=2.0)
    c = CommandConditioner(veh, SafetyConfig(), max_reverse=0.5)
    dt = 0.05
    out = c.condition(1.0, 5.0, Command(0.0, 1.95), dt)
    assert out.steer == pytest.approx(veh.max_steer_rate * dt)  # rate limit after saturation
    assert out.speed == pytest.approx(2.0)  # saturated at max_speed, within the accel limit
    out = c.condition(-1.0, -3.0, Command(0.0, 0.0), dt)
    assert out.speed == pytest.approx(-0.1)  # accel limit 2 m/s² · 0.05 s
    assert c.condition(0.0, -3.0, Command(0.0, -0.45), dt).speed == pytest.approx(-0.5)
    assert c.condition(0.0, 5.0, Command(0.0, 1.0), dt, speed_cap=0.5).speed == pytest.approx(0.9)
    with pytest.raises(ValueError, match="not finite"):
        c.condition(math.nan, 0.0, Command(0.0, 0.0), dt)


def test_lateral_acceleration_limit():
    veh = VehicleParams()
    c = CommandConditioner(veh, SafetyConfig(max_lateral_accel=1.0), veh.max_speed)
    out = c.condition(0.5, 2.0, Command(0.5, 2.0), 0.05)
    assert out.steer == pytest.approx(math.atan(veh.wheelbase * 1.0 / 4.0))


def test_stop_ramps_at_brake_decel_and_holds_steering():
    c = CommandConditioner(VehicleParams(), SafetyConfig(brake_decel=2.0), 2.0)
    cmd, speeds = Command(0.3, 1.0), []
    while cmd.speed != 0.0:
        cmd = c.stop(cmd, 0.05)
        speeds.append(cmd.speed)
        assert cmd.steer == 0.3
    assert speeds == pytest.approx([0.9 - 0.1 * i for i in range(10)], abs=1e-9)
    inf = CommandConditioner(VehicleParams(), SafetyConfig(brake_decel=math.inf), 2.0)
    assert inf.stop(Command(0.1, -1.5), 0.05) == Command(0.1, 0.0)


def _ok() -> Health:
    return Health()


def _stale() -> Health:
    return Health((Issue("scan", "stale"),))


def test_state_machine_arm_start_stop_resume():
    m = SafetyStateMachine(SafetyConfig(resume_ticks=3))
    assert m.update(0, _stale(), (), 0.0) == S.DISARMED
    m.start()
    assert m.update(1, _stale(), (), 0.0) == S.DISARMED  # never arms while unhealthy
    assert m.update(2, _ok(), (), 0.0) == S.ARMED
    assert [m.update(t, _ok(), (), 0.0) for t in (3, 4, 5)] == [S.ARMED, S.ACTIVE, S.ACTIVE]
    assert m.update(6, _stale(), (), 1.0) == S.STOPPING  # the first bad tick stops
    assert m.update(7, _ok(), (), 0.5) == S.STOPPING
    assert m.update(8, _ok(), (), 0.0) == S.ARMED  # stopped, recoverable
    # Healthy since tick 7, so resume_ticks=3 is met at tick 9.
    assert m.update(9, _ok(), (), 0.0) == S.ACTIVE
    m.stop()
    assert m.update(11, _ok(), (), 1.0) == S.STOPPING
    assert m.update(12, _ok(), (), 0.0) == S.ARMED
    assert all(m.update(13 + i, _ok(), (), 0.0) == S.ARMED for i in range(5))  # "go" cleared


def test_latching_fault_needs_an_operator_reset():
    m = SafetyStateMachine(SafetyConfig(resume_ticks=1))
    m.start()
    m.update(0, _ok(), (), 0.0)
    assert m.update(1, _ok(), (), 0.0) == S.ACTIVE
    nan = Issue("policy", "nan", latching=True)
    assert m.update(2, _ok(), (nan,), 1.0) == S.STOPPING
    assert m.update(3, _ok(), (), 0.5) == S.STOPPING
    assert m.update(4, _ok(), (), 0.0) == S.FAULT
    assert all(m.update(5 + i, _ok(), (), 0.0) == S.FAULT for i in range(5))
    m.start()
    assert m.update(10, _ok(), (), 0.0) == S.FAULT  # start does not clear a latch
    m.reset()
    assert m.update(11, _ok(), (), 0.0) == S.DISARMED
    assert m.reason[0].kind == "nan"


def test_no_auto_resume_needs_a_new_start():
    m = SafetyStateMachine(SafetyConfig(resume_ticks=1, auto_resume=False))
    m.start()
    m.update(0, _ok(), (), 0.0)
    m.update(1, _ok(), (), 0.0)
    m.update(2, _stale(), (), 1.0)
    assert m.update(3, _ok(), (), 0.0) == S.ARMED
    assert m.update(4, _ok(), (), 0.0) == S.ARMED
    m.start()
    assert m.update(5, _ok(), (), 0.0) == S.ACTIVE


def test_estop_is_immediate_and_latched():
    m = SafetyStateMachine(SafetyConfig(resume_ticks=1))
    m.start()
    m.update(0, _ok(), (), 0.0)
    m.update(1, _ok(), (), 0.0)
    m.estop()
    assert m.update(2, _ok(), (), 2.0) == S.FAULT
    assert m.transitions[-1][2] == "e-stop"


def test_heartbeat_toggles_only_while_alive():
    hb = Heartbeat()
    assert [hb.tick(True) for _ in range(4)] == [True, False, True, False]
    assert [hb.tick(False) for _ in range(3)] == [False, False, False]


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="scan_max_age"):
        SafetyConfig(scan_max_age=0.0)
    with pytest.raises(ValueError, match="gnss_loss"):
        SafetyConfig(gnss_loss="panic")
    with pytest.raises(ValueError, match="steer_at_10v"):
        HwConfig(actuators=ActuatorConfig(steer_at_10v=0.3))
    with pytest.raises(ValueError, match="bounds"):
        HwConfig(bounds=(0, 0, -1, 1))
    assert HwConfig(safety=SafetyConfig(max_reverse_speed=0.5)).max_reverse_speed == 0.5
