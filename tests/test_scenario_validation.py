"""Bad scenario, layout and motion settings: one error format naming the setting."""

from __future__ import annotations

import numpy as np
import pytest

from carnav_env.motion import LinearMotion, PathMotion
from carnav_env.scenarios import EmptyScenario, Layout, Mover, PaperScenario, RandomScenario

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _layout(**kw):
    base = dict(circles=np.zeros((0, 3)), polygons=(), start=(0, 0, 0), target=(5, 0))
    return Layout(**{**base, "bounds": (-10, -10, 10, 10), **kw})


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: RandomScenario(difficulty=1.5), "RandomScenario.difficulty=1.5 is invalid"),
        (lambda: RandomScenario(min_obstacles=-1), "RandomScenario.min_obstacles=-1 is invalid"),
        (
            lambda: RandomScenario(min_obstacles=5, max_obstacles=3),
            "RandomScenario.max_obstacles=3 is invalid: must be an integer >= 5",
        ),
        (lambda: RandomScenario(min_distance=0.0), "RandomScenario.min_distance=0.0 is invalid"),
        (
            lambda: RandomScenario(min_distance=20.0, max_distance=10.0),
            "RandomScenario.max_distance=10.0 is invalid: must be a finite number >= min_distance",
        ),
        (lambda: RandomScenario(box_fraction=2.0), "RandomScenario.box_fraction=2.0 is invalid"),
        (lambda: RandomScenario(clearance=-1.0), "RandomScenario.clearance=-1.0 is invalid"),
        (lambda: PaperScenario(obstacle_radius=0.0), "PaperScenario.obstacle_radius=0.0"),
        (lambda: EmptyScenario(max_bearing=4.0), "EmptyScenario.max_bearing=4.0 is invalid"),
        (lambda: _layout(bounds=(0, 0, -1, 1)), r"Layout.bounds=\(0, 0, -1, 1\) is invalid"),
        (lambda: _layout(polygons=(SQUARE[:2],)), r"Layout.polygons\[0\]=.* needs >= 3"),
        (lambda: _layout(polygons=(SQUARE, SQUARE[::-1])), r"Layout.polygons\[1\]=.*clockwise"),
        (lambda: Mover(LinearMotion((0, 0), (1, 0))), "Mover.radius=0.0 is invalid"),
        (lambda: LinearMotion((0.0, np.nan), (1, 0)), "LinearMotion.origin=.* is invalid"),
        (lambda: LinearMotion((0.0, 0.0), (1, 0, 2)), "LinearMotion.velocity_xy=.* is invalid"),
        (lambda: PathMotion(SQUARE[:1], 1.0), "PathMotion.waypoints=.* >= 2 finite points"),
        (lambda: PathMotion(SQUARE[[0, 0, 1]], 1.0), "PathMotion.waypoints=.* repeated"),
        (lambda: PathMotion(SQUARE, -1.0), "PathMotion.speed=-1.0 is invalid"),
        (lambda: PathMotion(SQUARE, 1.0, "spin"), "PathMotion.mode='spin' is invalid"),
    ],
)
def test_bad_settings_name_the_setting_and_its_value(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_good_settings_still_build():
    assert RandomScenario(min_obstacles=3, max_obstacles=3, min_distance=5.0, max_distance=5.0)
    assert LinearMotion(np.array([1.0, 2.0]), (np.float64(0.5), 0)).position(2.0).tolist() == [
        2.0,
        2.0,
    ]
    assert _layout(polygons=(SQUARE,)).polygons[0].shape == (4, 2)
