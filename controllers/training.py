"""Training RL agents on ``CarNav`` with a difficulty curriculum: :func:`train`.

The agent replaces the paper's potential-field controller (docs/ALGORITHMS.md §3–4) and
sees the same observation (the §2.3 occupancy grid crop, the scan and the goal state).
Training runs on in-process ``DummyVecEnv``s (sub-processes do not pay off on 2 cores),
with torch on one thread, every generator seeded from the run's seed, periodic
checkpoints, a progress bar, and the model zip saved with the exact settings in a JSON
sidecar (``carnav train`` is the command line).

**Curriculum** (on ``random``): each episode's difficulty is drawn from U(0, L). The level
L starts at ``start_level``; it rises by ``level_step`` whenever the success rate of the
last ``window`` episodes reaches ``promote_at``, and never lags the linear ramp that
reaches 1 at ``ramp_fraction`` of the budget. See :class:`CurriculumScenario`,
:class:`CurriculumSchedule` and :class:`controllers.callbacks.CurriculumCallback`.

The settings (:class:`TrainConfig`, :class:`CurriculumSchedule` and
:class:`controllers.rl_config.AgentConfig`) import without torch; :func:`train` and
:func:`make_train_env` need the ``rl`` extra (torch, stable-baselines3).
"""

from __future__ import annotations

import json
import math
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

import carnav_env
from carnav_env.config import CarNavConfig
from carnav_env.scenarios import SCENARIOS, Layout, RandomScenario
from carnav_env.validate import check, in_range, integer, invalid, non_negative
from controllers.rl_config import AgentConfig, sidecar_path

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv


# ------------------------------------------------------------------------ curriculum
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

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name in ("start_level", "promote_at", "ramp_fraction"):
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
    every draw comes from the env's generator.
    """

    def __init__(self, level: float = 0.2, options: dict[str, Any] | None = None) -> None:
        """Create the scenario.

        Args:
            level: Initial top of the difficulty range, in [0, 1].
            options: Further :class:`~carnav_env.scenarios.RandomScenario` settings (not
                ``difficulty``).

        Raises:
            ValueError: for a bad level or option.
        """
        self.options = dict(options or {})
        o = type(self).__name__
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
        """Draw a difficulty in [0, level], then a ``random`` layout at it."""
        d = float(rng.uniform(0.0, self._level))
        self.last_difficulty = d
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


# ----------------------------------------------------------------------------- train
@dataclass(frozen=True)
class TrainConfig:
    """Run-level settings of ``carnav train``."""

    env_id: str = "CarNav-fast-v0"
    """Registered env id (the -fast variant decides at 10 Hz)."""
    scenario: str = "random"
    """Training scenario name."""
    curriculum: bool = True
    """Use the difficulty curriculum (scenario ``random`` only)."""
    timesteps: int = 2_000_000
    """Total env steps (all envs together)."""
    max_minutes: float = 0.0
    """Stop after this wall time [min] (0: no limit)."""
    n_envs: int = 8
    """Number of in-process envs (DummyVecEnv)."""
    seed: int = 0
    """Seed of every generator (torch, numpy, random, the envs' resets)."""
    out: str = "runs"
    """Parent folder of the run folder."""
    name: str = ""
    """Run folder name (default: ``<algo>__<seed>__<YYYYmmdd-HHMMSS>``)."""
    checkpoint_every: int = 250_000
    """Save a checkpoint every this many steps (0: none)."""
    torch_threads: int = 1
    """torch intra-op threads (1 on these 2 shared cores)."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        known = f"known: {sorted(SCENARIOS)}"
        check(self.scenario in SCENARIOS, o, "scenario", self.scenario, known)
        for name in ("timesteps", "n_envs", "torch_threads"):
            integer(o, name, getattr(self, name), 1)
        integer(o, "checkpoint_every", self.checkpoint_every, 0)
        integer(o, "seed", self.seed, 0)
        non_negative(o, max_minutes=self.max_minutes)
        check(
            not self.curriculum or self.scenario == "random",
            o,
            "curriculum",
            self.curriculum,
            f"needs scenario='random', got scenario={self.scenario!r}",
        )
        ids = [k for k in gym.registry if k.startswith("CarNav")]
        check(self.env_id in gym.registry, o, "env_id", self.env_id, f"known: {ids}")


@dataclass
class TrainResult:
    """What :func:`train` produced."""

    model: BaseAlgorithm
    run_dir: Path
    model_path: Path
    metadata: dict[str, Any]


def make_train_env(
    train_cfg: TrainConfig,
    agent_cfg: AgentConfig,
    schedule: CurriculumSchedule,
    env_config: CarNavConfig | None = None,
    scenario_options: dict[str, Any] | None = None,
    monitor_dir: Path | None = None,
    vec_env_cls: type[VecEnv] | None = None,
    vec_env_kwargs: dict[str, Any] | None = None,
) -> VecEnv:
    """The training VecEnv: Monitor-wrapped envs, observation keys filtered.

    With the curriculum, each env draws its layouts from its own :class:`CurriculumScenario`
    behind a :class:`CurriculumLevel` wrapper, so the level is set through
    ``venv.env_method("set_curriculum_level", level)`` and read back with
    ``venv.get_attr("curriculum_level")``, in-process or in sub-processes alike.

    Args:
        train_cfg: Run settings (env id, scenario, number of envs, seed).
        agent_cfg: The agent (which observation keys it consumes).
        schedule: The curriculum's schedule (its start level).
        env_config: Env settings (the env id's registered ones if omitted).
        scenario_options: Scenario settings.
        monitor_dir: Folder of the per-env Monitor CSVs (none if omitted).
        vec_env_cls: The VecEnv class (SB3's ``DummyVecEnv`` if omitted).
        vec_env_kwargs: Its further arguments (e.g. ``start_method`` of ``SubprocVecEnv``).
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from controllers.rl import select_observation

    options = dict(scenario_options or {})

    def factory(i: int) -> Callable[[], gym.Env]:
        def init() -> gym.Env:
            kw: dict[str, Any] = {}
            if env_config is not None:
                kw["config"] = env_config
            scenario = None
            if train_cfg.curriculum:
                scenario = CurriculumScenario(schedule.start_level, options)
                kw["scenario"] = scenario
            else:
                kw["scenario"] = train_cfg.scenario
                if options:
                    kw["scenario_options"] = options
            env = select_observation(gym.make(train_cfg.env_id, **kw), agent_cfg)
            if scenario is not None:
                env = CurriculumLevel(env, scenario)
            filename = None if monitor_dir is None else str(monitor_dir / str(i))
            return Monitor(env, filename=filename, info_keywords=("goal_reached", "collision"))

        return init

    cls = DummyVecEnv if vec_env_cls is None else vec_env_cls
    venv = cls([factory(i) for i in range(train_cfg.n_envs)], **(vec_env_kwargs or {}))
    venv.seed(train_cfg.seed)
    return venv


def versions() -> dict[str, str]:
    """Versions of the packages that determine a run's numbers."""
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gym.__version__,
        "carnav": carnav_env.__version__,
    }


def train(
    train_cfg: TrainConfig,
    agent_cfg: AgentConfig,
    schedule: CurriculumSchedule | None = None,
    env_config: CarNavConfig | None = None,
    scenario_options: dict[str, Any] | None = None,
    command: str | None = None,
) -> TrainResult:
    """Train an agent and save ``model.zip`` plus its ``model.json`` sidecar.

    Args:
        train_cfg: Run settings.
        agent_cfg: Network and algorithm settings.
        schedule: Curriculum schedule (used when ``train_cfg.curriculum``).
        env_config: Env settings (the env id's registered ones if omitted).
        scenario_options: Scenario settings (for the curriculum: ``random``'s, except
            ``difficulty``).
        command: The command line to record (defaults to ``sys.argv``).

    Returns:
        The trained model, the run folder, the model path and the saved metadata.
    """
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

    from controllers.callbacks import CurriculumCallback, ProgressCallback
    from controllers.rl import make_model, set_torch_threads

    schedule = schedule or CurriculumSchedule()
    set_torch_threads(train_cfg.torch_threads)
    name = train_cfg.name or f"{agent_cfg.algo}__{train_cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir = Path(train_cfg.out) / name
    (run_dir / "monitor").mkdir(parents=True, exist_ok=True)
    venv = make_train_env(
        train_cfg, agent_cfg, schedule, env_config, scenario_options, run_dir / "monitor"
    )
    model = make_model(agent_cfg, venv, seed=train_cfg.seed)
    callbacks: list[BaseCallback] = []
    curriculum = None
    if train_cfg.curriculum:
        curriculum = CurriculumCallback(venv, schedule, train_cfg.timesteps)
        callbacks.append(curriculum)
    if train_cfg.checkpoint_every > 0:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(train_cfg.checkpoint_every // train_cfg.n_envs, 1),
                save_path=str(run_dir / "checkpoints"),
                name_prefix="model",
            )
        )
    max_s = train_cfg.max_minutes * 60.0 if train_cfg.max_minutes > 0 else math.inf
    progress = ProgressCallback(
        train_cfg.timesteps, run_dir / "progress.csv", curriculum, max_s, train_cfg.progress
    )
    callbacks.append(progress)
    t0 = time.perf_counter()
    model.learn(total_timesteps=train_cfg.timesteps, callback=CallbackList(callbacks))
    elapsed = time.perf_counter() - t0
    model_path = run_dir / "model.zip"
    model.save(model_path)
    env_cfg_used: CarNavConfig = venv.get_attr("config", [0])[0]
    metadata = {
        "algo": agent_cfg.algo,
        "agent_config": agent_cfg.to_dict(),
        "train_config": asdict(train_cfg),
        "curriculum_schedule": asdict(schedule) if train_cfg.curriculum else None,
        "env_id": train_cfg.env_id,
        "env_config": asdict(env_cfg_used),
        "scenario": train_cfg.scenario,
        "scenario_options": dict(scenario_options or {}),
        "seed": train_cfg.seed,
        "timesteps_done": int(model.num_timesteps),
        "elapsed_s": round(elapsed, 1),
        "stopped_by_time_limit": progress.stopped_by_time,
        "final_level": curriculum.level if curriculum else None,
        "final_success_rate_100": progress.success_rate,
        "promotions": curriculum.promotions if curriculum else [],
        "command": command if command is not None else " ".join(["carnav", *sys.argv[1:]]),
        "versions": versions(),
        "created": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    sidecar_path(model_path).write_text(json.dumps(metadata, indent=2, default=_json_default))
    venv.close()
    return TrainResult(model, run_dir, model_path, metadata)


def _json_default(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"not JSON serialisable: {value!r}")


__all__ = [
    "CurriculumLevel",
    "CurriculumScenario",
    "CurriculumSchedule",
    "TrainConfig",
    "TrainResult",
    "make_train_env",
    "train",
    "versions",
]
