"""The paper's detection results (docs/ALGORITHMS.md §5.2 Figs. 6-7, §5.3 Fig. 10), end to end.

Ground truth here is computed from the layout's geometry and the ray caster,
independently of the perception code: boundary cells from densely sampled
obstacle outlines, visibility from noise-free beams of the scanner.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from benchmarks import detection
from benchmarks.cli import main
from carnav_env.raycast import cast_rays
from carnav_env.sensors import beam_angles, scanner_origin


def _outline(layout, step=0.002):
    pts = []
    for cx, cy, r in layout.circles:
        a = np.linspace(0.0, 2 * math.pi, int(2 * math.pi * r / step), endpoint=False)
        pts.append(np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1))
    for poly in layout.polygons:
        for p0, p1 in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            t = np.linspace(0.0, 1.0, int(np.linalg.norm(p1 - p0) / step) + 1)[:, None]
            pts.append(p0 + (p1 - p0) * t)
    return np.vstack(pts)


def _cells_of(points, spec, tol=1e-7):
    """Cells whose closed square contains each point (both cells for a point on an edge)."""
    out = np.zeros(spec.shape, bool)
    for dx in (-tol, 0.0, tol):
        for dy in (-tol, 0.0, tol):
            ix = np.floor((points[:, 0] + dx - spec.x_min) / spec.cell).astype(int)
            iy = np.floor((points[:, 1] + dy - spec.y_min) / spec.cell).astype(int)
            ok = (ix >= 0) & (ix < spec.nx) & (iy >= 0) & (iy < spec.ny)
            out[iy[ok], ix[ok]] = True
    return out


def _occupied(layout, spec):
    """Cells that overlap an obstacle with positive area."""
    x0 = spec.x_min + np.arange(spec.nx) * spec.cell
    y0 = spec.y_min + np.arange(spec.ny) * spec.cell
    gx0, gy0 = np.meshgrid(x0, y0)
    gx1, gy1 = gx0 + spec.cell, gy0 + spec.cell
    occ = np.zeros(spec.shape, bool)
    for cx, cy, r in layout.circles:
        occ |= np.hypot(np.clip(cx, gx0, gx1) - cx, np.clip(cy, gy0, gy1) - cy) < r - 1e-9
    for poly in layout.polygons:
        (px0, py0), (px1, py1) = poly.min(axis=0), poly.max(axis=0)
        assert len(poly) == 4 and np.all(np.isin(poly[:, 0], (px0, px1)))  # axis-aligned box
        occ |= (np.minimum(gx1, px1) - np.maximum(gx0, px0) > 1e-9) & (
            np.minimum(gy1, py1) - np.maximum(gy0, py0) > 1e-9
        )
    return occ


def _window(spec, pose, grid_cfg):
    cx = spec.x_min + (np.arange(spec.nx) + 0.5) * spec.cell
    cy = spec.y_min + (np.arange(spec.ny) + 0.5) * spec.cell
    gx, gy = np.meshgrid(cx - pose[0], cy - pose[1])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    off = grid_cfg.local_length / 2 if grid_cfg.placement == "forward" else 0.0
    return (np.abs(c * gx + s * gy - off) <= grid_cfg.local_length / 2) & (
        np.abs(-s * gx + c * gy) <= grid_cfg.local_width / 2
    )


def _true_returns(run):
    """Noise-free returns of every scan's beams from the true poses, with their windows."""
    cfg = run.config
    geometry = run.layout.geometry(walls=False)
    spec = run.pipeline.grid.spec
    for pose in run.poses:
        ox, oy = scanner_origin(pose, cfg.lidar)
        ang = pose[2] + beam_angles(cfg.lidar)
        r = cast_rays(ox, oy, ang, cfg.lidar.max_range, geometry)
        hit = r < cfg.lidar.max_range
        pts = np.stack([ox + r[hit] * np.cos(ang[hit]), oy + r[hit] * np.sin(ang[hit])], axis=1)
        yield pts, _window(spec, pose, cfg.grid)


def _truth(run):
    spec = run.pipeline.grid.spec
    touch = _cells_of(_outline(run.layout), spec)
    boundary = _occupied(run.layout, spec) & touch  # a face on a grid line: the inside cell
    visible = np.zeros(spec.shape, bool)
    true_cells = np.zeros(spec.shape, bool)
    for pts, win in _true_returns(run):
        cells = _cells_of(pts, spec)
        visible |= cells & win & boundary
        true_cells |= cells
    near = ndimage.binary_dilation(touch, np.ones((3, 3), bool))
    return visible, near, true_cells


def _single_spurious_cells(run, true_cells):
    spec = run.pipeline.grid.spec
    ix, iy = spec.index(run.spurious[:, 0], run.spurious[:, 1])
    ok = (ix >= 0) & (ix < spec.nx) & (iy >= 0) & (iy < spec.ny)
    count = np.zeros(spec.shape, int)
    np.add.at(count, (iy[ok], ix[ok]), 1)
    return (count == 1) & ~true_cells


@pytest.mark.parametrize("seed", [0, 1])
def test_fig7_thresholding_recovers_the_obstacles(seed):
    run = detection.paper_detection(np.random.default_rng(seed), spurious_per_scan=5)
    grid = run.pipeline.grid
    assert (grid.spec.nx, grid.spec.ny, grid.spec.cell) == (100, 100, 1.0)
    assert len(run.poses) == 8 and list(run.poses[:, 0]) == [10, 20, 30, 40, 50, 60, 70, 80]
    assert len(run.spurious) >= 35
    labelled = grid.obstacle_mask()
    visible, near, true_cells = _truth(run)
    assert visible.sum() >= 15
    # 1. every labelled cell lies within one cell of a true obstacle boundary;
    assert labelled.sum() >= 12 and not np.any(labelled & ~near)
    # 2. at least 80 % of the boundary cells visible from the path are labelled;
    assert (labelled & visible).sum() >= 0.8 * visible.sum()
    # 3. no cell hit by a single spurious return is labelled.
    spurious = _single_spurious_cells(run, true_cells)
    assert spurious.sum() >= 25
    assert not np.any(labelled & spurious)
    # Both obstacles are found, the disc on the side facing the path.
    clusters = grid.clusters()
    disc = run.layout.circles[0]
    assert any(np.hypot(*(c.centroid - disc[:2])) < disc[2] + 1.0 for c in clusters)
    box = run.layout.polygons[0].mean(axis=0)
    assert any(np.max(np.abs(c.centroid - box)) < 3.5 for c in clusters)


def test_fig7_noisy_variant_degrades_gracefully():
    run = detection.paper_detection(np.random.default_rng(3), noise=True, spurious_per_scan=5)
    labelled = run.pipeline.grid.obstacle_mask()
    visible, near, true_cells = _truth(run)
    assert not np.any(labelled & ~near)
    assert not np.any(labelled & _single_spurious_cells(run, true_cells))
    assert (labelled & visible).sum() >= 0.5 * visible.sum()
    # The estimated poses carry the simulated GNSS noise (5 cm per axis).
    err = np.hypot(*(run.estimated[:, :2] - run.poses[:, :2]).T)
    assert 0.0 < err.max() < 0.3


def test_fig10_box_cluster_centre():
    run = detection.experiment_box(np.random.default_rng(0))
    grid = run.pipeline.grid
    assert (grid.spec.nx, grid.spec.ny, grid.spec.cell) == (90, 90, 1.0)
    cfg = run.config.grid
    assert (cfg.local_length, cfg.local_width, cfg.placement) == (10.0, 5.0, "forward")
    box_centre = run.layout.polygons[0].mean(axis=0)
    assert np.allclose(box_centre, (8.0, 0.5))  # the paper reports the box at (8, 1) m
    clusters = grid.clusters()
    assert len(clusters) == 1
    assert np.max(np.abs(clusters[0].centroid - box_centre)) <= grid.spec.cell
    noisy = detection.experiment_box(np.random.default_rng(1), noise=True).pipeline.grid.clusters()
    assert len(noisy) == 1 and np.max(np.abs(noisy[0].centroid - box_centre)) <= 1.0


def test_cli_writes_the_figures(tmp_path, capsys):
    assert main(["detection", "--out-dir", str(tmp_path), "--spurious", "3"]) == 0
    for name in ("detection_fig7.png", "detection_fig10.png"):
        with Image.open(tmp_path / name) as im:
            assert im.format == "PNG" and im.size[0] > 500 and im.size[1] > 400
    out = capsys.readouterr().out
    assert "paper §5.2" in out and "experiment §5.3" in out


def test_drive_rejects_bad_spurious_count():
    with pytest.raises(ValueError, match="spurious_per_scan"):
        detection.paper_detection(np.random.default_rng(0), spurious_per_scan=-1)
