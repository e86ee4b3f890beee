"""Reward of ``CarNav-v0`` as named terms; the reward is their weighted sum.

See :class:`carnav_env.config.RewardConfig` for each term's definition and weight.
"""

from __future__ import annotations

from carnav_env.config import RewardConfig

TERMS = ("progress", "collision", "goal", "time", "smoothness", "stall")
"""Names of the reward terms, in the order they are reported."""


def reward_terms(
    prev_distance: float,
    distance: float,
    collision: bool,
    goal_reached: bool,
    dt: float,
    action: tuple[float, float],
    prev_action: tuple[float, float],
    stall_speed: float = 0.05,
) -> dict[str, float]:
    """Unweighted values of every reward term for one decision.

    ``action`` is the normalised (speed, steering rate) the car executed; ``stall`` is
    −``dt`` when |speed| < ``stall_speed``.
    """
    da0 = action[0] - prev_action[0]
    da1 = action[1] - prev_action[1]
    return {
        "progress": prev_distance - distance,
        "collision": -1.0 if collision else 0.0,
        "goal": 1.0 if goal_reached else 0.0,
        "time": -dt,
        "smoothness": -(da0 * da0 + da1 * da1),
        "stall": -dt if abs(action[0]) < stall_speed else 0.0,
    }


def total_reward(terms: dict[str, float], weights: RewardConfig) -> float:
    """Weighted sum of the terms.

    ``stall`` enters only when its weight is not 0, so the default reward is bit for bit
    the one without the term.
    """
    total = (
        weights.progress * terms["progress"]
        + weights.collision * terms["collision"]
        + weights.goal * terms["goal"]
        + weights.time * terms["time"]
        + weights.smoothness * terms["smoothness"]
    )
    if weights.stall != 0.0:
        total += weights.stall * terms["stall"]
    return total
