"""``carnav evaluate``: a fixed, seeded suite run for any set of policies, with 95 % CIs.

The suite (:class:`SuiteConfig`) is the paper's scenarios (ALGORITHMS §5.1 target
seeking, the §5.2 detection drive, the §5.3 field experiment) plus ``random`` layouts at
several difficulty levels (≥ 200 by default) and a dynamic section (issue 8:
``crossing``, ``moving-target`` and ``dynamic`` layouts, one group each), each episode a
fixed reset seed. Every
policy drives the same layouts through :func:`benchmarks.rollout.run_episode`; per
policy and group it reports success, collision and timeout rates (Wilson score
intervals), mean time to goal (Student t), median time to goal (percentile bootstrap
with a seeded generator), path length over the straight start–target distance (t),
minimum clearance (t, and the worst episode) and decisions per second (t), and writes
``evaluation.md``, ``evaluation.csv``, ``episodes.csv`` and two plots::

    carnav evaluate --policy reference=potential-field --policy ppo=PPO.zip --policy random

``--ray ADDRESS`` fans the episodes out as Ray tasks (``local`` starts a local Ray with
``--ray-cpus`` CPUs); the records are the same as without Ray, apart from the
decision-rate timings.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from scipy import stats

import carnav_env  # noqa: F401  (registers the env ids)
from benchmarks.rollout import EpisodeResult, run_episode
from carnav_env.config import CarNavConfig, load_toml
from carnav_env.metrics import StaticClearance

Z95 = 1.959963984540054
"""Standard-normal quantile of 0.975."""


# ------------------------------------------------------------------------ statistics
def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n``.

    Returns ``(nan, nan)`` for ``n == 0``.

    Raises:
        ValueError: unless ``0 <= k <= n``.
    """
    if not (isinstance(k, (int, np.integer)) and isinstance(n, (int, np.integer)) and 0 <= k <= n):
        raise ValueError(f"wilson_interval: need integers 0 <= k <= n, got k={k!r}, n={n!r}")
    if n == 0:
        return math.nan, math.nan
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def t_interval(
    x: Sequence[float] | NDArray, confidence: float = 0.95
) -> tuple[float, float, float]:
    """``(mean, low, high)``: the Student-t confidence interval of the mean.

    Empty input gives all NaN; a single value gives ``(value, nan, nan)``.

    Raises:
        ValueError: for a confidence outside (0, 1) or non-finite data.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"t_interval: confidence={confidence!r} must be in (0, 1)")
    a = np.asarray(x, dtype=np.float64).ravel()
    if not np.all(np.isfinite(a)):
        raise ValueError(f"t_interval: data must be finite, got {a[~np.isfinite(a)][:3]}")
    if a.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(a.mean())
    if a.size < 2:
        return mean, math.nan, math.nan
    se = float(a.std(ddof=1)) / math.sqrt(a.size)
    q = float(stats.t.ppf(0.5 + confidence / 2, a.size - 1))
    return mean, mean - q * se, mean + q * se


def bootstrap_interval(
    x: Sequence[float] | NDArray,
    statistic: Callable[[NDArray], Any] = np.median,
    rng: np.random.Generator | None = None,
    n_boot: int = 2000,
    confidence: float = 0.95,
) -> tuple[float, float, float]:
    """``(statistic, low, high)``: a percentile-bootstrap confidence interval.

    Args:
        x: The sample.
        statistic: Vectorised statistic taking ``axis=-1`` (e.g. ``np.median``).
        rng: Generator of the resamples (a fresh ``default_rng(0)`` if omitted, so the
            interval is reproducible).
        n_boot: Number of resamples.
        confidence: Coverage in (0, 1).

    Raises:
        ValueError: for bad ``n_boot``/``confidence`` or non-finite data.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"bootstrap_interval: confidence={confidence!r} must be in (0, 1)")
    if not (isinstance(n_boot, int) and n_boot >= 10):
        raise ValueError(f"bootstrap_interval: n_boot={n_boot!r} must be an integer >= 10")
    a = np.asarray(x, dtype=np.float64).ravel()
    if not np.all(np.isfinite(a)):
        raise ValueError("bootstrap_interval: data must be finite")
    if a.size == 0:
        return math.nan, math.nan, math.nan
    value = float(statistic(a, axis=-1))
    if a.size < 2:
        return value, math.nan, math.nan
    rng = np.random.default_rng(0) if rng is None else rng
    samples = a[rng.integers(0, a.size, size=(n_boot, a.size))]
    boot = np.asarray(statistic(samples, axis=-1), dtype=np.float64)
    alpha = (1.0 - confidence) / 2
    lo, hi = np.quantile(boot, [alpha, 1.0 - alpha])
    return value, float(lo), float(hi)


# ----------------------------------------------------------------------------- suite
@dataclass(frozen=True)
class EpisodeSpec:
    """One episode of the suite: a scenario with settings and a reset seed."""

    index: int
    """Position in the suite."""
    group: str
    """``random`` or the paper scenario's name."""
    scenario: str
    """Scenario name."""
    options: tuple[tuple[str, Any], ...]
    """Scenario settings as sorted (key, value) pairs."""
    seed: int
    """Reset seed."""
    difficulty: float = math.nan
    """``random`` difficulty (NaN for the paper scenarios)."""


@dataclass(frozen=True)
class SuiteConfig:
    """The evaluation suite: paper scenarios plus seeded ``random`` layouts."""

    paper_scenarios: tuple[str, ...] = ("paper", "paper-detection", "experiment-box")
    """Fixed-layout scenarios, one episode each (noise-free sensors make repeats identical)."""
    difficulties: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
    """Difficulty levels of the ``random`` layouts."""
    layouts_per_difficulty: int = 40
    """``random`` layouts per difficulty level."""
    seed: int = 100_000
    """Seed of the first ``random`` layout (then +1 per layout across all levels)."""
    dynamic_scenarios: tuple[str, ...] = ("crossing", "moving-target", "dynamic")
    """Scenarios with moving obstacles or targets (issue 8), one group each."""
    dynamic_layouts: int = 0
    """Seeded layouts per dynamic scenario; 0 (the default here, so the static suite is
    unchanged) leaves the section out; ``carnav evaluate`` runs 20 unless told."""
    dynamic_seed: int = 200_000
    """Seed of the first layout of each dynamic scenario (then +1 per layout)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        from carnav_env.scenarios import SCENARIOS

        for name in self.paper_scenarios:
            if name not in SCENARIOS:
                raise ValueError(f"{o}.paper_scenarios: unknown scenario {name!r}")
        for d in self.difficulties:
            if not (isinstance(d, (int, float)) and 0.0 <= d <= 1.0):
                raise ValueError(f"{o}.difficulties: {d!r} is not in [0, 1]")
        if len(set(self.difficulties)) != len(self.difficulties):
            raise ValueError(f"{o}.difficulties={self.difficulties!r} has duplicates")
        lpd = self.layouts_per_difficulty
        if not (isinstance(lpd, int) and lpd >= 0):
            raise ValueError(f"{o}.layouts_per_difficulty={lpd!r} must be an integer >= 0")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"{o}.seed={self.seed!r} must be an integer >= 0")
        for name in self.dynamic_scenarios:
            if name not in SCENARIOS:
                raise ValueError(f"{o}.dynamic_scenarios: unknown scenario {name!r}")
        dl = self.dynamic_layouts
        if not (isinstance(dl, int) and dl >= 0):
            raise ValueError(f"{o}.dynamic_layouts={dl!r} must be an integer >= 0")
        if not (isinstance(self.dynamic_seed, int) and self.dynamic_seed >= 0):
            raise ValueError(f"{o}.dynamic_seed={self.dynamic_seed!r} must be an integer >= 0")
        dynamic = bool(self.dynamic_scenarios) and self.dynamic_layouts > 0
        if not self.paper_scenarios and (lpd == 0 or not self.difficulties) and not dynamic:
            raise ValueError(f"{o}: the suite is empty")

    def episodes(self) -> list[EpisodeSpec]:
        """The suite's episodes, in a fixed order (paper scenarios first)."""
        out: list[EpisodeSpec] = []
        for name in self.paper_scenarios:
            out.append(EpisodeSpec(len(out), name, name, (), 0))
        seed = self.seed
        for d in self.difficulties:
            for _ in range(self.layouts_per_difficulty):
                opts = (("difficulty", float(d)),)
                out.append(EpisodeSpec(len(out), "random", "random", opts, seed, float(d)))
                seed += 1
        for name in self.dynamic_scenarios:
            for k in range(self.dynamic_layouts):
                out.append(EpisodeSpec(len(out), name, name, (), self.dynamic_seed + k))
        return out


# --------------------------------------------------------------------------- running
@dataclass(frozen=True)
class PolicySpec:
    """A policy to evaluate: a label, a :func:`controllers.make_policy` name or model path."""

    label: str
    """Name in the tables."""
    name: str
    """Registered policy name or path to a model zip."""
    env_id: str = "CarNav-fast-v0"
    """Env id it runs on."""
    payload: tuple[tuple[str, bytes], ...] = field(default=(), repr=False, compare=False)
    """Model files (name, bytes) shipped with the task so a remote worker needs no path."""

    @staticmethod
    def parse(text: str, default_env: str) -> PolicySpec:
        """``[LABEL=]NAME[@ENV_ID]`` (label defaults to the name's stem).

        Raises:
            ValueError: for an empty name.
        """
        label, sep, rest = text.partition("=")
        if not sep:
            label, rest = "", text
        name, _, env_id = rest.partition("@")
        if not name:
            raise ValueError(f"--policy {text!r}: no policy name")
        if not label:
            label = Path(name).stem if name.endswith(".zip") else name
        return PolicySpec(label, name, env_id or default_env)

    @property
    def is_model(self) -> bool:
        """Whether ``name`` is a model file rather than a registered name."""
        from controllers.base import policy_names

        return self.name not in policy_names()

    def with_payload(self) -> PolicySpec:
        """A copy carrying the model zip (and its sidecar) as bytes, for remote workers."""
        if not self.is_model:
            return self
        from controllers.rl import sidecar_path

        files = [Path(self.name), sidecar_path(self.name)]
        payload = tuple((p.name, p.read_bytes()) for p in files if p.is_file())
        if not payload or not Path(self.name).is_file():
            raise ValueError(f"policy {self.label!r}: no model file at {self.name!r}")
        return PolicySpec(self.label, self.name, self.env_id, payload)


def _build_policy(spec: PolicySpec, env_config: CarNavConfig, seed: int, tmp: list[str]) -> Any:
    from controllers import make_policy

    if spec.name == "random":
        return make_policy("random", env_config, rng=seed)
    if spec.payload:
        if not tmp:
            tmp.append(tempfile.mkdtemp(prefix="carnav-eval-"))
        for fname, data in spec.payload:
            (Path(tmp[0]) / fname).write_bytes(data)
        path = str(Path(tmp[0]) / spec.payload[0][0])
        return make_policy(path, env_config)
    return make_policy(spec.name, env_config)


def run_chunk(
    policy: PolicySpec,
    episodes: Sequence[EpisodeSpec],
    env_config: CarNavConfig | None = None,
    trajectories: frozenset[int] = frozenset(),
    torch_threads: int = 1,
) -> list[dict[str, Any]]:
    """Run ``episodes`` for one policy; one record dict per episode (in order).

    The random policy gets a fresh generator seeded with each episode's seed, so every
    record depends only on (policy, episode) and not on how the suite was chunked.
    Episodes whose index is in ``trajectories`` also carry the true car-centre path.
    """
    import warnings

    if policy.is_model:
        import torch

        torch.set_num_threads(torch_threads)
    envs: dict[tuple[str, tuple[tuple[str, Any], ...]], gym.Env] = {}
    tmp: list[str] = []
    shared: Any = None
    records: list[dict[str, Any]] = []
    clearance = StaticClearance()
    try:
        for ep in episodes:
            key = (ep.scenario, ep.options)
            if key not in envs:
                kw: dict[str, Any] = {"scenario": ep.scenario}
                if ep.options:
                    kw["scenario_options"] = dict(ep.options)
                if env_config is not None:
                    kw["config"] = env_config
                envs[key] = gym.make(policy.env_id, **kw)
            env = envs[key]
            cfg = env.unwrapped.config
            if policy.name == "random":
                pol = _build_policy(policy, cfg, ep.seed, tmp)
            else:
                if shared is None:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        shared = _build_policy(policy, cfg, ep.seed, tmp)
                pol = shared
            path: list[tuple[float, float]] = []
            hook = None
            if ep.index in trajectories:

                def hook(obs: Any, action: Any, info: dict[str, Any], _p: list = path) -> None:
                    _p.append((float(info["pose"][0]), float(info["pose"][1])))

            result = run_episode(
                env, pol, ep.seed, deterministic=True, on_step=hook, clearance=clearance
            )
            if ep.index in trajectories:
                start = env.unwrapped.layout.start
                path.insert(0, (float(start[0]), float(start[1])))
            records.append(make_record(policy, ep, result, path or None))
    finally:
        for env in envs.values():
            env.close()
        if tmp:
            for f in Path(tmp[0]).iterdir():
                f.unlink()
            os.rmdir(tmp[0])
    return records


def outcome(result: EpisodeResult) -> str:
    """``success``, ``collision`` or ``timeout`` (neither: the time limit ended it)."""
    if result.reached:
        return "success"
    return "collision" if result.collision else "timeout"


def make_record(
    policy: PolicySpec,
    ep: EpisodeSpec,
    result: EpisodeResult,
    path: list[tuple[float, float]] | None = None,
) -> dict[str, Any]:
    """Flat record of one episode (the ``episodes.csv`` row, plus an optional path)."""
    rec: dict[str, Any] = {
        "policy": policy.label,
        "env_id": policy.env_id,
        "index": ep.index,
        "group": ep.group,
        "scenario": ep.scenario,
        "difficulty": ep.difficulty,
        "seed": ep.seed,
        "outcome": outcome(result),
    }
    rec.update(asdict(result))
    rec.pop("seed")
    rec["seed"] = ep.seed
    rec["path_ratio"] = (
        result.path_length / result.straight_distance if result.straight_distance > 0 else math.nan
    )
    rec["path"] = path
    return rec


def _chunks(seq: Sequence[EpisodeSpec], size: int) -> list[list[EpisodeSpec]]:
    return [list(seq[i : i + size]) for i in range(0, len(seq), size)]


def run_suite(
    policies: Sequence[PolicySpec],
    episodes: Sequence[EpisodeSpec],
    env_config: CarNavConfig | None = None,
    trajectories: Iterable[int] = (),
    ray_address: str | None = None,
    ray_cpus: int | None = None,
    chunk_size: int = 10,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every policy on every episode; records sorted by (policy order, episode index).

    Args:
        policies: What to evaluate.
        episodes: The suite (:meth:`SuiteConfig.episodes`).
        env_config: Env settings (each env id's registered ones if omitted).
        trajectories: Episode indices whose paths are kept (for the plots).
        ray_address: ``None`` to run here; ``local`` for a fresh local Ray; otherwise an
            address for ``ray.init`` (``auto``, ``ray://host:10001``, …).
        ray_cpus: CPUs of a ``local`` Ray (all of this machine's if omitted).
        chunk_size: Episodes per task.
        progress: Show a progress bar.

    Raises:
        ValueError: for an empty policy list or a bad chunk size.
        ImportError: if ``ray_address`` is given and Ray is not installed.
    """
    if not policies:
        raise ValueError("run_suite: no policies")
    if len({p.label for p in policies}) != len(policies):
        raise ValueError(f"run_suite: duplicate policy labels {[p.label for p in policies]}")
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ValueError(f"run_suite: chunk_size={chunk_size!r} must be an integer >= 1")
    keep = frozenset(int(i) for i in trajectories)
    tasks = [(p, c) for p in policies for c in _chunks(list(episodes), chunk_size)]
    if ray_address is None:
        from tqdm import tqdm

        out: list[dict[str, Any]] = []
        total = len(policies) * len(episodes)
        with tqdm(total=total, unit="ep", disable=not progress, desc="evaluate") as bar:
            for p, c in tasks:
                bar.set_postfix(policy=p.label)
                out.extend(run_chunk(p, c, env_config, keep))
                bar.update(len(c))
    else:
        out = _run_with_ray(tasks, env_config, keep, ray_address, ray_cpus, progress)
    order = {p.label: i for i, p in enumerate(policies)}
    return sorted(out, key=lambda r: (order[r["policy"]], r["index"]))


def _run_with_ray(
    tasks: list[tuple[PolicySpec, list[EpisodeSpec]]],
    env_config: CarNavConfig | None,
    keep: frozenset[int],
    address: str,
    cpus: int | None,
    progress: bool,
) -> list[dict[str, Any]]:
    try:
        import ray
    except ImportError as exc:
        raise ImportError("--ray needs Ray: pip install 'carnav[ray]' (or 'ray[default]')") from exc
    import benchmarks
    import controllers

    root = str(Path(benchmarks.__file__).resolve().parent.parent)
    started = False
    if not ray.is_initialized():
        if address == "local":
            env_vars = {"PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
            env_vars["OMP_NUM_THREADS"] = "1"
            ray.init(
                num_cpus=cpus,
                _node_ip_address="127.0.0.1",  # a local cluster stays on loopback
                include_dashboard=False,
                log_to_driver=False,
                runtime_env={"env_vars": env_vars},
            )
        else:
            ray.init(
                address=address,
                log_to_driver=False,
                runtime_env={
                    "py_modules": [carnav_env, controllers, benchmarks],
                    "env_vars": {"OMP_NUM_THREADS": "1"},
                },
            )
        started = True
    try:
        remote = ray.remote(num_cpus=1)(run_chunk)
        refs = [remote.remote(p.with_payload(), c, env_config, keep) for p, c in tasks]
        out: list[dict[str, Any]] = []
        from tqdm import tqdm

        with tqdm(total=len(refs), unit="task", disable=not progress, desc="ray") as bar:
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for chunk in ray.get(done):
                    out.extend(chunk)
                bar.update(len(done))
        return out
    finally:
        if started:
            ray.shutdown()


# ------------------------------------------------------------------------- summaries
METRICS = (
    "n",
    "success_rate",
    "success_lo",
    "success_hi",
    "collision_rate",
    "collision_lo",
    "collision_hi",
    "timeout_rate",
    "timeout_lo",
    "timeout_hi",
    "mean_time_to_goal",
    "mean_time_lo",
    "mean_time_hi",
    "median_time_to_goal",
    "median_time_lo",
    "median_time_hi",
    "path_ratio",
    "path_ratio_lo",
    "path_ratio_hi",
    "min_clearance_mean",
    "min_clearance_lo",
    "min_clearance_hi",
    "min_clearance_worst",
    "decisions_per_s",
    "decisions_per_s_lo",
    "decisions_per_s_hi",
)
"""Columns of :func:`summarise` (and ``evaluation.csv``), after ``policy`` and ``group``."""


def summarise(records: Sequence[dict[str, Any]], boot_seed: int = 0) -> dict[str, float]:
    """Every metric of one set of episode records, with 95 % intervals.

    Rates use Wilson intervals over all episodes; times to goal and path ratios use the
    successful episodes only; clearance and decision rate use all episodes. The median's
    bootstrap uses ``default_rng(boot_seed)``.
    """
    n = len(records)
    out: dict[str, float] = {"n": float(n)}
    for name, key in (("success", "success"), ("collision", "collision"), ("timeout", "timeout")):
        k = sum(r["outcome"] == key for r in records)
        lo, hi = wilson_interval(k, n)
        out[f"{name}_rate"] = k / n if n else math.nan
        out[f"{name}_lo"], out[f"{name}_hi"] = lo, hi
    ok = [r for r in records if r["outcome"] == "success"]
    times = [r["time"] for r in ok]
    out["mean_time_to_goal"], out["mean_time_lo"], out["mean_time_hi"] = t_interval(times)
    med = bootstrap_interval(times, np.median, np.random.default_rng(boot_seed))
    out["median_time_to_goal"], out["median_time_lo"], out["median_time_hi"] = med
    ratios = [r["path_ratio"] for r in ok if math.isfinite(r["path_ratio"])]
    out["path_ratio"], out["path_ratio_lo"], out["path_ratio_hi"] = t_interval(ratios)
    clear = [r["min_clearance"] for r in records if math.isfinite(r["min_clearance"])]
    m, lo, hi = t_interval(clear)
    out["min_clearance_mean"], out["min_clearance_lo"], out["min_clearance_hi"] = m, lo, hi
    out["min_clearance_worst"] = float(min(clear)) if clear else math.nan
    dps = [r["decisions_per_second"] for r in records if math.isfinite(r["decisions_per_second"])]
    m, lo, hi = t_interval(dps)
    out["decisions_per_s"], out["decisions_per_s_lo"], out["decisions_per_s_hi"] = m, lo, hi
    return out


def group_keys(records: Sequence[dict[str, Any]]) -> list[str]:
    """Summary groups present: ``all``, ``random``, ``random d=…`` per level, each paper one."""
    keys = ["all"]
    if any(r["group"] == "random" for r in records):
        keys.append("random")
        levels = sorted({r["difficulty"] for r in records if r["group"] == "random"})
        keys += [f"random d={d:g}" for d in levels]
    seen: list[str] = []
    for r in records:
        if r["group"] != "random" and r["group"] not in seen:
            seen.append(r["group"])
    return keys + seen


def select(records: Sequence[dict[str, Any]], group: str) -> list[dict[str, Any]]:
    """The records of a summary group named as in :func:`group_keys`."""
    if group == "all":
        return list(records)
    if group == "random":
        return [r for r in records if r["group"] == "random"]
    if group.startswith("random d="):
        d = float(group.split("=", 1)[1])
        return [r for r in records if r["group"] == "random" and r["difficulty"] == d]
    return [r for r in records if r["group"] == group]


def summary_table(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One summary row per (policy, group), policies in first-seen order."""
    labels: list[str] = []
    for r in records:
        if r["policy"] not in labels:
            labels.append(r["policy"])
    rows = []
    for label in labels:
        mine = [r for r in records if r["policy"] == label]
        for g in group_keys(mine):
            rows.append({"policy": label, "group": g, **summarise(select(mine, g))})
    return rows


# --------------------------------------------------------------------------- outputs
EPISODE_COLUMNS = (
    "policy",
    "env_id",
    "index",
    "group",
    "scenario",
    "difficulty",
    "seed",
    "outcome",
    "reached",
    "collision",
    "time",
    "path_length",
    "straight_distance",
    "path_ratio",
    "min_clearance",
    "steps",
    "decisions_per_second",
)
"""Columns of ``episodes.csv``."""


def write_csv(path: Path, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> None:
    """Write rows (dicts) with the given columns; floats with 6 significant digits."""

    def fmt(v: Any) -> Any:
        if isinstance(v, float):
            return "nan" if math.isnan(v) else f"{v:.6g}"
        return v

    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for row in rows:
            w.writerow([fmt(row[c]) for c in columns])


def _pct(row: dict[str, Any], name: str) -> str:
    rate, lo, hi = row[f"{name}_rate"], row[f"{name}_lo"], row[f"{name}_hi"]
    if math.isnan(rate):
        return "–"
    return f"{100 * rate:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def _num(v: float, lo: float, hi: float, digits: int = 2) -> str:
    if math.isnan(v):
        return "–"
    if math.isnan(lo):
        return f"{v:.{digits}f}"
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown_report(
    rows: Sequence[dict[str, Any]],
    records: Sequence[dict[str, Any]],
    header: dict[str, str],
) -> str:
    """The ``evaluation.md`` text: random-suite table, levels, dynamic worlds, paper runs."""
    lines = ["# carnav evaluation", ""]
    for k, v in header.items():
        lines.append(f"- **{k}**: {v}")
    lines += [
        "",
        "Rates in % with 95 % Wilson intervals; times [s] (simulated) over successful",
        "episodes, mean with a t interval, median with a percentile bootstrap; path ratio =",
        "path length / straight start–target distance (successful episodes); clearance [m] =",
        "each episode's smallest gap between the car's rectangle and any obstacle (mean over",
        "episodes, t interval; worst episode); decisions/s = policy `predict` calls per",
        "second of wall time (this machine, mean over episodes).",
        "",
    ]
    cols = (
        "| policy | group | n | success % | collision % | timeout % | mean time [s] "
        "| median time [s] | path ratio | clearance [m] | worst clear. [m] | decisions/s |"
    )
    sep = "|" + "---|" * 12

    def table(groups: Callable[[str], bool]) -> list[str]:
        out = [cols, sep]
        for r in rows:
            if not groups(r["group"]):
                continue
            out.append(
                f"| {r['policy']} | {r['group']} | {int(r['n'])} | {_pct(r, 'success')} | "
                f"{_pct(r, 'collision')} | {_pct(r, 'timeout')} | "
                f"{_num(r['mean_time_to_goal'], r['mean_time_lo'], r['mean_time_hi'], 1)} | "
                f"{_num(r['median_time_to_goal'], r['median_time_lo'], r['median_time_hi'], 1)} | "
                f"{_num(r['path_ratio'], r['path_ratio_lo'], r['path_ratio_hi'], 3)} | "
                f"{_num(r['min_clearance_mean'], r['min_clearance_lo'], r['min_clearance_hi'])} | "
                f"{r['min_clearance_worst']:.2f} | "
                f"{_num(r['decisions_per_s'], r['decisions_per_s_lo'], r['decisions_per_s_hi'], 0)}"
                " |"
            )
        return out

    lines += ["## Random suite (all difficulty levels)", ""]
    lines += table(lambda g: g == "random") + [""]
    lines += ["## Whole suite (paper scenarios + random)", ""]
    lines += table(lambda g: g == "all") + [""]
    lines += ["## Success by difficulty", ""]
    levels = [g for g in group_keys(records) if g.startswith("random d=")]
    labels = list(dict.fromkeys(r["policy"] for r in rows))
    if levels:
        lines.append("| policy | " + " | ".join(levels) + " |")
        lines.append("|" + "---|" * (len(levels) + 1))
        for label in labels:
            cells = []
            for g in levels:
                row = next((r for r in rows if r["policy"] == label and r["group"] == g), None)
                cells.append("–" if row is None else _pct(row, "success"))
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    dynamic = set(SuiteConfig.dynamic_scenarios)
    if any(r["group"] in dynamic for r in records):
        lines += ["## Dynamic worlds (moving obstacles and targets)", ""]
        lines.append("Clearance here is to the static obstacles only; a collision with a mover")
        lines.append("counts as a collision.")
        lines.append("")
        lines += table(lambda g: g in dynamic) + [""]
    paper = [r for r in records if r["group"] != "random" and r["group"] not in dynamic]
    if paper:
        lines += ["## Paper scenarios (one episode each)", ""]
        lines.append("| policy | scenario | outcome | time [s] | path ratio | clearance [m] |")
        lines.append("|---|---|---|---|---|---|")
        for r in paper:
            lines.append(
                f"| {r['policy']} | {r['scenario']} | {r['outcome']} | {r['time']:.1f} | "
                f"{r['path_ratio']:.3f} | {r['min_clearance']:.2f} |"
            )
        lines.append("")
    return "\n".join(lines)


def plot_success_by_difficulty(rows: Sequence[dict[str, Any]], path: Path) -> bool:
    """Success rate against difficulty with Wilson error bars; False if no random groups."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by: dict[str, list[tuple[float, float, float, float]]] = {}
    for r in rows:
        if r["group"].startswith("random d="):
            d = float(r["group"].split("=", 1)[1])
            by.setdefault(r["policy"], []).append(
                (d, r["success_rate"], r["success_lo"], r["success_hi"])
            )
    if not by:
        return False
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for i, (label, pts) in enumerate(by.items()):
        pts.sort()
        d = np.array([p[0] for p in pts]) + (i - (len(by) - 1) / 2) * 0.008
        s = np.array([p[1] for p in pts])
        err = np.array([[p[1] - p[2] for p in pts], [p[3] - p[1] for p in pts]])
        ax.errorbar(d, 100 * s, yerr=100 * err, marker="o", capsize=3, label=label)
    ax.set_xlabel("random-scenario difficulty")
    ax.set_ylabel("success [%] (95 % Wilson)")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def plot_trajectories(
    records: Sequence[dict[str, Any]],
    episodes: Sequence[EpisodeSpec],
    path: Path,
    env_config: CarNavConfig | None = None,
) -> bool:
    """Example episodes: obstacles, start, target and each policy's path; False if none."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    by_index: dict[int, list[dict[str, Any]]] = {}
    for r in records:
        if r.get("path"):
            by_index.setdefault(r["index"], []).append(r)
    if not by_index:
        return False
    specs = {e.index: e for e in episodes}
    n = len(by_index)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 4.2 * nrow), dpi=100, squeeze=False)
    labels = list(dict.fromkeys(r["policy"] for r in records))
    colours = {lab: f"C{i}" for i, lab in enumerate(labels)}
    for ax, index in zip(axes.flat, sorted(by_index), strict=False):
        ep = specs[index]
        kw: dict[str, Any] = {"scenario": ep.scenario}
        if ep.options:
            kw["scenario_options"] = dict(ep.options)
        if env_config is not None:
            kw["config"] = env_config
        env = gym.make(by_index[index][0]["env_id"], **kw)
        env.reset(seed=ep.seed)
        layout = env.unwrapped.layout
        env.close()
        for cx, cy, rad in layout.circles:
            ax.add_patch(Circle((cx, cy), rad, color="0.55"))
        for poly in layout.polygons:
            ax.add_patch(Polygon(poly, closed=True, color="0.55"))
        x0, y0, x1, y1 = layout.bounds
        if layout.walls:
            ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.3", lw=1)
        ax.plot(*layout.start[:2], "ks", ms=6)
        ax.plot(*layout.target, "k*", ms=12)
        for r in by_index[index]:
            p = np.asarray(r["path"])
            ax.plot(p[:, 0], p[:, 1], color=colours[r["policy"]], lw=1.5, label=r["policy"])
            marker = {"success": "o", "collision": "x", "timeout": "s"}[r["outcome"]]
            ax.plot(p[-1, 0], p[-1, 1], marker, color=colours[r["policy"]], ms=7)
        title = (
            ep.scenario if ep.group != "random" else f"random d={ep.difficulty:g} seed {ep.seed}"
        )
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    handles, labs = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="lower center", ncol=len(labels), fontsize=8)
    fig.suptitle("example trajectories (o goal, x collision, s timeout)", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    fig.savefig(path)
    plt.close(fig)
    return True


def example_indices(episodes: Sequence[EpisodeSpec], n_random: int = 3) -> list[int]:
    """Episodes to plot: the ``paper`` run and the first layout of ``n_random`` spread levels."""
    out = [e.index for e in episodes if e.group == "paper"]
    levels = sorted({e.difficulty for e in episodes if e.group == "random"})
    if levels and n_random > 0:
        picks = np.unique(np.round(np.linspace(0, len(levels) - 1, min(n_random, len(levels)))))
        for k in picks.astype(int):
            d = levels[k]
            out.append(next(e.index for e in episodes if e.group == "random" and e.difficulty == d))
    return out


def write_outputs(
    out_dir: Path,
    records: Sequence[dict[str, Any]],
    episodes: Sequence[EpisodeSpec],
    header: dict[str, str],
    env_config: CarNavConfig | None = None,
    plots: bool = True,
) -> dict[str, Path]:
    """Write ``evaluation.md``, ``evaluation.csv``, ``episodes.csv`` and the plots."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = summary_table(records)
    files = {
        "markdown": out_dir / "evaluation.md",
        "summary_csv": out_dir / "evaluation.csv",
        "episodes_csv": out_dir / "episodes.csv",
    }
    files["markdown"].write_text(markdown_report(rows, records, header))
    write_csv(files["summary_csv"], rows, ("policy", "group", *METRICS))
    write_csv(files["episodes_csv"], records, EPISODE_COLUMNS)
    if plots:
        p = out_dir / "success_by_difficulty.png"
        if plot_success_by_difficulty(rows, p):
            files["success_plot"] = p
        p = out_dir / "trajectories.png"
        if plot_trajectories(records, episodes, p, env_config):
            files["trajectories_plot"] = p
    return files


# ------------------------------------------------------------------------------- CLI
def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``evaluate`` subcommand."""
    p = sub.add_parser(
        "evaluate",
        help="run the seeded evaluation suite for policies; markdown + CSV + plots",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="[LABEL=]NAME[@ENV_ID]",
        help="policy to evaluate (repeatable): potential-field, random or a model .zip "
        "(default: reference=potential-field and random)",
    )
    p.add_argument("--env-id", default="CarNav-fast-v0", help="env id (default: CarNav-fast-v0)")
    p.add_argument("--config", default=None, help="TOML file with CarNavConfig settings")
    p.add_argument("--out", default="evaluation", help="output folder (default: ./evaluation)")
    p.add_argument(
        "--paper-scenarios",
        nargs="*",
        default=list(SuiteConfig.paper_scenarios),
        help="fixed scenarios in the suite (default: %(default)s)",
    )
    p.add_argument(
        "--difficulties",
        nargs="*",
        type=float,
        default=list(SuiteConfig.difficulties),
        help="random-scenario difficulty levels (default: %(default)s)",
    )
    p.add_argument(
        "--layouts-per-difficulty",
        type=int,
        default=SuiteConfig.layouts_per_difficulty,
        help="random layouts per level (default: %(default)s)",
    )
    p.add_argument("--seed", type=int, default=SuiteConfig.seed, help="first random-layout seed")
    p.add_argument(
        "--dynamic-layouts",
        type=int,
        default=20,
        help="layouts per dynamic scenario (crossing, moving-target, dynamic; default "
        "%(default)s; 0 skips the dynamic section)",
    )
    p.add_argument("--examples", type=int, default=3, help="random examples in trajectories.png")
    p.add_argument("--chunk-size", type=int, default=10, help="episodes per task (default 10)")
    p.add_argument("--ray", default=None, metavar="ADDRESS", help="run as Ray tasks (or 'local')")
    p.add_argument("--ray-cpus", type=int, default=None, help="CPUs of a --ray local cluster")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--json", default=None, help="also write every record to this JSON file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the suite from parsed CLI arguments and write the outputs."""
    texts = args.policy or ["reference=potential-field", "random"]
    try:
        policies = [PolicySpec.parse(t, args.env_id) for t in texts]
        suite = SuiteConfig(
            tuple(args.paper_scenarios),
            tuple(args.difficulties),
            args.layouts_per_difficulty,
            args.seed,
            dynamic_layouts=args.dynamic_layouts,
        )
        for p in policies:
            if p.env_id not in gym.registry:
                raise ValueError(f"policy {p.label!r}: unknown env id {p.env_id!r}")
            if p.is_model and not Path(p.name).is_file():
                raise ValueError(f"policy {p.label!r}: no model file at {p.name!r}")
    except ValueError as exc:
        raise SystemExit(f"carnav evaluate: {exc}") from None
    env_config = load_toml(CarNavConfig, args.config) if args.config else None
    episodes = suite.episodes()
    examples = example_indices(episodes, args.examples)
    t0 = time.perf_counter()
    records = run_suite(
        policies,
        episodes,
        env_config,
        examples,
        ray_address=args.ray,
        ray_cpus=args.ray_cpus,
        chunk_size=args.chunk_size,
        progress=not args.no_progress,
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
        ),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, load {load:.1f}, "
        f"{'Ray ' + args.ray if args.ray else 'one process'}, {elapsed:.0f} s wall",
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }
    files = write_outputs(Path(args.out), records, episodes, header, env_config, not args.no_plots)
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1, default=str))
    rows = [r for r in summary_table(records) if r["group"] in ("random", "all")]
    for r in rows:
        print(
            f"{r['policy']:<16} {r['group']:<8} n={int(r['n']):<4} success {_pct(r, 'success')}  "
            f"collision {_pct(r, 'collision')}  timeout {_pct(r, 'timeout')}"
        )
    for k, v in files.items():
        print(f"{k}: {v}")
    return 0


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Speed rows for ``carnav bench``: the clearance metric and suite episodes per second."""
    from carnav_env.config import VehicleParams
    from carnav_env.metrics import min_clearance
    from carnav_env.scenarios import make_scenario

    layout = make_scenario("random", difficulty=1.0).sample(np.random.default_rng(0))
    veh, fast = VehicleParams(), StaticClearance()
    poses = np.random.default_rng(1).uniform(-10, 10, (50 if quick else 400, 3))
    fast(poses[0], layout, veh, True)
    rows = []
    for name, fn, reps in (("metrics.min_clearance", min_clearance, 1), ("compiled", fast, 20)):
        t0 = time.perf_counter()
        for _ in range(reps):
            for p in poses:
                fn(p, layout, veh, True)
        us = (time.perf_counter() - t0) / (reps * len(poses)) * 1e6
        rows.append((f"min clearance, random d=1 + walls ({name})", us, "us/call"))
    eps = SuiteConfig((), (0.0, 1.0), 1 if quick else 3, 100_000).episodes()
    for label in ("potential-field", "random"):
        t0 = time.perf_counter()
        recs = run_chunk(PolicySpec(label, label), eps)
        dt = time.perf_counter() - t0
        steps = sum(r["steps"] for r in recs)
        rows.append((f"suite episodes, {label} (CarNav-fast-v0)", steps / dt, "steps/s"))
    return rows


__all__ = [
    "EpisodeSpec",
    "bench",
    "PolicySpec",
    "SuiteConfig",
    "bootstrap_interval",
    "example_indices",
    "markdown_report",
    "outcome",
    "run_chunk",
    "run_suite",
    "summarise",
    "summary_table",
    "t_interval",
    "wilson_interval",
    "write_outputs",
]
