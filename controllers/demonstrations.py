"""Expert demonstrations: seeded rollouts labelled by a classical policy, saved as ``.npz``.

Behaviour cloning and DAgger (:mod:`controllers.imitation`) learn from pairs
(learner observation, expert action). :func:`collect` drives episodes in which, at every
step, the expert (a registered policy, e.g. ``potential-field``) is asked for its action on
the *full* observation of the env step (so it may read keys the learner never sees, such
as a global map), while the stored observation holds only the learner's keys. The action
executed is the expert's with probability β and the learner's otherwise (DAgger's
mixture, Ross et al. 2011); the stored label is always the expert's.

**Seeds.** Episode ``i`` of a dataset with seed ``s`` resets with
:func:`episode_seed` ``= 1_000_000·(s + 1) + i``, disjoint from the evaluation suite's
seeds (100000–100199 and the paper/dynamic ones below 1,000,000) and from training's
streams (0–7). Its β draws come from ``default_rng([s, i])``. So an episode depends only on
(config, i, learner) and the dataset is the same whether it was collected here or over Ray
workers (:func:`controllers.parallel.ray_map`), in any chunking.

**File format** (:meth:`Demonstrations.save`): one ``.npz`` (``numpy.savez_compressed``)
with, per step (``N`` rows, episode after episode, steps in order):

* ``obs_<key>``: the learner's observation ``key`` (``obs_grid`` uint8 ``(N, 1, S, S)``,
  ``obs_scan`` float32 ``(N, beams)``, ``obs_state`` float32 ``(N, 10)``);
* ``action``: float32 ``(N, 2)``, the expert's action in [−1, 1]² (the label);
* ``reward``: float32 ``(N,)``, the env reward of the step taken;
* ``episode``: int32 ``(N,)``, the row's episode (index into the per-episode arrays);
* ``expert_acted``: bool ``(N,)``, whether the expert's action was the one executed;

and per episode (``E`` rows): ``episode_index`` (``i`` above), ``episode_seed``,
``episode_round`` (DAgger round), ``episode_beta``, ``episode_reached``,
``episode_collision``, ``episode_steps``. The JSON next to it
(:func:`dataset_sidecar`, ``demos.npz`` → ``demos.json``) holds the producing
:class:`RolloutSpec` (expert, env id and full ``CarNavConfig``, scenario and options,
seed), the format version and the package versions.
"""

from __future__ import annotations

import json
import platform
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import carnav_env
from carnav_env.config import CarNavConfig, from_dict
from carnav_env.validate import check, in_range, integer
from controllers.registry import (
    MAP_POLICIES,
    make_policy,
    policy_env_config,
    registered_env_config,
)
from controllers.rl_config import json_default

FORMAT_VERSION = 1
"""Version of the ``.npz`` layout described in the module docstring."""


def episode_seed(seed: int, index: int) -> int:
    """Reset seed of episode ``index`` of a dataset seeded ``seed`` (module docstring)."""
    return 1_000_000 * (int(seed) + 1) + int(index)


def dataset_sidecar(path: str | Path) -> Path:
    """The JSON written next to a dataset: ``demos.npz`` → ``demos.json``."""
    return Path(path).with_suffix(".json")


@dataclass(frozen=True)
class RolloutSpec:
    """What one collection run draws: env, scenario, expert, learner keys, seed."""

    expert: str = "potential-field"
    """Registered policy name of the expert."""
    learner_keys: tuple[str, ...] = ("grid", "scan", "state")
    """Observation keys stored (the learner's)."""
    env_id: str = "CarNav-fast-v0"
    """Registered env id."""
    env_config: CarNavConfig | None = None
    """Env settings (the env id's registered ones if omitted). The episodes run on them
    with the keys the expert reads switched on (:meth:`expert_env_config`: the map window
    for ``potential-field-global``); the learner's keys are the same either way."""
    scenario: str = "random"
    """Scenario name."""
    scenario_options: tuple[tuple[str, Any], ...] = ()
    """Scenario settings (``random`` with ``max_difficulty``: not ``difficulty``)."""
    max_difficulty: float | None = 1.0
    """``random``: draw each episode's difficulty from U(0, this); ``None``: the
    options' fixed difficulty."""
    trap_fraction: float = 0.0
    """``random`` with ``max_difficulty``: share of ``trap`` layouts instead
    (:class:`controllers.curriculum.CurriculumScenario`)."""
    seed: int = 0
    """Dataset seed (:func:`episode_seed`)."""
    keep_expert_failures: bool = False
    """Keep expert-driven (β = 1) episodes that did not reach the goal."""
    torch_threads: int = 1
    """torch threads of a worker that runs a learner."""
    learner_payload: tuple[tuple[str, bytes], ...] = field(default=(), repr=False)
    """The learner's model zip and sidecar (name, bytes), for β < 1."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        check(len(self.learner_keys) > 0, o, "learner_keys", self.learner_keys, "is empty")
        ids = [k for k in gym.registry if k.startswith("CarNav")]
        check(self.env_id in gym.registry, o, "env_id", self.env_id, f"known: {ids}")
        make_policy(self.expert, self.expert_env_config())  # names an unknown expert clearly
        integer(o, "seed", self.seed, 0)
        if self.max_difficulty is not None:
            check(
                self.scenario == "random",
                o,
                "max_difficulty",
                self.max_difficulty,
                f"applies to scenario 'random' only, got {self.scenario!r}",
            )
            in_range(o, "max_difficulty", self.max_difficulty, 0.0, 1.0)
        in_range(o, "trap_fraction", self.trap_fraction, 0.0, 1.0)
        check(
            self.trap_fraction == 0.0 or self.max_difficulty is not None,
            o,
            "trap_fraction",
            self.trap_fraction,
            "applies to scenario 'random' with max_difficulty only",
        )

    def expert_env_config(self) -> CarNavConfig | None:
        """``env_config`` (the env id's registered one if omitted) with the expert's keys on.

        ``None`` (the registered config, unchanged) for an expert that reads no extra key,
        so its episodes are the ones it always ran (``policy_env_config``).
        """
        if self.expert not in MAP_POLICIES:
            return self.env_config
        base = self.env_config or registered_env_config(self.env_id)
        return policy_env_config(self.expert, base)

    def make_env(self) -> gym.Env:
        """The unfiltered env the episodes run on (the expert sees every key)."""
        kw: dict[str, Any] = {}
        config = self.expert_env_config()
        if config is not None:
            kw["config"] = config
        options = dict(self.scenario_options)
        if self.max_difficulty is not None:
            from controllers.curriculum import CurriculumScenario

            kw["scenario"] = CurriculumScenario(self.max_difficulty, options, self.trap_fraction)
        else:
            kw["scenario"] = self.scenario
            if options:
                kw["scenario_options"] = options
        return gym.make(self.env_id, **kw)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings (without the learner payload)."""
        d = asdict(self)
        d.pop("learner_payload")
        d["learner_keys"] = list(self.learner_keys)
        d["scenario_options"] = dict(self.scenario_options)
        return d


@dataclass
class Demonstrations:
    """A dataset of (learner observation, expert action) pairs; see the module docstring."""

    obs: dict[str, NDArray[Any]]
    action: NDArray[np.float32]
    reward: NDArray[np.float32]
    episode: NDArray[np.int32]
    expert_acted: NDArray[np.bool_]
    episodes: dict[str, NDArray[Any]]
    """Per-episode arrays, keys without the ``episode_`` prefix: ``index``, ``seed``,
    ``round``, ``beta``, ``reached``, ``collision``, ``steps``."""
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.action.shape[0])

    @property
    def n_episodes(self) -> int:
        """Number of episodes."""
        return int(self.episodes["index"].shape[0])

    def returns(self, gamma: float) -> NDArray[np.float32]:
        """Discounted return from each row to its episode's end (the critic's BC target)."""
        out = np.zeros(len(self), dtype=np.float64)
        acc = 0.0
        for t in range(len(self) - 1, -1, -1):
            if t == len(self) - 1 or self.episode[t + 1] != self.episode[t]:
                acc = 0.0
            acc = float(self.reward[t]) + gamma * acc
            out[t] = acc
        return out.astype(np.float32)

    @staticmethod
    def concatenate(parts: Sequence[Demonstrations]) -> Demonstrations:
        """The parts one after the other (episode numbers renumbered; meta of the first)."""
        parts = [p for p in parts if p.n_episodes > 0] or list(parts[:1])
        offsets = np.cumsum([0] + [p.n_episodes for p in parts[:-1]])
        return Demonstrations(
            obs={k: np.concatenate([p.obs[k] for p in parts]) for k in parts[0].obs},
            action=np.concatenate([p.action for p in parts]),
            reward=np.concatenate([p.reward for p in parts]),
            episode=np.concatenate(
                [p.episode + np.int32(o) for p, o in zip(parts, offsets, strict=True)]
            ).astype(np.int32),
            expert_acted=np.concatenate([p.expert_acted for p in parts]),
            episodes={k: np.concatenate([p.episodes[k] for p in parts]) for k in parts[0].episodes},
            meta=dict(parts[0].meta),
        )

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (``.npz``) and its JSON sidecar; returns the ``.npz`` path."""
        p = Path(path)
        if p.suffix != ".npz":
            raise ValueError(f"dataset path {str(p)!r} must end in .npz")
        arrays = {f"obs_{k}": v for k, v in self.obs.items()}
        arrays |= {"action": self.action, "reward": self.reward, "episode": self.episode}
        arrays["expert_acted"] = self.expert_acted
        arrays |= {f"episode_{k}": v for k, v in self.episodes.items()}
        np.savez_compressed(p, **arrays)
        meta = {"format_version": FORMAT_VERSION, "rows": len(self), **self.meta}
        meta["episodes"] = self.n_episodes
        dataset_sidecar(p).write_text(json.dumps(meta, indent=2, default=json_default))
        return p

    @staticmethod
    def load(path: str | Path) -> Demonstrations:
        """Read a dataset written by :meth:`save`.

        Raises:
            ValueError: for a missing file or one that is not such a dataset.
        """
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"no dataset file at {str(p)!r}")
        side = dataset_sidecar(p)
        meta = json.loads(side.read_text()) if side.is_file() else {}
        try:
            with np.load(p) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError) as exc:
            raise ValueError(f"{str(p)!r} is not a demonstrations .npz ({exc})") from None
        needed = {"action", "reward", "episode", "expert_acted", "episode_index"}
        missing = sorted(needed - set(arrays))
        if missing:
            raise ValueError(f"{str(p)!r} is not a demonstrations .npz: it lacks {missing}")
        return Demonstrations(
            obs={k[4:]: v for k, v in arrays.items() if k.startswith("obs_")},
            action=arrays["action"],
            reward=arrays["reward"],
            episode=arrays["episode"],
            expert_acted=arrays["expert_acted"],
            episodes={k[8:]: v for k, v in arrays.items() if k.startswith("episode_")},
            meta=meta,
        )


def _learner_policy(spec: RolloutSpec, env_config: CarNavConfig, tmp: list[str]) -> Any:
    if not spec.learner_payload:
        return None
    import torch

    torch.set_num_threads(spec.torch_threads)
    tmp.append(tempfile.mkdtemp(prefix="carnav-dagger-"))
    for name, data in spec.learner_payload:
        (Path(tmp[0]) / name).write_bytes(data)
    return make_policy(str(Path(tmp[0]) / spec.learner_payload[0][0]), env_config)


def collect_chunk(
    spec: RolloutSpec, indices: Sequence[int], beta: float, round_index: int = 0
) -> Demonstrations:
    """Run the episodes ``indices`` of ``spec`` (one Ray task, or all of them here).

    Args:
        spec: The collection settings (with ``learner_payload`` when ``beta`` < 1).
        indices: Episode indices (their seeds: :func:`episode_seed`).
        beta: Probability that the expert's action is executed at each step.
        round_index: DAgger round, recorded per episode.

    Raises:
        ValueError: if ``beta`` < 1 and no learner was given.
    """
    in_range("collect_chunk", "beta", beta, 0.0, 1.0)
    check(
        beta == 1.0 or bool(spec.learner_payload),
        "collect_chunk",
        "beta",
        beta,
        "< 1 needs a learner (RolloutSpec.learner_payload)",
    )
    env = spec.make_env()
    cfg = env.unwrapped.config
    expert = make_policy(spec.expert, cfg)
    tmp: list[str] = []
    parts: list[Demonstrations] = []
    try:
        learner = _learner_policy(spec, cfg, tmp)
        for i in indices:
            part = _episode(env, expert, learner, spec, int(i), beta, round_index)
            if part is not None:
                parts.append(part)
    finally:
        env.close()
        for d in tmp:
            for f in Path(d).iterdir():
                f.unlink()
            Path(d).rmdir()
    if not parts:
        return _empty(spec, env.observation_space)
    return Demonstrations.concatenate(parts)


def _episode(
    env: gym.Env,
    expert: Any,
    learner: Any,
    spec: RolloutSpec,
    index: int,
    beta: float,
    round_index: int,
) -> Demonstrations | None:
    seed = episode_seed(spec.seed, index)
    rng = np.random.default_rng([spec.seed, index])
    obs, _ = env.reset(seed=seed)
    e_state = l_state = None
    start = np.array([True])
    rows: dict[str, list[Any]] = {k: [] for k in spec.learner_keys}
    actions, rewards, acted = [], [], []
    while True:
        label, e_state = expert.predict(obs, e_state, start, True)
        label = np.clip(np.asarray(label, dtype=np.float32), -1.0, 1.0)
        use_expert = beta >= 1.0 or rng.random() < beta
        if use_expert:
            action = label
            if learner is not None:  # keep the learner's memory in step (stateless: no-op)
                _, l_state = learner.predict(obs, l_state, start, True)
        else:
            action, l_state = learner.predict(obs, l_state, start, True)
        start = np.array([False])
        for k in spec.learner_keys:
            rows[k].append(np.asarray(obs[k]).copy())
        actions.append(label)
        acted.append(use_expert)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        if terminated or truncated:
            break
    reached, collision = bool(info["goal_reached"]), bool(info["collision"])
    if beta >= 1.0 and not reached and not spec.keep_expert_failures:
        return None
    n = len(actions)
    return Demonstrations(
        obs={k: np.stack(v) for k, v in rows.items()},
        action=np.stack(actions).astype(np.float32),
        reward=np.asarray(rewards, dtype=np.float32),
        episode=np.zeros(n, dtype=np.int32),
        expert_acted=np.asarray(acted, dtype=bool),
        episodes={
            "index": np.array([index], dtype=np.int64),
            "seed": np.array([seed], dtype=np.int64),
            "round": np.array([round_index], dtype=np.int32),
            "beta": np.array([beta], dtype=np.float32),
            "reached": np.array([reached]),
            "collision": np.array([collision]),
            "steps": np.array([n], dtype=np.int32),
        },
    )


def _empty(spec: RolloutSpec, space: gym.spaces.Dict) -> Demonstrations:
    return Demonstrations(
        obs={k: np.zeros((0, *space[k].shape), dtype=space[k].dtype) for k in spec.learner_keys},
        action=np.zeros((0, 2), dtype=np.float32),
        reward=np.zeros(0, dtype=np.float32),
        episode=np.zeros(0, dtype=np.int32),
        expert_acted=np.zeros(0, dtype=bool),
        episodes={
            "index": np.zeros(0, dtype=np.int64),
            "seed": np.zeros(0, dtype=np.int64),
            "round": np.zeros(0, dtype=np.int32),
            "beta": np.zeros(0, dtype=np.float32),
            "reached": np.zeros(0, dtype=bool),
            "collision": np.zeros(0, dtype=bool),
            "steps": np.zeros(0, dtype=np.int32),
        },
    )


def collect(
    spec: RolloutSpec,
    indices: Sequence[int],
    beta: float = 1.0,
    round_index: int = 0,
    ray_address: str | None = None,
    ray_cpus: int | None = None,
    chunk_size: int = 10,
    progress: bool = True,
) -> Demonstrations:
    """Collect episodes ``indices`` here or over Ray tasks; the same dataset either way.

    Args:
        spec: Collection settings.
        indices: Episode indices.
        beta: Per-step probability that the expert acts (1: pure expert data).
        round_index: DAgger round, recorded per episode.
        ray_address: ``None`` to run here, ``local`` or a cluster address for Ray.
        ray_cpus: CPUs of a ``local`` Ray.
        chunk_size: Episodes per task.
        progress: Show a progress bar.
    """
    integer("collect", "chunk_size", chunk_size, 1)
    chunks = [list(indices[i : i + chunk_size]) for i in range(0, len(indices), chunk_size)]
    if ray_address is None:
        from tqdm import tqdm

        parts = []
        for c in tqdm(chunks, unit="chunk", disable=not progress, desc=f"rollouts β={beta:.2f}"):
            parts.append(collect_chunk(spec, c, beta, round_index))
    else:
        from controllers.parallel import ray_map

        calls = [(spec, c, beta, round_index) for c in chunks]
        parts = ray_map(collect_chunk, calls, ray_address, ray_cpus, progress, "rollouts")
    demos = Demonstrations.concatenate(parts)
    env = spec.make_env()
    used = asdict(env.unwrapped.config)
    env.close()
    demos.meta = {"rollout_spec": spec.to_dict(), "env_config": used, "versions": _versions()}
    return demos


def spec_from_dict(data: dict[str, Any]) -> RolloutSpec:
    """Inverse of :meth:`RolloutSpec.to_dict` (the sidecar's ``rollout_spec``)."""
    d = dict(data)
    if d.get("env_config") is not None:
        d["env_config"] = from_dict(CarNavConfig, d["env_config"])
    d["learner_keys"] = tuple(d["learner_keys"])
    d["scenario_options"] = tuple(sorted(d.get("scenario_options", {}).items()))
    return RolloutSpec(**d)


def _versions() -> dict[str, str]:
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "carnav": carnav_env.__version__,
    }


__all__ = [
    "FORMAT_VERSION",
    "Demonstrations",
    "RolloutSpec",
    "collect",
    "collect_chunk",
    "dataset_sidecar",
    "episode_seed",
    "spec_from_dict",
]
