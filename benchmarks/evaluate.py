"""``carnav evaluate``: a fixed, seeded suite run for any set of policies, with 95 % CIs.

The suite (``controllers.evaluation.SuiteConfig``) is the paper's scenarios plus
``random`` layouts at several difficulty levels (≥ 200 by default) and a dynamic section
(``crossing``, ``moving-target`` and ``dynamic``) and a ``trap`` section,
each episode a fixed reset seed. Per
policy and group it reports success, collision and timeout rates (Wilson score
intervals), mean time to goal (Student t), median time to goal (percentile bootstrap),
path length over the straight start–target distance (t), SPL (success weighted by path
length, t), minimum clearance (t, and the
worst episode) and decisions per second (t), and writes ``evaluation.md``,
``evaluation.csv``, ``episodes.csv`` and two plots::

    carnav evaluate --policy reference=potential-field --policy ppo=PPO.zip --policy random

``--missions N`` also drives every policy through N generated GPS waypoint missions
(5–10 waypoints over 300–1,000 m with clutter along the legs, seeds ``--mission-seed``…;
``controllers.mission_evaluation``) and reports completion, collision, breach and
timeout rates and SPL per leg in ``missions.md`` and ``missions_<policy>.json``;
``--no-suite`` runs the missions only::

    carnav evaluate --no-suite --missions 100 --policy potential-field

``--shield both`` reports every policy with and without the action shield
(``controllers.shield``). ``--ray ADDRESS`` fans the episodes out as Ray tasks (the
``ray`` extra; ``local`` starts a local Ray with ``--ray-cpus`` CPUs); the records are the
same as without Ray, apart from the decision-rate timings.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from benchmarks.options import (
    add_dataclass_arguments,
    cli_field,
    existing_file,
    options_from_args,
    user_input,
)


@dataclass(frozen=True)
class EvaluateOptions:
    """Options of ``carnav evaluate`` (the suite's defaults are ``SuiteConfig``'s)."""

    policy: tuple[str, ...] = cli_field((), action="append", metavar="[LABEL=]NAME[@ENV_ID]")
    """Policy to evaluate (repeatable): potential-field, random, … or a model .zip; none
    given: reference=potential-field and random."""
    env_id: str = "CarNav-fast-v0"
    """Env id of the policies that name none."""
    config: str | None = None
    """TOML file with CarNavConfig settings."""
    out: str = "evaluation"
    """Output folder."""
    paper_scenarios: tuple[str, ...] = cli_field(
        ("paper", "paper-detection", "experiment-box"), nargs="*"
    )
    """Fixed scenarios in the suite (none: skip them)."""
    difficulties: tuple[float, ...] = cli_field((0.0, 0.25, 0.5, 0.75, 1.0), nargs="*")
    """Random-scenario difficulty levels."""
    layouts_per_difficulty: int = 40
    """Random layouts per level."""
    seed: int = 100_000
    """First random-layout seed."""
    dynamic_layouts: int = 20
    """Layouts per dynamic scenario (crossing, moving-target, dynamic; 0 skips them)."""
    dynamic_seed: int = 200_000
    """First seed of each dynamic scenario's layouts."""
    trap_layouts: int = 100
    """Trap layouts (pockets, off-axis gaps, disc curtains, corridors; 0 skips them)."""
    trap_seed: int = 300_000
    """First trap-layout seed (a validation suite for choosing between models takes seeds
    apart from the reported ones, e.g. --seed 400000 --trap-seed 500000)."""
    examples: int = 3
    """Random examples in trajectories.png."""
    chunk_size: int = 10
    """Episodes per task."""
    ray: str | None = cli_field(None, metavar="ADDRESS")
    """Run as Ray tasks at this address (or 'local')."""
    ray_cpus: int | None = None
    """CPUs of a --ray local cluster."""
    shield: Literal["off", "on", "both"] = "off"
    """Action shield (controllers.shield): run each policy without it (off), with it (on,
    labels LABEL+shield) or both, so a shield cannot hide a bad policy."""
    plots: bool = True
    """Draw the PNG plots."""
    json: str | None = None
    """Also write every record to this JSON file."""
    progress: bool = True
    """Show a progress bar."""
    suite: bool = True
    """Run the scenario suite (--no-suite: only the missions)."""
    missions: int = 0
    """Generated GPS waypoint missions per policy (0: none)."""
    mission_seed: int = 300_000
    """Seed of the first generated mission (then +1 each)."""

    def __post_init__(self) -> None:
        from carnav_env.validate import integer

        o = type(self).__name__
        integer(o, "chunk_size", self.chunk_size, 1)
        integer(o, "examples", self.examples, 0)
        integer(o, "missions", self.missions, 0)
        integer(o, "mission_seed", self.mission_seed, 0)
        if not self.suite and self.missions == 0:
            raise ValueError("EvaluateOptions.suite=False leaves nothing to run; add --missions N")
        if self.ray_cpus is not None:
            integer(o, "ray_cpus", self.ray_cpus, 1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``evaluate`` options."""
    add_dataclass_arguments(parser, EvaluateOptions)


def run(args: argparse.Namespace) -> int:
    """Run the suite from parsed CLI arguments and write the outputs."""
    from carnav_env.config import CarNavConfig, load_toml
    from controllers.evaluation import PolicySpec, SuiteConfig, run_suite
    from controllers.reports import example_indices, format_rate, write_outputs
    from controllers.statistics import summary_table

    opts: EvaluateOptions = options_from_args(EvaluateOptions, args)
    texts = opts.policy or ("reference=potential-field", "random")
    with user_input():
        policies = [PolicySpec.parse(t, opts.env_id) for t in texts]
        if opts.shield != "off":
            shielded = [p.shielded() for p in policies]
            policies = (
                shielded
                if opts.shield == "on"
                else [q for pair in zip(policies, shielded, strict=True) for q in pair]
            )
        labels = [p.label for p in policies]
        if len(set(labels)) != len(labels):
            raise ValueError(f"--policy: duplicate labels {labels}; name them LABEL=NAME")
        suite = SuiteConfig(
            opts.paper_scenarios,
            opts.difficulties,
            opts.layouts_per_difficulty,
            opts.seed,
            dynamic_layouts=opts.dynamic_layouts,
            dynamic_seed=opts.dynamic_seed,
            trap_layouts=opts.trap_layouts,
            trap_seed=opts.trap_seed,
        )
        env_config = None
        if opts.config:
            env_config = load_toml(CarNavConfig, existing_file(opts.config, "--config"))
    if not opts.suite:
        return _run_missions(opts, policies, env_config)
    episodes = suite.episodes()
    examples = example_indices(episodes, opts.examples)
    t0 = time.perf_counter()
    records = run_suite(
        policies,
        episodes,
        env_config,
        examples,
        ray_address=opts.ray,
        ray_cpus=opts.ray_cpus,
        chunk_size=opts.chunk_size,
        progress=opts.progress,
    )
    elapsed = time.perf_counter() - t0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    header = {
        "command": "`carnav " + " ".join(sys.argv[1:]) + "`"
        if sys.argv[1:]
        else "`carnav evaluate`",
        "policies": ", ".join(f"{p.label} = `{p.name}` on {p.env_id}" for p in policies),
        "suite": (
            f"{len(suite.paper_scenarios)} paper scenarios + {suite.layouts_per_difficulty} "
            f"random layouts × difficulty {list(suite.difficulties)} (seeds {suite.seed}…"
            f"{suite.seed + suite.layouts_per_difficulty * len(suite.difficulties) - 1})"
            + (
                f" + {suite.dynamic_layouts} layouts each of {list(suite.dynamic_scenarios)}"
                f" (seeds {suite.dynamic_seed}…)"
                if suite.dynamic_layouts
                else ""
            )
            + (
                f" + {suite.trap_layouts} trap layouts × difficulty "
                f"{list(suite.trap_difficulties)} (seeds {suite.trap_seed}…)"
                if suite.trap_layouts
                else ""
            )
        ),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, load {load:.1f}, "
        f"{'Ray ' + opts.ray if opts.ray else 'one process'}, {elapsed:.0f} s wall",
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }
    files = write_outputs(Path(opts.out), records, episodes, header, env_config, opts.plots)
    if opts.json:
        Path(opts.json).write_text(json.dumps(records, indent=1, default=str))
    rows = [r for r in summary_table(records) if r["group"] in ("random", "trap", "all")]
    for r in rows:
        print(
            f"{r['policy']:<16} {r['group']:<8} n={int(r['n']):<4} "
            f"success {format_rate(r, 'success')}  collision {format_rate(r, 'collision')}  "
            f"timeout {format_rate(r, 'timeout')}  SPL {r['spl']:.3f}"
        )
    for k, v in files.items():
        print(f"{k}: {v}")
    if opts.missions:
        return _run_missions(opts, policies, env_config)
    return 0


def _run_missions(opts: EvaluateOptions, policies: list, env_config) -> int:  # noqa: ANN001
    """The mission section: every policy on ``opts.missions`` generated missions."""
    from controllers.mission_evaluation import (
        evaluate_missions,
        format_mission_summary,
        summarise_missions,
        write_mission_results,
    )

    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Generated missions",
        "",
        f"`carnav {' '.join(sys.argv[1:]) or 'evaluate'}`: {opts.missions} missions per policy "
        f"(seeds {opts.mission_seed}…{opts.mission_seed + opts.missions - 1}), "
        f"{time.strftime('%Y-%m-%d %H:%M')}",
        "",
    ]
    for p in policies:
        t0 = time.perf_counter()
        results = evaluate_missions(
            p.name, opts.missions, opts.mission_seed, p.env_id, env_config, progress=opts.progress
        )
        summary = summarise_missions(results)
        line = f"{p.label:<16} missions {format_mission_summary(summary)}"
        print(line)
        write_mission_results(out / f"missions_{p.label}.json", results, summary)
        lines.append(
            f"- **{p.label}** (`{p.name}` on {p.env_id}, "
            f"{time.perf_counter() - t0:.0f} s wall): {format_mission_summary(summary)}"
        )
    (out / "missions.md").write_text("\n".join(lines) + "\n")
    print(f"missions: {out / 'missions.md'}")
    return 0
