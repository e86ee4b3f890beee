"""Reward of ``CarNav-v0`` as named terms; the reward is their weighted sum.

See :class:`carnav_env.config.RewardConfig` for each term's definition and weight.
"""

from __future__ import annotations

from carnav_env.config import RewardConfig

TERMS = ("progress", "collision", "goal", "time", "smoothness")
"""Names of the reward terms, in the order they are reported."""


def reward_terms(
    prev_distance: float,
    distance: float,
    collision: bool,
    goal_reached: bool,
    dt: float,
    action: tuple[float, float],
    prev_action: tuple[float, float],
) -> dict[str, float]:
    """Unweighted values of every reward term for one decision."""
    da0 = action[0] - prev_action[0]
    da1 = action[1] - prev_action[1]
    return {
        "progress": prev_distance - distance,
        "collision": -1.0 if collision else 0.0,
        "goal": 1.0 if goal_reached else 0.0,
        "time": -dt,
        "smoothness": -(da0 * da0 + da1 * da1),
    }


def total_reward(terms: dict[str, float], weights: RewardConfig) -> float:
    """Weighted sum of the terms."""
    return (
        weights.progress * terms["progress"]
        + weights.collision * terms["collision"]
        + weights.goal * terms["goal"]
        + weights.time * terms["time"]
        + weights.smoothness * terms["smoothness"]
    )
