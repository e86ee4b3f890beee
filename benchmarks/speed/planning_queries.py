"""The planning queries of :mod:`benchmarks.speed.planning_methods` (docs/ALGORITHMS.md §6.7).

A query is one start pose and one goal on one impassable-cell mask, in the frame of the
mask's lower-left corner (row = +y, column = +x, as the observation's ``map``). Every
method of the comparison solves the same queries. Two sources:

* :func:`ground_truth_queries`: the ``random`` and ``trap`` layouts' ground truth,
  rasterised as for SPL (:func:`carnav_env.layout_routes.clearance_field`, cells whose
  centre lies within half the car's width of an obstacle are impassable, 0.25 m cells).
* :func:`sensor_queries`: map windows as ``potential-field-global`` sees them
  (``obs["map"]`` with ``CarNavConfig.map`` on), recorded along its own episodes, with
  the estimated pose and the goal; obstacle cells ``P ≥ τ`` are inflated as its planner
  does (:class:`controllers.planning.RoutePlanner`, impassable within its
  ``lethal_radius``). Windows whose goal lies beyond the window, or whose start or goal
  cell is impassable (the planner then escapes or aims next to the goal), are left out.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from carnav_env import pathfinding as pf
from carnav_env.config import CarNavConfig
from carnav_env.layout_routes import clearance_field
from carnav_env.observation import STATE_INDEX
from carnav_env.scenarios import make_scenario

if TYPE_CHECKING:
    from controllers.planning import RoutePlanner

GROUND_TRUTH_CELL = 0.25
"""Lattice cell of the ground-truth queries [m] (as SPL's reference path)."""


class PlanningQuery(NamedTuple):
    """One planning problem: a start pose and a goal on an impassable-cell mask."""

    name: str
    """Where it comes from, e.g. ``"trap d=0.5 seed=3"``."""
    source: str
    """``"ground truth"`` or ``"sensor map"``."""
    blocked: NDArray[np.bool_]
    """``(ny, nx)`` impassable cells (obstacles inflated for the car)."""
    cell: float
    """Cell side [m]."""
    start: tuple[float, float, float]
    """Car pose (x, y, θ) in the mask's frame [m, rad]."""
    goal: tuple[float, float]
    """Goal (x, y) in the mask's frame [m]."""

    @property
    def lattice(self) -> pf.Lattice:
        """The mask's lattice (origin at its lower-left corner)."""
        ny, nx = self.blocked.shape
        return pf.Lattice(0.0, 0.0, self.cell, nx, ny)

    def endpoints_free(self) -> bool:
        """Whether the start and goal cells lie on the mask and are passable."""
        lat = self.lattice
        for x, y in (self.start[:2], self.goal):
            r, c = lat.cell_of(x, y)
            if not lat.contains(r, c) or self.blocked[r, c]:
                return False
        return True


def ground_truth_queries(
    scenario: str, difficulties: Iterable[float], seeds: Iterable[int], radius: float
) -> list[PlanningQuery]:
    """One query per layout: its start pose and target on its inflated ground truth.

    Args:
        scenario: ``"random"`` or ``"trap"`` (any scenario with static obstacles works).
        difficulties: Values of the scenario's ``difficulty``.
        seeds: Layout seeds (``np.random.default_rng(seed)``) per difficulty.
        radius: Inflation radius [m] (SPL's: half the car's width).
    """
    out: list[PlanningQuery] = []
    seeds = list(seeds)
    for d in difficulties:
        sc = make_scenario(scenario, difficulty=float(d))
        for seed in seeds:
            layout = sc.sample(np.random.default_rng(seed))
            lat = pf.Lattice.covering(layout.bounds, GROUND_TRUTH_CELL, 2 * GROUND_TRUTH_CELL)
            blocked = clearance_field(layout, lat) <= radius
            x, y, th = layout.start
            gx, gy = layout.target
            q = PlanningQuery(
                f"{scenario} d={d:g} seed={seed}",
                "ground truth",
                blocked,
                lat.cell,
                (x - lat.x_min, y - lat.y_min, float(th)),
                (gx - lat.x_min, gy - lat.y_min),
            )
            if q.endpoints_free():
                out.append(q)
    return out


def sensor_queries(
    cases: Iterable[tuple[str, dict, int]], every: int = 40, max_steps: int = 1200
) -> tuple[list[PlanningQuery], int]:
    """Map windows recorded along ``potential-field-global`` episodes, as queries.

    Args:
        cases: ``(scenario, scenario options, seed)`` of each episode.
        every: Record a window every this many decisions (40: every 2 s at 20 Hz).
        max_steps: Longest episode [decisions].

    Returns:
        ``(queries, left_out)``: the queries, and how many recorded windows were left
        out (goal beyond the window, start or goal cell impassable).
    """
    import gymnasium as gym

    import carnav_env  # noqa: F401  (registers the env ids)
    from controllers.registry import make_policy, policy_env_config

    name = "potential-field-global"
    config: CarNavConfig = policy_env_config(name)
    policy = make_policy(name, config)
    planner = policy.planner
    out: list[PlanningQuery] = []
    left_out = 0
    for scenario, options, seed in cases:
        env = gym.make("CarNav-v0", scenario=scenario, scenario_options=options, config=config)
        obs, _ = env.reset(seed=seed)
        state = None
        for step in range(max_steps):
            if step % every == 0:
                q = _window_query(obs, planner, f"{scenario} seed={seed} t={step * config.dt:g}s")
                if q is None:
                    left_out += 1
                else:
                    out.append(q)
            action, state = policy.predict(obs, state)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        env.close()
    return out, left_out


def _window_query(obs: dict, planner: RoutePlanner, name: str) -> PlanningQuery | None:
    """The query of one observation's map window (``None`` if it is left out)."""
    window = np.asarray(obs["map"])
    pose = np.asarray(obs["map_pose"], dtype=np.float64)
    state = np.asarray(obs["state"], dtype=np.float64)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    bx, by = state[STATE_INDEX["goal_x"]], state[STATE_INDEX["goal_y"]]
    goal = (float(pose[0] + c * bx - s * by), float(pose[1] + s * bx + c * by))
    occupied = planner.occupied(window)
    blocked = pf.obstacle_distance(occupied, planner.cell) <= planner.lethal_radius
    q = PlanningQuery(
        name,
        "sensor map",
        blocked,
        planner.cell,
        (float(pose[0]), float(pose[1]), float(pose[2])),
        goal,
    )
    return q if q.endpoints_free() else None


__all__ = ["GROUND_TRUTH_CELL", "PlanningQuery", "ground_truth_queries", "sensor_queries"]
