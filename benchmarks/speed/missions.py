"""Missions: loading the example files, env steps/s on a 1 km mission, its memory.

Figures: the median time to load ``examples/campus_loop`` as GPX, QGroundControl plan
and TOML (the TOML file also reads the GPX route it names); ``CarNav-v0`` steps/s on a
generated 1 km, 8-waypoint mission with clutter and on the ``paper`` scenario in the
same run (random actions with auto-reset, median of timed blocks) and their ratio; the
median reset of that mission (its dense global grid is allocated per mission); and the
resident memory that mission's env adds to a process already holding a ``paper`` env.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import carnav_env  # noqa: F401

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
KM_MISSION = {
    "generator": {
        "min_waypoints": 8,
        "max_waypoints": 8,
        "min_length": 1000.0,
        "max_length": 1000.0,
    }
}
"""Scenario options of the benchmark mission: 8 waypoints, 1,000 m, default clutter."""


def load_ms(name: str, reps: int = 20) -> float:
    """Median milliseconds of :func:`carnav_env.missions.load_mission` on an example file."""
    from carnav_env.missions import load_mission

    path = EXAMPLES / name
    load_mission(path)  # first call imports gpxpy
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        load_mission(path)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def steps_per_second(scenario: str, options: dict | None, steps: int, blocks: int = 10) -> float:
    """Median block rate [steps/s] of random actions with auto-reset (seed 0)."""
    kw = {"scenario": scenario, "scenario_options": options} if options else {"scenario": scenario}
    if scenario == "mission":
        kw["max_episode_steps"] = -1
    env = gym.make("CarNav-v0", **kw)
    actions = np.random.default_rng(0).uniform(-1, 1, (4096, 2)).astype(np.float32)
    env.reset(seed=0)
    for i in range(200):
        *_, term, trunc, _ = env.step(actions[i])
        if term or trunc:
            env.reset()
    per_block, rates, i = max(steps // blocks, 1), [], 0
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(per_block):
            *_, term, trunc, _ = env.step(actions[i & 4095])
            i += 1
            if term or trunc:
                env.reset()
        rates.append(per_block / (time.perf_counter() - t0))
    env.close()
    return statistics.median(rates)


def mission_reset_ms(resets: int = 10) -> float:
    """Median reset of the 1 km mission env over fresh seeds (new mission, new grid) [ms]."""
    env = gym.make("CarNav-v0", scenario="mission", scenario_options=KM_MISSION)
    env.reset(seed=0)
    times = []
    for s in range(1, resets + 1):
        t0 = time.perf_counter()
        env.reset(seed=s)
        times.append(time.perf_counter() - t0)
    env.close()
    return 1e3 * statistics.median(times)


_RSS_SCRIPT = """
import gc, json, os, sys
def rss():
    with open(f"/proc/{os.getpid()}/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
import gymnasium as gym
import numpy as np
import carnav_env
base = gym.make("CarNav-v0", scenario="paper")
base.reset(seed=0)
for _ in range(200):
    base.step(base.action_space.sample())
gc.collect()
before = rss()
env = gym.make("CarNav-v0", scenario="mission", scenario_options=json.loads(sys.argv[1]),
               max_episode_steps=-1)
env.reset(seed=0)
rng = np.random.default_rng(0)
for _ in range(int(sys.argv[2])):
    *_, term, trunc, _ = env.step(np.array([1.0, rng.uniform(-0.3, 0.3)], np.float32))
    if term or trunc:
        break
gc.collect()
spec = env.unwrapped.perception.spec
print(rss() - before, spec.nx * spec.ny)
"""


def mission_memory_mb(steps: int = 2000) -> tuple[float, float]:
    """(RSS the 1 km mission env adds after ``steps`` forward steps [MB], its grid cells)."""
    import json

    out = subprocess.run(
        [sys.executable, "-c", _RSS_SCRIPT, json.dumps(KM_MISSION), str(steps)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    return float(out[0]), float(out[1])


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Rows for ``carnav bench``."""
    rows: list[tuple[str, float, str]] = []
    for name in ("campus_loop.gpx", "campus_loop.plan", "campus_loop.toml"):
        rows.append((f"load {name} (9 waypoints)", load_ms(name, 5 if quick else 20), "ms"))
    steps = 2000 if quick else 10_000
    paper = steps_per_second("paper", None, steps)
    mission = steps_per_second("mission", KM_MISSION, steps)
    rows.append(("CarNav-v0 steps/s, paper, median", paper, "1/s"))
    rows.append(("CarNav-v0 steps/s, 1 km 8-waypoint mission, median", mission, "1/s"))
    rows.append(("mission steps/s over paper steps/s", mission / paper, "×"))
    rows.append(("reset of a 1 km mission (new mission and grid)", mission_reset_ms(), "ms"))
    mb, cells = mission_memory_mb(500 if quick else 2000)
    rows.append(("RSS a 1 km mission env adds (dense grid)", mb, "MB"))
    rows.append(("global grid cells of that mission", cells, "cells"))
    return rows
