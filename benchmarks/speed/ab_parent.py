"""Same-run A/B: perception step and env steps/s of this tree against an older commit.

``python -m benchmarks.speed.ab_parent [--before REF] [--rounds N]`` exports ``REF`` (by
default the last commit before the architecture step, ``ca8a316``: the tree the
``arch-viz``, ``arch-lastmile``, kernel-state and ``arch-cli`` merges started from) with
``git archive`` into a temporary folder, then times both trees in alternating fresh
processes (A B B A A B …, so a load change on the shared machine hits both sides alike).
Each process imports one tree only (``PYTHONPATH``), warms up (numba compile and
dispatch excluded) and measures, through the public API both trees share:

* the perception step: :meth:`carnav_env.perception.PerceptionPipeline.step` on
  precomputed 181-beam scans along a curve through a seeded ``random`` layout, simulated
  GNSS + IMU included (the ``perception step, 181 beams`` row of ``carnav bench``), median
  of 3000 calls [µs];
* env steps/s: ``gym.make("CarNav-v0")`` with random actions and auto-reset, 181 beams,
  the median of 10 blocks of 2000 steps (the ``CarNav-v0 steps/s`` row of ``carnav
  bench``).

The report gives, per figure, the median over rounds of each side and the median of
the after/before ratios (``ratio``) of the pairs measured back to back, with the load average at
the start and the end. Quote it with that load: the 2-core development machine is
shared, and the best block (steps/s) or the 10th percentile (perception) show what the
code does when a neighbour leaves the core alone. The CPU-time figures
(``time.process_time``: the time the process actually ran) are the least sensitive to
the load, since waiting for a core is not counted; cache and frequency effects remain.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

from benchmarks.options import UsageError, add_dataclass_arguments, options_from_args

ROOT = Path(__file__).resolve().parents[2]
"""This tree (the "after" side)."""

DEFAULT_BEFORE = "ca8a316"
"""The last commit on main before the architecture step."""

MEASURE = r"""
import gc, json, statistics, sys, time
import numpy as np

def perception(n=3000):
    from carnav_env.config import CarNavConfig
    from carnav_env.perception import GridSpec, PerceptionPipeline
    from carnav_env.scenarios import make_scenario
    from carnav_env.sensors import gnss_fix, imu_attitude, lidar_scan
    cfg = CarNavConfig()
    layout = make_scenario("random", difficulty=0.7).sample(np.random.default_rng(0))
    geometry = layout.geometry()
    spec = GridSpec.covering(layout.bounds, cfg.grid)
    (x0, y0, th0), (tx, ty) = layout.start, layout.target
    s = np.linspace(0.0, 1.0, 200)
    poses = np.stack([x0 + s * (tx - x0), y0 + s * (ty - y0), th0 + 0.5 * np.sin(6 * s)], 1)
    ranges = [lidar_scan(p, geometry, cfg.lidar) for p in poses]
    pipe = PerceptionPipeline(cfg, spec)
    rng = np.random.default_rng(1)
    gnss = None
    times, cpu = np.empty(n), np.empty(n)
    for k in range(-200, n):  # 200 warm-up calls
        pose = poses[k % 200]
        fix, gnss = gnss_fix(pose, cfg.gnss, gnss, 0.05 * k, rng)
        att = imu_attitude(pose, cfg.imu, rng)
        c0, t0 = time.process_time(), time.perf_counter()
        pipe.step(ranges[k % 200], fix, att)
        if k >= 0:
            times[k], cpu[k] = time.perf_counter() - t0, time.process_time() - c0
    return {"perception": float(np.median(times) * 1e6),
            "perception_p10": float(np.percentile(times, 10) * 1e6),
            "perception_cpu": float(np.mean(cpu) * 1e6)}

def steps(blocks=8, per_block=1500):
    import gymnasium as gym
    import carnav_env  # noqa: F401  (registers CarNav-v0)
    env = gym.make("CarNav-v0", scenario="random")
    actions = np.random.default_rng(0).uniform(-1, 1, (4096, 2)).astype(np.float32)
    env.reset(seed=0)
    i, rates, cpu_rates = 0, [], []
    for b in range(blocks + 1):  # block 0 is the warm-up
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(per_block if b else 300):
            _, _, term, trunc, _ = env.step(actions[i & 4095])
            i += 1
            if term or trunc:
                env.reset()
        if b:
            rates.append(per_block / (time.perf_counter() - t0))
            cpu_rates.append(per_block / (time.process_time() - c0))
        gc.collect()
    return {"steps": statistics.median(rates), "steps_best": max(rates),
            "steps_cpu": statistics.median(cpu_rates)}

print(json.dumps({"perception": perception, "steps": steps}[sys.argv[1]]()))
"""

KINDS = ("perception", "steps")
"""The two measuring processes; each returns some of :data:`FIGURES`."""

FIGURES = {
    "perception": ("perception step, 181 beams, median [us]", "us"),
    "perception_p10": ("perception step, 181 beams, 10th percentile [us]", "us"),
    "perception_cpu": ("perception step, 181 beams, mean CPU time [us]", "us"),
    "steps": ("CarNav-v0 steps/s, 181 beams, median block [1/s]", "1/s"),
    "steps_best": ("CarNav-v0 steps/s, 181 beams, best block [1/s]", "1/s"),
    "steps_cpu": ("CarNav-v0 steps per CPU second, 181 beams, median block", "1/s"),
}
"""Figure key → (label, unit)."""


@dataclass(frozen=True)
class AbOptions:
    """Options of the A/B run."""

    before: str = DEFAULT_BEFORE
    """Git commit (or any ref) of the "before" side."""
    rounds: int = 6
    """Fresh processes per side and figure (alternating)."""
    json: str | None = None
    """Also write the raw figures to this JSON file."""

    def __post_init__(self) -> None:
        if self.rounds < 1:
            raise ValueError(f"rounds must be at least 1, got {self.rounds}")


def export_tree(ref: str, dest: Path) -> Path:
    """``git archive`` of ``ref`` unpacked into ``dest``; returns ``dest``.

    Raises:
        UsageError: if git does not know ``ref``.
    """
    proc = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", ref],
        capture_output=True,
        check=False,
    )
    if proc.returncode != 0:
        raise UsageError(f"--before {ref!r}: {proc.stderr.decode().strip()}")
    tar_path = dest / "tree.tar"
    tar_path.write_bytes(proc.stdout)
    with tarfile.open(tar_path) as tar:
        tar.extractall(dest / "tree", filter="data")
    return dest / "tree"


def measure(tree: Path, kind: str) -> dict[str, float]:
    """One fresh process importing ``tree`` only: the figures of ``kind`` (:data:`KINDS`)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-c", MEASURE, kind],
        capture_output=True,
        text=True,
        cwd=tree,
        env=env,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"measuring {kind} in {tree} failed:\n{proc.stderr[-3000:]}")
    return {k: float(v) for k, v in json.loads(proc.stdout.splitlines()[-1]).items()}


def run_ab(before: Path, after: Path, rounds: int) -> dict[str, dict[str, list[float]]]:
    """Alternating measurements, ``{figure: {"before": [...], "after": [...]}}``.

    Round ``r`` measures each kind on both sides back to back, "before" first in even
    rounds and "after" first in odd ones, so entry ``r`` of both lists is a pair.
    """
    for tree in (before, after):  # fill both trees' numba caches, untimed
        for kind in KINDS:
            measure(tree, kind)
    out: dict[str, dict[str, list[float]]] = {f: {"before": [], "after": []} for f in FIGURES}
    for r in range(rounds):
        order = [("before", before), ("after", after)]
        if r % 2:
            order.reverse()
        for kind in KINDS:
            for side, tree in order:
                for fig, value in measure(tree, kind).items():
                    out[fig][side].append(value)
                    print(f"  round {r + 1}/{rounds} {fig:<15} {side:<6} {value:10.1f}", flush=True)
    return out


def summary(raw: dict[str, dict[str, list[float]]]) -> list[tuple[str, float, float, float, str]]:
    """Per figure: (label, median before, median after, median of the pairwise ratios, unit).

    The ratio is after/before of the two values measured back to back in each round, which
    cancels most of a load change that hits both; its median is the figure to quote.
    """
    rows = []
    for fig, (label, unit) in FIGURES.items():
        b, a = raw[fig]["before"], raw[fig]["after"]
        ratio = statistics.median(x / y for x, y in zip(a, b, strict=True))
        rows.append((label, statistics.median(b), statistics.median(a), ratio, unit))
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run the A/B and print the table."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.speed.ab_parent")
    add_dataclass_arguments(parser, AbOptions)
    args = parser.parse_args(argv)
    try:
        opts: AbOptions = options_from_args(AbOptions, args)
        with tempfile.TemporaryDirectory(prefix="carnav-ab-") as tmp:
            before = export_tree(opts.before, Path(tmp))
            load0 = os.getloadavg()
            print(f"# A/B: {opts.before} (before) vs {ROOT} (after), load avg {load0}")
            raw = run_ab(before, ROOT, opts.rounds)
            load1 = os.getloadavg()
    except UsageError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    print(f"# load avg at the end {load1}")
    for label, b, a, ratio, unit in summary(raw):
        print(f"{label:<50} before {b:9.1f} {unit:<3} after {a:9.1f} {unit:<3} ratio {ratio:.3f}")
    if opts.json:
        record = {"before": opts.before, "load": [load0, load1], **raw}
        Path(opts.json).write_text(json.dumps(record, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
