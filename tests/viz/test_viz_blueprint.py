"""Tests of carnav_env.viz.blueprint: the default layout stored in a recording."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from rerun.chunk import RrdReader
from viz_fixtures import CFG, LAYOUT, SPEC

from carnav_env.viz import make_blueprint, open_recorder


def blueprint_of(path: Path) -> dict[str, dict]:
    """Components of the default blueprint stored in an .rrd, per blueprint entity."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    out: dict[str, dict] = defaultdict(dict)
    for ch in reader.stream(store=store).to_chunks():
        rb = ch.to_record_batch()
        for name in rb.schema.names:
            if ":" in name:
                out[ch.entity_path][name] = rb.column(name).to_pylist()[-1]
    return out


def test_default_blueprint_opens_map_local_grid_and_plots(tmp_path):
    path = tmp_path / "bp.rrd"
    with open_recorder(path) as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        rec.log_step(0, 0.0, (0.0, 0.0, 0.0))
    bp = blueprint_of(path)
    views = {
        e: c["ViewBlueprint:display_name"][0]
        for e, c in bp.items()
        if "ViewBlueprint:display_name" in c
    }
    queries = {
        views[e.rsplit("/", 1)[0]]: c["ViewContents:query"]
        for e, c in bp.items()
        if e.endswith("/ViewContents") and "ViewContents:query" in c
    }
    assert queries == {
        "top-down map": ["/world/**"],
        "local grid (estimated body frame)": ["/local/**"],
        "speed [m/s] & steering [rad]": ["/plots/speed", "/plots/steer"],
        "virtual forces": ["/plots/forces"],
        "planner command": ["/plots/command"],
        "reward terms": ["/plots/reward"],
    }
    (map_id,) = [e for e, name in views.items() if name == "top-down map"]
    assert bp[map_id]["ViewBlueprint:space_origin"] == ["/"]
    # the map opens on the arena (-5..35 m) padded by 5 % of its size (2 m), given in the
    # y-flipped frame of the view origin "/"
    assert bp[f"{map_id}/VisualBounds2D"]["VisualBounds2D:range"] == [
        {"x_range": [-7.0, 37.0], "y_range": [-37.0, 7.0]}
    ]
    # the trajectory entity shows its whole history up to the time cursor
    ranges = bp[f"{map_id}/ViewContents/overrides/world/trajectory/visualizers"]
    assert ranges["VisibleTimeRanges:ranges"] == [
        {"timeline": "step", "range": {"start": None, "end": 0}},
        {"timeline": "sim_time", "range": {"start": None, "end": 0}},
    ]
    assert make_blueprint(None) is not None  # no bounds: the viewer fits the data
