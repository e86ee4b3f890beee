"""Tests of carnav_env.viz.diagnostics: the policy's forces as arrows and plots."""

from __future__ import annotations

import math

import numpy as np
import pytest
from viz_fixtures import CFG, LAYOUT, SPEC, Recording, diag

from carnav_env.viz import FORCE_NAMES, RecorderConfig, open_recorder


def test_diagnostics_arrows_and_plots(tmp_path):
    path = tmp_path / "forces.rrd"
    cfg = RecorderConfig(force_scale=0.5, max_arrow_length=2.0)
    with open_recorder(path, config=cfg) as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        rec.log_step(0, 0.0, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(diag())
        rec.log_step(1, 0.05, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(None)  # the policy stopped reporting: arrows disappear
        rec.log_step(2, 0.1, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(diag(att=(0.0, -1.0)), step=1)  # explicit step, still buffered
    r = Recording(path)
    steps, _, origins = r.column("/world/estimate/forces", "Arrows2D:origins")
    _, _, vectors = r.column("/world/estimate/forces", "Arrows2D:vectors")
    assert steps == [0, 1, 1]
    # FORCE_NAMES order: attractive and repulsive_front at the front point, repulsive_rear
    # at the rear point, total at the front point
    assert np.allclose(origins[0], [[0.4, 0], [0.4, 0], [-0.4, 0], [0.4, 0]])
    # |(3,4)|·0.5 = 2.5 → clipped to 2.0; |(0.4,0)|·0.5 = 0.2; zero stays zero
    assert np.allclose(vectors[0][0], [1.2, 1.6]) and np.allclose(vectors[0][1], [0.2, 0.0])
    assert np.allclose(vectors[0][2], [0.0, 0.0])
    assert np.allclose(np.hypot(*np.array(vectors[0][3]).T), 2.0)
    assert sorted(len(v) for v in vectors[1:]) == [0, 4]
    assert r.column("/local/forces", "Arrows2D:vectors")[2][0] == vectors[0]
    steps, _, mags = r.column("/plots/forces", "Scalars:scalars")
    assert steps == [0, 1]
    assert np.allclose(mags[0], [5.0, 0.4, 0.0, math.hypot(3.4, 4.0)])
    assert np.allclose(r.column("/plots/command", "Scalars:scalars")[2][0], [1.25, -0.5, 1.0])
    names = r.static["/plots/forces"]["SeriesLines:names"]
    assert names == [f"|{n}|" for n in FORCE_NAMES]


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"frame": "world"}, "frame='world'"),
        ({"points": {"front": (0, 0)}}, "malformed"),
        ({"forces": {"attractive": (1, 1)}}, "malformed"),
        ({"forces": dict.fromkeys(FORCE_NAMES, (math.nan, 0.0))}, "finite"),
        ({"forces": dict.fromkeys(FORCE_NAMES, "ab")}, "malformed|finite"),
        ({"points": None}, "'points' and 'forces'"),
    ],
)
def test_malformed_diagnostics_are_rejected(tmp_path, bad, match):
    with open_recorder(tmp_path / "bad.rrd") as rec:
        rec.begin_episode(LAYOUT, CFG)
        rec.log_step(0, 0.0, (0, 0, 0))
        with pytest.raises(ValueError, match=match):
            rec.log_diagnostics(diag(**bad))
        with pytest.raises(ValueError, match="must be a dict"):
            rec.log_diagnostics([1, 2])  # type: ignore[arg-type]


def test_route_lookahead_and_replans_are_recorded(tmp_path):
    path = tmp_path / "route.rrd"
    route = [(0.0, 0.0), (3.0, 1.0), (6.0, 1.0)]
    with open_recorder(path) as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        rec.log_step(0, 0.0, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(
            diag(route=route, lookahead=(3.0, 1.0), replanned="first", route_status="ok")
        )
        rec.log_step(1, 0.05, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(diag(route=route, lookahead=(3.2, 1.0), replanned=None))
        rec.log_step(2, 0.1, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(
            diag(route=np.zeros((0, 2)), lookahead=None, replanned="blocked",
                 route_status="no-route")
        )  # fmt: skip
    r = Recording(path)
    steps, _, strips = r.column("/world/estimate/route", "LineStrips2D:strips")
    assert steps == [0, 1, 2]
    assert np.allclose(strips[0][0], route) and np.allclose(strips[1][0], route)
    assert strips[2] == []  # no route: the strip is cleared
    assert r.column("/local/route", "LineStrips2D:strips")[2] == strips
    steps, _, looks = r.column("/world/estimate/lookahead", "Points2D:positions")
    assert steps == [0, 1, 2]
    assert np.allclose(looks[0], [(3.0, 1.0)]) and looks[2] == []
    steps, _, texts = r.column("/log/replans", "TextLog:text")
    assert steps == [0, 2]
    assert texts == [["replan: first -> ok"], ["replan: blocked -> no-route"]]
    # Diagnostics without a route draw none.
    with open_recorder(tmp_path / "plain.rrd") as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        rec.log_step(0, 0.0, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(diag())
    assert "/world/estimate/route" not in Recording(tmp_path / "plain.rrd").entities()


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"route": [(0.0, math.nan)]}, "route must be finite"),
        ({"route": "abc"}, "route must be finite"),
        ({"route": [(0, 0), (1, 1)], "lookahead": (1.0,)}, "lookahead must be"),
    ],
)
def test_malformed_route_diagnostics_are_rejected(tmp_path, bad, match):
    with open_recorder(tmp_path / "bad.rrd") as rec:
        rec.begin_episode(LAYOUT, CFG)
        rec.log_step(0, 0.0, (0, 0, 0))
        with pytest.raises(ValueError, match=match):
            rec.log_diagnostics(diag(**bad))
