import math

import pytest

from carnav_env.config import (
    CarNavConfig,
    GridConfig,
    LidarConfig,
    VehicleParams,
    from_dict,
    load_toml,
)


def test_defaults_match_the_paper_car():
    v = VehicleParams()
    assert (v.length, v.width, v.wheelbase, v.max_speed) == (1.2, 0.8, 0.8, 2.0)
    assert v.max_steer == pytest.approx(math.radians(35))
    assert v.body_radius == pytest.approx(math.sqrt(0.4**2 + 0.4**2))
    c = CarNavConfig()
    assert (c.physics_hz, c.decision_hz, c.substeps) == (100.0, 20.0, 5)


@pytest.mark.parametrize(
    "make,name",
    [
        (lambda: VehicleParams(wheelbase=-1.0), "wheelbase"),
        (lambda: VehicleParams(max_steer=2.0), "max_steer"),
        (lambda: VehicleParams(max_speed=float("nan")), "max_speed"),
        (lambda: LidarConfig(n_beams=1), "n_beams"),
        (lambda: LidarConfig(dropout_prob=1.5), "dropout_prob"),
        (lambda: GridConfig(normalisation="bayes"), "normalisation"),
        (lambda: GridConfig(crop_size=32), "crop_size"),
        (lambda: CarNavConfig(decision_hz=30.0), "decision_hz"),
        (lambda: CarNavConfig(lidar=5), "lidar"),
    ],
)
def test_bad_values_are_named(make, name):
    with pytest.raises(ValueError, match=name):
        make()


def test_from_dict_nested_and_unknown_key(tmp_path):
    c = from_dict(CarNavConfig, {"lidar": {"n_beams": 361}, "decision_hz": 10.0})
    assert c.lidar.n_beams == 361 and c.decision_hz == 10.0
    with pytest.raises(ValueError, match="n_beam"):
        from_dict(CarNavConfig, {"lidar": {"n_beam": 361}})
    p = tmp_path / "c.toml"
    p.write_text("goal_tolerance = 0.3\n[vehicle]\nmax_speed = 1.5\n")
    c = load_toml(CarNavConfig, p)
    assert c.goal_tolerance == 0.3 and c.vehicle.max_speed == 1.5
