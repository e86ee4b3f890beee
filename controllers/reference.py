"""The paper's reference controller: Ge & Cui potential field + Bemporad local planning.

``PotentialFieldPolicy`` runs one control step of docs/ALGORITHMS.md §4.7 behind the
:class:`controllers.base.Policy` interface, perceiving only through the observation:

1. Obstacles (§2.4 B): the egocentric crop is thresholded at ``round(255·τ)`` and split
   into 8-connected clusters (``scipy.ndimage.label``); per cluster and per application
   point the nearest cell is a disc of radius c/2, so ``ρ_s = d_RO − c/2 − r_b``.
2. Forces (§3, §4.2): attraction (Eqns 5–8) on the front-axle midpoint only, repulsion
   (Eqns 9–10) on the front- and rear-axle midpoints, with the velocities of the last
   speed ``state["speed"]`` and the steering angle ``state["steer"]`` (§4.7 step 1); the
   target velocity ``v_tar`` is ``(state["goal_vx"], state["goal_vy"])`` with
   ``use_velocities``, else 0 (a fixed target).
3. Virtual work (Eqns 14–15), desired velocities (Eqn 16), driving law (Eqn 13), speed
   limit and emergency brake (§3.5).
4. ∇F (Eqn 18): analytic for the attraction, central differences (step c/4) for the
   repulsion, both axle points moving together with θ and the velocities fixed; steering
   law (Eqn 17); ``φ̇ = u2 − (u1/ℓ) sin φ``; the normalised action.

**Frame.** Everything is computed in the body frame of the *estimated* car centre
(x forward, y left): θ = 0, β = φ, ``p_f = (ℓ/2, 0)``, ``p_r = (−ℓ/2, 0)``, the goal is
``(state["goal_x"], state["goal_y"])``. The forces are built from differences of positions
and velocities, so they rotate with the frame; ``M_θ`` and ``u1`` are invariant and u2 only
depends on angle differences, so the commands equal those of the world-frame formulation.

**Remedies** (all switched off by :meth:`PotentialFieldConfig.paper`, which reproduces the
paper's controller as published):

* Hysteresis on the repulsion switch (§6.3): once an axle point was repelled, its obstacles
  keep repelling while ``v_RO > −switch_hysteresis``, with ``max(v_RO, 0)`` in the force (the
  position-only limit ``−η/ρ_s² n_RO`` of §3.5 (i)); the latch clears when nothing repels it.
* Low-pass filtered speed in the field (§3.5 (ii)) and an acceleration limit ``a_max`` on u1
  (the deceleration the field's braking distance ρ_m assumes): both damp the discrete-time
  speed chatter in front of obstacles.
* Forward/backward decision of Eqn 17 by the body axis (see
  :func:`controllers.steering.steering_law`), so the steering never aims at an alignment its
  ±φ_max cannot reach.
* Goal fade of the repulsion within ``goal_fade_radius`` of the goal (GNRON, §6.4).
* Trap detection with a sub-goal escape (§6.1): when the goal distance has not shrunk by
  ``trap_progress`` for ``trap_time`` seconds (farther than ``trap_min_goal_distance`` from
  the goal), the attraction pulls for ``escape_time`` seconds towards the goal direction
  rotated by ``escape_angle`` to the side where the repulsion already deflects the car from
  the attraction (right if undecided); that side is kept for the whole escape.

**Moving obstacles and targets** (§2.5; off by default, so the static behaviour above
is unchanged): with ``use_velocities`` the field uses Ge & Cui's relative velocities
(§3.1): each crop cluster takes v_obs from the tracked obstacle of the observation's
``obstacles`` that matches it (a track whose disc comes within one cell of the cluster),
so ``v_RO = (v − v_obs)ᵀ n_RO`` in ρ_m, F_rep1 and F_rep2, and the attraction uses the
target's velocity ``v_tar = (goal_vx, goal_vy)`` plus, with ``target_feedforward``, the
uniform force ``v_tar/k_f1`` (Eqn 16 then asks for v_tar plus the field's correction:
Bemporad's planner solved in the target's frame). With ``track_obstacles`` the tracked
discs repel as obstacles of their own: a track that matches no cluster (a mover the
hits/seen map has not accumulated: freshly occupied cells stay below τ) and a moving track
(speed ≥ ``moving_speed``) in place of the clusters it matches (their cells lag behind it).
:meth:`PotentialFieldConfig.dynamic` switches both on.

**State** (SB3's ``state``): float64 ``(n, len(MEMORY_FIELDS))``, one row per observation,
columns :data:`MEMORY_FIELDS`; ``None`` or a true ``episode_start`` resets a row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from carnav_env.config import CarNavConfig
from carnav_env.observation import (
    OBSTACLE_FIELDS,
    OBSTACLE_INDEX,
    OBSTACLE_SLOTS,
    STATE_FIELDS,
    STATE_INDEX,
    obstacle_rows,
)
from carnav_env.validate import invalid
from controllers.base import Observation, batch_size, episode_starts
from controllers.local_planner import (
    brake,
    desired_velocities,
    driving_speed,
    generalised_forces,
    limit_speed_change,
    saturate_speed,
)
from controllers.potential_field import (
    STATUS_EMERGENCY,
    STATUS_OFF,
    attractive_force,
    attractive_jacobian,
    cluster_repulsion,
    goal_fade,
)
from controllers.steering import steer_rate, steering_law, to_action

MEMORY_FIELDS: tuple[str, ...] = (
    "best_distance",  # smallest goal distance since the last progress [m] (inf: fresh)
    "stall_time",  # time without progress [s]
    "escape_time",  # remaining escape time [s]
    "escape_side",  # +1: the escape sub-goal lies left of the goal, −1: right
    "latch_front",  # 1 if the front point was repelled at the last decision
    "latch_rear",  # 1 if the rear point was repelled at the last decision
    "speed_filtered",  # low-pass filtered speed that enters the field [m/s] (nan: fresh)
)
"""Names of the columns of the policy's SB3 ``state``."""

_M = {name: i for i, name in enumerate(MEMORY_FIELDS)}
_EIGHT = np.ones((3, 3), dtype=bool)
_MAY_BE_ZERO = (
    "alpha_v",
    "k_f2",
    "switch_hysteresis",
    "speed_filter_time",
    "goal_fade_radius",
    "moving_speed",
)


@dataclass(frozen=True)
class PotentialFieldConfig:
    """Gains of the field and the planner (docs/ALGORITHMS.md §5.1) and the remedies (§3.5, §6).

    The vehicle limits, wheelbase, body radius, grid cell, threshold and decision period
    come from the env's ``CarNavConfig``.
    """

    k_beta: float = 1.0
    """Steering alignment gain k_β of Eqn 17 [1/s] (paper)."""
    k_f1: float = 2.5
    """Inverse linear damping k_f1 of Eqn 16 [m/s per force unit] (paper)."""
    k_f2: float = 1.0
    """Inverse angular damping k_f2 of Eqn 16 [rad/s per moment unit] (paper)."""
    theta_weight: float = 0.95
    """α of Eqns 11–13, the length weighting θ against positions [m] (paper)."""
    alpha_p: float = 0.1
    """Attraction position weight α_p (§5.1 [O])."""
    alpha_v: float = 0.05
    """Attraction velocity weight α_v (§5.1 [O]); keep n·α_v·k_f1 < 1."""
    m_exp: float = 2.0
    """Attraction position exponent m (≥ 1; > 1 to stop softly)."""
    n_exp: float = 2.0
    """Attraction velocity exponent n (≥ 1)."""
    eta: float = 2.0
    """Repulsion gain η (§5.1 [O])."""
    rho_0: float = 3.0
    """Influence distance ρ_0 of an obstacle [m] (§5.1 [O])."""
    a_max: float = 2.0
    """Maximum deceleration a_max in ρ_m, the brake and the accel limit [m/s²] (§5.1 [O])."""
    clearance_floor: float = 0.05
    """ε: closing in with ``ρ_s − ρ_m ≤ ε`` is the "not defined" branch (§3.5) [m]."""
    max_repulsion: float = 100.0
    """F_max: cap on each cluster's repulsion magnitude, returned where not defined (§3.5)."""
    allow_reverse: bool = True
    """Fold the steering error (Eqn 17) and allow u1 < 0; off: wheels turn to F, u1 ≥ 0."""
    feedforward: bool = True
    """Use the β̇_F feed-forward term of Eqn 17."""
    jacobian_step: float | None = None
    """Central-difference step of the repulsion Jacobian [m]; ``None``: grid cell / 4."""
    switch_hysteresis: float = 0.3
    """Hysteresis band on the ``v_RO > 0`` switch [m/s] (§6.3); 0: Ge & Cui's switch."""
    speed_filter_time: float = 0.25
    """Time constant of the low-pass filter on the speed entering the field [s]; 0: none."""
    limit_accel: bool = True
    """Keep each new u1 within ``a_max·dt`` of the last one."""
    fold_on_body: bool = True
    """Decide forwards/backwards in Eqn 17 by the body axis; off: the paper's wheel fold."""
    goal_fade_radius: float = 3.0
    """GNRON remedy (§6.4): the repulsive potential is scaled by (ρ_g/R)^k within this
    distance R of the goal, so it vanishes there [m]; 0 switches it off."""
    goal_fade_exponent: float = 2.0
    """k of the goal fade (≥ 1)."""
    trap_detection: bool = True
    """Detect traps (no progress) and escape towards a rotated sub-goal (§6.1)."""
    trap_time: float = 5.0
    """Time without progress that declares a trap [s]."""
    trap_progress: float = 0.5
    """Decrease of the goal distance that counts as progress [m]."""
    trap_min_goal_distance: float = 2.0
    """No trap is declared closer than this to the goal [m]."""
    escape_time: float = 5.0
    """Duration of an escape [s]."""
    escape_angle: float = math.radians(60.0)
    """Rotation of the goal direction during an escape [rad], in (0, π)."""
    use_velocities: bool = False
    """Ge & Cui's relative velocities (§2.5, §3.1): v_obs of the matching tracked
    obstacle in each cluster's repulsion and v_tar = (goal_vx, goal_vy) in the
    attraction; off: static obstacles and a fixed target (the behaviour without it)."""
    track_obstacles: bool = False
    """Tracked obstacles (observation ``obstacles``) repel as discs: those no crop cluster
    matches, and moving ones (≥ ``moving_speed``) in place of the clusters they match."""
    moving_speed: float = 0.3
    """A track at least this fast is moving [m/s] (static ones are ~0.05 m/s)."""
    target_feedforward: bool = True
    """With ``use_velocities``: add the uniform force ``v_tar/k_f1`` on the front point, so
    the car follows a moving target instead of trailing it by ``v_tar/(2α_p k_f1)``."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "bool":
                if not isinstance(value, bool):
                    raise invalid(o, f.name, value, "must be a bool")
                continue
            if f.name == "jacobian_step" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise invalid(o, f.name, value, "must be a number")
            if not math.isfinite(value) or value < 0 or (value == 0 and f.name not in _MAY_BE_ZERO):
                need = ">= 0" if f.name in _MAY_BE_ZERO else "> 0"
                raise invalid(o, f.name, value, f"must be finite and {need}")
        for name in ("m_exp", "n_exp", "goal_fade_exponent"):
            if getattr(self, name) < 1:
                raise invalid(o, name, getattr(self, name), "must be >= 1")
        if not self.escape_angle < math.pi:
            raise invalid(o, "escape_angle", self.escape_angle, "must be < π")

    @classmethod
    def dynamic(cls, **overrides: Any) -> PotentialFieldConfig:
        """The default controller with tracked obstacles and relative velocities on."""
        return replace(cls(use_velocities=True, track_obstacles=True), **overrides)

    @classmethod
    def paper(cls, **overrides: Any) -> PotentialFieldConfig:
        """The paper's controller as published: §5.1 values, every remedy off."""
        base = cls(
            switch_hysteresis=0.0,
            speed_filter_time=0.0,
            limit_accel=False,
            fold_on_body=False,
            goal_fade_radius=0.0,
            trap_detection=False,
        )
        return replace(base, **overrides)


def fresh_memory(n: int) -> NDArray[np.float64]:
    """``(n, len(MEMORY_FIELDS))`` memory rows for new episodes."""
    mem = np.zeros((n, len(MEMORY_FIELDS)))
    mem[:, _M["best_distance"]] = np.inf
    mem[:, _M["speed_filtered"]] = np.nan
    return mem


def _rotate(v: tuple[float, float], angle: float) -> tuple[float, float]:
    c, s = math.cos(angle), math.sin(angle)
    return c * v[0] - s * v[1], s * v[0] + c * v[1]


class PotentialFieldPolicy:
    """The paper's reference policy behind SB3's ``predict`` (see the module docstring).

    Attributes:
        env_config: The env's configuration the policy was built for.
        config: The controller gains and switches.
        last_diagnostics: The side channel of :mod:`controllers.base` (first observation of
            the last ``predict``).
    """

    def __init__(
        self, env_config: CarNavConfig | None = None, config: PotentialFieldConfig | None = None
    ) -> None:
        """Build the policy.

        Args:
            env_config: The env's ``CarNavConfig`` (``CarNavConfig()`` if omitted).
            config: The controller configuration (``PotentialFieldConfig()`` if omitted).
        """
        self.env_config = CarNavConfig() if env_config is None else env_config
        self.config = PotentialFieldConfig() if config is None else config
        if not isinstance(self.env_config, CarNavConfig):
            raise ValueError(f"env_config must be a CarNavConfig, got {self.env_config!r}")
        if not isinstance(self.config, PotentialFieldConfig):
            raise ValueError(f"config must be a PotentialFieldConfig, got {self.config!r}")
        veh, grid, cfg = self.env_config.vehicle, self.env_config.grid, self.config
        self._threshold = int(round(255 * grid.threshold))
        self._coords = (np.arange(grid.crop_size) + 0.5 - 0.5 * grid.crop_size) * grid.cell
        self._h = cfg.jacobian_step if cfg.jacobian_step is not None else 0.25 * grid.cell
        half = 0.5 * veh.wheelbase
        self._front = (half, 0.0)
        self._rear = (-half, 0.0)
        # Nominal points and the central-difference stencil: rows 0–4 front, 5–9 rear.
        stencil = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.float64) * self._h
        self._points = np.vstack([stencil + self._front, stencil + self._rear])
        # Cells farther than this from the car centre cannot repel any stencil point.
        self._reach = (
            cfg.rho_0
            + veh.max_speed**2 / (2.0 * cfg.a_max)
            + 0.5 * grid.cell
            + veh.body_radius
            + half
            + 2.0 * self._h
        )
        self.last_diagnostics: dict[str, Any] | None = None

    def obstacle_cells(self, crop: NDArray) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Obstacle cells of one crop and their cluster labels (§2.4 B).

        Args:
            crop: ``(S, S)`` or ``(1, S, S)`` crop, values ``round(255·P)``.

        Returns:
            ``(K, 2)`` body-frame centres [m] of the obstacle cells within reach of the axle
            points, and ``(K,)`` cluster indices (8-connectivity over the whole crop).
        """
        img = np.asarray(crop)
        img = img.reshape(img.shape[-2:])
        lab, n = ndimage.label(img >= self._threshold, structure=_EIGHT)
        if n == 0:
            return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        rows, cols = np.nonzero(lab)
        x, y = self._coords[cols], self._coords[rows]
        near = x * x + y * y <= self._reach * self._reach
        return np.column_stack((x[near], y[near])), lab[rows[near], cols[near]].astype(np.int64) - 1

    def moving_obstacles(
        self, cells: NDArray[np.float64], labels: NDArray[np.int64], obstacles: NDArray
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """Crop clusters and tracked obstacles combined (see the module docstring).

        A valid track *matches* every cluster with a cell within its radius plus one grid
        cell of its centre; a cluster takes the velocity of its nearest matching track
        (``use_velocities``, else 0). With ``track_obstacles`` a track becomes a cluster of
        its own — one "cell" at its centre with its radius — when it matches nothing or
        moves (≥ ``moving_speed``); a moving track's matched clusters are dropped. Tracks
        beyond reach (ρ_0 plus the braking distance at the closing speed) are ignored.

        Args:
            cells: ``(K, 2)`` body-frame cell centres (:meth:`obstacle_cells`).
            labels: ``(K,)`` their cluster indices.
            obstacles: The observation's ``obstacles`` (flat or ``(OBSTACLE_SLOTS, 6)``).

        Returns:
            ``(cells, labels, radii, velocities)`` for :func:`cluster_repulsion`: cells and
            labels (clusters may be missing), ``(C,)`` radius and ``(C, 2)`` v_obs per label.
        """
        cfg, veh = self.config, self.env_config.vehicle
        cell = self.env_config.grid.cell
        rows = np.asarray(obstacles, dtype=np.float64).reshape(OBSTACLE_SLOTS, -1)
        rows = rows[rows[:, OBSTACLE_INDEX["valid"]] > 0.5]
        n_lab = int(labels.max()) + 1 if labels.size else 0
        radii = [0.5 * cell] * n_lab
        velocities = [(0.0, 0.0)] * n_lab
        nearest = np.full(n_lab, np.inf)
        drop = np.zeros(n_lab, dtype=bool)
        disc_cells, disc_radii, disc_velocities = [], [], []
        for x, y, vx, vy, radius, _valid in rows:
            speed = math.hypot(vx, vy)
            v_obs = (vx, vy) if cfg.use_velocities else (0.0, 0.0)
            d = np.hypot(cells[:, 0] - x, cells[:, 1] - y)
            near = d <= radius + cell
            matched = np.unique(labels[near])
            for k in matched:
                dk = d[near][labels[near] == k].min()
                if dk < nearest[k]:
                    nearest[k] = dk
                    velocities[k] = v_obs
            if not cfg.track_obstacles:
                continue
            moving = speed >= cfg.moving_speed
            if moving:
                drop[matched] = True
            closing = veh.max_speed + (speed if cfg.use_velocities else 0.0)
            reach = (
                cfg.rho_0
                + closing**2 / (2.0 * cfg.a_max)
                + radius
                + veh.body_radius
                + 0.5 * veh.wheelbase
                + 2.0 * self._h
            )
            if (moving or matched.size == 0) and math.hypot(x, y) <= reach:
                disc_cells.append((x, y))
                disc_radii.append(radius)
                disc_velocities.append(v_obs)
        keep = ~drop[labels]
        cells, labels = cells[keep], labels[keep]
        if disc_cells:
            cells = np.vstack([cells, np.array(disc_cells)])
            labels = np.concatenate([labels, n_lab + np.arange(len(disc_cells))])
        return (
            cells,
            labels,
            np.array(radii + disc_radii, dtype=np.float64),
            np.array(velocities + disc_velocities, dtype=np.float64).reshape(-1, 2),
        )

    def decide(
        self,
        crop: NDArray,
        state: NDArray,
        memory: NDArray[np.float64],
        obstacles: NDArray | None = None,
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], dict[str, Any]]:
        """One control step (§4.7) for one observation.

        Args:
            crop: The observation's ``grid`` entry, ``(1, S, S)``.
            state: The observation's ``state`` vector (:data:`STATE_FIELDS`).
            memory: This episode's memory row (:data:`MEMORY_FIELDS`).
            obstacles: The observation's ``obstacles`` (flat or ``(K, 6)`` rows), used with
                ``use_velocities`` / ``track_obstacles``; ``None``: no tracks.

        Returns:
            ``(action (2,) float32, new memory row, diagnostics dict)``.
        """
        cfg, veh, dt = self.config, self.env_config.vehicle, self.env_config.dt
        mem = np.array(memory, dtype=np.float64)
        goal = (float(state[STATE_INDEX["goal_x"]]), float(state[STATE_INDEX["goal_y"]]))
        u1_prev = float(state[STATE_INDEX["speed"]])
        phi = float(state[STATE_INDEX["steer"]])

        # 1. Axle-point velocities in the body frame (θ = 0, β = φ).
        u1_field = self._filtered_speed(mem, u1_prev, dt)
        vf = (u1_field * math.cos(phi), u1_field * math.sin(phi))
        vr = (u1_field * math.cos(phi), 0.0)

        # 2. Repulsion at the nominal points and the stencil (§2.4 B, Eqn 10, §6.4).
        rep, status = self._repulsion(crop, mem, vf, vr, goal, obstacles)
        emergency = bool(status[0] == STATUS_EMERGENCY or status[5] == STATUS_EMERGENCY)
        if cfg.switch_hysteresis > 0:
            mem[_M["latch_front"]] = float(status[0] != STATUS_OFF)
            mem[_M["latch_rear"]] = float(status[5] != STATUS_OFF)

        # 3. Attraction on the front point (Eqns 5–8), towards the escape sub-goal if trapped.
        att = dict(alpha_p=cfg.alpha_p, alpha_v=cfg.alpha_v, m_exp=cfg.m_exp, n_exp=cfg.n_exp)
        v_tar = (0.0, 0.0)
        if cfg.use_velocities:
            v_tar = (float(state[STATE_INDEX["goal_vx"]]), float(state[STATE_INDEX["goal_vy"]]))
        f_att = attractive_force(self._front, vf, goal, v_tar, **att)
        if cfg.trap_detection:
            distance = float(state[STATE_INDEX["goal_distance"]])
            if self._update_trap(mem, distance, rep[0] + rep[5], f_att, dt):
                goal = _rotate(goal, mem[_M["escape_side"]] * cfg.escape_angle)
                f_att = attractive_force(self._front, vf, goal, v_tar, **att)

        if cfg.use_velocities and cfg.target_feedforward:
            f_att = f_att + np.array(v_tar) / cfg.k_f1  # the target's velocity, fed forward

        # 4. Virtual work, desired velocities, driving law (Eqns 13–16).
        rep_f, rep_r = rep[0], rep[5]
        f_front = (f_att[0] + rep_f[0], f_att[1] + rep_f[1])
        force, moment = generalised_forces(f_front, (rep_r[0], rep_r[1]), 0.0, veh.wheelbase)
        xd, yd, thd = desired_velocities(force, moment, cfg.k_f1, cfg.k_f2)
        u1 = driving_speed(xd, yd, thd, 0.0, phi, veh.wheelbase, cfg.theta_weight)
        u1 = saturate_speed(u1, veh.max_speed, cfg.allow_reverse)
        if emergency:
            u1 = brake(u1_prev, cfg.a_max, dt)
        elif cfg.limit_accel:
            u1 = limit_speed_change(u1, u1_prev, cfg.a_max * dt)

        # 5. ∇F (Eqn 18) and the steering law (Eqn 17) → φ̇ → action.
        jac = attractive_jacobian(self._front, goal, alpha_p=cfg.alpha_p, m_exp=cfg.m_exp)
        jac += (
            np.column_stack((rep[1] - rep[2], rep[3] - rep[4]))
            + np.column_stack((rep[6] - rep[7], rep[8] - rep[9]))
        ) / (2.0 * self._h)
        u2 = steering_law(
            phi,
            force,
            jac,
            u1,
            cfg.k_beta,
            allow_reverse=cfg.allow_reverse,
            feedforward=cfg.feedforward,
            heading=0.0 if cfg.fold_on_body else None,
        )
        phi_dot = steer_rate(u2, u1, phi, veh.wheelbase, veh.max_steer_rate)
        action = to_action(u1, phi_dot, veh.max_speed, veh.max_steer_rate)
        diagnostics = {
            "frame": "body",
            "points": {"front": self._front, "rear": self._rear},
            "forces": {
                "attractive": (float(f_att[0]), float(f_att[1])),
                "repulsive_front": (float(rep_f[0]), float(rep_f[1])),
                "repulsive_rear": (float(rep_r[0]), float(rep_r[1])),
                "total": (float(force[0]), float(force[1])),
            },
            "emergency": emergency,
            "u1": float(u1),
            "u2": float(u2),
        }
        return action, mem, diagnostics

    def _filtered_speed(self, mem: NDArray[np.float64], u1_prev: float, dt: float) -> float:
        """First-order low-pass of the last speed (exact discretisation), started at u1_prev."""
        tau = self.config.speed_filter_time
        if tau == 0:
            return u1_prev
        prev = mem[_M["speed_filtered"]]
        value = u1_prev if math.isnan(prev) else prev - math.expm1(-dt / tau) * (u1_prev - prev)
        mem[_M["speed_filtered"]] = value
        return value

    def _repulsion(
        self,
        crop: NDArray,
        mem: NDArray[np.float64],
        vf: tuple[float, float],
        vr: tuple[float, float],
        goal: tuple[float, float],
        obstacles: NDArray | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.int8]]:
        cfg, veh = self.config, self.env_config.vehicle
        vel = np.empty((10, 2))
        vel[:5], vel[5:] = vf, vr
        v_switch = np.zeros(10)
        if mem[_M["latch_front"]] > 0:
            v_switch[:5] = -cfg.switch_hysteresis
        if mem[_M["latch_rear"]] > 0:
            v_switch[5:] = -cfg.switch_hysteresis
        cells, labels = self.obstacle_cells(crop)
        extra: dict[str, NDArray[np.float64]] = {}
        if (cfg.use_velocities or cfg.track_obstacles) and obstacles is not None:
            cells, labels, radii, velocities = self.moving_obstacles(cells, labels, obstacles)
            extra = {"cluster_radii": radii, "cluster_velocities": velocities}
        rep, pot, status = cluster_repulsion(
            self._points,
            vel,
            cells,
            labels,
            0.5 * self.env_config.grid.cell,
            veh.body_radius,
            eta=cfg.eta,
            rho_0=cfg.rho_0,
            a_max=cfg.a_max,
            eps=cfg.clearance_floor,
            f_max=cfg.max_repulsion,
            v_switch=v_switch,
            **extra,
        )
        if cfg.goal_fade_radius > 0:
            rep = goal_fade(
                rep, pot, self._points, goal, cfg.goal_fade_radius, cfg.goal_fade_exponent
            )
        return rep, status

    def _update_trap(
        self,
        mem: NDArray[np.float64],
        goal_distance: float,
        f_rep: NDArray[np.float64],
        f_att: NDArray[np.float64],
        dt: float,
    ) -> bool:
        """Advance the trap detector (§6.1); returns whether an escape is under way."""
        cfg = self.config
        mem[_M["escape_time"]] = max(mem[_M["escape_time"]] - dt, 0.0)
        if goal_distance < mem[_M["best_distance"]] - cfg.trap_progress:
            mem[_M["best_distance"]] = goal_distance
            mem[_M["stall_time"]] = 0.0
        else:
            mem[_M["stall_time"]] += dt
        if (
            mem[_M["stall_time"]] >= cfg.trap_time - 0.5 * dt  # robust to summed dt
            and goal_distance > cfg.trap_min_goal_distance
            and mem[_M["escape_time"]] == 0.0
        ):
            # Escape on the side to which the repulsion already deflects the attraction.
            lateral = f_att[0] * f_rep[1] - f_att[1] * f_rep[0]
            mem[_M["escape_side"]] = 1.0 if lateral > 0.0 else -1.0
            mem[_M["escape_time"]] = cfg.escape_time
            mem[_M["stall_time"]] = 0.0
            mem[_M["best_distance"]] = goal_distance
        return bool(mem[_M["escape_time"]] > 0.0)

    def _obstacle_rows(self, observation: Observation, n: int) -> NDArray[np.float64] | None:
        """``(n, OBSTACLE_SLOTS, 6)`` tracks when the config uses them, else ``None``."""
        cfg = self.config
        if not (cfg.use_velocities or cfg.track_obstacles):
            return None
        if "obstacles" not in observation:
            raise ValueError(
                "use_velocities / track_obstacles need the observation's 'obstacles'; "
                f"keys: {sorted(observation)}"
            )
        flat = np.asarray(observation["obstacles"], dtype=np.float64)
        width = OBSTACLE_SLOTS * len(OBSTACLE_FIELDS)
        if flat.size != n * width or not np.all(np.isfinite(flat)):
            raise ValueError(
                f"observation['obstacles'] must be finite with {width} entries per row, "
                f"got shape {flat.shape}"
            )
        return obstacle_rows(flat.reshape(n, width))

    def predict(
        self,
        observation: Observation,
        state: NDArray[np.float64] | None = None,
        episode_start: NDArray[np.bool_] | bool | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """SB3's ``predict`` for a single or batched observation.

        Args:
            observation: A ``CarNav-v0`` observation dict, optionally batched.
            state: The memory returned by the previous call, ``(n, len(MEMORY_FIELDS))``,
                or ``None`` for new episodes.
            episode_start: ``(n,)`` bools; true rows of ``state`` are reset first.
            deterministic: Ignored (the controller has no randomness).

        Returns:
            ``(action, state)``: float32 actions ``(2,)`` or ``(n, 2)`` in [−1, 1], and the
            updated memory ``(n, len(MEMORY_FIELDS))``.

        Raises:
            ValueError: on a malformed observation or state.
        """
        n = batch_size(observation)
        single = n is None
        n = 1 if single else n
        size = self.env_config.grid.crop_size
        if "grid" not in observation:
            raise ValueError(f"observation has no 'grid' key; keys: {sorted(observation)}")
        grids = np.asarray(observation["grid"])
        grids = grids[None] if single else grids
        states = np.asarray(observation["state"], dtype=np.float64).reshape(n, -1)
        if grids.shape != (n, 1, size, size):
            raise ValueError(
                f"observation['grid'] has shape {np.shape(observation['grid'])}; expected "
                f"(1, {size}, {size}) or (n, 1, {size}, {size}) with n={n}"
            )
        if states.shape[1] != len(STATE_FIELDS) or not np.all(np.isfinite(states)):
            raise ValueError(
                f"observation['state'] must be finite with {len(STATE_FIELDS)} entries per "
                f"row, got {observation['state']!r}"
            )
        tracks = self._obstacle_rows(observation, n)
        if state is None:
            memory = fresh_memory(n)
        else:
            memory = np.array(state, dtype=np.float64).reshape(-1, len(MEMORY_FIELDS))
            if memory.shape[0] != n:
                raise ValueError(f"state has {memory.shape[0]} rows for a batch of {n}")
        starts = episode_starts(episode_start, n)
        memory[starts] = fresh_memory(int(starts.sum()))
        actions = np.empty((n, 2), dtype=np.float32)
        for i in range(n):
            rows = None if tracks is None else tracks[i]
            actions[i], memory[i], diagnostics = self.decide(grids[i], states[i], memory[i], rows)
            if i == 0:
                self.last_diagnostics = diagnostics
        return (actions[0] if single else actions), memory
