"""The analog command protocol: typed drive commands ↔ the ±10 V of the Copley drives."""

import math
from dataclasses import replace

import numpy as np
import pytest

from hw.config import ActuatorConfig
from hw.protocols.analog import MIN_COS_STEER, command_to_volts, volts_to_command

CFG = ActuatorConfig(steer_at_10v=math.radians(40), speed_at_10v=3.0, volt_limit=9.5)


def test_known_volts_for_the_rear_and_front_speed_references():
    vs, vd = command_to_volts(math.radians(20), 1.5, CFG)
    assert vs == pytest.approx(5.0, abs=1e-12)  # half of the +10 V angle
    assert vd == pytest.approx(1.5 * math.cos(math.radians(20)) / 3.0 * 10.0, abs=1e-12)
    front = replace(CFG, speed_reference="front")
    assert command_to_volts(math.radians(20), 1.5, front) == pytest.approx((5.0, 5.0), abs=1e-12)
    assert command_to_volts(-math.radians(10), -0.6, front) == pytest.approx((-2.5, -2.0))


@pytest.mark.parametrize("reference", ["rear", "front"])
def test_volts_round_trip_to_the_command_inside_the_limit(reference):
    cfg = replace(CFG, speed_reference=reference)
    rng = np.random.default_rng(0)
    for steer, speed in rng.uniform((-0.6, -2.8), (0.6, 2.8), (200, 2)):
        volts = command_to_volts(steer, speed, cfg)
        assert max(abs(v) for v in volts) < cfg.volt_limit
        assert volts_to_command(*volts, cfg) == pytest.approx((steer, speed), rel=1e-12, abs=1e-12)


def test_volts_are_clamped_to_the_limit_with_their_sign():
    assert command_to_volts(1.0, 10.0, CFG) == (9.5, 9.5)
    assert command_to_volts(-1.0, -10.0, CFG) == (-9.5, -9.5)
    vs, vd = command_to_volts(1.0, 0.3, CFG)  # only the saturated channel is clamped
    assert vs == 9.5 and vd == pytest.approx(0.3 * math.cos(1.0) / 3.0 * 10.0)


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.0, math.inf), (-math.inf, 1.0)])
def test_a_non_finite_command_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="must be finite"):
        command_to_volts(*bad, CFG)


def test_rear_reference_at_a_right_angle_gives_no_front_speed():
    cfg = replace(CFG, steer_at_10v=math.pi)  # +5 V = 90° steering
    steer, speed = volts_to_command(5.0, 3.0, cfg)
    assert steer == pytest.approx(math.pi / 2) and abs(math.cos(steer)) <= MIN_COS_STEER
    assert speed == 0.0
