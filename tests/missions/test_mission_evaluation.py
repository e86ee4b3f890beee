"""Mission runs and their summary: SPL per leg against hand values, rates, the CLI rows."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from benchmarks.cli import main
from carnav_env.missions import Mission, write_gpx
from controllers import make_policy
from controllers.mission_evaluation import (
    MissionResult,
    evaluate_missions,
    make_mission_env,
    run_mission,
    summarise_missions,
    write_mission_results,
)
from controllers.statistics import wilson_interval

ORIGIN = (35.6812, 139.7671, 40.0)
SMALL = {"min_waypoints": 2, "max_waypoints": 3, "min_length": 40.0, "max_length": 60.0}


def result(reached, paths, legs=(10.0, 20.0), collision=False, waypoints=2):
    return MissionResult(
        seed=0,
        name="t",
        waypoints=waypoints,
        reached=reached,
        complete=reached == waypoints,
        collision=collision,
        breach=False,
        time=1.0,
        path_length=sum(paths),
        length=sum(legs),
        leg_lengths=legs,
        leg_paths=paths,
        steps=1,
    )


def test_leg_spl_is_success_weighted_by_path_length():
    assert result(2, (12.5, 20.0)).leg_spl == (0.8, 1.0)
    assert result(1, (10.0, 40.0), collision=True).leg_spl == (1.0, 0.0)
    # a mission that starts on waypoint 0 has one leg fewer than waypoints
    r = result(3, (12.5, 25.0), waypoints=3)
    assert r.leg_spl == (0.8, 0.8) and r.outcome == "complete"
    assert result(2, (9.0, 20.0)).leg_spl == (1.0, 1.0)  # shorter than straight: capped


def test_summary_rates_and_intervals():
    rs = [result(2, (10.0, 20.0))] * 3 + [result(1, (10.0, 5.0), collision=True)]
    s = summarise_missions(rs)
    assert s["complete_rate"] == 0.75 and s["collision_rate"] == 0.25
    assert (s["complete_lo"], s["complete_hi"]) == wilson_interval(3, 4)
    assert s["timeout_rate"] == 0.0 and s["legs"] == 8
    assert s["spl_leg"] == pytest.approx(7 / 8)


def test_run_mission_accounts_every_metre_per_leg():
    m = Mission.from_xy(ORIGIN, [(15.0, 0.0), (25.0, 12.0)], start_xy=(0.0, 0.0))
    env = make_mission_env("CarNav-v0", m, clutter=None)
    r = run_mission(env, make_policy("potential-field", env.unwrapped.config), 0, keep_track=True)
    assert r.complete and r.reached == 2 and r.outcome == "complete"
    track = np.array(r.track)
    assert sum(r.leg_paths) == pytest.approx(np.hypot(*np.diff(track, axis=0).T).sum())
    for ell, p, rad in zip(r.leg_lengths, r.leg_paths, m.acceptance_radii, strict=True):
        assert p >= ell - 2 * rad  # no shorter than the straight leg less the radii
    assert all(0.5 < s <= 1.0 for s in r.leg_spl)


def test_evaluate_missions_is_seeded_and_writes_json(tmp_path):
    opts = {"generator": SMALL}
    a = evaluate_missions("potential-field", 2, 7, scenario_options=opts, progress=False)
    b = evaluate_missions("potential-field", 2, 7, scenario_options=opts, progress=False)
    assert [r.leg_paths for r in a] == [r.leg_paths for r in b]
    assert [r.seed for r in a] == [7, 8] and a[0].name != a[1].name
    s = summarise_missions(a)
    assert sum(s[f"{k}_rate"] for k in ("complete", "collision", "breach", "timeout")) == 1.0
    write_mission_results(tmp_path / "m.json", a, s)
    doc = json.loads((tmp_path / "m.json").read_text())
    assert len(doc["missions"]) == 2 and doc["summary"]["n"] == 2.0
    assert doc["missions"][0]["outcome"] == a[0].outcome
    with pytest.raises(ValueError, match="evaluate_missions.n=0"):
        evaluate_missions("potential-field", 0)


def test_evaluate_missions_gives_potential_field_global_its_map_keys():
    # without the map observation the policy raises on the first decision
    (r,) = evaluate_missions(
        "potential-field-global", 1, 7, scenario_options={"generator": SMALL}, progress=False
    )
    assert r.outcome == "complete"


def test_rollout_cli_drives_a_gpx_mission(tmp_path):
    m = Mission.from_xy(ORIGIN, [(0.0, 0.0), (18.0, 0.0), (30.0, 10.0)], name="lane")
    path = tmp_path / "lane.gpx"
    write_gpx(path, m)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(["rollout", "--mission", str(path), "--json", str(tmp_path / "r.json")])
    assert rc == 0
    text = out.getvalue()
    assert "3/3  complete" in text and "complete 100.0%" in text
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["missions"][0]["reached"] == 3 and len(doc["missions"][0]["leg_spl"]) == 2
