"""Single-target scenarios reproduce the episodes of before missions, bit for bit.

The digests below were computed on the code before the ``mission`` scenario existed
(commit cec221a) with :func:`episode_digest`; the missions work must not change a single
bit of an observation, a reward or a pose of these episodes. Regenerate them only for a
change that is meant to alter the episodes: ``python tests/test_single_target_episodes.py``.
"""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401

DIGESTS = {
    ("paper", 0): "2793a77df23dc0c383d382be34fdf0e265caa378a5b0cfca6977ae199eba867a",
    ("random", 3): "6eb59d95dec1176b43b8604c195784f92834a40d60d039855008677d5efb213e",
    ("experiment-box", 0): "f81600726ccdd0d60dd6804f674fae35f4831e20934218b687a7bda0ccb9b6a9",
    ("dynamic", 5): "3ca0a0e030e95b9ac6a3d78c09b89e37c11a0ddc1e8f64e1dee776f635f5759f",
    ("moving-target", 2): "3f4049b8962c44fd77a0748fdfd79130430d15bded549e2f535034fb0fb5e299",
}


def episode_digest(scenario: str, seed: int, steps: int = 40) -> str:
    """SHA-256 of every observation, reward, flag and pose under seeded random actions."""
    env = gym.make("CarNav-v0", scenario=scenario)
    h = hashlib.sha256()

    def add(obs, info, extra):
        for k in sorted(obs):
            h.update(np.ascontiguousarray(obs[k]).tobytes())
        h.update(np.asarray(extra, dtype=np.float64).tobytes())
        h.update(np.asarray(info["pose"], dtype=np.float64).tobytes())
        h.update(np.asarray(info["estimated_pose"], dtype=np.float64).tobytes())

    obs, info = env.reset(seed=seed)
    add(obs, info, [info["distance_to_goal"], info["sim_time"]])
    rng = np.random.default_rng(1000 + seed)
    for _ in range(steps):
        a = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
        a[0] = abs(a[0])
        obs, r, term, trunc, info = env.step(a)
        add(obs, info, [r, term, trunc, info["distance_to_goal"], info["sim_time"]])
        if term or trunc:
            break
    env.close()
    return h.hexdigest()


@pytest.mark.parametrize(("scenario", "seed"), sorted(DIGESTS))
def test_single_target_episode_is_unchanged(scenario, seed):
    assert episode_digest(scenario, seed) == DIGESTS[(scenario, seed)]


if __name__ == "__main__":
    for scenario, seed in DIGESTS:
        print(f'    ("{scenario}", {seed}): "{episode_digest(scenario, seed)}",')
