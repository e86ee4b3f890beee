"""The learning curve of a training run: ``progress.csv`` drawn as ``progress.png``.

:class:`controllers.callbacks.ProgressCallback` writes one ``progress.csv`` row per rollout
(at most every 2,048 steps): steps, learning wall time, curriculum level, the goal rate of
the last 100 stochastic episodes, and the mean episode reward and length.
:func:`plot_training_progress` draws the goal rate and level, and the mean reward, against
the steps. matplotlib (Agg) is imported only here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

PROGRESS_COLUMNS = ("timesteps", "elapsed_s", "level", "success_rate", "ep_rew_mean", "ep_len_mean")
"""Columns of ``progress.csv``, in order."""


def read_progress(csv_path: Path) -> dict[str, np.ndarray]:
    """The columns of a ``progress.csv`` (NaN where a value was not yet known).

    Raises:
        ValueError: for a file whose header is not :data:`PROGRESS_COLUMNS`, or a row that
            is not six numbers.
    """
    with Path(csv_path).open() as fh:
        header = tuple(fh.readline().strip().split(","))
        if header != PROGRESS_COLUMNS:
            raise ValueError(f"{str(csv_path)!r}: header {header} is not {PROGRESS_COLUMNS}")
        rows = [line for line in fh if line.strip()]
    data = np.zeros((0, len(PROGRESS_COLUMNS)))
    if rows:
        try:
            data = np.loadtxt(rows, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise ValueError(f"{str(csv_path)!r}: {exc}") from None
        if data.shape[1] != len(PROGRESS_COLUMNS):
            raise ValueError(f"{str(csv_path)!r}: rows of {data.shape[1]} values, not 6")
    return {name: data[:, i] for i, name in enumerate(PROGRESS_COLUMNS)}


def plot_training_progress(csv_path: Path, png_path: Path, title: str = "") -> bool:
    """Draw ``csv_path``'s learning curve into ``png_path``; False if it has no rows."""
    cols = read_progress(csv_path)
    steps = cols["timesteps"]
    if steps.size == 0:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5.5), dpi=100, sharex=True)
    top.plot(steps, 100 * cols["success_rate"], label="goal rate, last 100 episodes [%]")
    if np.isfinite(cols["level"]).any():
        top.plot(steps, 100 * cols["level"], "--", label="curriculum level [% of max]")
    top.set_ylim(-3, 103)
    top.set_ylabel("%")
    top.legend(loc="lower right", fontsize=8)
    top.grid(alpha=0.3)
    bottom.plot(steps, cols["ep_rew_mean"], color="tab:green")
    bottom.set_ylabel("mean episode reward")
    minutes = cols["elapsed_s"][-1] / 60.0
    bottom.set_xlabel(f"env steps ({int(steps[-1]):,} in {minutes:.1f} min of learning)")
    bottom.grid(alpha=0.3)
    fig.suptitle(title or Path(csv_path).parent.name, fontsize=10)
    fig.tight_layout()
    fig.savefig(png_path)
    plt.close(fig)
    return True


__all__ = ["PROGRESS_COLUMNS", "plot_training_progress", "read_progress"]
