"""``carnav rollout``: run a policy on a scenario and summarise the episodes (the main job).

Example::

    carnav rollout --scenario paper --policy potential-field --episodes 1 --record paper.rrd
    carnav rollout --mission examples/campus_loop.gpx --policy potential-field

Prints one row per episode and a summary line; ``--json`` also writes every episode and
the summary (:func:`controllers.statistics.summarise`, with the SPL, whose reference
path is computed only then), ``--record`` a rerun recording.
``--mission FILE`` (a ``.gpx``, ``.plan`` or ``.toml`` mission) runs the ``mission``
scenario on that file; ``--scenario mission`` alone runs generated missions. A mission
prints its waypoints reached, outcome and SPL per leg
(:mod:`controllers.mission_evaluation`).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from benchmarks.options import (
    UsageError,
    add_dataclass_arguments,
    cli_field,
    existing_file,
    options_from_args,
    parse_key_values,
    user_input,
    writable_path,
)


@dataclass(frozen=True)
class RolloutOptions:
    """Options of ``carnav rollout``."""

    scenario: str = "paper"
    """Scenario name: paper, paper-detection, experiment-box, random, empty, crossing,
    moving-target, dynamic or mission (generated missions)."""
    mission: str | None = None
    """Mission file (.gpx, .plan or .toml) to drive; implies --scenario mission."""
    policy: str = "potential-field"
    """Policy name (potential-field, potential-field-paper, potential-field-dynamic, random)
    or the path of a trained model .zip (needs the 'rl' extra)."""
    episodes: int = 1
    """Number of episodes."""
    seed: int = 0
    """Seed of the first episode (then +1 each)."""
    env_id: str = "CarNav-v0"
    """Registered env id."""
    config: str | None = None
    """TOML file with CarNavConfig settings."""
    scenario_option: tuple[str, ...] = cli_field((), action="append", metavar="KEY=VALUE")
    """Scenario setting, e.g. difficulty=0.8 (repeatable)."""
    json: str | None = None
    """Write per-episode results and the summary (SPL included) to this JSON file."""
    record: str | None = None
    """Write a rerun recording (.rrd) to this path."""
    record_every: int = 1
    """Log every Nth step when recording."""
    spawn: bool = False
    """Also stream to a rerun viewer."""
    stochastic: bool = False
    """Sample actions (not deterministic)."""

    def __post_init__(self) -> None:
        from carnav_env.validate import integer

        o = type(self).__name__
        integer(o, "episodes", self.episodes, 1)
        integer(o, "seed", self.seed, 0)
        integer(o, "record_every", self.record_every, 1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``rollout`` options."""
    add_dataclass_arguments(parser, RolloutOptions)


def make_env(
    env_id: str,
    scenario: str,
    config: str | None = None,
    scenario_options: dict[str, Any] | None = None,
    policy: str | None = None,
) -> Any:
    """The env of a rollout from its command-line settings.

    With ``policy``, the observation keys that policy reads are switched on
    (:func:`controllers.registry.policy_env_config`).

    Raises:
        UsageError: for an unknown env id or a missing config file.
        ValueError: for an unknown scenario or a bad setting.
    """
    import gymnasium as gym

    import carnav_env  # noqa: F401  (registers the env ids)
    from carnav_env.config import CarNavConfig, load_toml

    if env_id not in gym.registry:
        ids = [k for k in gym.registry if k.startswith("CarNav")]
        raise UsageError(f"--env-id {env_id!r}: not a registered env id; known: {ids}")
    kwargs: dict[str, Any] = {"scenario": scenario}
    if scenario == "mission":
        kwargs["max_episode_steps"] = -1  # the mission's own, length-scaled time limit
    if config:
        kwargs["config"] = load_toml(CarNavConfig, existing_file(config, "--config"))
    if policy is not None:
        from controllers.registry import policy_env_config, registered_env_config

        base = kwargs.get("config") or registered_env_config(env_id)
        kwargs["config"] = policy_env_config(policy, base)
    if scenario_options:
        kwargs["scenario_options"] = scenario_options
    return gym.make(env_id, **kwargs)


def run(args: argparse.Namespace) -> int:
    """Run the rollout and print a summary table."""
    from tqdm import tqdm

    from controllers import make_policy
    from controllers.evaluation import EpisodeResult, run_episode
    from controllers.statistics import summarise

    opts: RolloutOptions = options_from_args(RolloutOptions, args)
    options = parse_key_values(opts.scenario_option, "--scenario-option")
    scenario = opts.scenario
    if opts.mission:
        if opts.scenario not in ("paper", "mission"):
            raise UsageError(f"--mission {opts.mission!r} drives a mission; drop --scenario")
        scenario, options["mission"] = "mission", str(existing_file(opts.mission, "--mission"))
    for flag, path in (("--json", opts.json), ("--record", opts.record)):
        if path:
            writable_path(path, flag)
    with user_input():
        env = make_env(opts.env_id, scenario, opts.config, options, opts.policy)
        policy = make_policy(opts.policy, env.unwrapped.config)
    label = Path(opts.mission).stem if opts.mission else scenario
    if opts.record:
        from carnav_env.viz import RecordEpisode, open_recorder

        recorder = open_recorder(
            opts.record,
            spawn=opts.spawn,
            recording_id=f"{label}__{opts.policy}__seed{opts.seed}",
        )
        env = RecordEpisode(
            env,
            recorder,
            record_every=opts.record_every,
            diagnostics=lambda: getattr(policy, "last_diagnostics", None),
        )
    if scenario == "mission":
        return _run_missions(env, policy, opts, label)
    results: list[EpisodeResult] = []
    try:
        for i in tqdm(range(opts.episodes), desc=f"{label}/{opts.policy}", unit="ep"):
            # The SPL reference path (a Dijkstra on the ground truth, and its kernels'
            # compile on a cold start) only where it is written: the table has no SPL.
            results.append(
                run_episode(env, policy, opts.seed + i, not opts.stochastic, spl=bool(opts.json))
            )
    finally:
        env.close()  # also closes (flushes) the recorder
    summary = summarise(results)
    print_table(results, summary)
    if opts.json:
        with open(opts.json, "w") as fh:
            json.dump({"episodes": [asdict(r) for r in results], "summary": summary}, fh, indent=2)
    if opts.record:
        print(f"recording written to {opts.record}  (open it with: rerun {opts.record})")
    return 0


def _run_missions(env: Any, policy: Any, opts: RolloutOptions, label: str) -> int:
    """The mission rollout: one row per mission, a summary line, optional JSON."""
    from tqdm import tqdm

    from controllers.mission_evaluation import (
        format_mission_summary,
        run_mission,
        summarise_missions,
        write_mission_results,
    )

    results = []
    try:
        for i in tqdm(range(opts.episodes), desc=f"{label}/{opts.policy}", unit="mission"):
            results.append(run_mission(env, policy, opts.seed + i, not opts.stochastic))
    finally:
        env.close()
    print(
        f"{'seed':>6} {'waypoints':>9} {'outcome':>9} {'time[s]':>8} {'path[m]':>8} "
        f"{'route[m]':>8} {'SPL/leg':>7}"
    )
    for r in results:
        spl = sum(r.leg_spl) / len(r.leg_spl)
        print(
            f"{r.seed:>6} {f'{r.reached}/{r.waypoints}':>9} {r.outcome:>9} {r.time:>8.1f} "
            f"{r.path_length:>8.1f} {r.length:>8.1f} {spl:>7.3f}"
        )
    summary = summarise_missions(results)
    print(format_mission_summary(summary))
    if opts.json:
        write_mission_results(opts.json, results, summary)
    if opts.record:
        print(f"recording written to {opts.record}  (open it with: rerun {opts.record})")
    return 0


def print_table(results: list[Any], summary: dict[str, float]) -> None:
    """Print one row per episode and a summary line."""
    print(
        f"{'seed':>6} {'reached':>8} {'collision':>9} {'time[s]':>8} {'path[m]':>8} {'clear[m]':>9}"
    )
    for r in results:
        print(
            f"{r.seed:>6} {str(r.reached):>8} {str(r.collision):>9} {r.time:>8.2f} "
            f"{r.path_length:>8.2f} {r.min_clearance:>9.3f}"
        )
    s = summary
    print(
        f"success {s['success_rate']:.1%}  collision {s['collision_rate']:.1%}  "
        f"mean time to goal {s['mean_time_to_goal']:.2f} s  "
        f"min clearance {s['min_clearance_worst']:.3f} m"
    )
