"""Issue 8's acceptance runs: the reference policy with and without velocity terms.

* :func:`crossing_acceptance` — ``crossing`` (a car-sized box crossing the straight
  route at constant speed, timed to hit a car driving straight) on ≥ 50 seeded layouts,
  for the variants of :data:`DYNAMIC_VARIANTS`: success, collision and timeout rates with
  Wilson 95 % intervals.
* :func:`moving_target_following` — ``moving-target`` (0.5 m/s) with
  ``terminate_on_goal=False``: is the target reached, and how close does the car stay
  while following it.

Run ``python -m benchmarks.dynamic_acceptance [N]`` for the tables (about 1 s of wall
time per episode on these machines). The velocity terms are those of ALGORITHMS §3.1
(``v_RO = (v − v_obs)ᵀ n_RO``, v_tar in the attraction), v_obs from the perception's
obstacle tracker (:class:`carnav_env.perception.ObstacleTracker`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import carnav_env  # noqa: F401  (registers the env ids)
from carnav_env.config import CarNavConfig
from controllers.evaluation import run_episode
from controllers.statistics import wilson_interval

DYNAMIC_VARIANTS: dict[str, dict[str, bool]] = {
    "static": {},
    "positions": {"track_obstacles": True},
    "velocities": {"track_obstacles": True, "use_velocities": True},
}
"""Reference-policy variants of the dynamic acceptance runs: as published for static
worlds (the grid only), with the tracked obstacles as position-only discs, and with the
tracks and Ge & Cui's relative velocities (``potential-field-dynamic``)."""


def crossing_acceptance(
    n_layouts: int = 50,
    seed: int = 0,
    scenario_options: dict[str, Any] | None = None,
    variants: Sequence[str] = tuple(DYNAMIC_VARIANTS),
) -> list[dict[str, Any]]:
    """Issue 8's acceptance run: the reference policy with and without velocity terms.

    Every variant of :data:`DYNAMIC_VARIANTS` drives the same ``n_layouts`` seeded
    ``crossing`` layouts (reset seeds ``seed …``) on ``CarNav-v0``.

    Args:
        n_layouts: Layouts (≥ 1).
        seed: First reset seed.
        scenario_options: ``CrossingScenario`` settings (e.g. ``{"speed": (1.5, 2.0)}``).
        variants: Names in :data:`DYNAMIC_VARIANTS`.

    Returns:
        One row per variant: ``variant``, ``n``, ``success``/``collision``/``timeout``
        rates with Wilson 95 % bounds (``*_lo``, ``*_hi``), ``mean_time`` to goal [s] and
        ``min_distance``, the smallest car-centre–crosser-centre distance [m].
    """
    from controllers.reference import PotentialFieldConfig, PotentialFieldPolicy

    if not (isinstance(n_layouts, int) and n_layouts >= 1):
        raise ValueError(f"n_layouts={n_layouts!r} must be an integer >= 1")
    unknown = [v for v in variants if v not in DYNAMIC_VARIANTS]
    if unknown:
        raise ValueError(f"unknown variants {unknown}; known: {list(DYNAMIC_VARIANTS)}")
    env = gym.make("CarNav-v0", scenario="crossing", scenario_options=scenario_options)
    rows = []
    for name in variants:
        policy = PotentialFieldPolicy(
            env.unwrapped.config, PotentialFieldConfig(**DYNAMIC_VARIANTS[name])
        )
        counts = {"success": 0, "collision": 0, "timeout": 0}
        times, closest = [], math.inf
        for s in range(seed, seed + n_layouts):
            near: list[float] = []

            def hook(obs: Any, action: Any, info: dict[str, Any], _near: list = near) -> None:
                movers = env.unwrapped.layout.mover_centres(info["sim_time"])
                _near.append(float(np.min(np.linalg.norm(movers - info["pose"][:2], axis=1))))

            result = run_episode(env, policy, s, on_step=hook)
            counts[result.outcome] += 1
            if result.reached:
                times.append(result.time)
            closest = min(closest, min(near))
        row: dict[str, Any] = {"variant": name, "n": n_layouts}
        for key, k in counts.items():
            row[key] = k / n_layouts
            row[f"{key}_lo"], row[f"{key}_hi"] = wilson_interval(k, n_layouts)
        row["mean_time"] = float(np.mean(times)) if times else math.nan
        row["min_distance"] = closest
        rows.append(row)
    env.close()
    return rows


def moving_target_following(
    n_layouts: int = 20, seed: int = 0, variant: str = "velocities", follow_time: float = 10.0
) -> dict[str, float]:
    """Reaching and following a moving target (``moving-target``, 0.5 m/s; issue 8).

    The episodes run the full 60 s with ``terminate_on_goal=False``; after the first
    time the car centre is within ``goal_tolerance`` of the target, the distance to the
    target is recorded for ``follow_time`` seconds.

    Args:
        n_layouts: Layouts (≥ 1).
        seed: First reset seed.
        variant: A name in :data:`DYNAMIC_VARIANTS`.
        follow_time: Following window after the first arrival [s].

    Returns:
        ``n``; ``reached`` (fraction of layouts), ``time_to_reach`` (mean [s]),
        ``followed`` (fraction that were followed for the whole ``follow_time``),
        ``max_distance`` and ``mean_distance`` car centre–target while following (over
        all layouts [m]).
    """
    from controllers.reference import PotentialFieldConfig, PotentialFieldPolicy

    if not (isinstance(n_layouts, int) and n_layouts >= 1):
        raise ValueError(f"n_layouts={n_layouts!r} must be an integer >= 1")
    if variant not in DYNAMIC_VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; known: {list(DYNAMIC_VARIANTS)}")
    if not (math.isfinite(follow_time) and follow_time > 0):
        raise ValueError(f"follow_time={follow_time!r} must be > 0 [s]")

    cfg = CarNavConfig(terminate_on_goal=False)
    env = gym.make("CarNav-v0", scenario="moving-target", config=cfg)
    policy = PotentialFieldPolicy(cfg, PotentialFieldConfig(**DYNAMIC_VARIANTS[variant]))
    reach_times, followed, distances = [], 0, []
    for s in range(seed, seed + n_layouts):
        log: list[tuple[float, bool, float]] = []

        def hook(obs: Any, action: Any, info: dict[str, Any], _log: list = log) -> None:
            _log.append((info["sim_time"], info["goal_reached"], info["distance_to_goal"]))

        run_episode(env, policy, s, on_step=hook)
        first = next((i for i, (_, ok, _) in enumerate(log) if ok), None)
        if first is None:
            continue
        t0 = log[first][0]
        reach_times.append(t0)
        after = [d for t, _, d in log[first:] if t <= t0 + follow_time]
        followed += log[-1][0] >= t0 + follow_time
        distances += after
    env.close()
    return {
        "n": float(n_layouts),
        "reached": len(reach_times) / n_layouts,
        "time_to_reach": float(np.mean(reach_times)) if reach_times else math.nan,
        "followed": followed / n_layouts,
        "max_distance": float(np.max(distances)) if distances else math.nan,
        "mean_distance": float(np.mean(distances)) if distances else math.nan,
    }


def _print_rows(rows: Sequence[dict[str, Any]]) -> None:
    for r in rows:
        print(
            f"{r['variant']:<11} n={r['n']:<3} success {100 * r['success']:5.1f} % "
            f"[{100 * r['success_lo']:.1f}, {100 * r['success_hi']:.1f}]  collision "
            f"{100 * r['collision']:5.1f} % [{100 * r['collision_lo']:.1f}, "
            f"{100 * r['collision_hi']:.1f}]  timeout {100 * r['timeout']:5.1f} %  "
            f"mean time {r['mean_time']:.1f} s  closest {r['min_distance']:.2f} m"
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Print the acceptance tables: ``[N]`` crossing layouts (default 50)."""
    args = list(sys.argv[1:] if argv is None else argv)
    n = int(args[0]) if args else 50
    print(f"crossing, {n} layouts (crosser 0.6–1.2 m/s):")
    _print_rows(crossing_acceptance(n))
    print(f"crossing, {n} layouts, faster crossers (1.5–2.0 m/s):")
    _print_rows(crossing_acceptance(n, scenario_options={"speed": (1.5, 2.0)}))
    m = max(1, n // 2)
    for variant in ("velocities", "static"):
        res = moving_target_following(m, variant=variant)
        print(
            f"moving-target, {m} layouts, {variant}: "
            + ", ".join(f"{k} {v:.3g}" for k, v in res.items())
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
