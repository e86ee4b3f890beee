"""Shared pieces of the viz tests: a recording read back with rerun's own RrdReader, the
synthetic layout, grid spec and diagnostics they log."""

from __future__ import annotations

import math
import warnings
from collections import defaultdict
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from carnav_env.config import CarNavConfig
from carnav_env.scenarios import Layout, box_polygon

REPO = Path(__file__).resolve().parents[2]
CFG = CarNavConfig()
LAYOUT = Layout(
    circles=np.array([[6.0, 10.0, 1.0], [20.0, 20.0, 2.0]]),
    polygons=(box_polygon(12.0, 4.0, 3.0, 2.0, 0.3),),
    start=(0.0, 0.0, 0.0),
    target=(30.0, 30.0),
    bounds=(-5.0, -5.0, 35.0, 35.0),
    walls=True,
)
SPEC = SimpleNamespace(x_min=-15.0, y_min=-10.0, cell=0.5, nx=80, ny=60)


# ----------------------------------------------------------------------------- reading back
class Recording:
    """Rows of an .rrd per entity, read with rerun.chunk.RrdReader."""

    def __init__(self, path: Path) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a crashed writer leaves no footer: rerun warns
            reader = RrdReader(path)
            self.recordings = reader.recordings()
            self.blueprints = reader.blueprints()
            self.static: dict[str, dict] = defaultdict(dict)
            self.rows: dict[str, list[dict]] = defaultdict(list)
            for ch in reader.stream().to_chunks():
                rb = ch.to_record_batch()
                data = {}
                for name, col in zip(rb.schema.names, rb.columns, strict=True):
                    if name == "sim_time":  # duration[ns] -> seconds, without precision loss
                        data[name] = [v / 1e9 for v in col.cast(pa.int64()).to_pylist()]
                    elif name != "rerun.controls.RowId":
                        data[name] = col.to_pylist()
                if ch.is_static:
                    for key, values in data.items():
                        self.static[ch.entity_path][key] = values[-1]
                else:
                    for i in range(ch.num_rows):
                        self.rows[ch.entity_path].append({k: v[i] for k, v in data.items()})
        for rows in self.rows.values():
            rows.sort(key=lambda r: r["step"])

    def column(self, entity: str, component: str) -> tuple[list[int], list[float], list]:
        """Steps, sim times [s] and values of the rows that carry ``component``."""
        rows = [r for r in self.rows[entity] if r.get(component) is not None]
        return (
            [r["step"] for r in rows],
            [r["sim_time"] for r in rows],
            [r[component] for r in rows],
        )

    def entities(self) -> set[str]:
        return set(self.rows) | set(self.static)


def angle_of(quaternion: list[float]) -> float:
    x, y, z, w = quaternion
    assert abs(x) < 1e-7 and abs(y) < 1e-7
    return math.atan2(2 * z * w, w * w - z * z)


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def diag(att=(3.0, 4.0), rep_f=(0.4, 0.0), rep_r=(0.0, 0.0), total=(3.4, 4.0), **kw):
    d = {
        "frame": "body",
        "points": {"front": (0.4, 0.0), "rear": (-0.4, 0.0)},
        "forces": {
            "attractive": att,
            "repulsive_front": rep_f,
            "repulsive_rear": rep_r,
            "total": total,
        },
        "emergency": True,
        "u1": 1.25,
        "u2": -0.5,
    }
    d.update(kw)
    return d


def synthetic_poses(n: int) -> list[tuple[float, float, float]]:
    return [(0.3 * k, 0.1 * k * k / n, wrap(0.2 * k)) for k in range(n)]
