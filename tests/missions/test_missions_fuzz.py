"""Hypothesis fuzzing of the three mission loaders.

Random bytes, mutated good files and structured documents with wrong values may only
give a valid :class:`Mission` or raise :class:`MissionError`; any other exception is a bug.
Bounded: 150 examples per test, no deadline (the first call compiles numba kernels).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from carnav_env.missions import (
    Mission,
    MissionError,
    MissionGenerator,
    Waypoint,
    mission_to_gpx,
    mission_to_toml,
    parse_gpx,
    parse_plan,
    parse_toml,
)

DATA = Path(__file__).parent / "data"
FUZZ = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
)
PARSERS = {"gpx": parse_gpx, "plan": parse_plan, "toml": parse_toml}
SEEDS = {
    "gpx": [(DATA / n).read_bytes() for n in ("route.gpx", "waypoints.gpx")],
    "plan": [(DATA / "survey.plan").read_bytes()],
    "toml": [(DATA / "good.toml").read_bytes()],
}


def only_mission_errors(kind: str, data: bytes | str) -> None:
    """Parse; a result must be a valid mission, an error must be a MissionError."""
    try:
        m = PARSERS[kind](data, file=f"fuzz.{kind}")
    except MissionError as e:
        assert e.file == f"fuzz.{kind}" and e.reason
        return
    assert isinstance(m, Mission) and len(m.waypoints) >= 1
    assert np.all(np.isfinite(m.waypoints_xy))


@st.composite
def mutated(draw, kind: str) -> bytes:
    """A good file with random flips, inserts, deletes, and possibly truncated."""
    data = bytearray(draw(st.sampled_from(SEEDS[kind])))
    for _ in range(draw(st.integers(1, 8))):
        i = draw(st.integers(0, len(data) - 1))
        op = draw(st.sampled_from(["flip", "insert", "delete", "set"]))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            data[i:i] = draw(
                st.sampled_from([b"<", b">", b'"', b"]", b"[", b"{", b"-", b"9", b"\xff"])
            )
        elif op == "delete":
            del data[i : i + draw(st.integers(1, 20))]
        else:
            data[i] = draw(st.sampled_from(b'0.-e"<>[]{},=\n '))
        if not data:
            break
    if draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data)))]
    return bytes(data)


@FUZZ
@given(kind=st.sampled_from(sorted(PARSERS)), data=st.binary(max_size=2000))
def test_random_bytes(kind, data):
    only_mission_errors(kind, data)


@FUZZ
@given(data=st.data())
def test_mutated_files(data):
    kind = data.draw(st.sampled_from(sorted(PARSERS)))
    only_mission_errors(kind, data.draw(mutated(kind)))


# -- structured but wrong ---------------------------------------------------------------

json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.sampled_from([0, 16, 178, -1, -2, 95.0, -181.0, 14.036, 100.728, "", "SimpleItem", "Plan"])
    | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=8) | st.dictionaries(st.text(max_size=6), children, max_size=5)
    ),
    max_leaves=20,
)


def paths(doc, prefix=()):
    """Every path into a JSON document."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from paths(v, prefix + (i,))


PLAN = json.loads(SEEDS["plan"][0])
PLAN_PATHS = [p for p in paths(PLAN) if p]


@FUZZ
@given(
    edits=st.lists(
        st.tuples(st.sampled_from(PLAN_PATHS), json_values, st.booleans()), min_size=1, max_size=4
    )
)
def test_plans_with_wrong_values(edits):
    doc = json.loads(json.dumps(PLAN))
    for path, value, delete in edits:
        node = doc
        try:
            for key in path[:-1]:
                node = node[key]
            if delete:
                del node[path[-1]]
            else:
                node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed or replaced this path
    only_mission_errors("plan", json.dumps(doc, allow_nan=True))


attribute_text = st.one_of(
    st.sampled_from(
        [
            "",
            "nan",
            "NaN",
            "inf",
            "-inf",
            "1e400",
            "95",
            "-90.0001",
            "180.5",
            "abc",
            "0x10",
            " 1 ",
            "1,5",
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(st.characters(codec="utf-8", exclude_categories=["Cs", "Cc"]), max_size=6),
)


def xml_escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace('"', "&quot;")


@FUZZ
@given(
    points=st.lists(
        st.tuples(
            attribute_text, attribute_text, st.none() | attribute_text, st.none() | attribute_text
        ),
        min_size=0,
        max_size=6,
    ),
    tag=st.sampled_from(["rte", "wpt", "trk"]),
)
def test_gpx_with_wrong_values(points, tag):
    body = ""
    for lat, lon, ele, radius in points:
        inner = "" if ele is None else f"<ele>{xml_escape(ele)}</ele>"
        if radius is not None:
            radius_tag = f"<c:acceptance_radius>{xml_escape(radius)}</c:acceptance_radius>"
            inner += f"<extensions>{radius_tag}</extensions>"
        name = {"rte": "rtept", "wpt": "wpt", "trk": "trkpt"}[tag]
        body += f'<{name} lat="{xml_escape(lat)}" lon="{xml_escape(lon)}">{inner}</{name}>'
    if tag == "rte":
        body = f"<rte>{body}</rte>"
    elif tag == "trk":
        body = f"<trk><trkseg>{body}</trkseg></trk>"
    ns = 'xmlns="http://www.topografix.com/GPX/1/1" xmlns:c="urn:carnav:gpx:1"'
    text = f'<gpx version="1.1" creator="t" {ns}>{body}</gpx>'
    only_mission_errors("gpx", text)


toml_literals = st.sampled_from(
    [
        '"14.0"',
        "nan",
        "inf",
        "-inf",
        "95.0",
        "-200",
        "true",
        "[]",
        "[1, 2]",
        "{}",
        "{ lat = 1 }",
        "1979-05-27",
        "07:32:00",
        "0",
        "-1.0",
        "1e400",
        '""',
        "[[14.0, 100.0]]",
        "[[1, 2], [1, 2], [1, 2]]",
    ]
)
TOML_LINES = SEEDS["toml"][0].decode().splitlines()
TOML_VALUE_LINES = [
    i for i, line in enumerate(TOML_LINES) if " = " in line and not line.startswith("#")
]


@FUZZ
@given(
    edits=st.lists(
        st.tuples(st.sampled_from(TOML_VALUE_LINES), toml_literals, st.booleans()),
        min_size=1,
        max_size=4,
    )
)
def test_toml_with_wrong_values(edits):
    lines = list(TOML_LINES)
    for i, literal, rename in edits:
        key = lines[i].split(" = ", 1)[0]
        lines[i] = f"{key}x = {literal}" if rename else f"{key} = {literal}"
    only_mission_errors("toml", "\n".join(lines) + "\n")


# -- writers: what is written reads back equal ------------------------------------------

names = st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12)


@FUZZ
@given(
    seed=st.integers(0, 2**32 - 1),
    wp_names=st.lists(names, min_size=10, max_size=10),
    name=names,
    random_origin=st.booleans(),
)
def test_written_missions_read_back_equal(seed, wp_names, name, random_origin):
    m = MissionGenerator(random_origin=random_origin).sample(np.random.default_rng(seed))
    wps = tuple(
        Waypoint(w.lat, w.lon, w.height, w.acceptance_radius, 1.25, n)
        for w, n in zip(m.waypoints, wp_names[: len(m.waypoints)], strict=True)
    )
    m = m.replace(waypoints=wps, name=name)
    assert parse_toml(mission_to_toml(m)) == m
    xml_safe = all(c >= " " or c in "\t\n" for c in name + "".join(wp_names))
    if xml_safe and all(n == n.strip() for n in wp_names) and name == name.strip():
        # XML carries no control characters (and reads \\r as \\n); gpxpy strips outer space
        route = parse_gpx(mission_to_gpx(m))
        assert route.waypoints == tuple(
            Waypoint(w.lat, w.lon, w.height, w.acceptance_radius, w.speed_limit, w.name)
            for w in wps
        )
    assert math.isfinite(m.length)
