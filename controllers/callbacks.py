"""SB3 callbacks of :func:`controllers.training.train`: the curriculum and the progress log.

Imported only when training runs (it needs stable-baselines3, the ``rl`` extra).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from controllers.training_plot import PROGRESS_COLUMNS

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

    from controllers.curriculum import CurriculumSchedule


class CurriculumCallback(BaseCallback):
    """Moves the curriculum level of every training env by a schedule.

    The level reaches the envs through ``venv.env_method("set_curriculum_level", level)``
    (:class:`controllers.training.CurriculumLevel`), so it works the same for in-process
    and sub-process VecEnvs.
    """

    def __init__(
        self,
        venv: VecEnv,
        schedule: CurriculumSchedule,
        total_timesteps: int,
    ) -> None:
        """Track the outcomes of finished episodes and set the envs' level.

        Args:
            venv: The training VecEnv (its envs wrapped in ``CurriculumLevel``).
            schedule: How the level moves.
            total_timesteps: The training budget (for the schedule's ramp).
        """
        super().__init__()
        self.venv = venv
        self.schedule = schedule
        self.total = int(total_timesteps)
        self.level = schedule.start_level
        self.outcomes: deque[bool] = deque(maxlen=schedule.window)
        self.recent: deque[bool] = deque(maxlen=100)
        self.promotions: list[tuple[int, float]] = []

    def record(self, dones: Sequence[bool], infos: Sequence[dict[str, Any]], timestep: int) -> None:
        """Account for one vector step and update the level (also usable without a model)."""
        for done, info in zip(dones, infos, strict=True):
            if done:
                ok = bool(info.get("goal_reached", False))
                self.outcomes.append(ok)
                self.recent.append(ok)
        level, promoted = self.schedule.next_level(self.level, self.outcomes, timestep, self.total)
        if promoted:
            self.outcomes.clear()
            self.promotions.append((timestep, level))
        if level != self.level:
            self.level = level
            self.venv.env_method("set_curriculum_level", level)

    @property
    def success_rate(self) -> float:
        """Success rate of the last (up to) 100 finished episodes (NaN before any)."""
        return float(np.mean(self.recent)) if self.recent else math.nan

    def _on_step(self) -> bool:
        self.record(self.locals["dones"], self.locals["infos"], self.num_timesteps)
        return True


class ProgressCallback(BaseCallback):
    """A tqdm bar, a ``progress.csv`` row per rollout (at most every 2048 steps), a time limit."""

    def __init__(
        self,
        total_timesteps: int,
        csv_path: Path | None,
        curriculum: CurriculumCallback | None = None,
        max_seconds: float = math.inf,
        show: bool = True,
    ) -> None:
        """Set up the bar (shown when ``show``), the CSV log and the time limit."""
        super().__init__()
        self.total = int(total_timesteps)
        self.csv_path = csv_path
        self.curriculum = curriculum
        self.max_seconds = max_seconds
        self.show = show
        self.bar: Any = None
        self.t0 = time.perf_counter()
        self.stopped_by_time = False
        self.recent: deque[bool] = deque(maxlen=100)
        self.log_every = 2048
        self.last_log = -1

    @property
    def success_rate(self) -> float:
        """Goal rate of the last (up to) 100 finished episodes (NaN before any)."""
        return float(np.mean(self.recent)) if self.recent else math.nan

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.t0 = time.perf_counter()
        self.bar = tqdm(total=self.total, unit="step", disable=not self.show, smoothing=0.05)
        if self.csv_path is not None:
            self.csv_path.write_text(",".join(PROGRESS_COLUMNS) + "\n")

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                self.recent.append(bool(info.get("goal_reached", False)))
        if time.perf_counter() - self.t0 > self.max_seconds:
            self.stopped_by_time = True
            return False
        return True

    def _on_rollout_end(self) -> None:
        # off-policy algorithms end a "rollout" every train_freq steps: log every ~2k steps
        if self.num_timesteps - self.last_log < self.log_every and self.last_log >= 0:
            return
        self.last_log = self.num_timesteps
        buf = self.model.ep_info_buffer or []
        rew = float(np.mean([e["r"] for e in buf])) if buf else math.nan
        length = float(np.mean([e["l"] for e in buf])) if buf else math.nan
        level = self.curriculum.level if self.curriculum else math.nan
        succ = self.success_rate
        self.bar.set_postfix(level=f"{level:.2f}", success=f"{succ:.2f}", rew=f"{rew:.1f}")
        if self.csv_path is not None:
            with self.csv_path.open("a") as fh:
                fh.write(
                    f"{self.num_timesteps},{time.perf_counter() - self.t0:.1f},{level:.3f},"
                    f"{succ:.3f},{rew:.3f},{length:.1f}\n"
                )

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


__all__ = ["CurriculumCallback", "ProgressCallback"]
