"""``carnav train``: train a PPO (default) or SAC agent on ``CarNav-v0`` with a curriculum.

Runs :func:`controllers.training.train` (the ``rl`` extra: torch and stable-baselines3)
and saves the model zip with its exact settings in a JSON sidecar, checkpoints and a
progress log under ``--out/--name``::

    carnav train --algo ppo --timesteps 2000000 --seed 0 --out runs --name ppo_random

The options are the fields of ``TrainConfig``, ``AgentConfig`` and ``CurriculumSchedule``
(see ``controllers.training`` for the curriculum).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from benchmarks.options import (
    add_dataclass_arguments,
    cli_field,
    existing_file,
    options_from_args,
    parse_key_values,
    user_input,
)
from controllers.rl_config import AgentConfig
from controllers.training import CurriculumSchedule, TrainConfig


@dataclass(frozen=True)
class TrainInputs:
    """Inputs of ``carnav train`` besides the run, agent and curriculum settings."""

    config: str | None = None
    """TOML file with CarNavConfig settings."""
    scenario_option: tuple[str, ...] = cli_field((), action="append", metavar="KEY=VALUE")
    """Scenario setting (repeatable); with the curriculum, random's except difficulty."""


SETTINGS: tuple[type, ...] = (TrainConfig, AgentConfig, CurriculumSchedule, TrainInputs)
"""The dataclasses whose fields are ``carnav train``'s options, one group each."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``train`` options."""
    for cls in SETTINGS:
        add_dataclass_arguments(parser, cls, cls.__name__)


def run(args: argparse.Namespace) -> int:
    """Train from parsed CLI arguments and print where the model went."""
    from carnav_env.config import CarNavConfig, load_toml
    from controllers.rl_config import sidecar_path
    from controllers.training import train

    train_cfg, agent_cfg, schedule, inputs = (options_from_args(c, args) for c in SETTINGS)
    options = parse_key_values(inputs.scenario_option, "--scenario-option")
    with user_input():
        env_config = None
        if inputs.config:
            env_config = load_toml(CarNavConfig, existing_file(inputs.config, "--config"))
        if train_cfg.curriculum:
            from controllers.training import CurriculumScenario

            CurriculumScenario(schedule.start_level, options)  # checks the options up front
    result = train(train_cfg, agent_cfg, schedule, env_config, options)
    md = result.metadata
    print(
        f"trained {md['algo']} for {md['timesteps_done']} steps in {md['elapsed_s']:.0f} s; "
        f"final level {md['final_level']}, success (last 100) {md['final_success_rate_100']}"
    )
    print(f"model: {result.model_path}\nsettings: {sidecar_path(result.model_path)}")
    return 0
