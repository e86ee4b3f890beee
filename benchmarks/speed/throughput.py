"""Env throughput: steps/s of ``CarNav-v0`` (random actions, auto-reset, no rendering).

Figures: single process through ``gymnasium.make`` at 181 and 361 beams (the median
and the best of 10 timed blocks of one run: these 2-core virtual machines are shared,
and a noisy neighbour slows whole blocks by 20–40 %), a 2-worker ``AsyncVectorEnv`` and
an 8-env ``SyncVectorEnv`` (total steps/s), the median reset time, and the resident
memory one env adds to a process. Also a per-part breakdown of one step (what dominates
it).
"""

from __future__ import annotations

import gc
import statistics
import time

import gymnasium as gym
import numpy as np

import carnav_env  # noqa: F401
from carnav_env.config import CarNavConfig, LidarConfig


def _config(n_beams: int) -> CarNavConfig:
    return CarNavConfig(lidar=LidarConfig(n_beams=n_beams))


def env_steps_per_second(
    n_beams: int = 181,
    steps: int = 20_000,
    scenario: str = "random",
    seed: int = 0,
    blocks: int = 10,
) -> tuple[float, float]:
    """Single-process steps/s through ``gym.make`` with auto-reset on episode end.

    One run of ``steps`` random actions, timed in ``blocks`` equal blocks.

    Returns:
        ``(median, best)`` block rate [steps/s]. The median is the figure to quote; the
        best block shows what the code does when the (shared, virtual) machine is quiet.
    """
    env = gym.make("CarNav-v0", scenario=scenario, config=_config(n_beams))
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (4096, 2)).astype(np.float32)
    env.reset(seed=seed)
    for i in range(200):  # warm-up (numba dispatch, caches)
        _, _, term, trunc, _ = env.step(actions[i])
        if term or trunc:
            env.reset()
    gc.collect()
    per_block = max(steps // blocks, 1)
    rates = []
    i = 0
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(per_block):
            _, _, term, trunc, _ = env.step(actions[i & 4095])
            i += 1
            if term or trunc:
                env.reset()
        rates.append(per_block / (time.perf_counter() - t0))
    env.close()
    return statistics.median(rates), max(rates)


def vector_steps_per_second(
    num_envs: int, mode: str, n_beams: int = 181, steps: int = 4000
) -> float:
    """Total steps/s of a gymnasium vector env (``mode`` = ``sync`` or ``async``)."""
    envs = gym.make_vec(
        "CarNav-v0",
        num_envs=num_envs,
        vectorization_mode=mode,
        scenario="random",
        config=_config(n_beams),
    )
    rng = np.random.default_rng(0)
    envs.reset(seed=0)
    for _ in range(50):
        envs.step(rng.uniform(-1, 1, (num_envs, 2)).astype(np.float32))
    n = max(steps // num_envs, 1)
    acts = rng.uniform(-1, 1, (n, num_envs, 2)).astype(np.float32)
    t0 = time.perf_counter()
    for i in range(n):
        envs.step(acts[i])
    dt = time.perf_counter() - t0
    envs.close()
    return n * num_envs / dt


def median_reset_ms(resets: int = 300, scenario: str = "random") -> float:
    """Median wall time of ``reset()`` [ms] (new layout each time)."""
    env = gym.make("CarNav-v0", scenario=scenario)
    env.reset(seed=0)
    times = []
    for i in range(resets):
        t0 = time.perf_counter()
        env.reset(seed=i)
        times.append(time.perf_counter() - t0)
    env.close()
    return 1e3 * statistics.median(times)


_RSS_SCRIPT = """
import gc, os, sys
def rss():
    with open(f"/proc/{os.getpid()}/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
import gymnasium as gym
import carnav_env
envs = []
for i in range(int(sys.argv[1])):
    e = gym.make("CarNav-v0", scenario="random")
    e.reset(seed=i)
    for _ in range(200):
        e.step(e.action_space.sample())
    envs.append(e)
    gc.collect()
    if i == 0:
        one = rss()
print(one, (rss() - one) / max(len(envs) - 1, 1))
"""


def resident_memory_mb(n_envs: int = 5) -> tuple[float, float]:
    """(RSS of a fresh process holding one stepped env [MB], extra RSS per further env [MB]).

    Measured in a subprocess, so nothing else this benchmark imported is counted.
    """
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", _RSS_SCRIPT, str(n_envs)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    return float(out[0]), float(out[1])


def step_breakdown(n_beams: int = 181, reps: int = 2000) -> dict[str, float]:
    """Median µs of each part of one ``CarNav-v0`` step, and of the whole step.

    The parts are timed one by one on the env's current state (a random layout, the car
    at its start pose), so they are each a little cheaper than inside a running step.
    """
    from carnav_env import sensors
    from carnav_env.observation import assemble_observation
    from carnav_env.vehicle import integrate_with_centres

    env = gym.make("CarNav-v0", scenario="random", config=_config(n_beams))
    env.reset(seed=1)
    base = env.unwrapped
    cfg = base.config
    veh = cfg.vehicle

    def timeit(fn) -> float:
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return 1e6 * statistics.median(ts)

    def physics():
        _, centres = integrate_with_centres(
            base._vstate,
            0.5,
            0.0,
            veh.wheelbase,
            veh.max_steer,
            cfg.physics_dt,
            cfg.substeps,
            True,
        )
        base._world.first_collision(centres, sweep=0.5 * veh.max_speed * cfg.dt)

    pose = base._pose
    ranges = sensors.lidar_scan(pose, base._geometry, cfg.lidar)
    gnss_state = base._gnss_state

    def gnss_imu():
        sensors.gnss_fix(pose, cfg.gnss, gnss_state, base._sim_time, base.np_random)
        sensors.imu_attitude(pose, cfg.imu, base.np_random)

    fix, _ = sensors.gnss_fix(pose, cfg.gnss, gnss_state, base._sim_time, base.np_random)
    attitude = sensors.imu_attitude(pose, cfg.imu, base.np_random)
    result = base.perception.step(ranges, fix, attitude)

    def observation():
        assemble_observation(
            ranges,
            result.pose,
            result.crop,
            base._target,
            0.0,
            0.0,
            cfg,
            base.observer.state_low,
            base.observer.state_high,
            (0.0, 0.0),
            result.obstacles,
        )

    out = {
        "physics (RK4 x5 + broad phase, per decision)": timeit(physics),
        "lidar scan (compiled ray caster)": timeit(
            lambda: sensors.lidar_scan(pose, base._geometry, cfg.lidar)
        ),
        "GNSS + IMU simulation": timeit(gnss_imu),
        "perception (pose, scan, grid, tracks, crop)": timeit(
            lambda: base.perception.step(ranges, fix, attitude)
        ),
        "observation dict": timeit(observation),
    }
    a = np.zeros(2, dtype=np.float32)

    def full():
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()

    out["full step through gym.make (car at rest)"] = timeit(full)
    env.close()
    return out


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Rows for ``carnav bench``."""
    steps = 3000 if quick else 20_000
    rows: list[tuple[str, float, str]] = []
    for beams in (181, 361):
        median, best = env_steps_per_second(beams, steps)
        rows.append((f"CarNav-v0 steps/s, {beams} beams, 1 process, median", median, "1/s"))
        rows.append((f"CarNav-v0 steps/s, {beams} beams, 1 process, best block", best, "1/s"))
    rows.append(
        ("AsyncVectorEnv 2 workers, 181 beams (total)", vector_steps_per_second(2, "async"), "1/s")
    )
    rows.append(
        ("SyncVectorEnv 8 envs, 181 beams (total)", vector_steps_per_second(8, "sync"), "1/s")
    )
    rows.append(("median reset", median_reset_ms(100 if quick else 300), "ms"))
    one, per = resident_memory_mb()
    rows.append(("fresh process RSS with one stepped env", one, "MB"))
    rows.append(("extra RSS per additional env", per, "MB"))
    for name, us in step_breakdown(reps=500 if quick else 2000).items():
        rows.append((name, us, "µs"))
    return rows
