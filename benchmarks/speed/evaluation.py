"""Evaluation speed: the compiled clearance metric and suite episodes per second."""

from __future__ import annotations

import time

import numpy as np

from carnav_env.metrics import StaticClearance
from controllers.evaluation import PolicySpec, SuiteConfig, run_chunk


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Speed rows for ``carnav bench``: the clearance metric and suite episodes per second."""
    from carnav_env.config import VehicleParams
    from carnav_env.metrics import min_clearance
    from carnav_env.scenarios import make_scenario

    layout = make_scenario("random", difficulty=1.0).sample(np.random.default_rng(0))
    veh, fast = VehicleParams(), StaticClearance()
    poses = np.random.default_rng(1).uniform(-10, 10, (50 if quick else 400, 3))
    fast(poses[0], layout, veh, True)
    rows = []
    for name, fn, reps in (("metrics.min_clearance", min_clearance, 1), ("compiled", fast, 20)):
        t0 = time.perf_counter()
        for _ in range(reps):
            for p in poses:
                fn(p, layout, veh, True)
        us = (time.perf_counter() - t0) / (reps * len(poses)) * 1e6
        rows.append((f"min clearance, random d=1 + walls ({name})", us, "us/call"))
    eps = SuiteConfig((), (0.0, 1.0), 1 if quick else 3, 100_000).episodes()
    for label in ("potential-field", "random"):
        t0 = time.perf_counter()
        recs = run_chunk(PolicySpec(label, label), eps)
        dt = time.perf_counter() - t0
        steps = sum(r["steps"] for r in recs)
        rows.append((f"suite episodes, {label} (CarNav-fast-v0)", steps / dt, "steps/s"))
    return rows
