"""``carnav detection``: reproduce the paper's obstacle-detection results (ALGORITHMS §5.2–5.3).

Figs. 6–7 (§5.2): the ``paper-detection`` layout (a disc of radius 4 at (45, 60), a
6 × 4 box with its corner at (60, 38)); the robot drives along y = 50 heading east
and scans at x = 10, 20, …, 80; a 100 × 100 global grid of 1 m cells and a 30 × 30
local window centred on the robot; 181 beams at 1°. Each scan goes through the
full perception chain (simulated GNSS + IMU + laser → :class:`PerceptionPipeline`,
the code the vehicle runs). Optional range/GNSS/IMU noise and injected spurious
returns test the thresholding.

Fig. 10 (§5.3): the ``experiment-box`` layout (a 0.6 m box centred at (8, 0.5)); a
90 × 90 grid of 1 m cells, a local window 10 cells ahead × 5 across (``forward``);
the cart moves along y = 0 from x = 0 to 6 m in 0.5 m steps, stopping short of the box.

Thresholds: with only eight poses 10 m apart, each cell is in the 30 m window for
at most three scans and in the forward field of view for one or two, so the default
evidence rule of ALGORITHMS §2.3 (``seen ≥ N_min = 3`` scans) can never be met. The
runs therefore require evidence in *returns* instead (``min_seen = 1``,
``min_returns = 2``: the paper's per-return occurrence count): a cell hit by a
single spurious return has P = 0 by construction, while a boundary cell hit by two
or more beams gets P = hits/seen (per scan, §2.3) ≥ τ = 0.5 unless it was also
seen empty. Counting per beam instead (hits/seen over beams) dilutes the cells
that an obstacle only partly covers and labels too few of them.

Example::

    carnav detection --out-dir docs --noise --spurious 20
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from benchmarks.options import add_dataclass_arguments, options_from_args
from carnav_env.config import CarNavConfig, GnssConfig, GridConfig, ImuConfig, LidarConfig
from carnav_env.perception import GridSpec, PerceptionPipeline
from carnav_env.scenarios import Layout, make_scenario
from carnav_env.sensors import beam_angles, gnss_fix, imu_attitude, lidar_scan, scanner_origin
from carnav_env.validate import integer

PAPER_GRID = GridSpec(x_min=0.0, y_min=0.0, cell=1.0, nx=100, ny=100)
"""Global grid of the §5.2 simulation: 100 × 100 cells of 1 m, origin at (0, 0)."""
PAPER_POSES_X: tuple[float, ...] = tuple(float(x) for x in range(10, 81, 10))
"""x of the eight §5.2 scan poses (y = 50, heading 0)."""
PAPER_LINE_Y = 50.0
"""y of the §5.2 robot line [m]."""

EXPERIMENT_GRID = GridSpec(x_min=-5.0, y_min=-45.0, cell=1.0, nx=90, ny=90)
"""Global grid of the §5.3 experiment: 90 × 90 cells of 1 m around the route."""
EXPERIMENT_POSES_X: tuple[float, ...] = tuple(0.5 * k for k in range(13))
"""x of the cart's scan poses along y = 0 (0 … 6 m; the box face is at x = 7.7 m)."""


def detection_config(
    local_length: float,
    local_width: float,
    placement: str,
    noise: bool = False,
) -> CarNavConfig:
    """The detection runs' config: 1 m cells, ``seen`` normalisation, evidence in returns.

    Args:
        local_length: Local window length along the heading [m].
        local_width: Local window width [m].
        placement: ``centred`` or ``forward``.
        noise: Add 3 cm range noise, 5 cm GNSS noise and 0.1° attitude noise.
    """
    grid = GridConfig(
        cell=1.0,
        margin=0.0,
        local_length=local_length,
        local_width=local_width,
        placement=placement,  # type: ignore[arg-type]
        normalisation="seen",
        min_seen=1,
        min_returns=2,
        threshold=0.5,
    )
    return CarNavConfig(
        lidar=LidarConfig(n_beams=181, range_noise_std=0.03 if noise else 0.0),
        gnss=GnssConfig(noise_std=0.05 if noise else 0.0),
        imu=ImuConfig(noise_std=math.radians(0.1) if noise else 0.0),
        grid=grid,
    )


@dataclass
class DetectionRun:
    """Everything one detection run produced (for plots and tests)."""

    layout: Layout
    config: CarNavConfig
    pipeline: PerceptionPipeline
    poses: NDArray[np.float64]
    """``(n, 3)`` true car-centre poses of the scans."""
    estimated: NDArray[np.float64]
    """``(n, 3)`` poses estimated from GNSS + IMU."""
    points: list[NDArray[np.float64]] = field(default_factory=list)
    """World points of each scan's valid returns (as perception mapped them)."""
    spurious: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    """``(m, 2)`` true world positions of the injected spurious returns."""


def drive(
    layout: Layout,
    config: CarNavConfig,
    spec: GridSpec,
    poses: NDArray[np.float64],
    rng: np.random.Generator,
    spurious_per_scan: int = 0,
) -> DetectionRun:
    """Scan at each pose and feed the perception pipeline, as the vehicle would.

    Spurious returns replace the range of ``spurious_per_scan`` random beams per
    scan by a false echo 2–20 m from the scanner and at least 3 m short of the
    true one, each at least two cells (Chebyshev) from every other spurious
    return of the run, so that each is alone in its cell even after pose noise.

    Args:
        layout: Obstacles (no walls).
        config: Sensors and grid settings.
        spec: Global grid geometry.
        poses: ``(n, 3)`` car-centre poses (x, y, θ) of the scans.
        rng: Random generator for noise and spurious returns.
        spurious_per_scan: Number of spurious returns injected into each scan.
    """
    if spurious_per_scan < 0 or spurious_per_scan > config.lidar.n_beams:
        raise ValueError(f"spurious_per_scan={spurious_per_scan!r} must be in [0, n_beams]")
    pipeline = PerceptionPipeline(config, spec)
    geometry = layout.geometry(walls=False)
    angles = beam_angles(config.lidar)
    state = None
    estimated, clouds, fakes = [], [], []
    used: set[tuple[int, int]] = set()
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    for k, pose in enumerate(poses):
        ranges = lidar_scan(pose, geometry, config.lidar, rng).astype(np.float64)
        if spurious_per_scan:
            ox, oy = scanner_origin(pose, config.lidar)
            done, tries = 0, 0
            while done < spurious_per_scan and tries < 20 * spurious_per_scan:
                tries += 1
                b = int(rng.integers(ranges.shape[0]))
                hi = min(float(ranges[b]) - 3.0, 20.0)
                if hi <= 2.0:
                    continue
                r = rng.uniform(2.0, hi)
                a = pose[2] + angles[b]
                fx, fy = ox + r * math.cos(a), oy + r * math.sin(a)
                cell = (int(spec.index(fx, fy)[0]), int(spec.index(fx, fy)[1]))
                if any((cell[0] + i, cell[1] + j) in used for i in (-1, 0, 1) for j in (-1, 0, 1)):
                    continue
                used.add(cell)
                ranges[b] = r
                fakes.append((fx, fy))
                done += 1
        fix, state = gnss_fix(pose, config.gnss, state, float(k), rng)
        attitude = imu_attitude(pose, config.imu, rng)
        result = pipeline.step(ranges, fix, attitude)
        estimated.append(result.pose)
        clouds.append(result.points)
    return DetectionRun(
        layout,
        config,
        pipeline,
        poses,
        np.array(estimated),
        clouds,
        np.array(fakes, dtype=np.float64).reshape(-1, 2),
    )


def paper_detection(
    rng: np.random.Generator, noise: bool = False, spurious_per_scan: int = 0
) -> DetectionRun:
    """The §5.2 run (paper Figs. 6–7)."""
    layout = make_scenario("paper-detection").sample(rng)
    poses = np.array([(x, PAPER_LINE_Y, 0.0) for x in PAPER_POSES_X])
    cfg = detection_config(30.0, 30.0, "centred", noise)
    return drive(layout, cfg, PAPER_GRID, poses, rng, spurious_per_scan)


def experiment_box(rng: np.random.Generator, noise: bool = False) -> DetectionRun:
    """The §5.3 run (paper Fig. 10)."""
    layout = make_scenario("experiment-box").sample(rng)
    poses = np.array([(x, 0.0, 0.0) for x in EXPERIMENT_POSES_X])
    cfg = detection_config(10.0, 5.0, "forward", noise)
    return drive(layout, cfg, EXPERIMENT_GRID, poses, rng)


def _draw_obstacles(ax, layout: Layout) -> None:
    import matplotlib.patches as mpatches

    for cx, cy, r in layout.circles:
        ax.add_patch(mpatches.Circle((cx, cy), r, fill=False, ec="cyan", lw=1.2))
    for poly in layout.polygons:
        ax.add_patch(mpatches.Polygon(poly, closed=True, fill=False, ec="cyan", lw=1.2))


def _show_map(ax, grid_p: NDArray, spec: GridSpec, title: str):
    extent = (spec.x_min, spec.x_max, spec.y_min, spec.y_max)
    im = ax.imshow(grid_p, origin="lower", extent=extent, cmap="viridis", vmin=0.0, vmax=1.0)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    return im


def _labelled_overlay(ax, mask: NDArray, spec: GridSpec) -> None:
    iy, ix = np.nonzero(mask)
    cx, cy = spec.centre(ix, iy)
    ax.scatter(cx, cy, s=6, marker="s", facecolors="none", edgecolors="red", linewidths=0.6)


def plot_paper(run: DetectionRun, path: Path) -> None:
    """Fig. 6–7 style PNG: occurrence counts and probability map with labelled cells."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = run.pipeline.grid
    spec = grid.spec
    fig, axes = plt.subplots(1, 2, figsize=(11, 5), constrained_layout=True)
    ax = axes[0]
    extent = (spec.x_min, spec.x_max, spec.y_min, spec.y_max)
    im0 = ax.imshow(grid.returns, origin="lower", extent=extent, cmap="magma")
    ax.set_title("occurrence count (returns per cell), Fig. 6", fontsize=9)
    fig.colorbar(im0, ax=ax, shrink=0.8)
    im1 = _show_map(
        axes[1], grid.probability(), spec, "probability of occurrence hits/seen, Fig. 7"
    )
    fig.colorbar(im1, ax=axes[1], shrink=0.8)
    _labelled_overlay(axes[1], grid.obstacle_mask(), spec)
    for ax in axes:
        _draw_obstacles(ax, run.layout)
        ax.plot(run.poses[:, 0], run.poses[:, 1], "w^", ms=4)
        if len(run.spurious):
            ax.plot(run.spurious[:, 0], run.spurious[:, 1], "x", color="orange", ms=3)
        ax.set_xlim(0, 100)
        ax.set_ylim(25, 75)
    fig.suptitle("Obstacle detection along y = 50 (scans at x = 10…80; red: labelled cells)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_experiment(run: DetectionRun, path: Path) -> None:
    """Fig. 10 style PNG: first and overlaid point clouds, local and global grids."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = run.pipeline.grid
    spec = grid.spec
    fig, axes = plt.subplots(2, 2, figsize=(10, 8), constrained_layout=True)
    ax = axes[0, 0]
    ax.plot(run.points[0][:, 0], run.points[0][:, 1], ".", ms=3)
    ax.set_title("point cloud at the first scan", fontsize=9)
    ax = axes[0, 1]
    for pts in run.points:
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=2)
    ax.set_title("overlaid point clouds as the cart moves", fontsize=9)
    for ax in axes[0]:
        _draw_obstacles(ax, run.layout)
        ax.plot(run.poses[:, 0], run.poses[:, 1], "k^", ms=3)
        ax.set_aspect("equal")
        ax.set_xlim(-2, 14)
        ax.set_ylim(-6, 6)
    ax = axes[1, 0]
    local = grid.local_view(run.estimated[-1])
    ax.imshow(local, origin="lower", cmap="viridis", vmin=0, vmax=1)
    ax.set_title("local grid at the final time (columns ahead, rows left)", fontsize=9)
    ax.set_xlabel("cells ahead")
    ax.set_ylabel("cells to the left (row 0 = rightmost)")
    im = _show_map(axes[1, 1], grid.probability(), spec, "global grid at the final time")
    _labelled_overlay(axes[1, 1], grid.obstacle_mask(), spec)
    _draw_obstacles(axes[1, 1], run.layout)
    axes[1, 1].set_xlim(-5, 20)
    axes[1, 1].set_ylim(-8, 8)
    fig.colorbar(im, ax=axes[1, 1], shrink=0.8)
    clusters = grid.clusters()
    for c in clusters:
        axes[1, 1].plot(*c.centroid, "r+", ms=10)
    fig.suptitle("Box detection (ALGORITHMS §5.3, paper Fig. 10)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


@dataclass(frozen=True)
class DetectionOptions:
    """Options of ``carnav detection``."""

    which: Literal["paper", "experiment", "both"] = "both"
    """Which run: paper (Figs. 6-7), experiment (Fig. 10) or both."""
    out_dir: str = "docs"
    """Folder for the PNGs."""
    seed: int = 0
    """Seed of the noise and spurious returns."""
    noise: bool = False
    """Add range, GNSS and attitude noise."""
    spurious: int = 0
    """Spurious returns injected per scan (paper run)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        integer(o, "seed", self.seed, 0)
        integer(o, "spurious", self.spurious, 0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``detection`` options."""
    add_dataclass_arguments(parser, DetectionOptions)


def run(cli_args: argparse.Namespace) -> int:
    """Run the requested detection reproductions, print a summary, save PNGs."""
    args: DetectionOptions = options_from_args(DetectionOptions, cli_args)
    out = Path(args.out_dir)
    rng = np.random.default_rng(args.seed)
    if args.which in ("paper", "both"):
        r = paper_detection(rng, noise=args.noise, spurious_per_scan=args.spurious)
        grid = r.pipeline.grid
        path = out / "detection_fig7.png"
        plot_paper(r, path)
        print(
            f"paper §5.2: {int(grid.obstacle_mask().sum())} labelled cells in "
            f"{len(grid.clusters())} clusters, {len(r.spurious)} spurious returns -> {path}"
        )
    if args.which in ("experiment", "both"):
        r = experiment_box(rng, noise=args.noise)
        grid = r.pipeline.grid
        path = out / "detection_fig10.png"
        plot_experiment(r, path)
        box = r.layout.polygons[0].mean(axis=0)
        for c in grid.clusters():
            print(
                f"experiment §5.3: cluster of {len(c.cells)} cells centred at "
                f"({c.centroid[0]:.2f}, {c.centroid[1]:.2f}) m; box centre "
                f"({box[0]:.2f}, {box[1]:.2f}) m -> {path}"
            )
    return 0
