"""``carnav train``: train a PPO (default) or SAC agent, or imitate an expert (BC, DAgger).

``--algo ppo|sac`` runs :func:`controllers.training.train` (the ``rl`` extra: torch and
stable-baselines3) with the difficulty curriculum; ``--algo bc|dagger`` runs
:func:`controllers.imitation.train_imitation`, which clones ``--expert`` (a classical
policy) into a PPO policy from seeded expert episodes (``--ray local`` fans them out).
``--init-from`` continues PPO from such a model. Each saves the model zip with its exact
settings in a JSON sidecar under ``--out/--name`` (BC/DAgger also ``demos.npz`` + ``.json``)::

    carnav train --algo ppo --timesteps 2000000 --seed 0 --out runs --name ppo_random
    carnav train --algo bc --expert potential-field --episodes 300 --out runs --name bc
    carnav train --algo ppo --init-from runs/bc/model.zip --learning-rate 1e-4 \
        --critic-warmup 20000 --bc-reg-dataset runs/bc/demos.npz --init-log-std -1.5

The options are the fields of ``TrainConfig``, ``AgentConfig``, ``CurriculumSchedule``,
``ImitationConfig`` and ``FineTuneConfig``.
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
from controllers.imitation_config import FineTuneConfig, ImitationConfig
from controllers.rl_config import AgentConfig
from controllers.training import CurriculumSchedule, TrainConfig


@dataclass(frozen=True)
class TrainInputs:
    """Inputs of ``carnav train`` besides the run, agent and curriculum settings."""

    config: str | None = None
    """TOML file with CarNavConfig settings."""
    scenario_option: tuple[str, ...] = cli_field((), action="append", metavar="KEY=VALUE")
    """Scenario setting (repeatable); with the curriculum, random's except difficulty."""


SETTINGS: tuple[type, ...] = (
    TrainConfig,
    AgentConfig,
    CurriculumSchedule,
    ImitationConfig,
    FineTuneConfig,
    TrainInputs,
)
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

    settings = [options_from_args(c, args) for c in SETTINGS]
    train_cfg, agent_cfg, schedule, im_cfg, ft_cfg, inputs = settings
    options = parse_key_values(inputs.scenario_option, "--scenario-option")
    with user_input():
        env_config = None
        if inputs.config:
            env_config = load_toml(CarNavConfig, existing_file(inputs.config, "--config"))
        for flag, path in (
            ("--init-from", ft_cfg.init_from),
            ("--bc-reg-dataset", ft_cfg.bc_reg_dataset),
            ("--dataset", im_cfg.dataset),
        ):
            if path is not None:
                existing_file(path, flag)
        if agent_cfg.algo in ("bc", "dagger"):
            from controllers.registry import make_policy

            make_policy(im_cfg.expert, env_config)  # an unknown --expert fails here
    if agent_cfg.algo in ("bc", "dagger"):
        return run_imitation(
            train_cfg, agent_cfg, im_cfg, env_config, options, schedule.trap_fraction
        )
    with user_input():
        if train_cfg.curriculum:
            from controllers.training import CurriculumScenario

            CurriculumScenario(schedule.start_level, options)  # checks the options up front
    result = train(train_cfg, agent_cfg, schedule, env_config, options, finetune=ft_cfg)
    md = result.metadata
    print(
        f"trained {md['algo']} for {md['timesteps_done']} steps in {md['elapsed_s']:.0f} s; "
        f"final level {md['final_level']}, success (last 100) {md['final_success_rate_100']}"
    )
    print(f"model: {result.model_path}\nsettings: {sidecar_path(result.model_path)}")
    curve = result.run_dir / "progress.png"
    if curve.is_file():
        print(f"learning curve: {curve}")
    return 0


def run_imitation(
    train_cfg: TrainConfig,
    agent_cfg: AgentConfig,
    im_cfg: ImitationConfig,
    env_config: object,
    options: dict[str, object],
    trap_fraction: float = 0.0,
) -> int:
    """``--algo bc|dagger``: clone the expert and print where the model and data went.

    ``--trap-fraction`` (a curriculum option) mixes ``trap`` layouts into its episodes.
    """
    import sys

    from controllers.imitation import train_imitation

    md = train_imitation(
        train_cfg,
        agent_cfg,
        im_cfg,
        env_config,  # type: ignore[arg-type]
        options,
        command=" ".join(["carnav", *sys.argv[1:]]),
        trap_fraction=trap_fraction,
    )
    print(
        f"{md['trained_by']}: {md['dataset_rows']} expert-labelled steps from "
        f"{md['dataset_episodes']} episodes, {md['elapsed_s']:.0f} s "
        f"(timings {md['timings_s']}); final BC NLL {md['final_bc_nll']:.3f}"
    )
    print(f"model: {md['model_path']}\ndataset: {md['dataset_path']}")
    return 0
