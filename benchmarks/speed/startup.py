"""Start-up cost of the ``carnav`` command, as a newcomer meets it (wall time of fresh processes).

Rows:

* ``carnav --help``: the parser alone (no subcommand module is imported);
* ``carnav rollout --scenario paper`` (one episode of the reference planner), *warm*: the
  numba kernels load from their on-disk cache (``cache=True``);
* the same rollout *cold*: ``NUMBA_CACHE_DIR`` points at a fresh, empty folder, so every
  kernel compiles, as on the first run after an install.

Each figure is the median wall time of fresh processes (the cold one runs once in quick
mode), and for the rollouts also their CPU time (user + system): on a shared machine the
wall time grows with the load, the CPU time much less, and on a quiet one the two meet.
Targets: ``--help`` ≤ 1 s, warm ≤ 3 s, cold ≤ 25 s.
"""

from __future__ import annotations

import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

ROLLOUT: tuple[str, ...] = ("rollout", "--scenario", "paper", "--episodes", "1")
"""The rollout timed (the README's main job, without the recording)."""


def carnav_command() -> list[str]:
    """The ``carnav`` console script next to this interpreter, else ``python -c`` of its entry."""
    script = Path(sys.executable).with_name("carnav")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-c", "import sys; from benchmarks.cli import main; sys.exit(main())"]


def timed_run(args: Sequence[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of one ``carnav`` process with ``args`` (cpu: user + system).

    Raises:
        RuntimeError: if the process fails (its stderr is in the message).
    """
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*carnav_command(), *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        check=False,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"carnav {' '.join(args)} failed: {proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def median_run(args: Sequence[str], repeats: int, cold: bool = False) -> tuple[float, float]:
    """Median ``(wall, cpu)`` of ``repeats`` runs; ``cold``: each with a fresh numba cache."""
    runs = []
    for _ in range(repeats):
        cache = tempfile.mkdtemp(prefix="carnav-numba-cold-") if cold else None
        try:
            runs.append(timed_run(args, {"NUMBA_CACHE_DIR": cache} if cache else None))
        finally:
            if cache:
                shutil.rmtree(cache, ignore_errors=True)
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Rows for ``carnav bench``: ``--help``, a warm and a cold one-episode rollout."""
    timed_run(ROLLOUT)  # fills the numba cache (and the OS file cache) for the warm runs
    help_wall, _ = median_run(["--help"], 3 if quick else 7)
    warm_wall, warm_cpu = median_run(ROLLOUT, 1 if quick else 3)
    cold_wall, cold_cpu = median_run(ROLLOUT, 1 if quick else 2, cold=True)
    return [
        ("carnav --help (wall)", help_wall, "s"),
        ("rollout paper, 1 episode, warm numba cache (wall)", warm_wall, "s"),
        ("rollout paper, 1 episode, warm numba cache (CPU)", warm_cpu, "s"),
        ("same, cold: empty NUMBA_CACHE_DIR (wall)", cold_wall, "s"),
        ("same, cold: empty NUMBA_CACHE_DIR (CPU)", cold_cpu, "s"),
    ]
