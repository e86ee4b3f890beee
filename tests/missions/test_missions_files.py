"""Mission files: GPX, QGroundControl plan and TOML round trips, known contents, bad files."""

from __future__ import annotations

import json
from pathlib import Path

import gpxpy
import numpy as np
import pytest

from carnav_env.missions import (
    Mission,
    MissionError,
    MissionGenerator,
    Track,
    Waypoint,
    load_gpx,
    load_mission,
    load_plan,
    load_toml,
    mission_to_gpx,
    mission_to_plan,
    mission_to_toml,
    parse_gpx,
    parse_plan,
    parse_toml,
    write_gpx,
)
from carnav_env.missions.gpx import thin_track

DATA = Path(__file__).parent / "data"
EXAMPLES = Path(__file__).parents[2] / "examples"


def unnamed(m: Mission) -> Mission:
    """The mission without its names (QGroundControl plans keep none)."""
    return m.replace(
        name="", waypoints=tuple(w.__class__(**{**w.__dict__, "name": ""}) for w in m.waypoints)
    )


# -- round trips ------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["route.gpx", "waypoints.gpx", "track.gpx"])
def test_gpx_mission_gpx_round_trip_is_exact(name):
    m = load_gpx(DATA / name)
    again = parse_gpx(mission_to_gpx(m))
    assert again == m
    assert parse_gpx(mission_to_gpx(again)) == m


def test_gpx_keeps_radius_and_speed_in_extensions_that_other_readers_ignore():
    m = load_toml(DATA / "good.toml").replace(start=None, geofence=None)
    text = mission_to_gpx(m)
    assert parse_gpx(text) == m
    plain = gpxpy.parse(text).routes[0].points  # a generic reader sees the plain route
    assert [(p.latitude, p.longitude) for p in plain] == [(w.lat, w.lon) for w in m.waypoints]


@pytest.mark.parametrize("seed", range(5))
def test_generated_missions_survive_every_format(seed):
    m = MissionGenerator(random_origin=seed % 2 == 1).sample(np.random.default_rng(seed))
    assert parse_toml(mission_to_toml(m)) == m  # TOML keeps everything
    route = parse_gpx(mission_to_gpx(m))  # GPX keeps the waypoints
    assert route.waypoints == m.waypoints
    plan = parse_plan(mission_to_plan(m))  # the plan keeps all but names and a separate origin
    assert plan.waypoints == unnamed(m).waypoints
    assert (plan.start.lat, plan.start.lon) == (m.start.lat, m.start.lon)
    assert plan.start.height == m.origin_point.height and plan.geofence == m.geofence
    np.testing.assert_allclose(plan.waypoints_xy, m.waypoints_xy, atol=1e-9)
    assert parse_plan(mission_to_plan(plan)) == plan


def test_qgc_plan_contents():
    m = load_plan(DATA / "survey.plan")
    # take-off and camera items skipped, the survey's stored waypoints expanded in place
    assert [(w.lat, w.lon) for w in m.waypoints] == [
        (14.0360, 100.7280),
        (14.0362, 100.7282),
        (14.0368, 100.7290),
        (14.0372, 100.7296),
        (14.0365, 100.7296),
    ]
    assert [w.height for w in m.waypoints] == [None, None, None, 5.0, None]  # frame 0 only
    assert list(m.acceptance_radii) == [2.0, 2.0, 2.0, 4.0, 2.0]  # params[1], 0 = default
    assert list(m.speed_limits) == [1.2, 1.2, 1.2, 1.2, np.inf]  # DO_CHANGE_SPEED 1.2, then -2
    assert m.start is not None and (m.start.lat, m.start.lon, m.start.height) == (
        14.0358,
        100.7278,
        3.0,
    )
    assert m.origin_point.height == 3.0 and m.name == "survey"
    assert m.geofence == (
        (14.0355, 100.7275),
        (14.0355, 100.73),
        (14.0375, 100.73),
        (14.0375, 100.7275),
    )
    assert parse_plan(mission_to_plan(m), file="survey.plan") == m
    assert (
        load_plan(DATA / "survey.plan", acceptance_radius=3.0, speed_limit=0.5).speed_limits[-1]
        == 0.5
    )


def test_plan_writer_output_is_a_qgroundcontrol_plan():
    doc = json.loads(mission_to_plan(load_plan(DATA / "survey.plan")))
    assert doc["fileType"] == "Plan" and doc["version"] == 1 and doc["mission"]["version"] == 2
    assert doc["mission"]["vehicleType"] == 10 and doc["geoFence"]["version"] == 2
    nav = [i for i in doc["mission"]["items"] if i["command"] == 16]
    assert len(nav) == 5 and all(len(i["params"]) == 7 and i["type"] == "SimpleItem" for i in nav)
    assert [i["doJumpId"] for i in doc["mission"]["items"]] == list(
        range(1, len(doc["mission"]["items"]) + 1)
    )


def test_toml_contents_and_round_trip():
    m = load_toml(DATA / "good.toml")
    assert m.name == "Hand-written" and len(m.waypoints) == 3
    assert m.waypoints[0] == Waypoint(14.036, 100.728, None, 3.0, 1.5, "gate")
    assert m.waypoints[1] == Waypoint(14.0369, 100.728, 2.5, 1.0, 0.8, "")
    assert m.start is not None and m.start.height == 2.0 and len(m.geofence) == 4
    assert parse_toml(mission_to_toml(m)) == m
    odd = m.replace(name='quote " back\\slash \x7f tab\t ünï', origin=m.start)
    assert parse_toml(mission_to_toml(odd)) == odd


def test_toml_route_takes_the_gpx_waypoints_and_adds_the_fence():
    m = load_toml(DATA / "with_route.toml")
    gpx = load_gpx(DATA / "route.gpx", acceptance_radius=4.0)
    assert m.waypoints == gpx.waypoints and m.geofence is not None and m.name == "with_route"
    text = (DATA / "with_route.toml").read_text()
    assert parse_toml(text, file="with_route.toml", base_dir=DATA) == m


def test_track_is_thinned_to_the_spacing():
    m = load_gpx(DATA / "track.gpx")  # 501 points about 1 m apart, two segments
    assert m.name == "Morning drive" and 45 <= len(m.waypoints) <= 55
    legs = m.leg_lengths
    assert np.all(legs[:-1] >= 10.0) and np.all(legs[:-1] < 10.0 + 1.5) and legs[-1] >= 5.0
    assert load_gpx(DATA / "track.gpx", spacing=50.0).waypoints[-1] == m.waypoints[-1]
    assert len(load_gpx(DATA / "track.gpx", spacing=50.0).waypoints) == 11


@pytest.mark.parametrize("seed", range(4))
def test_thin_track_laws(seed):
    rng = np.random.default_rng(seed)
    xy = np.cumsum(rng.normal(0, 1.0, (500, 2)), axis=0)
    spacing = float(rng.uniform(2, 20))
    keep = thin_track(xy, spacing)
    assert keep[0] == 0 and keep[-1] == len(xy) - 1 and np.all(np.diff(keep) > 0)
    gaps = np.hypot(*np.diff(xy[keep], axis=0).T)
    assert np.all(gaps[:-1] >= spacing) and gaps[-1] >= 0.5 * spacing
    # a dropped point lies within the spacing of the last point kept before it (within twice
    # that on the last stretch, where the end replaced a point closer than half the spacing)
    for i in np.setdiff1d(np.arange(len(xy)), keep):
        before = keep[keep < i][-1]
        reach = spacing if i < keep[-2] else 2 * spacing
        assert np.hypot(*(xy[i] - xy[before])) < reach


def test_driven_track_writes_to_gpx_and_reads_back(tmp_path):
    m = load_mission(EXAMPLES / "campus_loop.toml")
    t = np.linspace(0.0, 1.0, 400)
    xy = m.path_xy[0] + np.outer(t, m.path_xy[1] - m.path_xy[0]) * 3.0
    times = 1.8e9 + 0.5 * np.arange(len(t))
    path = tmp_path / "driven.gpx"
    write_gpx(path, m, Track.from_xy(m, xy, times))
    g = gpxpy.parse(path.read_text())
    assert len(g.routes) == 1 and len(g.tracks[0].segments[0].points) == 400
    pts = g.tracks[0].segments[0].points
    assert pts[3].time.timestamp() == pytest.approx(times[3], abs=1e-3)
    back = m.to_xy(
        [p.latitude for p in pts], [p.longitude for p in pts], [p.elevation for p in pts]
    )
    np.testing.assert_allclose(back, xy, atol=1e-3)  # the GIS sees where the car drove, to 1 mm
    assert load_gpx(path).waypoints == m.waypoints  # the route comes back first
    driven = load_gpx(path, kind="trk", spacing=20.0)
    assert driven.name == "driven" and driven.length == pytest.approx(
        3 * m.leg_lengths[0], abs=0.01
    )


def test_several_routes_need_a_name_and_kind_selects_the_source():
    with pytest.raises(
        MissionError, match=r"has 2 rtes \(rte\[0\] 'Test route', rte\[1\] 'Other'\)"
    ):
        load_gpx(DATA / "bad_two_routes.gpx")
    assert len(load_gpx(DATA / "bad_two_routes.gpx", name="Other").waypoints) == 2
    with pytest.raises(MissionError, match=r"no route, waypoint or track points named 'Nope'"):
        load_gpx(DATA / "route.gpx", name="Nope")
    with pytest.raises(MissionError, match="no track points"):
        load_gpx(DATA / "route.gpx", kind="trk")
    assert load_gpx(DATA / "waypoints.gpx").waypoints == load_gpx(DATA / "route.gpx").waypoints


def test_xml_declared_encoding_is_honoured():
    text = (DATA / "route.gpx").read_text().replace("UTF-8", "ISO-8859-1").replace(">A<", ">Café<")
    m = parse_gpx(text.encode("latin-1"))
    assert m.waypoints[0].name == "Café"
    with pytest.raises(MissionError, match="not utf-8-sig text"):
        parse_plan("{}".encode("utf-16"))


def test_an_entity_expansion_bomb_is_refused_quickly():
    entities = '<!ENTITY a0 "lol">' + "".join(
        f'<!ENTITY a{i} "{f"&a{i - 1};" * 10}">' for i in range(1, 10)
    )
    gpx = '<gpx version="1.1"><wpt lat="1" lon="2"><name>&a9;</name></wpt></gpx>'
    text = f"<!DOCTYPE g [{entities}]>{gpx}"
    with pytest.raises(MissionError, match="malformed XML"):
        parse_gpx(text)


def test_deeply_nested_documents_are_refused():
    with pytest.raises(MissionError, match=r"^<plan>: malformed JSON \(nested too deeply\)$"):
        parse_plan("[" * 100_000)
    with pytest.raises(MissionError, match=r"^<toml>: malformed TOML \(nested too deeply\)$"):
        parse_toml("a = " + "[" * 100_000)
    with pytest.raises(MissionError, match=r"^<gpx>: malformed XML"):
        parse_gpx("<a>" * 100_000)


def test_loader_options_are_checked():
    with pytest.raises(
        ValueError, match=r"parse_gpx.spacing=3.0 is invalid: must be at least twice"
    ):
        load_gpx(DATA / "track.gpx", spacing=3.0)
    with pytest.raises(ValueError, match=r"parse_gpx.kind='tracks' is invalid"):
        load_gpx(DATA / "track.gpx", kind="tracks")
    with pytest.raises(ValueError, match=r"parse_plan.acceptance_radius=0 is invalid"):
        load_plan(DATA / "survey.plan", acceptance_radius=0)


def test_load_mission_dispatches_on_the_suffix(tmp_path):
    assert load_mission(DATA / "route.gpx") == load_gpx(DATA / "route.gpx")
    assert load_mission(DATA / "survey.plan") == load_plan(DATA / "survey.plan")
    assert load_mission(DATA / "good.toml") == load_toml(DATA / "good.toml")
    with pytest.raises(MissionError, match=r"route\.kml: unknown mission file type '\.kml'"):
        load_mission(tmp_path / "route.kml")


# -- the shipped example ----------------------------------------------------------------


def test_example_mission_is_one_mission_in_three_files():
    toml = load_mission(EXAMPLES / "campus_loop.toml")
    gpx = load_mission(EXAMPLES / "campus_loop.gpx")
    plan = load_mission(EXAMPLES / "campus_loop.plan")
    assert len(toml.waypoints) >= 6 and toml.length >= 500.0
    assert (
        toml.waypoints
        == gpx.replace(
            waypoints=tuple(
                Waypoint(w.lat, w.lon, w.height, 2.0, 1.5, w.name) for w in gpx.waypoints
            )
        ).waypoints
    )
    assert unnamed(plan) == unnamed(toml)
    assert toml.fence is not None and gpx.fence is None
    assert np.min(toml.fence.clearances(toml.path_xy)) >= 20.0  # room for GNSS error
    # near the paper's test site in Pathum Thani
    assert (
        abs(toml.origin_point.lat - 14.036) < 0.01 and abs(toml.origin_point.lon - 100.728) < 0.01
    )


# -- bad files --------------------------------------------------------------------------

BAD = [
    (
        "bad_lat_95.gpx",
        "rte[0].rtept[2] 'C'",
        "Waypoint.lat=95.0 is invalid: must be in [-90.0, 90.0]",
    ),
    ("bad_lat_nan.gpx", "rte[0].rtept[1] 'B'", "Waypoint.lat=nan is invalid"),
    ("bad_lon_200.gpx", "rte[0].rtept[3] 'D'", "Waypoint.lon=200.0 is invalid"),
    ("bad_missing_lon.gpx", "rte[0].rtept[1] 'B'", "longitude (lon=) is missing"),
    ("bad_lat_text.gpx", "rte[0].rtept[2] 'C'", "latitude 'north' is not a number"),
    (
        "bad_too_close.gpx",
        "rte[0].rtept[2] 'B2'",
        "is 1.11 m from the waypoint before, closer than",
    ),
    ("bad_empty_route.gpx", None, "no route, waypoint or track points (an empty route)"),
    ("bad_extension.gpx", "rte[0].rtept[1] 'B'", "<acceptance_radius> 'wide' is not a number"),
    ("bad_truncated.gpx", None, "malformed XML (unclosed token: line 7"),
    (
        "bad_fence_start.plan",
        "geoFence.polygons[0].polygon",
        "does not contain the start: it lies 55.32 m",
    ),
    ("bad_outside_fence.plan", "mission.items[6]", "lies outside the geofence"),
    ("bad_lat_null.plan", "mission.items[2]", "latitude (params[4]) is missing"),
    ("bad_lat_95.plan", "mission.items[4]", "Waypoint.lat=95.0 is invalid"),
    (
        "bad_nan.plan",
        "mission.items[3].TransectStyleComplexItem.Items[2]",
        "latitude (params[4]) must be finite, got nan",
    ),
    (
        "bad_inner_too_close.plan",
        "mission.items[3].TransectStyleComplexItem.Items[2]",
        "closer than their acceptance radius 2 m",
    ),
    ("bad_params_type.plan", "mission.items[2].params", "must be a JSON array, got str"),
    (
        "bad_no_waypoints.plan",
        "mission.items",
        "no NAV_WAYPOINT (command 16) items (an empty route)",
    ),
    ("bad_filetype.plan", "fileType", "is 'Mission', expected 'Plan'"),
    (
        "bad_exclusion.plan",
        "geoFence.polygons[1]",
        "exclusion (keep-out) polygons are not supported",
    ),
    ("bad_circle.plan", "geoFence.circles", "circular fences are not supported"),
    (
        "bad_complex_no_items.plan",
        "mission.items[3]",
        "ComplexItem 'survey' stores no TransectStyleComplexItem.Items",
    ),
    (
        "bad_speed_zero.plan",
        "mission.items[1]",
        "speed (params[1]) 0.0 must be > 0, -1 (no change) or -2",
    ),
    ("bad_truncated.plan", None, "malformed JSON (Expecting"),
    (
        "bad_unknown_key.toml",
        "waypoints[1]",
        "unknown key 'speed'; known: acceptance_radius, height",
    ),
    ("bad_lat_string.toml", "waypoints[1]", "lat must be a number, got '14.0369'"),
    ("bad_lat_95.toml", "waypoints[2]", "Waypoint.lat=95.0 is invalid"),
    ("bad_radius_negative.toml", "waypoints[1]", "Waypoint.acceptance_radius=-1.0 is invalid"),
    (
        "bad_truncated.toml",
        None,
        "malformed TOML (Expected ']]' at the end of an array declaration",
    ),
    ("bad_empty.toml", "waypoints", "no waypoints (an empty route)"),
    ("bad_fence_start.toml", "geofence", "does not contain the start: it lies 55.32 m outside"),
    ("bad_fence_crossing.toml", "geofence", "edges 0 and 2 cross"),
    ("bad_route_and_waypoints.toml", "route", "give either route or [[waypoints]], not both"),
]


@pytest.mark.parametrize(("name", "item", "reason"), BAD, ids=[b[0] for b in BAD])
def test_bad_file_names_the_file_the_item_and_the_problem(name, item, reason):
    with pytest.raises(MissionError) as e:
        load_mission(DATA / name)
    err = e.value
    assert err.file == str(DATA / name) and err.item == item and reason in err.reason
    assert str(err) == ": ".join(p for p in (str(DATA / name), item, err.reason) if p)
    # no traceback from inside a parser: raised afresh, any parser exception suppressed
    assert err.__cause__ is None and (err.__context__ is None or err.__suppress_context__)


def test_errors_in_a_referenced_gpx_name_that_file():
    with pytest.raises(MissionError) as e:
        load_mission(DATA / "bad_route_missing.toml")
    assert e.value.file == str(DATA / "no_such_file.gpx")
    assert e.value.reason == "cannot read the file: No such file or directory"
