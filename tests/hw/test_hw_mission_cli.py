"""`carnav hw --mission FILE --emulate --lockstep`: completion, GPX track, replay; bad input."""

from __future__ import annotations

import contextlib
import io

import gpxpy
import pytest

from benchmarks.cli import main
from carnav_env.missions import Mission, write_toml

ORIGIN = (51.4779, -0.0015, 46.0)


def run(*args: str) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(list(args))
    return rc, out.getvalue()


@pytest.fixture(scope="module")
def mission_file(tmp_path_factory):
    m = Mission.from_xy(
        ORIGIN,
        [(20.0, 0.0), (35.0, 15.0)],
        start_xy=(0.0, 0.0),
        fence_xy=[(-10, -10), (50, -10), (50, 30), (-10, 30)],
        name="yard",
    )
    path = tmp_path_factory.mktemp("mission") / "yard.toml"
    write_toml(path, m)
    return path, m


def test_cli_drives_the_mission_writes_the_track_and_replays_it(mission_file, tmp_path):
    path, m = mission_file
    raw = tmp_path / "yard.raw"
    rc, out = run("hw", "--mission", str(path), "--emulate", "--lockstep", "--raw-log", str(raw))
    assert rc == 0, out
    assert "waypoints 2/2 complete=True reached=True collided=False" in out
    gpx = gpxpy.parse((tmp_path / "yard.gpx").read_text())
    assert [(p.latitude, p.longitude) for p in gpx.routes[0].points] == [
        (w.lat, w.lon) for w in m.waypoints
    ]
    track = gpx.tracks[0].segments[0].points
    end = m.to_xy(track[-1].latitude, track[-1].longitude)
    assert ((end - m.waypoints_xy[-1]) ** 2).sum() ** 0.5 <= m.acceptance_radii[-1]
    rc, out = run("hw", "--replay", str(raw))
    assert rc == 0 and "scenario=mission" in out
    assert "waypoint 1 of 2" in out and "waypoint 2 of 2" in out
    assert "mission 'yard': 2 of 2 waypoints reached" in out


def test_cli_switches_on_the_map_keys_potential_field_global_reads(mission_file):
    # without them the policy raises and the safety layer stops the car at the first tick
    path, _ = mission_file
    args = ("hw", "--mission", str(path), "--emulate", "--lockstep")
    rc, out = run(*args, "--policy", "potential-field-global")
    assert rc == 0, out
    assert "waypoints 2/2 complete=True reached=True collided=False" in out
    assert "policy:exception" not in out


def test_bad_mission_file_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.gpx"
    bad.write_text("<gpx")
    assert main(["hw", "--mission", str(bad), "--emulate", "--lockstep"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.gpx" in err[0]
