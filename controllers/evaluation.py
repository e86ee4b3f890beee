"""Running policies on ``CarNav`` envs: one episode, and the fixed, seeded evaluation suite.

* :func:`run_episode` drives any policy with SB3's ``predict`` interface through one
  episode and returns an :class:`EpisodeResult` (like SB3's ``evaluate_policy``, plus the
  path length, the minimum clearance and the decision rate).
* :class:`SuiteConfig` is the suite: the paper's scenarios (docs/ALGORITHMS.md §5.1 target
  seeking, the §5.2 detection drive, the §5.3 field experiment), ``random`` layouts at
  several difficulty levels (≥ 200 by default) and a dynamic section (``crossing``,
  ``moving-target`` and ``dynamic`` layouts, one group each), each episode a fixed reset
  seed (:class:`EpisodeSpec`).
* :func:`run_suite` runs every :class:`PolicySpec` on every episode, here or as Ray tasks
  (the ``ray`` extra); the records are the same either way, apart from the decision-rate
  timings. :mod:`controllers.statistics` summarises them and :mod:`controllers.reports`
  writes the tables and plots.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import carnav_env  # noqa: F401  (registers the env ids)
from carnav_env.config import CarNavConfig
from carnav_env.metrics import StaticClearance
from carnav_env.validate import check, integer, invalid, is_number
from controllers.registry import (
    make_policy,
    policy_env_config,
    policy_kind,
    policy_names,
    registered_env_config,
)
from controllers.rl_config import sidecar_path


# ---------------------------------------------------------------------------- episode
@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one episode (times in simulated seconds, lengths in metres)."""

    seed: int
    reached: bool
    collision: bool
    time: float
    path_length: float
    min_clearance: float
    straight_distance: float
    steps: int
    decisions_per_second: float
    shortest_path: float = math.nan
    """Length of the shortest collision-free route on the layout's ground truth [m]
    (:func:`shortest_reference_path`); ``inf`` when none, NaN when not computed."""

    @property
    def outcome(self) -> str:
        """``success``, ``collision`` or ``timeout`` (neither: the time limit ended it)."""
        if self.reached:
            return "success"
        return "collision" if self.collision else "timeout"

    @property
    def path_ratio(self) -> float:
        """Path length over the straight start–target distance (NaN when that is 0)."""
        if self.straight_distance > 0:
            return self.path_length / self.straight_distance
        return math.nan

    @property
    def spl(self) -> float:
        """Success weighted by path length, ``S·l/max(p, l)`` (Anderson et al. 2018).

        ``l`` is :attr:`shortest_path`, ``p`` the driven :attr:`path_length`; NaN when
        ``l`` is not a finite positive length (not computed, or no route exists).
        """
        ell = self.shortest_path
        if not (math.isfinite(ell) and ell > 0):
            return math.nan
        return ell / max(self.path_length, ell) if self.reached else 0.0


SPL_CELL = 0.25
"""Lattice cell of the SPL reference path [m]."""


def shortest_reference_path(layout: Any, vehicle: Any) -> float:
    """The SPL reference: the shortest route of the car's centre on the ground truth [m].

    :func:`carnav_env.layout_routes.shortest_path` on the static obstacles (movers left
    out; the target at t = 0), inflated by half the car's width: a lower bound on any
    collision-free drive, so SPL ≤ 1. ``inf`` when the inflated map has no route.
    """
    from carnav_env.layout_routes import shortest_path

    return shortest_path(layout, 0.5 * vehicle.width, cell=SPL_CELL).length


def run_episode(
    env: gym.Env,
    policy: Any,
    seed: int,
    deterministic: bool = True,
    on_step: Callable[[Any, Any, dict[str, Any]], None] | None = None,
    clearance: Any = None,
    spl: bool = True,
) -> EpisodeResult:
    """Run one episode of ``policy`` (SB3 ``predict`` interface) on ``env``.

    Args:
        env: A ``CarNav`` env (possibly wrapped).
        policy: Anything with ``predict(obs, state, episode_start, deterministic)``.
        seed: Seed of the reset.
        deterministic: Passed to ``predict``.
        on_step: Optional callback ``(obs, action, info)`` after each step.
        clearance: ``(pose, layout, vehicle, walls) -> float`` used for the minimum
            clearance (default: a compiled :class:`carnav_env.metrics.StaticClearance`,
            which equals :func:`carnav_env.metrics.min_clearance`).
        spl: Compute the SPL reference path (:func:`shortest_reference_path`).
    """
    if clearance is None:
        clearance = StaticClearance()
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    layout, vehicle = base.layout, base.config.vehicle
    walls = layout.walls
    start = info["pose"][:2].copy()
    shortest = shortest_reference_path(layout, vehicle) if spl else math.nan
    state, episode_start = None, np.array([True])
    path, min_clear = 0.0, clearance(info["pose"], layout, vehicle, walls)
    prev = start
    steps, t_policy = 0, 0.0
    while True:
        t0 = time.perf_counter()
        action, state = policy.predict(
            obs, state=state, episode_start=episode_start, deterministic=deterministic
        )
        t_policy += time.perf_counter() - t0
        episode_start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if on_step is not None:
            on_step(obs, action, info)
        pos = info["pose"][:2]
        path += float(np.linalg.norm(pos - prev))
        prev = pos.copy()
        min_clear = min(min_clear, clearance(info["pose"], layout, vehicle, walls))
        if terminated or truncated:
            break
    return EpisodeResult(
        seed=seed,
        reached=bool(info["goal_reached"]),
        collision=bool(info["collision"]),
        time=float(info["sim_time"]),
        path_length=path,
        min_clearance=min_clear,
        straight_distance=float(math.dist(start, layout.target)),
        steps=steps,
        decisions_per_second=steps / t_policy if t_policy > 0 else float("inf"),
        shortest_path=shortest,
    )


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
    """Scenarios with moving obstacles or targets, one group each."""
    dynamic_layouts: int = 0
    """Seeded layouts per dynamic scenario; 0 (the default here, so the static suite is
    unchanged) leaves the section out; ``carnav evaluate`` runs 20 unless told."""
    dynamic_seed: int = 200_000
    """Seed of the first layout of each dynamic scenario (then +1 per layout)."""
    trap_layouts: int = 0
    """Seeded ``trap`` layouts (docs/ALGORITHMS.md §5.4: U-pockets, off-axis wall gaps, curtains,
    of discs, corridors with a turn), one group; 0 (the default here) leaves the section out;
    ``carnav evaluate`` runs 100 unless told."""
    trap_difficulties: tuple[float, ...] = (0.0, 0.5, 1.0)
    """Difficulty levels the trap layouts cycle through."""
    trap_seed: int = 300_000
    """Seed of the first trap layout (then +1 per layout)."""

    def __post_init__(self) -> None:
        from carnav_env.scenarios import SCENARIOS

        o = type(self).__name__
        known = f"known scenarios: {sorted(SCENARIOS)}"
        for name in ("paper_scenarios", "dynamic_scenarios"):
            value = getattr(self, name)
            bad = [s for s in value if s not in SCENARIOS]
            check(not bad, o, name, value, f"unknown scenario {bad[:1]}; {known}")
        bad = [d for d in self.difficulties if not (isinstance(d, (int, float)) and 0 <= d <= 1)]
        check(not bad, o, "difficulties", self.difficulties, f"{bad[:1]} is not in [0, 1]")
        unique = len(set(self.difficulties)) == len(self.difficulties)
        check(unique, o, "difficulties", self.difficulties, "has duplicates")
        for name in (
            "layouts_per_difficulty",
            "seed",
            "dynamic_layouts",
            "dynamic_seed",
            "trap_layouts",
            "trap_seed",
        ):
            integer(o, name, getattr(self, name), 0)
        bad = [d for d in self.trap_difficulties if not (is_number(d) and 0 <= d <= 1)]
        ok = bool(self.trap_difficulties) and not bad
        why = f"{bad[:1]} is not in [0, 1]" if bad else "must not be empty"
        check(ok, o, "trap_difficulties", self.trap_difficulties, why)
        random = self.layouts_per_difficulty > 0 and bool(self.difficulties)
        dynamic = self.dynamic_layouts > 0 and bool(self.dynamic_scenarios)
        if not (self.paper_scenarios or random or dynamic or self.trap_layouts):
            raise invalid(
                o,
                "paper_scenarios",
                self.paper_scenarios,
                "the suite is empty (no random or dynamic layouts either)",
            )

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
        levels = self.trap_difficulties
        for k in range(self.trap_layouts):
            d = float(levels[k % len(levels)])
            opts = (("difficulty", d),)
            out.append(EpisodeSpec(len(out), "trap", "trap", opts, self.trap_seed + k, d))
        return out


# --------------------------------------------------------------------------- running
@dataclass(frozen=True)
class PolicySpec:
    """A policy to evaluate: a label, a :func:`controllers.make_policy` name or model path.

    Raises:
        ValueError: for a name that is neither registered nor an existing model file, or
            an env id that is not registered.
    """

    label: str
    """Name in the tables."""
    name: str
    """Registered policy name or path to a model zip."""
    env_id: str = "CarNav-fast-v0"
    """Env id it runs on."""
    payload: tuple[tuple[str, bytes], ...] = field(default=(), repr=False, compare=False)
    """Model files (name, bytes) shipped with the task so a remote worker needs no path."""
    shield: bool = False
    """Drive through :class:`controllers.shield.ActionShield` (default settings)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        try:
            policy_kind(self.name)
        except ValueError as exc:
            raise invalid(o, "name", self.name, str(exc)) from None
        ids = [k for k in gym.registry if k.startswith("CarNav")]
        check(self.env_id in gym.registry, o, "env_id", self.env_id, f"known: {ids}")

    @staticmethod
    def parse(text: str, default_env: str) -> PolicySpec:
        """``[LABEL=]NAME[@ENV_ID]`` (label defaults to the name's stem).

        Raises:
            ValueError: for an empty or unknown name or env id.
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
        return self.name not in policy_names()

    def with_payload(self) -> PolicySpec:
        """A copy carrying the model zip (and its sidecar) as bytes, for remote workers."""
        if not self.is_model:
            return self
        files = [Path(self.name), sidecar_path(self.name)]
        payload = tuple((p.name, p.read_bytes()) for p in files if p.is_file())
        return PolicySpec(self.label, self.name, self.env_id, payload, self.shield)

    def shielded(self) -> PolicySpec:
        """The same policy behind the action shield, labelled ``LABEL+shield``."""
        return PolicySpec(f"{self.label}+shield", self.name, self.env_id, self.payload, True)


def _build_policy(spec: PolicySpec, env_config: CarNavConfig, seed: int, tmp: list[str]) -> Any:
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
                base = registered_env_config(policy.env_id) if env_config is None else env_config
                kw["config"] = policy_env_config(policy.name, base)
                envs[key] = gym.make(policy.env_id, **kw)
                if policy.shield:
                    from controllers.shield import ActionShield

                    envs[key] = ActionShield(envs[key])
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
        "outcome": result.outcome,
    }
    rec.update(asdict(result))
    rec.pop("seed")
    rec["seed"] = ep.seed
    rec["path_ratio"] = result.path_ratio
    rec["spl"] = result.spl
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
        ModuleNotFoundError: if ``ray_address`` is given and Ray (the ``ray`` extra) is
            not installed.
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
    from controllers.parallel import ray_map

    calls = [(p.with_payload(), c, env_config, keep) for p, c in tasks]
    chunks = ray_map(run_chunk, calls, address, cpus, progress)
    return [record for chunk in chunks for record in chunk]


__all__ = [
    "EpisodeResult",
    "EpisodeSpec",
    "PolicySpec",
    "SuiteConfig",
    "make_record",
    "run_chunk",
    "run_episode",
    "run_suite",
    "SPL_CELL",
    "shortest_reference_path",
]
