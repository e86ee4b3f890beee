"""Cost of recording episodes to rerun (:mod:`carnav_env.viz`), in ms per logged step.

The issue's target: ≤ 0.3 ms per step at 181 beams with the global grid logged every
10th step and everything else (pose, wheels, estimate, trajectory, hits in the world and
the body frame, observation crop, scalars, policy forces) every step, written to a
``.rrd`` file. Rows:

* ``log_step+diagnostics``: :class:`EpisodeRecorder` fed synthetic arrays of the
  default config (181 hits, 64×64 crop, 120×120 grid every 10th step), wall time per
  step including the share of the column sends and the final close;
* ``RecordEpisode overhead``: the same through the Gymnasium wrapper on ``CarNav-v0``
  (``paper`` scenario, zero action): wrapped minus bare seconds per step;
* ``rrd size``: bytes written per logged step.

Run with ``carnav bench --only recorder`` (``--quick`` for a smoke run).
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from carnav_env.config import CarNavConfig
from carnav_env.viz import RecordEpisode, open_recorder

_DIAG = {
    "frame": "body",
    "points": {"front": (0.4, 0.0), "rear": (-0.4, 0.0)},
    "forces": {
        "attractive": (3.0, 2.0),
        "repulsive_front": (-1.0, 0.5),
        "repulsive_rear": (0.0, -0.4),
        "total": (2.0, 2.1),
    },
    "emergency": False,
    "u1": 1.5,
    "u2": 0.1,
}


def _synthetic(n_steps: int, folder: Path) -> tuple[float, float, float]:
    """Wall seconds, CPU seconds (all threads) and bytes per step on synthetic inputs."""
    from carnav_env.scenarios import make_scenario

    cfg = CarNavConfig()
    layout = make_scenario("paper").sample(np.random.default_rng(0))
    spec = SimpleNamespace(x_min=-15.0, y_min=-15.0, cell=0.5, nx=120, ny=120)
    rng = np.random.default_rng(1)
    grid = rng.random((spec.ny, spec.nx), dtype=np.float32)
    crop = rng.integers(0, 256, (1, 64, 64), dtype=np.uint8)
    beams = np.linspace(-math.pi / 2, math.pi / 2, cfg.lidar.n_beams)
    path = folder / "synthetic.rrd"
    rec = open_recorder(path, recording_id="bench")
    rec.begin_episode(layout, cfg, spec)
    # inputs prepared up front: only the recorder is timed
    poses = [(0.05 * k, 0.02 * k, 0.001 * k) for k in range(n_steps)]
    hits = [
        np.column_stack([x + 10 * np.cos(beams + th), y + 10 * np.sin(beams + th)])
        for x, y, th in poses
    ]
    terms = {"progress": 0.1, "collision": 0.0, "goal": 0.0, "time": -0.05, "smoothness": 0.0}
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n_steps):
        rec.log_step(
            k,
            k * cfg.dt,
            poses[k],
            estimated_pose=poses[k],
            steer=0.1,
            speed=1.5,
            distance_to_goal=40.0,
            reward=0.05,
            reward_terms=terms,
            scan_points=hits[k],
            crop=crop,
            grid=grid,
        )
        rec.log_diagnostics(_DIAG)
    rec.close()
    wall = (time.perf_counter() - t0) / n_steps
    cpu = (time.process_time() - c0) / n_steps
    return wall, cpu, path.stat().st_size / n_steps


def _wrapper_overhead(n_steps: int, folder: Path) -> float:
    """Seconds per step that :class:`RecordEpisode` adds to ``CarNav-v0`` (paper)."""
    import gymnasium as gym

    import carnav_env  # noqa: F401  (registers the ids)

    action = np.zeros(2, dtype=np.float32)

    def run(env: gym.Env) -> float:
        env.reset(seed=0)
        t0 = time.perf_counter()
        for _ in range(n_steps):
            _, _, term, trunc, _ = env.step(action)
            if term or trunc:
                env.reset()
        dt = time.perf_counter() - t0
        env.close()
        return dt / n_steps

    def make() -> gym.Env:
        return gym.make("CarNav-v0", scenario="paper", max_episode_steps=10**9)

    run(make())  # warm-up (numba compile)
    bare, wrapped = math.inf, math.inf
    for i in range(3):  # interleaved, best of 3: other load on the box hits both alike
        bare = min(bare, run(make()))
        wrapped = min(
            wrapped, run(RecordEpisode(make(), folder / f"w{i}.rrd", diagnostics=lambda: _DIAG))
        )
    return wrapped - bare


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Rows (name, value, unit): recorder cost per step and file size."""
    n = 300 if quick else 3000
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        wall, cpu, size = _synthetic(n, folder)
        overhead = _wrapper_overhead(100 if quick else 1000, folder)
    return [
        ("recorder wall, 181 beams, grid every 10th (target <= 0.3)", wall * 1e3, "ms/step"),
        ("recorder CPU incl. rerun threads, same", cpu * 1e3, "ms/step"),
        ("RecordEpisode overhead on CarNav-v0 paper", overhead * 1e3, "ms/step"),
        ("rrd size, same", size / 1024.0, "KiB/step"),
    ]


if __name__ == "__main__":
    for name, value, unit in bench(quick=False):
        print(f"{name:<64} {value:>10.4g} {unit}")
