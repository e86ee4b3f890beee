"""Start-up cost of the ``carnav`` command, as a newcomer meets it (wall time of fresh processes).

Rows:

* ``carnav --help``: the parser alone (no subcommand module is imported);
* ``carnav rollout --scenario paper`` (one episode of the reference planner), *warm*: the
  numba kernels load from their on-disk cache (``cache=True``);
* the same rollout *cold*: ``NUMBA_CACHE_DIR`` points at a fresh, empty folder, so every
  kernel compiles, as on the first run after an install.

Each figure is the median wall time of fresh processes (the cold one runs once in quick
mode). Targets: ``--help`` ≤ 1 s, warm ≤ 3 s, cold ≤ 25 s.
"""

from __future__ import annotations

import os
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


def wall_seconds(args: Sequence[str], env: dict[str, str] | None = None) -> float:
    """Wall time [s] of one ``carnav`` process with ``args``.

    Raises:
        RuntimeError: if the process fails (its stderr is in the message).
    """
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*carnav_command(), *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        check=False,
    )
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"carnav {' '.join(args)} failed: {proc.stderr[-2000:]}")
    return dt


def median_wall_seconds(
    args: Sequence[str], repeats: int, env: dict[str, str] | None = None
) -> float:
    """Median of ``repeats`` :func:`wall_seconds`."""
    return statistics.median(wall_seconds(args, env) for _ in range(repeats))


def cold_rollout_seconds(repeats: int = 1) -> float:
    """Median wall time [s] of the rollout with an empty numba cache (a fresh one each run)."""
    times = []
    for _ in range(repeats):
        cache = tempfile.mkdtemp(prefix="carnav-numba-cold-")
        try:
            times.append(wall_seconds(ROLLOUT, {"NUMBA_CACHE_DIR": cache}))
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    return statistics.median(times)


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Rows for ``carnav bench``: ``--help``, a warm and a cold one-episode rollout."""
    wall_seconds(ROLLOUT)  # fills the numba cache (and the OS file cache) for the warm runs
    return [
        ("carnav --help (wall, median)", median_wall_seconds(["--help"], 3 if quick else 7), "s"),
        (
            "carnav rollout --scenario paper, 1 episode, warm (wall)",
            median_wall_seconds(ROLLOUT, 1 if quick else 3),
            "s",
        ),
        (
            "same, cold: empty NUMBA_CACHE_DIR (wall)",
            cold_rollout_seconds(1 if quick else 2),
            "s",
        ),
    ]
