"""Statistics of evaluation episodes: 95 % intervals and the one summary of a set of episodes.

* :func:`wilson_interval` (binomial rates), :func:`t_interval` (Student t interval of the
  mean) and :func:`bootstrap_interval` (percentile bootstrap with a seeded generator).
* :func:`summarise`: every metric of a set of episodes (:data:`METRICS`), for
  ``carnav rollout``'s summary line as for the suite's tables; :func:`summary_table`: one
  summary per (policy, group) of the suite's records (:func:`group_keys`).

An episode is an :class:`controllers.evaluation.EpisodeResult` or a suite record (a dict
with the same fields plus ``outcome`` and ``path_ratio``); both are read by field name.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

Z95 = 1.959963984540054
"""Standard-normal quantile of 0.975."""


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

    The quantile is ``scipy.special.stdtrit``, the function behind ``scipy.stats.t.ppf``
    (equal to it bit for bit), so summaries do not import ``scipy.stats``. Empty input
    gives all NaN; a single value gives ``(value, nan, nan)``.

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
    from scipy import special  # imported here: a one-episode summary never needs it

    se = float(a.std(ddof=1)) / math.sqrt(a.size)
    q = float(special.stdtrit(a.size - 1, 0.5 + confidence / 2))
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
    "spl",
    "spl_lo",
    "spl_hi",
    "min_clearance_mean",
    "min_clearance_lo",
    "min_clearance_hi",
    "min_clearance_worst",
    "decisions_per_s",
    "decisions_per_s_lo",
    "decisions_per_s_hi",
)
"""Keys of :func:`summarise` (the columns of ``evaluation.csv`` after ``policy``, ``group``)."""


def _get(episode: Any, key: str) -> Any:
    return episode[key] if isinstance(episode, Mapping) else getattr(episode, key)


def _spl(episode: Any) -> float:
    # Records written before SPL existed have no such field.
    try:
        return float(_get(episode, "spl"))
    except (KeyError, AttributeError):
        return math.nan


def summarise(episodes: Sequence[Any], boot_seed: int = 0) -> dict[str, float]:
    """Every metric of :data:`METRICS` over a set of episodes, with 95 % intervals.

    Rates use Wilson intervals over all episodes; times to goal and path ratios use the
    successful episodes only; SPL (success weighted by path length, Anderson et al. 2018)
    averages every episode with a finite reference path, failures counting 0; clearance and
    decision rate use all episodes with a finite value (the worst clearance is ``inf`` when
    no episode came near an obstacle). The median's bootstrap uses ``default_rng(boot_seed)``.

    Args:
        episodes: :class:`~controllers.evaluation.EpisodeResult` objects or suite records
            (dicts), each with ``outcome``, ``time``, ``path_ratio``, ``min_clearance`` and
            ``decisions_per_second``.
        boot_seed: Seed of the median's bootstrap.
    """
    n = len(episodes)
    outcomes = [_get(e, "outcome") for e in episodes]
    out: dict[str, float] = {"n": float(n)}
    for name in ("success", "collision", "timeout"):
        k = sum(o == name for o in outcomes)
        lo, hi = wilson_interval(k, n)
        out[f"{name}_rate"] = k / n if n else math.nan
        out[f"{name}_lo"], out[f"{name}_hi"] = lo, hi
    ok = [e for e, o in zip(episodes, outcomes, strict=True) if o == "success"]
    times = [_get(e, "time") for e in ok]
    out["mean_time_to_goal"], out["mean_time_lo"], out["mean_time_hi"] = t_interval(times)
    med = bootstrap_interval(times, np.median, np.random.default_rng(boot_seed))
    out["median_time_to_goal"], out["median_time_lo"], out["median_time_hi"] = med
    ratios = [r for r in (_get(e, "path_ratio") for e in ok) if math.isfinite(r)]
    out["path_ratio"], out["path_ratio_lo"], out["path_ratio_hi"] = t_interval(ratios)
    spls = [x for x in (_spl(e) for e in episodes) if math.isfinite(x)]
    out["spl"], out["spl_lo"], out["spl_hi"] = t_interval(spls)
    clearances = [_get(e, "min_clearance") for e in episodes]
    m, lo, hi = t_interval([c for c in clearances if math.isfinite(c)])
    out["min_clearance_mean"], out["min_clearance_lo"], out["min_clearance_hi"] = m, lo, hi
    out["min_clearance_worst"] = float(min(clearances)) if clearances else math.nan
    rates = [r for r in (_get(e, "decisions_per_second") for e in episodes) if math.isfinite(r)]
    m, lo, hi = t_interval(rates)
    out["decisions_per_s"], out["decisions_per_s_lo"], out["decisions_per_s_hi"] = m, lo, hi
    return out


def group_keys(records: Sequence[Mapping[str, Any]]) -> list[str]:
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


def select(records: Sequence[Mapping[str, Any]], group: str) -> list[Mapping[str, Any]]:
    """The records of a summary group named as in :func:`group_keys`."""
    if group == "all":
        return list(records)
    if group == "random":
        return [r for r in records if r["group"] == "random"]
    if group.startswith("random d="):
        d = float(group.split("=", 1)[1])
        return [r for r in records if r["group"] == "random" and r["difficulty"] == d]
    return [r for r in records if r["group"] == group]


def summary_table(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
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


__all__ = [
    "METRICS",
    "Z95",
    "bootstrap_interval",
    "group_keys",
    "select",
    "summarise",
    "summary_table",
    "t_interval",
    "wilson_interval",
]
