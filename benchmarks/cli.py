"""The ``carnav`` console script: one argparse parser with a subcommand per module.

Each module named in :data:`SUBCOMMAND_MODULES` exposes ``register(subparsers)``
(which adds its parser and sets ``func``) and ``run(args) -> int``. ``carnav bench``
collects rows from every module in :data:`BENCH_MODULES` that exposes
``bench(quick: bool) -> list[tuple[str, float, str]]``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

SUBCOMMAND_MODULES: list[str] = [
    "benchmarks.rollout",
    "benchmarks.bench",
    "benchmarks.train",
    "benchmarks.evaluate",
    "benchmarks.detection",
    "benchmarks.hw_cmd",
]
"""Modules that each add one subcommand."""

BENCH_MODULES: list[str] = [
    "benchmarks.throughput",
    "benchmarks.policy_bench",
    "benchmarks.train",
    "benchmarks.evaluate",
    "benchmarks.recorder_bench",
    "benchmarks.perception_bench",
    "benchmarks.hw_cmd",
    "benchmarks.peers",
]
"""Modules whose ``bench(quick)`` rows ``carnav bench`` prints."""


def build_parser() -> argparse.ArgumentParser:
    """The full ``carnav`` parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="carnav",
        description="carnav: car-like robot navigation (env, reference planner, RL, hardware).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``carnav`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
