"""Obstacles for the potential field from the observation (docs/ALGORITHMS.md §2.4 B).

Two sources, both in the body frame of the estimated car centre (x forward, y left):

* the egocentric crop (observation ``grid``): cells at or above ``round(255·τ)`` are
  obstacle cells, split into 8-connected clusters (numbered like ``scipy.ndimage.label``:
  in the raster order of their first cell; compiled, since the call overhead of scipy's on
  a 64 × 64 crop was a fifth of a decision); only cells within reach of the force
  application points are kept;
* the tracked obstacles (``obstacles``, docs/ALGORITHMS.md §2.5): a valid track *matches*
  every cluster with a cell within its radius plus one grid cell of its centre, and a
  cluster takes the velocity of its nearest matching track; tracks that match nothing,
  and moving ones in place of the clusters they match, become discs of their own.

:class:`CropObstacles` holds the constants of both; the reference policy
(:mod:`controllers.reference`) calls it once per decision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env.observation import OBSTACLE_INDEX, OBSTACLE_SLOTS


@numba.njit(cache=True)
def _root(parent: NDArray[np.int64], k: int) -> int:
    while parent[k] != k:
        parent[k] = parent[parent[k]]
        k = parent[k]
    return k


@numba.njit(cache=True)
def label8(mask: NDArray[np.bool_]) -> tuple[NDArray[np.int64], int]:
    """8-connected components of a 2-D mask: ``(labels, n)``, 0 off the mask, 1..n on it.

    Numbered in the raster order of each component's first cell, as
    ``scipy.ndimage.label`` with a 3 × 3 structure numbers them.
    """
    ny, nx = mask.shape
    lab = np.zeros((ny, nx), dtype=np.int64)
    parent = np.empty(ny * nx + 1, dtype=np.int64)
    count = 0
    for r in range(ny):
        for c in range(nx):
            if not mask[r, c]:
                continue
            best = 0
            for dr, dc in ((-1, -1), (-1, 0), (-1, 1), (0, -1)):
                rr, cc = r + dr, c + dc
                if rr < 0 or cc < 0 or cc >= nx or lab[rr, cc] == 0:
                    continue
                k = _root(parent, lab[rr, cc])
                if best == 0:
                    best = k
                elif k != best:
                    lo, hi = min(k, best), max(k, best)
                    parent[hi] = lo
                    best = lo
            if best == 0:
                count += 1
                parent[count] = count
                best = count
            lab[r, c] = best
    final = np.zeros(count + 1, dtype=np.int64)
    n = 0
    for r in range(ny):
        for c in range(nx):
            if lab[r, c]:
                k = _root(parent, lab[r, c])
                if final[k] == 0:
                    n += 1
                    final[k] = n
                lab[r, c] = final[k]
    return lab, n


@numba.njit(cache=True)
def _crop_cells(img, threshold, coords, behind, reach):  # type: ignore[no-untyped-def]
    """Body-frame centres and 0-based labels of the obstacle cells within reach."""
    mask = img >= threshold
    if not math.isnan(behind):
        for c in range(mask.shape[1]):
            if not coords[c] < behind:
                mask[:, c] = False
    lab, _ = label8(mask)
    rows, cols = np.nonzero(lab)
    out = np.empty((len(rows), 2))
    labels = np.empty(len(rows), dtype=np.int64)
    k = 0
    for i in range(len(rows)):
        x, y = coords[cols[i]], coords[rows[i]]
        if x * x + y * y <= reach * reach:
            out[k, 0], out[k, 1] = x, y
            labels[k] = lab[rows[i], cols[i]] - 1
            k += 1
    return out[:k], labels[:k]


@numba.njit(cache=True)
def _scan_clusters(points, reach, gap):  # type: ignore[no-untyped-def]
    """The points within reach and their labels along the scan (see ``scan_clusters``)."""
    out = np.empty_like(points)
    labels = np.zeros(points.shape[0], dtype=np.int64)
    k, label = 0, 0
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        if x * x + y * y <= reach * reach:
            if k > 0 and np.hypot(x - out[k - 1, 0], y - out[k - 1, 1]) > gap:
                label += 1
            out[k, 0], out[k, 1] = x, y
            labels[k] = label
            k += 1
    return out[:k], labels[:k]


@numba.njit(cache=True)
def _nearest_per_label(cells, labels, x, y, limit, n_lab):  # type: ignore[no-untyped-def]
    """Per label, the least distance ``hypot`` of its cells within ``limit`` of (x, y).

    ``inf`` for a label with no cell that near (the track does not match it).
    """
    out = np.full(n_lab, np.inf)
    for i in range(cells.shape[0]):
        d = np.hypot(cells[i, 0] - x, cells[i, 1] - y)
        k = labels[i]
        if d <= limit and d < out[k]:
            out[k] = d
    return out


@dataclass(frozen=True, eq=False)
class CropObstacles:
    """Obstacle cells of the crop and their combination with the tracked obstacles.

    Attributes:
        threshold: Obstacle byte ``round(255·τ)``.
        coords: ``(S,)`` body-frame coordinate of each crop row/column centre [m].
        reach: Cells farther than this from the car centre cannot repel [m].
        cell: Grid cell c [m].
        rho_0: Influence distance ρ_0 [m].
        a_max: Deceleration a_max of the braking distance [m/s²].
        max_speed: The car's speed limit [m/s].
        body_radius: The car's body radius r_b [m].
        half_wheelbase: ℓ/2, the axle points' distance from the centre [m].
        jacobian_step: Central-difference step h of the repulsion Jacobian [m].
        use_velocities: Clusters take the velocity of their matching track.
        track_obstacles: Unmatched and moving tracks repel as discs.
        moving_speed: A track at least this fast is moving [m/s].
    """

    threshold: int
    coords: NDArray[np.float64]
    reach: float
    cell: float
    rho_0: float
    a_max: float
    max_speed: float
    body_radius: float
    half_wheelbase: float
    jacobian_step: float
    use_velocities: bool = False
    track_obstacles: bool = False
    moving_speed: float = 0.3

    def cells(
        self, crop: NDArray, behind: float | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Obstacle cells of one crop and their cluster labels (§2.4 B).

        Args:
            crop: ``(S, S)`` or ``(1, S, S)`` crop, values ``round(255·P)``.
            behind: Keep only the cells whose centre lies behind this body x [m] (where
                the laser does not see now); ``None``: all.

        Returns:
            ``(K, 2)`` body-frame centres [m] of the obstacle cells within :attr:`reach`,
            and ``(K,)`` cluster indices (8-connectivity over the kept cells).
        """
        img = np.asarray(crop)
        img = np.ascontiguousarray(img.reshape(img.shape[-2:]))
        limit = math.nan if behind is None else float(behind)
        return _crop_cells(img, self.threshold, self.coords, limit, float(self.reach))

    def scan_clusters(
        self, points: NDArray[np.float64], gap: float
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """The scan's returns within :attr:`reach`, split into clusters along the scan.

        Consecutive returns (in beam order) belong to one cluster while they lie within
        ``gap`` of each other.

        Args:
            points: ``(K, 2)`` body-frame return points [m], in beam order.
            gap: Largest distance between neighbours of one cluster [m].

        Returns:
            ``(K', 2)`` points and ``(K',)`` cluster indices from 0.
        """
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        return _scan_clusters(pts, float(self.reach), float(gap))

    def with_tracks(
        self,
        cells: NDArray[np.float64],
        labels: NDArray[np.int64],
        obstacles: NDArray,
        radii: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """Crop clusters and tracked obstacles combined (see the module docstring).

        Tracks beyond reach (ρ_0 plus the braking distance at the closing speed, the
        track's radius, r_b, ℓ/2 and 2h) are ignored.

        Args:
            cells: ``(K, 2)`` body-frame cell centres (:meth:`cells`).
            labels: ``(K,)`` their cluster indices.
            obstacles: The observation's ``obstacles`` (flat or ``(OBSTACLE_SLOTS, 6)``).
            radii: ``(C,)`` disc radius of each cluster's cells [m]; ``None``: c/2.

        Returns:
            ``(cells, labels, radii, velocities)`` for
            :func:`controllers.potential_field.cluster_repulsion`: cells and labels
            (clusters may be missing), ``(C,)`` radius and ``(C, 2)`` v_obs per label.
        """
        cell = self.cell
        rows = np.asarray(obstacles, dtype=np.float64).reshape(OBSTACLE_SLOTS, -1)
        rows = rows[rows[:, OBSTACLE_INDEX["valid"]] > 0.5]
        n_lab = int(labels.max()) + 1 if labels.size else 0
        if radii is None:
            radii = np.full(n_lab, 0.5 * cell)
        radii = np.asarray(radii[:n_lab], dtype=np.float64)
        velocities = np.zeros((n_lab, 2))
        if rows.shape[0] == 0:  # the common case: nothing tracked near
            return cells, labels, radii, velocities
        nearest = np.full(n_lab, np.inf)
        drop = np.zeros(n_lab, dtype=bool)
        disc_cells, disc_radii, disc_velocities = [], [], []
        for x, y, vx, vy, radius, _valid in rows.tolist():
            speed = math.hypot(vx, vy)
            v_obs = (vx, vy) if self.use_velocities else (0.0, 0.0)
            dist = _nearest_per_label(cells, labels, x, y, radius + cell, n_lab)
            matched = np.flatnonzero(dist < np.inf)
            better = matched[dist[matched] < nearest[matched]]
            nearest[better] = dist[better]
            velocities[better] = v_obs
            if not self.track_obstacles:
                continue
            moving = speed >= self.moving_speed
            if moving:
                drop[matched] = True
            closing = self.max_speed + (speed if self.use_velocities else 0.0)
            reach = (
                self.rho_0
                + closing**2 / (2.0 * self.a_max)
                + radius
                + self.body_radius
                + self.half_wheelbase
                + 2.0 * self.jacobian_step
            )
            if (moving or matched.size == 0) and math.hypot(x, y) <= reach:
                disc_cells.append((x, y))
                disc_radii.append(radius)
                disc_velocities.append(v_obs)
        if drop.any():
            keep = ~drop[labels]
            cells, labels = cells[keep], labels[keep]
        if disc_cells:
            cells = np.vstack([cells, np.array(disc_cells)])
            labels = np.concatenate([labels, n_lab + np.arange(len(disc_cells))])
            radii = np.concatenate([radii, np.array(disc_radii)])
            velocities = np.vstack([velocities, np.array(disc_velocities)])
        return cells, labels, radii, velocities


__all__ = ["CropObstacles", "label8"]
