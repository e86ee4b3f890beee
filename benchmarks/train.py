"""``carnav train``: train a PPO (default) or SAC agent on ``CarNav-v0`` with a curriculum.

The agent replaces the paper's potential-field controller (ALGORITHMS §3–4) and sees the
same observation (the §2.3 occupancy grid crop, the scan and the goal state). Training
runs on in-process ``DummyVecEnv``s (STACK §3: sub-processes do not pay off on 2 cores),
with torch on one thread, every generator seeded from ``--seed``, periodic checkpoints,
a progress bar, and the model zip saved with the exact settings in a JSON sidecar::

    carnav train --algo ppo --timesteps 2000000 --seed 0 --out runs --name ppo_random

**Curriculum** (on ``random``): each episode's difficulty is drawn from U(0, L). The level
L starts at ``start_level``; it rises by ``level_step`` whenever the success rate of the
last ``window`` episodes reaches ``promote_at``, and never lags the linear ramp that
reaches 1 at ``ramp_fraction`` of the budget. See :class:`CurriculumScenario` and
:class:`CurriculumSchedule`.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import math
import platform
import sys
import textwrap
import time
import types
import typing
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import carnav_env  # noqa: F401  (registers the env ids)
from carnav_env.config import CarNavConfig, load_toml
from carnav_env.scenarios import Layout, RandomScenario
from carnav_env.validate import in_range, integer, non_negative
from controllers.rl import (
    AgentConfig,
    make_model,
    select_observation,
    set_torch_threads,
    sidecar_path,
)


# --------------------------------------------------------------------- dataclass CLIs
def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings (the string literal under each field) of a dataclass."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body  # type: ignore[attr-defined]
        for node, nxt in zip(body, body[1:], strict=False):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _parse_optional_bool(text: str) -> bool | None:
    table = {"auto": None, "none": None, "yes": True, "true": True, "no": False, "false": False}
    if text.lower() not in table:
        raise argparse.ArgumentTypeError(f"expected auto, yes or no, got {text!r}")
    return table[text.lower()]


def add_dataclass_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """Add one ``--field-name`` option per dataclass field, its docstring as the help.

    Supported field types: ``int``, ``float``, ``str``, ``bool`` (``--x/--no-x``),
    ``bool | None`` (``auto|yes|no``), ``Literal[...]`` (choices) and ``tuple[int, ...]``.
    Defaults are ``argparse.SUPPRESS`` so :func:`dataclass_from_args` keeps the dataclass
    defaults for options not given.
    """
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    group = parser.add_argument_group(cls.__name__)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        default = f.default if f.default is not dataclasses.MISSING else None
        helptext = f"{docs.get(f.name, '')} (default: {default!r})"
        flag = "--" + f.name.replace("_", "-")
        kw: dict[str, Any] = {"dest": f.name, "default": argparse.SUPPRESS, "help": helptext}
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if tp is bool:
            group.add_argument(flag, action=argparse.BooleanOptionalAction, **kw)
        elif origin in (typing.Union, types.UnionType) and set(args) == {bool, type(None)}:
            group.add_argument(flag, type=_parse_optional_bool, metavar="auto|yes|no", **kw)
        elif origin is typing.Literal:
            group.add_argument(flag, choices=list(args), **kw)
        elif origin is tuple:
            group.add_argument(flag, type=args[0], nargs="+", **kw)
        elif tp in (int, float, str):
            group.add_argument(flag, type=tp, **kw)
        else:  # pragma: no cover - a programming error caught by the tests
            raise TypeError(f"{cls.__name__}.{f.name}: unsupported CLI type {tp!r}")


def dataclass_from_args(cls: type, args: argparse.Namespace) -> Any:
    """Build ``cls`` from the options :func:`add_dataclass_arguments` added (given ones only)."""
    kw = {}
    for f in dataclasses.fields(cls):
        if hasattr(args, f.name):
            value = getattr(args, f.name)
            kw[f.name] = tuple(value) if isinstance(value, list) else value
    return cls(**kw)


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
    :class:`CurriculumCallback`); every draw comes from the env's generator.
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
        if "difficulty" in self.options:
            raise ValueError("CurriculumScenario: 'difficulty' is set by the curriculum")
        try:
            RandomScenario(**self.options)
        except TypeError as exc:
            raise ValueError(f"CurriculumScenario: bad random-scenario option: {exc}") from None
        self.level = level
        self.last_difficulty = math.nan

    @property
    def level(self) -> float:
        """Top of the per-episode difficulty range, in [0, 1]."""
        return self._level

    @level.setter
    def level(self, value: float) -> None:
        if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
            raise ValueError(f"CurriculumScenario.level={value!r} must be in [0, 1]")
        self._level = float(value)

    def sample(self, rng: np.random.Generator) -> Layout:
        """Draw a difficulty in [0, level], then a ``random`` layout at it."""
        d = float(rng.uniform(0.0, self._level))
        self.last_difficulty = d
        return RandomScenario(difficulty=d, **self.options).sample(rng)


class CurriculumCallback(BaseCallback):
    """Moves every :class:`CurriculumScenario` of the training envs by a schedule."""

    def __init__(
        self,
        scenarios: Sequence[CurriculumScenario],
        schedule: CurriculumSchedule,
        total_timesteps: int,
    ) -> None:
        """Track the outcomes of finished episodes and set the scenarios' level."""
        super().__init__()
        self.scenarios = list(scenarios)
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
            for sc in self.scenarios:
                sc.level = level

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
            self.csv_path.write_text(
                "timesteps,elapsed_s,level,success_rate,ep_rew_mean,ep_len_mean\n"
            )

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
        for name in ("timesteps", "n_envs", "torch_threads"):
            integer(o, name, getattr(self, name), 1)
        integer(o, "checkpoint_every", self.checkpoint_every, 0)
        integer(o, "seed", self.seed, 0)
        non_negative(o, max_minutes=self.max_minutes)
        if self.curriculum and self.scenario != "random":
            raise ValueError(
                f"{o}.curriculum=True needs scenario='random', got scenario={self.scenario!r}"
            )
        if self.env_id not in gym.registry:
            raise ValueError(f"{o}.env_id={self.env_id!r} is not a registered env id")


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
) -> tuple[DummyVecEnv, list[CurriculumScenario]]:
    """The training VecEnv (Monitor-wrapped, observation keys filtered) and its scenarios."""
    scenarios: list[CurriculumScenario] = []
    options = dict(scenario_options or {})

    def factory(i: int) -> Callable[[], gym.Env]:
        def init() -> gym.Env:
            kw: dict[str, Any] = {}
            if env_config is not None:
                kw["config"] = env_config
            if train_cfg.curriculum:
                sc = CurriculumScenario(schedule.start_level, options)
                scenarios.append(sc)
                kw["scenario"] = sc
            else:
                kw["scenario"] = train_cfg.scenario
                if options:
                    kw["scenario_options"] = options
            env = select_observation(gym.make(train_cfg.env_id, **kw), agent_cfg)
            filename = None if monitor_dir is None else str(monitor_dir / str(i))
            return Monitor(env, filename=filename, info_keywords=("goal_reached", "collision"))

        return init

    venv = DummyVecEnv([factory(i) for i in range(train_cfg.n_envs)])
    venv.seed(train_cfg.seed)
    return venv, scenarios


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
    schedule = schedule or CurriculumSchedule()
    set_torch_threads(train_cfg.torch_threads)
    name = train_cfg.name or f"{agent_cfg.algo}__{train_cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir = Path(train_cfg.out) / name
    (run_dir / "monitor").mkdir(parents=True, exist_ok=True)
    venv, scenarios = make_train_env(
        train_cfg, agent_cfg, schedule, env_config, scenario_options, run_dir / "monitor"
    )
    model = make_model(agent_cfg, venv, seed=train_cfg.seed)
    callbacks: list[BaseCallback] = []
    curriculum = None
    if train_cfg.curriculum:
        curriculum = CurriculumCallback(scenarios, schedule, train_cfg.timesteps)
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
    env_cfg_used: CarNavConfig = venv.envs[0].unwrapped.config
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


# ------------------------------------------------------------------------------- CLI
def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``train`` subcommand."""
    p = sub.add_parser(
        "train",
        help="train a PPO/SAC agent (curriculum on random), save model.zip + model.json",
        description=__doc__.split("\n\n")[0],
    )
    add_dataclass_arguments(p, TrainConfig)
    add_dataclass_arguments(p, AgentConfig)
    add_dataclass_arguments(p, CurriculumSchedule)
    p.add_argument("--config", default=None, help="TOML file with CarNavConfig settings")
    p.add_argument(
        "--scenario-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario setting (repeatable); with the curriculum, random's except difficulty",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train from parsed CLI arguments and print where the model went."""
    from benchmarks.rollout import parse_options

    try:
        train_cfg = dataclass_from_args(TrainConfig, args)
        agent_cfg = dataclass_from_args(AgentConfig, args)
        schedule = dataclass_from_args(CurriculumSchedule, args)
    except ValueError as exc:
        raise SystemExit(f"carnav train: {exc}") from None
    env_config = load_toml(CarNavConfig, args.config) if args.config else None
    result = train(train_cfg, agent_cfg, schedule, env_config, parse_options(args.scenario_option))
    md = result.metadata
    print(
        f"trained {md['algo']} for {md['timesteps_done']} steps in {md['elapsed_s']:.0f} s; "
        f"final level {md['final_level']}, success (last 100) {md['final_success_rate_100']}"
    )
    print(f"model: {result.model_path}\nsettings: {sidecar_path(result.model_path)}")
    return 0


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Training throughput rows for ``carnav bench`` (PPO vector / grid-CNN, SAC vector)."""
    import shutil
    import tempfile

    steps = 2048 if quick else 8192
    rows = []
    out = tempfile.mkdtemp(prefix="carnav-train-bench-")
    try:
        for label, agent, n_envs in (
            ("PPO vector input, 8 envs", AgentConfig(grid=False), 8),
            ("PPO grid CNN + vector, 8 envs", AgentConfig(grid=True), 8),
            ("SAC vector input, 4 envs", AgentConfig(algo="sac", train_freq=1), 4),
        ):
            cfg = TrainConfig(
                scenario="random",
                timesteps=steps,
                n_envs=n_envs,
                out=out,
                name=agent.algo + str(agent.uses_grid),
                checkpoint_every=0,
                progress=False,
            )
            res = train(cfg, agent, command="bench")
            rows.append(
                (
                    f"train {label}",
                    res.metadata["timesteps_done"] / res.metadata["elapsed_s"],
                    "steps/s",
                )
            )
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return rows


__all__ = [
    "bench",
    "CurriculumCallback",
    "CurriculumSchedule",
    "CurriculumScenario",
    "ProgressCallback",
    "TrainConfig",
    "TrainResult",
    "add_dataclass_arguments",
    "dataclass_from_args",
    "field_docs",
    "make_train_env",
    "train",
]
