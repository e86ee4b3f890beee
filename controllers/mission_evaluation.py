"""Running policies on GPS waypoint missions: one mission, and N seeded random missions.

* :func:`run_mission` drives a policy (SB3 ``predict``) through one episode of a
  ``mission`` scenario (docs/ALGORITHMS.md §5.5) and returns a :class:`MissionResult`:
  the waypoints reached, how it ended, and per leg the straight and the driven length.
* :func:`evaluate_missions` runs one policy on ``n`` generated missions (reset seeds
  ``seed``, ``seed + 1``, …) and :func:`summarise_missions` reports the completion,
  collision, breach and timeout rates (Wilson 95 % intervals), the waypoints reached and
  SPL per leg (success weighted by path length, Anderson et al. 2018: for a leg of
  straight length ℓ driven in p metres, S·ℓ/max(p, ℓ), S = 1 if its waypoint was
  reached; legs after the one where the episode ended count as failures).

Each waypoint reached starts a new leg, and the policy is told so as at the start of an
episode (SB3's ``episode_start``): its memory, such as the potential field's trap detector
(which measures progress towards *the* goal), belongs to the old goal. The vehicle
(:mod:`hw.adapter`) does the same.

A car that makes no progress (the distance left shrinks by less than ``stall_progress``
for ``stall_time`` simulated seconds: stopped in a trap, or circling) is ended early and
counted as a timeout, so a stuck mission does not run to its length-scaled time limit.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import carnav_env  # noqa: F401  (registers the env ids)
from carnav_env.config import CarNavConfig
from carnav_env.validate import integer
from controllers.statistics import t_interval, wilson_interval


@dataclass(frozen=True)
class MissionResult:
    """Outcome of one mission episode (times in simulated seconds, lengths in metres)."""

    seed: int
    name: str
    waypoints: int
    reached: int
    """Waypoints reached (a start on waypoint 0 counts it)."""
    complete: bool
    collision: bool
    breach: bool
    time: float
    path_length: float
    length: float
    """The mission's straight length (start to last waypoint)."""
    leg_lengths: tuple[float, ...]
    """Straight length of each leg (the last ``len(leg_lengths)`` waypoints end them; a
    mission that starts on waypoint 0 has one leg fewer than waypoints)."""
    leg_paths: tuple[float, ...]
    """Length driven on each leg (0 for the legs never started)."""
    steps: int
    track: tuple[tuple[float, float], ...] = field(default=(), repr=False)
    """The true car-centre path, start first (only when asked for)."""

    @property
    def outcome(self) -> str:
        """``complete``, ``collision``, ``breach`` or ``timeout``."""
        if self.complete:
            return "complete"
        if self.collision:
            return "collision"
        return "breach" if self.breach else "timeout"

    @property
    def leg_spl(self) -> tuple[float, ...]:
        """SPL of each leg: S·ℓ/max(p, ℓ)."""
        done = self.reached - (self.waypoints - len(self.leg_lengths))
        out = []
        for j, (ell, p) in enumerate(zip(self.leg_lengths, self.leg_paths, strict=True)):
            out.append(ell / max(p, ell) if j < done else 0.0)
        return tuple(out)


def run_mission(
    env: gym.Env,
    policy: Any,
    seed: int,
    deterministic: bool = True,
    on_step: Callable[[Any, Any, dict[str, Any]], None] | None = None,
    keep_track: bool = False,
    stall_time: float | None = 120.0,
    stall_progress: float = 1.0,
) -> MissionResult:
    """Run one mission episode of ``policy`` on ``env`` (a ``mission`` scenario).

    Args:
        env: A ``CarNav`` env on a ``mission`` scenario (possibly wrapped).
        policy: Anything with ``predict(obs, state, episode_start, deterministic)``.
        seed: Seed of the reset.
        deterministic: Passed to ``predict``.
        on_step: Optional callback ``(obs, action, info)`` after each step.
        keep_track: Keep the true car-centre path in :attr:`MissionResult.track`.
        stall_time: End a mission without progress for this long [s] (``None``: never).
        stall_progress: Progress that counts [m].

    Raises:
        ValueError: if the env's layout carries no mission.
    """
    obs, info = env.reset(seed=seed)
    layout = env.unwrapped.layout
    mission = layout.mission
    if mission is None:
        raise ValueError("run_mission: the env's scenario is not a mission")
    n = int(info["waypoints"])
    legs = mission.leg_lengths.tolist()
    offset = n - len(legs)  # 1 when the start is waypoint 0 (no leg leads to it)
    leg_paths = [0.0] * len(legs)
    prev = info["pose"][:2].copy()
    track = [(float(prev[0]), float(prev[1]))] if keep_track else []
    state, start = None, np.array([True])
    steps = 0
    best_left, best_time = math.inf, 0.0
    while True:
        action, state = policy.predict(
            obs, state=state, episode_start=start, deterministic=deterministic
        )
        k = min(int(info["waypoint_index"]), n - 1) - offset  # the leg being driven
        obs, _, terminated, truncated, info = env.step(action)
        start = np.array([min(int(info["waypoint_index"]), n - 1) - offset != k])  # a new leg
        steps += 1
        if on_step is not None:
            on_step(obs, action, info)
        pos = info["pose"][:2]
        if k >= 0:
            leg_paths[k] += float(np.hypot(*(pos - prev)))
        prev = pos.copy()
        if keep_track:
            track.append((float(pos[0]), float(pos[1])))
        if terminated or truncated:
            break
        left, now = float(info["distance_left"]), float(info["sim_time"])
        if left < best_left - stall_progress:
            best_left, best_time = left, now
        elif stall_time is not None and now - best_time >= stall_time:
            break
    return MissionResult(
        seed=seed,
        name=mission.name,
        waypoints=n,
        reached=int(info["waypoint_index"]),
        complete=bool(info["mission_complete"]),
        collision=bool(info["collision"]),
        breach=bool(info["geofence_breach"]),
        time=float(info["sim_time"]),
        path_length=float(sum(leg_paths)),
        length=mission.length,
        leg_lengths=tuple(legs),
        leg_paths=tuple(leg_paths),
        steps=steps,
        track=tuple(track),
    )


def make_mission_env(
    env_id: str = "CarNav-v0",
    mission: Any = None,
    config: CarNavConfig | None = None,
    **scenario_options: Any,
) -> gym.Env:
    """A ``mission`` scenario env without the registered step limit (the mission's applies).

    Args:
        env_id: Registered env id.
        mission: A Mission, a mission file path, or ``None`` for generated missions.
        config: Env settings (the id's registered ones if omitted).
        scenario_options: More :class:`carnav_env.scenarios.MissionScenario` fields.
    """
    kw: dict[str, Any] = {"scenario": "mission", "max_episode_steps": -1}
    options = dict(scenario_options)
    if mission is not None:
        options["mission"] = mission
    if options:
        kw["scenario_options"] = options
    if config is not None:
        kw["config"] = config
    return gym.make(env_id, **kw)


def evaluate_missions(
    policy_name: str,
    n: int,
    seed: int = 300_000,
    env_id: str = "CarNav-v0",
    config: CarNavConfig | None = None,
    scenario_options: dict[str, Any] | None = None,
    progress: bool = True,
) -> list[MissionResult]:
    """Run a registered policy (or model path) on ``n`` generated missions, seeds ``seed``….

    Raises:
        ValueError: for a bad ``n`` or ``seed``, an unknown policy or a bad scenario option.
    """
    from tqdm import tqdm

    from controllers.registry import make_policy, policy_env_config, registered_env_config

    integer("evaluate_missions", "n", n, 1)
    integer("evaluate_missions", "seed", seed, 0)
    # the observation keys the policy reads (the map window for potential-field-global)
    config = policy_env_config(policy_name, config or registered_env_config(env_id))
    env = make_mission_env(env_id, None, config, **(scenario_options or {}))
    try:
        cfg = env.unwrapped.config
        policy = make_policy(policy_name, cfg)
        out = []
        for i in tqdm(
            range(n), desc=f"missions/{policy_name}", unit="mission", disable=not progress
        ):
            if policy_name == "random":
                policy = make_policy("random", cfg, rng=seed + i)
            out.append(run_mission(env, policy, seed + i))
        return out
    finally:
        env.close()


def summarise_missions(results: Sequence[MissionResult]) -> dict[str, float]:
    """Rates with Wilson 95 % intervals, waypoints reached and SPL per leg (t intervals)."""
    n = len(results)
    out: dict[str, float] = {"n": float(n)}
    for name in ("complete", "collision", "breach", "timeout"):
        k = sum(r.outcome == name for r in results)
        lo, hi = wilson_interval(k, n)
        out.update({f"{name}_rate": k / n if n else math.nan, f"{name}_lo": lo, f"{name}_hi": hi})
    spl = [s for r in results for s in r.leg_spl]
    out["legs"] = float(len(spl))
    out["spl_leg"], out["spl_leg_lo"], out["spl_leg_hi"] = t_interval(spl)
    frac = [r.reached / r.waypoints for r in results]
    out["waypoints_reached"], out["waypoints_reached_lo"], out["waypoints_reached_hi"] = t_interval(
        frac
    )
    out["mean_length"] = float(np.mean([r.length for r in results])) if n else math.nan
    out["mean_time"] = float(np.mean([r.time for r in results])) if n else math.nan
    return out


def format_mission_summary(summary: dict[str, float]) -> str:
    """One line: completion, collision, breach, timeout [95 % CI] and SPL per leg."""

    def rate(name: str) -> str:
        r, lo, hi = summary[f"{name}_rate"], summary[f"{name}_lo"], summary[f"{name}_hi"]
        return f"{name} {100 * r:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"

    s = summary
    spl = f"SPL/leg {s['spl_leg']:.3f}"
    if not math.isnan(s["spl_leg_lo"]):
        spl += f" [{s['spl_leg_lo']:.3f}, {s['spl_leg_hi']:.3f}]"
    parts = [rate(k) for k in ("complete", "collision", "breach", "timeout")]
    return f"n={int(s['n'])}  " + "  ".join(parts) + f"  {spl} over {int(s['legs'])} legs"


def write_mission_results(
    path: str | Path, results: Sequence[MissionResult], summary: dict[str, float]
) -> None:
    """Every mission (with its outcome and leg SPLs) and the summary, as JSON."""
    rows = []
    for r in results:
        row = asdict(r)
        row.pop("track")
        row.update(outcome=r.outcome, leg_spl=list(r.leg_spl))
        rows.append(row)
    Path(path).write_text(json.dumps({"missions": rows, "summary": summary}, indent=1))


__all__ = [
    "MissionResult",
    "evaluate_missions",
    "format_mission_summary",
    "make_mission_env",
    "run_mission",
    "summarise_missions",
    "write_mission_results",
]
