"""The difficulty curriculum of ``carnav train`` (on ``random``).

Each episode's difficulty is drawn from U(0, L). The level L starts at ``start_level``; it
rises by ``level_step`` whenever the success rate of the last ``window`` episodes reaches
``promote_at``, and never lags the linear ramp that reaches 1 at ``ramp_fraction`` of the
budget. :class:`CurriculumSchedule` is the rule, :class:`CurriculumScenario` the mutable
scenario and :class:`CurriculumLevel` the wrapper that exposes its level to
``VecEnv.env_method``; :class:`controllers.callbacks.CurriculumCallback` moves it.
Imitation's expert episodes draw their difficulties from a :class:`CurriculumScenario` too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from carnav_env.scenarios import Layout, RandomScenario, TrapScenario
from carnav_env.validate import check, in_range, integer, invalid


@dataclass(frozen=True)
class CurriculumSchedule:
    """How the curriculum level L (the top of the per-episode difficulty range) moves."""

    start_level: float = 0.2
    """Level at the start of training, in [0, 1]."""
    level_step: float = 0.1
    """Increase of the level on each promotion."""
    promote_at: float = 0.8
    """Success rate over the last ``window`` episodes that triggers a promotion."""
    window: int = 100
    """Episodes in the success-rate window (cleared after each promotion)."""
    ramp_fraction: float = 0.7
    """The level is at least a ramp start→1 that ends at this fraction of the budget (0: off)."""
    trap_fraction: float = 0.0
    """Share of the episodes drawn from the ``trap`` family instead of ``random``, at a
    difficulty from the same U(0, L) (:class:`CurriculumScenario`; 0: ``random`` only).
    ``carnav train --algo bc|dagger`` draws its expert episodes the same way."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name in ("start_level", "promote_at", "ramp_fraction", "trap_fraction"):
            in_range(o, name, getattr(self, name), 0.0, 1.0)
        in_range(o, "level_step", self.level_step, 0.0, 1.0, include_lo=False)
        integer(o, "window", self.window, 1)

    def ramp(self, timestep: int, total: int) -> float:
        """Lower bound of the level at ``timestep`` of ``total`` (``start_level`` if off)."""
        if self.ramp_fraction == 0.0 or total <= 0:
            return self.start_level
        frac = min(max(timestep / (self.ramp_fraction * total), 0.0), 1.0)
        return self.start_level + (1.0 - self.start_level) * frac

    def next_level(
        self, level: float, outcomes: Sequence[bool], timestep: int, total: int
    ) -> tuple[float, bool]:
        """``(new level, promoted)`` after the outcomes (True = goal) of the window."""
        promoted = (
            len(outcomes) >= self.window
            and float(np.mean(outcomes)) >= self.promote_at
            and level < 1.0
        )
        new = min(1.0, level + self.level_step) if promoted else level
        return max(new, min(1.0, self.ramp(timestep, total))), promoted


class CurriculumScenario:
    """``random`` layouts whose difficulty is drawn per episode from U(0, ``level``).

    A mutable scenario (its ``level`` is the curriculum's state, moved by
    :class:`controllers.callbacks.CurriculumCallback` through :class:`CurriculumLevel`);
    every draw comes from the env's generator. With ``trap_fraction`` p > 0 an episode is
    a ``trap`` layout (:class:`~carnav_env.scenarios.TrapScenario`, ``kind="mixed"``) with
    probability p, at a difficulty from the same U(0, ``level``); with p = 0 the generator
    is drawn exactly as without the option.
    """

    def __init__(
        self,
        level: float = 0.2,
        options: dict[str, Any] | None = None,
        trap_fraction: float = 0.0,
    ) -> None:
        """Create the scenario.

        Args:
            level: Initial top of the difficulty range, in [0, 1].
            options: Further :class:`~carnav_env.scenarios.RandomScenario` settings (not
                ``difficulty``; the trap layouts use their defaults).
            trap_fraction: Share of ``trap`` layouts, in [0, 1].

        Raises:
            ValueError: for a bad level, option or trap fraction.
        """
        self.options = dict(options or {})
        o = type(self).__name__
        in_range(o, "trap_fraction", trap_fraction, 0.0, 1.0)
        self.trap_fraction = float(trap_fraction)
        why = "'difficulty' is set by the curriculum"
        check("difficulty" not in self.options, o, "options", self.options, why)
        try:
            RandomScenario(**self.options)
        except TypeError as exc:
            why = f"not a random-scenario setting ({exc})"
            raise invalid(o, "options", self.options, why) from None
        self.level = level
        self.last_difficulty = math.nan

    @property
    def level(self) -> float:
        """Top of the per-episode difficulty range, in [0, 1]."""
        return self._level

    @level.setter
    def level(self, value: float) -> None:
        in_range(type(self).__name__, "level", value, 0.0, 1.0)
        self._level = float(value)

    def sample(self, rng: np.random.Generator) -> Layout:
        """Draw a difficulty in [0, level], then a ``random`` (or ``trap``) layout at it."""
        trap = self.trap_fraction > 0.0 and float(rng.random()) < self.trap_fraction
        d = float(rng.uniform(0.0, self._level))
        self.last_difficulty = d
        if trap:
            return TrapScenario(difficulty=d).sample(rng)
        return RandomScenario(difficulty=d, **self.options).sample(rng)


class CurriculumLevel(gym.Wrapper):
    """Exposes a :class:`CurriculumScenario`'s level on its env, for ``VecEnv.env_method``.

    ``venv.env_method("set_curriculum_level", level)`` moves the level and
    ``venv.get_attr("curriculum_level")`` reads it, whether the env runs in this process
    or in a ``SubprocVecEnv`` worker (where the scenario object lives). Steps and resets
    pass through unchanged.
    """

    def __init__(self, env: gym.Env, scenario: CurriculumScenario) -> None:
        """Wrap ``env``, whose layouts ``scenario`` draws."""
        super().__init__(env)
        self.scenario = scenario

    @property
    def curriculum_level(self) -> float:
        """The scenario's level."""
        return self.scenario.level

    def set_curriculum_level(self, level: float) -> None:
        """Set the scenario's level (checked by :attr:`CurriculumScenario.level`)."""
        self.scenario.level = level


__all__ = ["CurriculumLevel", "CurriculumScenario", "CurriculumSchedule"]
