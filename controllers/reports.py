"""Reports of the evaluation suite: ``evaluation.md``, ``evaluation.csv``, ``episodes.csv``, plots.

:func:`write_outputs` writes all of them from the records of
:func:`controllers.evaluation.run_suite`; the summaries come from
:func:`controllers.statistics.summary_table`. The plots use matplotlib (Agg backend),
imported only when a plot is drawn.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from carnav_env.config import CarNavConfig
from controllers.evaluation import EpisodeSpec, SuiteConfig
from controllers.statistics import METRICS, group_keys, summary_table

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
    "shortest_path",
    "spl",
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


def format_rate(row: dict[str, Any], name: str) -> str:
    """``rate [lo, hi]`` in % of a summary row's ``name`` (``success``, …); ``–`` for NaN."""
    rate, lo, hi = row[f"{name}_rate"], row[f"{name}_lo"], row[f"{name}_hi"]
    if math.isnan(rate):
        return "–"
    return f"{100 * rate:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def format_interval(v: float, lo: float, hi: float, digits: int = 2) -> str:
    """``v [lo, hi]`` with ``digits`` decimals (``v`` alone without an interval; ``–`` for NaN)."""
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
        "path length / straight start–target distance (successful episodes); SPL = success",
        "weighted by path length (Anderson et al. 2018: S·l/max(p, l), l the shortest route of",
        "the car's centre on the ground truth inflated by half its width; mean over episodes,",
        "t interval); clearance [m] =",
        "each episode's smallest gap between the car's rectangle and any obstacle (mean over",
        "episodes, t interval; worst episode); decisions/s = policy `predict` calls per",
        "second of wall time (this machine, mean over episodes).",
        "",
    ]
    cols = (
        "| policy | group | n | success % | collision % | timeout % | mean time [s] "
        "| median time [s] | path ratio | SPL | clearance [m] | worst clear. [m] | decisions/s |"
    )
    sep = "|" + "---|" * 13

    def interval(r: dict[str, Any], value: str, bounds: str, digits: int) -> str:
        return format_interval(r[value], r[f"{bounds}_lo"], r[f"{bounds}_hi"], digits)

    def table(groups: Callable[[str], bool]) -> list[str]:
        out = [cols, sep]
        for r in rows:
            if not groups(r["group"]):
                continue
            out.append(
                f"| {r['policy']} | {r['group']} | {int(r['n'])} | {format_rate(r, 'success')} | "
                f"{format_rate(r, 'collision')} | {format_rate(r, 'timeout')} | "
                f"{interval(r, 'mean_time_to_goal', 'mean_time', 1)} | "
                f"{interval(r, 'median_time_to_goal', 'median_time', 1)} | "
                f"{interval(r, 'path_ratio', 'path_ratio', 3)} | "
                f"{interval(r, 'spl', 'spl', 3)} | "
                f"{interval(r, 'min_clearance_mean', 'min_clearance', 2)} | "
                f"{r['min_clearance_worst']:.2f} | "
                f"{interval(r, 'decisions_per_s', 'decisions_per_s', 0)} |"
            )
        return out

    lines += ["## Random suite (all difficulty levels)", ""]
    lines += table(lambda g: g == "random") + [""]
    lines += ["## Whole suite (every group)", ""]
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
                cells.append("–" if row is None else format_rate(row, "success"))
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    dynamic = set(SuiteConfig.dynamic_scenarios)
    if any(r["group"] in dynamic for r in records):
        lines += ["## Dynamic worlds (moving obstacles and targets)", ""]
        lines.append("Clearance here is to the static obstacles only; a collision with a mover")
        lines.append("counts as a collision.")
        lines.append("")
        lines += table(lambda g: g in dynamic) + [""]
    if any(r["group"] == "trap" for r in records):
        lines += ["## Trap layouts (U-pockets, off-axis wall gaps, disc curtains, corridors)", ""]
        lines += table(lambda g: g == "trap") + [""]
    fixed = dynamic | {"random", "trap"}
    paper = [r for r in records if r["group"] not in fixed]
    if paper:
        lines += ["## Paper scenarios (one episode each)", ""]
        lines.append(
            "| policy | scenario | outcome | time [s] | path ratio | SPL | clearance [m] |"
        )
        lines.append("|---|---|---|---|---|---|---|")
        for r in paper:
            lines.append(
                f"| {r['policy']} | {r['scenario']} | {r['outcome']} | {r['time']:.1f} | "
                f"{r['path_ratio']:.3f} | {r.get('spl', math.nan):.3f} | "
                f"{r['min_clearance']:.2f} |"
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


__all__ = [
    "EPISODE_COLUMNS",
    "example_indices",
    "format_interval",
    "format_rate",
    "markdown_report",
    "plot_success_by_difficulty",
    "plot_trajectories",
    "write_csv",
    "write_outputs",
]
