"""``carnav bench``: print every speed figure the project tracks, as one table.

Each module in :data:`BENCH_MODULES` exposes ``bench(quick: bool) -> list[(name, value,
unit)]``. A module whose optional extra is not installed prints one row saying which
extra it needs and the others still run.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import time
from dataclasses import dataclass

from benchmarks.options import add_dataclass_arguments, options_from_args, writable_path

BENCH_MODULES: tuple[str, ...] = (
    "benchmarks.speed.startup",
    "benchmarks.speed.throughput",
    "benchmarks.speed.policy_bench",
    "benchmarks.speed.global_policy_bench",
    "benchmarks.speed.training",
    "benchmarks.speed.evaluation",
    "benchmarks.speed.recorder_bench",
    "benchmarks.speed.perception_bench",
    "benchmarks.speed.hw",
    "benchmarks.speed.codec",
    "benchmarks.speed.missions",
    "benchmarks.speed.peers",
    "benchmarks.speed.planning_methods",
)
"""Modules whose ``bench(quick)`` rows ``carnav bench`` prints, in order."""


@dataclass(frozen=True)
class BenchOptions:
    """Options of ``carnav bench``."""

    quick: bool = False
    """Fewer repetitions (a smoke run)."""
    only: str = ""
    """Comma-separated substrings: run only the bench modules whose name contains one."""
    json: str | None = None
    """Also write the rows to this JSON file."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``bench`` options."""
    add_dataclass_arguments(parser, BenchOptions)


def run(args: argparse.Namespace) -> int:
    """Run the bench modules and print their rows."""
    from benchmarks.cli import missing_extra, missing_package

    opts: BenchOptions = options_from_args(BenchOptions, args)
    if opts.json:
        writable_path(opts.json, "--json")
    wanted = [w for w in opts.only.split(",") if w]
    rows: list[tuple[str, str, float, str]] = []
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"# carnav bench on {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cpus, load avg {load:.2f}, {time.strftime('%Y-%m-%d %H:%M')}"
    )
    for name in BENCH_MODULES:
        if wanted and not any(w in name for w in wanted):
            continue
        short = name.rsplit(".", 1)[-1]
        try:
            module_rows = importlib.import_module(name).bench(opts.quick)
        except ModuleNotFoundError as exc:
            extra = missing_extra(exc)
            if extra is None:
                raise
            why = f"needs the '{extra}' extra ({missing_package(exc)} is missing)"
            print(f"{short:<18} skipped: {why}")
            continue
        for row_name, value, unit in module_rows:
            rows.append((short, row_name, float(value), unit))
            shown = f"{value:>12,.0f}" if abs(value) >= 1000 else f"{value:>12.4g}"
            print(f"{short:<18} {row_name:<52} {shown} {unit}", flush=True)
    if opts.json:
        with open(opts.json, "w") as fh:
            json.dump(
                [{"module": m, "name": n, "value": v, "unit": u} for m, n, v, u in rows],
                fh,
                indent=2,
            )
    return 0
