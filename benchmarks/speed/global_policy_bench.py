"""Decision time of ``potential-field-global``, replans included.

Every ``predict`` of the policy is timed where it happens, along whole ``CarNav-v0``
episodes (20 Hz decisions) of ``random`` layouts (difficulty 0.5) and ``trap`` layouts,
so replans (a first plan, the periodic one, a blocked route) count as they come. Targets:
median ≤ 1 ms and p99 ≤ 10 ms. The replan rows time the decisions that replanned.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

import carnav_env  # noqa: F401  (registers the env ids)
from controllers.registry import make_policy, policy_env_config

POLICY = "potential-field-global"


def timed_episodes(
    scenario: str, seeds: range, options: dict | None = None, max_steps: int = 1200
) -> tuple[np.ndarray, np.ndarray]:
    """``(times [ms], replanned)`` of every decision of the episodes."""
    config = policy_env_config(POLICY)
    env = gym.make("CarNav-v0", scenario=scenario, scenario_options=options, config=config)
    policy = make_policy(POLICY, env.unwrapped.config)
    times: list[float] = []
    replans: list[bool] = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        state = None
        for _ in range(max_steps):
            t0 = time.perf_counter()
            action, state = policy.predict(obs, state)
            times.append((time.perf_counter() - t0) * 1e3)
            replans.append(policy.last_diagnostics["replanned"] is not None)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    env.close()
    return np.array(times), np.array(replans)


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Median, p99 and worst decision time, and the replans' share and median."""
    rows: list[tuple[str, float, str]] = []
    warm = timed_episodes("paper", range(1), max_steps=40)  # compile the kernels first
    del warm
    cases = (
        ("random", {"difficulty": 0.5}, range(2 if quick else 6)),
        ("trap", {"difficulty": 0.5}, range(2 if quick else 6)),
    )
    for scenario, options, seeds in cases:
        t, replanned = timed_episodes(scenario, seeds, options, 300 if quick else 1200)
        name = f"policy {POLICY} ({scenario})"
        rows += [
            (f"{name} decision median", float(np.median(t)), "ms"),
            (f"{name} decision p99", float(np.percentile(t, 99)), "ms"),
            (f"{name} decision max", float(t.max()), "ms"),
            (f"{name} replans", 100.0 * float(replanned.mean()), "% of decisions"),
        ]
        if replanned.any():
            rows.append((f"{name} replan median", float(np.median(t[replanned])), "ms"))
    return rows


if __name__ == "__main__":
    for row in bench(False):
        print(f"{row[0]:<60} {row[1]:10.3f} {row[2]}")
