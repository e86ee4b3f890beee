"""``carnav rollout``: run a policy on a scenario and summarise the episodes (the main job).

Example::

    carnav rollout --scenario paper --policy potential-field --episodes 1 --record paper.rrd
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import carnav_env  # noqa: F401  (registers the env ids)
from carnav_env.config import CarNavConfig, load_toml
from carnav_env.metrics import StaticClearance


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one episode (times in simulated seconds, lengths in metres)."""

    seed: int
    reached: bool
    collision: bool
    time: float
    path_length: float
    min_clearance: float
    straight_distance: float
    steps: int
    decisions_per_second: float


def run_episode(
    env: gym.Env,
    policy: Any,
    seed: int,
    deterministic: bool = True,
    on_step: Any = None,
    clearance: Any = None,
) -> EpisodeResult:
    """Run one episode of ``policy`` (SB3 ``predict`` interface) on ``env``.

    Args:
        env: A ``CarNav`` env (possibly wrapped).
        policy: Anything with ``predict(obs, state, episode_start, deterministic)``.
        seed: Seed of the reset.
        deterministic: Passed to ``predict``.
        on_step: Optional callback ``(obs, action, info)`` after each step.
        clearance: ``(pose, layout, vehicle, walls) -> float`` used for the minimum
            clearance (default: a compiled :class:`carnav_env.metrics.StaticClearance`,
            which equals :func:`carnav_env.metrics.min_clearance`).
    """
    if clearance is None:
        clearance = StaticClearance()
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    layout, vehicle = base.layout, base.config.vehicle
    walls = layout.walls
    start = info["pose"][:2].copy()
    state, episode_start = None, np.array([True])
    path, min_clear = 0.0, clearance(info["pose"], layout, vehicle, walls)
    prev = start
    steps, t_policy = 0, 0.0
    while True:
        t0 = time.perf_counter()
        action, state = policy.predict(
            obs, state=state, episode_start=episode_start, deterministic=deterministic
        )
        t_policy += time.perf_counter() - t0
        episode_start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if on_step is not None:
            on_step(obs, action, info)
        pos = info["pose"][:2]
        path += float(np.linalg.norm(pos - prev))
        prev = pos.copy()
        min_clear = min(min_clear, clearance(info["pose"], layout, vehicle, walls))
        if terminated or truncated:
            break
    return EpisodeResult(
        seed=seed,
        reached=bool(info["goal_reached"]),
        collision=bool(info["collision"]),
        time=float(info["sim_time"]),
        path_length=path,
        min_clearance=min_clear,
        straight_distance=float(math.dist(start, layout.target)),
        steps=steps,
        decisions_per_second=steps / t_policy if t_policy > 0 else float("inf"),
    )


def summarise(results: list[EpisodeResult]) -> dict[str, float]:
    """Success and collision rates, mean time to goal and clearance over episodes."""
    n = len(results)
    reached = [r for r in results if r.reached]
    return {
        "episodes": n,
        "success_rate": len(reached) / n if n else float("nan"),
        "collision_rate": sum(r.collision for r in results) / n if n else float("nan"),
        "mean_time_to_goal": float(np.mean([r.time for r in reached])) if reached else math.nan,
        "median_time_to_goal": float(np.median([r.time for r in reached])) if reached else math.nan,
        "mean_path_ratio": float(np.mean([r.path_length / r.straight_distance for r in reached]))
        if reached
        else math.nan,
        "min_clearance": float(min(r.min_clearance for r in results)) if n else math.nan,
    }


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``rollout`` subcommand."""
    p = sub.add_parser("rollout", help="run a policy on a scenario and summarise the episodes")
    p.add_argument("--scenario", default="paper", help="scenario name (default: paper)")
    p.add_argument(
        "--policy",
        default="potential-field",
        help="policy name (potential-field, random) or a path to a trained model .zip",
    )
    p.add_argument("--episodes", type=int, default=1, help="number of episodes")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (then +1 each)")
    p.add_argument("--env-id", default="CarNav-v0", help="registered env id")
    p.add_argument("--config", default=None, help="TOML file with CarNavConfig settings")
    p.add_argument(
        "--scenario-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario setting, e.g. difficulty=0.8 (repeatable)",
    )
    p.add_argument("--json", default=None, help="write per-episode results to this JSON file")
    p.add_argument("--record", default=None, help="write a rerun recording (.rrd) to this path")
    p.add_argument("--record-every", type=int, default=1, help="log every Nth step when recording")
    p.add_argument("--spawn", action="store_true", help="also stream to a rerun viewer")
    p.add_argument("--stochastic", action="store_true", help="sample actions (not deterministic)")
    p.set_defaults(func=run)


def parse_options(pairs: list[str]) -> dict[str, Any]:
    """Parse ``KEY=VALUE`` pairs, reading values as JSON where possible."""
    out: dict[str, Any] = {}
    for pair in pairs:
        if "=" not in pair:
            raise SystemExit(f"--scenario-option expects KEY=VALUE, got {pair!r}")
        key, value = pair.split("=", 1)
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def make_env(args: argparse.Namespace) -> gym.Env:
    """Build the env that ``rollout`` (and ``evaluate``) use from CLI arguments."""
    kwargs: dict[str, Any] = {"scenario": args.scenario}
    if args.config:
        kwargs["config"] = load_toml(CarNavConfig, args.config)
    options = parse_options(args.scenario_option)
    if options:
        kwargs["scenario_options"] = options
    return gym.make(args.env_id, **kwargs)


def run(args: argparse.Namespace) -> int:
    """Run the rollout and print a summary table."""
    from controllers import make_policy

    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    if args.record_every < 1:
        raise SystemExit(f"--record-every must be >= 1, got {args.record_every}")
    env = make_env(args)
    policy = make_policy(args.policy, env.unwrapped.config)
    recorder = None
    if args.record:
        from carnav_env.viz import RecordEpisode, open_recorder

        recorder = open_recorder(
            args.record,
            spawn=args.spawn,
            recording_id=f"{args.scenario}__{args.policy}__seed{args.seed}",
        )
        env = RecordEpisode(
            env,
            recorder,
            record_every=args.record_every,
            diagnostics=lambda: getattr(policy, "last_diagnostics", None),
        )
    results: list[EpisodeResult] = []
    try:
        for i in tqdm(range(args.episodes), desc=f"{args.scenario}/{args.policy}", unit="ep"):
            results.append(run_episode(env, policy, args.seed + i, not args.stochastic))
    finally:
        env.close()  # also closes (flushes) the recorder
    print_table(results)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {"episodes": [asdict(r) for r in results], "summary": summarise(results)},
                fh,
                indent=2,
            )
    if args.record:
        print(f"recording written to {args.record}  (open it with: rerun {args.record})")
    return 0


def print_table(results: list[EpisodeResult]) -> None:
    """Print one row per episode and a summary line."""
    print(
        f"{'seed':>6} {'reached':>8} {'collision':>9} {'time[s]':>8} {'path[m]':>8} {'clear[m]':>9}"
    )
    for r in results:
        print(
            f"{r.seed:>6} {str(r.reached):>8} {str(r.collision):>9} {r.time:>8.2f} "
            f"{r.path_length:>8.2f} {r.min_clearance:>9.3f}"
        )
    s = summarise(results)
    print(
        f"success {s['success_rate']:.1%}  collision {s['collision_rate']:.1%}  "
        f"mean time to goal {s['mean_time_to_goal']:.2f} s  "
        f"min clearance {s['min_clearance']:.3f} m"
    )
