"""Speed and success figures of the reference policy (issue 4).

* :func:`bench` (for ``carnav bench``): milliseconds per decision of
  ``PotentialFieldPolicy.predict`` (crop → clusters → forces → ∇F → u1, u2 → action) on
  observations recorded along real episodes; the target is ≤ 0.5 ms median.
* :func:`evaluate_layouts`: success rate, collision rate and time to goal over seeded
  layouts of a scenario, through the env (:func:`controllers.evaluation.run_episode`).

Run the 100-layout evaluation with::

    python -m benchmarks.speed.policy_bench --episodes 100 --preset default
    python -m benchmarks.speed.policy_bench --episodes 100 --preset paper
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np

import carnav_env  # noqa: F401  (registers the env ids)
from controllers.evaluation import run_episode
from controllers.reference import PotentialFieldConfig, PotentialFieldPolicy
from controllers.statistics import summarise

PRESETS = {"default": PotentialFieldConfig, "paper": PotentialFieldConfig.paper}
"""Named controller configurations."""


def record_decisions(
    scenario: str, seeds: range, config: PotentialFieldConfig, max_steps: int
) -> tuple[PotentialFieldPolicy, list[tuple[dict[str, np.ndarray], np.ndarray]]]:
    """Drive episodes with the policy and keep every ``(observation, memory)`` it decided on."""
    env = gym.make("CarNav-v0", scenario=scenario)
    policy = PotentialFieldPolicy(env.unwrapped.config, config)
    samples: list[tuple[dict[str, np.ndarray], np.ndarray]] = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        memory = None
        for _ in range(max_steps):
            samples.append((obs, memory))
            action, memory = policy.predict(obs, memory)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    env.close()
    return policy, samples


def decision_times_ms(
    policy: PotentialFieldPolicy,
    samples: list[tuple[dict[str, np.ndarray], np.ndarray]],
    repeats: int,
) -> np.ndarray:
    """Wall time [ms] of one ``predict`` per sample (best of ``repeats`` per sample)."""
    out = np.empty(len(samples))
    for i, (obs, memory) in enumerate(samples):
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            policy.predict(obs, memory)
            best = min(best, time.perf_counter() - t0)
        out[i] = best * 1e3
    return out


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Milliseconds per decision on the paper scenario and on random layouts."""
    rows: list[tuple[str, float, str]] = []
    for scenario, seeds in (("paper", range(1)), ("random", range(2 if quick else 5))):
        policy, samples = record_decisions(
            scenario, seeds, PotentialFieldConfig(), max_steps=200 if quick else 1200
        )
        times = decision_times_ms(policy, samples, repeats=1 if quick else 3)
        rows.append(
            (f"policy potential-field decision median ({scenario})", float(np.median(times)), "ms")
        )
        rows.append(
            (
                f"policy potential-field decision p95 ({scenario})",
                float(np.percentile(times, 95)),
                "ms",
            )
        )
    return rows


def evaluate_layouts(
    scenario: str = "random",
    episodes: int = 100,
    seed: int = 0,
    config: PotentialFieldConfig | None = None,
    scenario_options: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Success/collision rates and time to goal of the policy over seeded layouts.

    Args:
        scenario: Scenario name.
        episodes: Number of episodes (seeds ``seed … seed + episodes − 1``).
        seed: First seed.
        config: Controller configuration (``PotentialFieldConfig()`` if omitted).
        scenario_options: Scenario dataclass fields (e.g. ``{"difficulty": 0.8}``).

    Returns:
        :func:`controllers.statistics.summarise` of the episodes.
    """
    kwargs: dict[str, Any] = {"scenario": scenario}
    if scenario_options:
        kwargs["scenario_options"] = scenario_options
    env = gym.make("CarNav-v0", **kwargs)
    policy = PotentialFieldPolicy(env.unwrapped.config, config)
    results = [run_episode(env, policy, seed + i) for i in range(episodes)]
    env.close()
    return summarise(results)


def main(argv: list[str] | None = None) -> int:
    """Print :func:`evaluate_layouts` for one preset."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="random", help="scenario name (default: random)")
    p.add_argument("--episodes", type=int, default=100, help="number of seeded layouts")
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--preset", choices=sorted(PRESETS), default="default", help="controller preset")
    args = p.parse_args(argv)
    summary = evaluate_layouts(args.scenario, args.episodes, args.seed, PRESETS[args.preset]())
    for key, value in summary.items():
        print(f"{key:>22}: {value:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
