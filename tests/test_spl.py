"""SPL (Anderson et al. 2018) in the evaluation, and the trap section of the suite."""

import math

import numpy as np
import pytest

from carnav_env.config import VehicleParams
from carnav_env.layout_routes import shortest_path
from carnav_env.scenarios import Layout, box_polygon
from controllers.evaluation import EpisodeResult, SuiteConfig, shortest_reference_path
from controllers.statistics import summarise


def result(reached, path, shortest, collision=False):
    return EpisodeResult(0, reached, collision, 10.0, path, 1.0, 10.0, 100, 1e3, shortest)


def test_spl_of_one_episode_is_success_times_shortest_over_driven():
    assert result(True, 12.5, 10.0).spl == pytest.approx(0.8)
    assert result(True, 9.0, 10.0).spl == 1.0  # a shorter drive than the lower bound: capped
    assert result(False, 3.0, 10.0, collision=True).spl == 0.0
    assert result(False, 30.0, 10.0).spl == 0.0
    assert math.isnan(result(True, 12.0, math.inf).spl)  # no reference route
    assert math.isnan(result(True, 12.0, math.nan).spl)  # not computed
    assert math.isnan(EpisodeResult(0, True, False, 1.0, 1.0, 1.0, 1.0, 1, 1.0).spl)


def test_summarise_averages_spl_over_episodes_with_a_reference():
    eps = [result(True, 12.5, 10.0), result(True, 10.0, 10.0), result(False, 2.0, 10.0)]
    eps.append(result(True, 11.0, math.inf))  # left out
    s = summarise(eps)
    assert s["spl"] == pytest.approx((0.8 + 1.0 + 0.0) / 3)
    assert s["spl_lo"] < s["spl"] < s["spl_hi"]
    legacy = summarise(
        [
            {
                "outcome": "success",
                "time": 1.0,
                "path_ratio": 1.0,
                "min_clearance": 1.0,
                "decisions_per_second": 1.0,
            }
        ]
    )
    assert math.isnan(legacy["spl"])


def test_reference_path_is_the_straight_line_in_free_space_and_detours_round_a_wall():
    veh = VehicleParams()
    free = Layout(np.zeros((0, 3)), (), (0.0, 0.0, 0.0), (20.0, 5.0), (-5, -5, 25, 10))
    # The start and goal replace their cells' centres: the straight line exactly.
    straight = math.hypot(20.0, 5.0)
    assert shortest_reference_path(free, veh) == pytest.approx(straight, abs=1e-9)
    # A wall across x = 10 from y = -20 to y = 3: the route passes its end, beyond the
    # inflation (half the car's width): at least the two legs to the corner (10, 3.4).
    wall = Layout(
        np.zeros((0, 3)),
        (box_polygon(10.0, -8.5, 0.4, 23.0),),
        (0.0, 0.0, 0.0),
        (20.0, 0.0),
        (-5, -25, 25, 15),
    )
    corner = (10.0, 3.0 + 0.5 * veh.width)
    lower = math.dist((0, 0), corner) + math.dist(corner, (20, 0))
    got = shortest_reference_path(wall, veh)
    assert lower - 0.3 <= got <= lower + 1.0
    assert got == shortest_path(wall, 0.5 * veh.width, cell=0.25).length


def test_suite_trap_section_cycles_difficulties_with_fixed_seeds():
    suite = SuiteConfig((), (), 0, trap_layouts=7, trap_seed=50)
    eps = suite.episodes()
    assert [e.group for e in eps] == ["trap"] * 7
    assert [e.seed for e in eps] == list(range(50, 57))
    assert [e.difficulty for e in eps] == [0.0, 0.5, 1.0, 0.0, 0.5, 1.0, 0.0]
    assert all(dict(e.options) == {"difficulty": e.difficulty} for e in eps)
    assert not [e for e in SuiteConfig().episodes() if e.group == "trap"]  # off by default
    with pytest.raises(ValueError, match="SuiteConfig.trap_difficulties"):
        SuiteConfig(trap_layouts=1, trap_difficulties=(1.5,))
    with pytest.raises(ValueError, match="SuiteConfig.trap_layouts"):
        SuiteConfig(trap_layouts=-1)
