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
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

import carnav_env
from carnav_env.config import CarNavConfig
from carnav_env.scenarios import SCENARIOS
from carnav_env.validate import check, integer, non_negative
from controllers.curriculum import CurriculumLevel, CurriculumScenario, CurriculumSchedule
from controllers.imitation_config import FineTuneConfig
from controllers.rl_config import AgentConfig, json_default, sidecar_path

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv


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
    """Stop after this much learning wall time [min] (0: no limit). Set-up before learning
    (envs, model, initial weights) is not counted; the sidecar records it as ``setup_s``."""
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
    shield: bool = False
    """Train behind the action shield (controllers.shield.ActionShield)."""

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
                scenario = CurriculumScenario(schedule.start_level, options, schedule.trap_fraction)
                kw["scenario"] = scenario
            else:
                kw["scenario"] = train_cfg.scenario
                if options:
                    kw["scenario_options"] = options
            env = gym.make(train_cfg.env_id, **kw)
            if train_cfg.shield:
                from controllers.shield import ActionShield

                env = ActionShield(env)
            env = select_observation(env, agent_cfg)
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
    finetune: FineTuneConfig | None = None,
) -> TrainResult:
    """Train an agent and save ``model.zip``, its ``model.json`` sidecar and its learning curve.

    The curve is ``progress.csv`` and ``progress.png`` (:mod:`controllers.training_plot`).

    Args:
        train_cfg: Run settings.
        agent_cfg: Network and algorithm settings.
        schedule: Curriculum schedule (used when ``train_cfg.curriculum``).
        env_config: Env settings (the env id's registered ones if omitted).
        scenario_options: Scenario settings (for the curriculum: ``random``'s, except
            ``difficulty``).
        command: The command line to record (defaults to ``sys.argv``).
        finetune: Start from an imitation model and guard it against forgetting
            (:mod:`controllers.finetune`); its network settings replace ``agent_cfg``'s.

    Returns:
        The trained model, the run folder, the model path and the saved metadata.
    """
    t_setup = time.perf_counter()
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

    from controllers.callbacks import CurriculumCallback, ProgressCallback
    from controllers.rl import make_model, set_torch_threads
    from controllers.training_plot import plot_training_progress

    schedule = schedule or CurriculumSchedule()
    finetune = finetune or FineTuneConfig()
    if finetune.init_from is not None:
        from controllers.finetune import init_agent_config

        agent_cfg = init_agent_config(agent_cfg, finetune.init_from)
    set_torch_threads(train_cfg.torch_threads)
    name = train_cfg.name or f"{agent_cfg.algo}__{train_cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir = Path(train_cfg.out) / name
    (run_dir / "monitor").mkdir(parents=True, exist_ok=True)
    venv = make_train_env(
        train_cfg, agent_cfg, schedule, env_config, scenario_options, run_dir / "monitor"
    )
    model = make_model(agent_cfg, venv, seed=train_cfg.seed)
    callbacks: list[BaseCallback] = []
    guards: list[BaseCallback] = []
    if finetune.init_from is not None:
        from controllers.finetune import finetune_callbacks, load_initial_weights

        load_initial_weights(model, finetune)
        guards = finetune_callbacks(finetune, train_cfg.seed)
        callbacks += guards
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
        "setup_s": round(t0 - t_setup, 2),
        "elapsed_s": round(elapsed, 1),
        "stopped_by_time_limit": progress.stopped_by_time,
        "final_level": curriculum.level if curriculum else None,
        "finetune": asdict(finetune) if finetune.init_from else None,
        "final_success_rate_100": progress.success_rate,
        "promotions": curriculum.promotions if curriculum else [],
        "command": command if command is not None else " ".join(["carnav", *sys.argv[1:]]),
        "versions": versions(),
        "created": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    if guards:
        from controllers.finetune import finetune_summary

        metadata["finetune_summary"] = finetune_summary(guards)
    sidecar_path(model_path).write_text(json.dumps(metadata, indent=2, default=json_default))
    venv.close()
    plot_training_progress(run_dir / "progress.csv", run_dir / "progress.png", name)
    return TrainResult(model, run_dir, model_path, metadata)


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
