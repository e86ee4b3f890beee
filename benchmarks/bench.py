"""``carnav bench``: print every speed figure the project tracks, as one table."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import time

from benchmarks.cli import BENCH_MODULES


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bench`` subcommand."""
    p = sub.add_parser("bench", help="print throughput and latency figures")
    p.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run)")
    p.add_argument(
        "--only",
        default="",
        help="comma-separated substrings: run only the bench modules whose name contains one",
    )
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the bench modules and print their rows."""
    wanted = [w for w in args.only.split(",") if w]
    rows: list[tuple[str, str, float, str]] = []
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"# carnav bench on {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cpus, load avg {load:.2f}, {time.strftime('%Y-%m-%d %H:%M')}"
    )
    for name in BENCH_MODULES:
        if wanted and not any(w in name for w in wanted):
            continue
        mod = importlib.import_module(name)
        if not hasattr(mod, "bench"):
            continue
        for row_name, value, unit in mod.bench(args.quick):
            rows.append((name.rsplit(".", 1)[-1], row_name, float(value), unit))
            shown = f"{value:>12,.0f}" if abs(value) >= 1000 else f"{value:>12.4g}"
            print(f"{rows[-1][0]:<18} {row_name:<52} {shown} {unit}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                [{"module": m, "name": n, "value": v, "unit": u} for m, n, v, u in rows],
                fh,
                indent=2,
            )
    return 0
