"""The paper's reference controller: Ge & Cui potential field + Bemporad local planning.

``PotentialFieldPolicy`` runs one control step of docs/ALGORITHMS.md §4.7 behind the
:class:`controllers.base.Policy` interface, perceiving only through the observation:

1. Obstacles (§2.4 B, :mod:`controllers.crop_obstacles`): the egocentric crop is
   thresholded at ``round(255·τ)`` and split into 8-connected clusters
   (``scipy.ndimage.label``); per cluster and per application point the nearest cell is a
   disc of radius c/2, so ``ρ_s = d_RO − c/2 − r_b``.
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
* A speed governor (§3.5, ``speed_governor``, off by default): u1 stays below the speed
  from which braking at ``a_max`` stops each axle point ``governor_margin`` short of every
  obstacle cell it closes in on.
* Goal fade of the repulsion within ``goal_fade_radius`` of the goal (GNRON, §6.4).
* Trap detection with a sub-goal escape (§6.1, :mod:`controllers.trap`): when the goal
  distance has not shrunk by ``trap_progress`` for ``trap_time`` seconds (farther than
  ``trap_min_goal_distance`` from the goal), the attraction pulls for ``escape_time``
  seconds towards the goal direction rotated by ``escape_angle`` to the side where the
  repulsion already deflects the car from the attraction (right if undecided); that side
  is kept for the whole escape.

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

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env.config import CarNavConfig
from carnav_env.observation import (
    OBSTACLE_FIELDS,
    OBSTACLE_SLOTS,
    STATE_FIELDS,
    STATE_INDEX,
    obstacle_rows,
)
from carnav_env.validate import invalid
from controllers.base import Observation, batch_size, episode_starts
from controllers.crop_obstacles import CropObstacles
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
from controllers.speed_governor import speed_governor
from controllers.steering import steer_rate, steering_law, to_action
from controllers.trap import TRAP_FIELDS, TrapDetector

MEMORY_FIELDS: tuple[str, ...] = TRAP_FIELDS + (
    "latch_front",  # 1 if the front point was repelled at the last decision
    "latch_rear",  # 1 if the rear point was repelled at the last decision
    "speed_filtered",  # low-pass filtered speed that enters the field [m/s] (nan: fresh)
)
"""Names of the columns of the policy's SB3 ``state``."""

_M = {name: i for i, name in enumerate(MEMORY_FIELDS)}
_TRAP = slice(0, len(TRAP_FIELDS))  # the trap detector's columns lead the memory row
_MAY_BE_ZERO = (
    "alpha_v",
    "k_f2",
    "switch_hysteresis",
    "speed_filter_time",
    "goal_fade_radius",
    "moving_speed",
    "governor_margin",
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
    speed_governor: bool = False
    """§3.5's speed governor (:func:`controllers.speed_governor.speed_governor`): cap u1
    (and the reverse speed) so that braking at ``a_max`` stops each axle point at least
    ``governor_margin`` short of every crop cell and tracked disc it closes in on."""
    governor_margin: float = 0.3
    """d_safe of the speed governor [m]."""
    scan_obstacles: bool = False
    """Ahead of the scanner the obstacles are the current scan's returns (observation
    ``scan``: exact surface points, clustered along the scan while neighbours lie within
    ``scan_gap``) instead of the crop's cells, whose centres may lie up to a cell off the
    surface; behind the scanner, where the laser sees nothing now, the crop's cells."""
    scan_gap: float = 0.6
    """Largest distance between neighbouring returns of one scan cluster [m]."""
    brake_continues_only: bool = False
    """The emergency brake of §3.5 holds back only a command that continues the last
    motion (same sign, from ≥ 0.05 m/s): a car that stands or turns its direction
    round is not closing in any more, so it may leave (the speed governor bounds any
    approach). Off: every command is braked while the status is "emergency"."""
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


@numba.njit(cache=True)
def _scan_points(r, cos_a, sin_a, mx, my, max_range):  # type: ignore[no-untyped-def]
    """Body-frame points of the ranges below max_range, in beam order."""
    out = np.empty((r.shape[0], 2))
    k = 0
    for i in range(r.shape[0]):
        if r[i] < max_range:
            out[k, 0] = mx + r[i] * cos_a[i]
            out[k, 1] = my + r[i] * sin_a[i]
            k += 1
    return out[:k]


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
        self.crop_obstacles = CropObstacles(
            threshold=int(round(255 * grid.threshold)),
            coords=(np.arange(grid.crop_size) + 0.5 - 0.5 * grid.crop_size) * grid.cell,
            reach=self._reach,
            cell=grid.cell,
            rho_0=cfg.rho_0,
            a_max=cfg.a_max,
            max_speed=veh.max_speed,
            body_radius=veh.body_radius,
            half_wheelbase=half,
            jacobian_step=self._h,
            use_velocities=cfg.use_velocities,
            track_obstacles=cfg.track_obstacles,
            moving_speed=cfg.moving_speed,
        )
        lid = self.env_config.lidar
        angles = -0.5 * lid.fov + lid.angle_increment * np.arange(lid.n_beams)
        self._beams = (np.cos(angles), np.sin(angles), lid.mount_x, lid.mount_y, lid.max_range)
        self.trap = TrapDetector(
            stall_time=cfg.trap_time,
            progress=cfg.trap_progress,
            min_goal_distance=cfg.trap_min_goal_distance,
            escape_time=cfg.escape_time,
            escape_angle=cfg.escape_angle,
        )
        self.last_diagnostics: dict[str, Any] | None = None

    def obstacle_cells(self, crop: NDArray) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Obstacle cells of one crop and their cluster labels (:meth:`CropObstacles.cells`)."""
        return self.crop_obstacles.cells(crop)

    def scan_points(self, scan: NDArray) -> NDArray[np.float64]:
        """Body-frame points ``(K, 2)`` [m] of a scan's returns (beams below max range)."""
        cos_a, sin_a, mx, my, max_range = self._beams
        r = np.ascontiguousarray(scan, dtype=np.float64).reshape(-1)
        return _scan_points(r, cos_a, sin_a, float(mx), float(my), float(max_range))

    def moving_obstacles(
        self, cells: NDArray[np.float64], labels: NDArray[np.int64], obstacles: NDArray
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """Crop clusters and tracked obstacles combined (:meth:`CropObstacles.with_tracks`)."""
        return self.crop_obstacles.with_tracks(cells, labels, obstacles)

    def decide(
        self,
        crop: NDArray,
        state: NDArray,
        memory: NDArray[np.float64],
        obstacles: NDArray | None = None,
        attractor: tuple[float, float] | None = None,
        speed_limit: float | None = None,
        scan: NDArray | None = None,
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], dict[str, Any]]:
        """One control step (§4.7) for one observation.

        Args:
            crop: The observation's ``grid`` entry, ``(1, S, S)``.
            state: The observation's ``state`` vector (:data:`STATE_FIELDS`).
            memory: This episode's memory row (:data:`MEMORY_FIELDS`).
            obstacles: The observation's ``obstacles`` (flat or ``(K, 6)`` rows), used with
                ``use_velocities`` / ``track_obstacles``; ``None``: no tracks.
            attractor: A body-frame point [m] the attraction pulls to instead of the goal
                (a global route's look-ahead point); the goal fade and the trap detector
                still use the goal. ``None``: the goal (the paper's controller).
            speed_limit: A cap on |u1| below the vehicle's [m/s] (a caller's speed
                regulation), applied with the saturation; ``None``: none.
            scan: The observation's ``scan`` ranges, used with ``scan_obstacles``.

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
        rep, status, cells, radii = self._repulsion(crop, mem, vf, vr, goal, obstacles, scan)
        emergency = bool(status[0] == STATUS_EMERGENCY or status[5] == STATUS_EMERGENCY)
        if cfg.switch_hysteresis > 0:
            mem[_M["latch_front"]] = float(status[0] != STATUS_OFF)
            mem[_M["latch_rear"]] = float(status[5] != STATUS_OFF)

        # 3. Attraction on the front point (Eqns 5–8), towards the escape sub-goal if trapped.
        att = dict(alpha_p=cfg.alpha_p, alpha_v=cfg.alpha_v, m_exp=cfg.m_exp, n_exp=cfg.n_exp)
        v_tar = (0.0, 0.0)
        if cfg.use_velocities:
            v_tar = (float(state[STATE_INDEX["goal_vx"]]), float(state[STATE_INDEX["goal_vy"]]))
        if attractor is not None:
            goal = (float(attractor[0]), float(attractor[1]))
        f_att = attractive_force(self._front, vf, goal, v_tar, **att)
        if cfg.trap_detection:
            distance = float(state[STATE_INDEX["goal_distance"]])
            if self.trap.update(mem[_TRAP], distance, rep[0] + rep[5], f_att, dt):
                goal = self.trap.sub_goal(goal, mem[_TRAP])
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
        if speed_limit is not None:
            u1 = min(max(u1, -speed_limit), speed_limit)
        if cfg.speed_governor:
            c, s = math.cos(phi), math.sin(phi)
            ahead, behind = speed_governor(
                (self._front, self._rear),
                ((c, s), (c, 0.0)),
                cells,
                radii,
                veh.body_radius,
                a_max=cfg.a_max,
                margin=cfg.governor_margin,
                eps=cfg.clearance_floor,
            )
            u1 = min(max(u1, -behind), ahead)
        if emergency and cfg.brake_continues_only:
            emergency = abs(u1_prev) >= 0.05 and u1 * u1_prev > 0.0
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
        scan: NDArray | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.int8], NDArray[np.float64], NDArray[np.float64]]:
        """Repulsion and status at the 10 points, the obstacle cells and their radii."""
        cfg, veh = self.config, self.env_config.vehicle
        vel = np.empty((10, 2))
        vel[:5], vel[5:] = vf, vr
        v_switch = np.zeros(10)
        if mem[_M["latch_front"]] > 0:
            v_switch[:5] = -cfg.switch_hysteresis
        if mem[_M["latch_rear"]] > 0:
            v_switch[5:] = -cfg.switch_hysteresis
        half_cell = 0.5 * self.env_config.grid.cell
        extra: dict[str, NDArray[np.float64]] = {}
        if cfg.scan_obstacles and scan is not None:
            cells, labels = self.crop_obstacles.cells(crop, behind=self.env_config.lidar.mount_x)
            n_crop = int(labels.max()) + 1 if labels.size else 0
            pts, pl = self.crop_obstacles.scan_clusters(self.scan_points(scan), cfg.scan_gap)
            n_scan = int(pl.max()) + 1 if pl.size else 0
            cells = np.vstack([cells, pts])
            labels = np.concatenate([labels, pl + n_crop])
            radii = np.concatenate([np.full(n_crop, half_cell), np.zeros(n_scan)])
            extra = {"cluster_radii": radii}
        else:
            cells, labels = self.obstacle_cells(crop)
            radii = np.full(int(labels.max()) + 1 if labels.size else 0, half_cell)
        if (cfg.use_velocities or cfg.track_obstacles) and obstacles is not None:
            cells, labels, radii, velocities = self.crop_obstacles.with_tracks(
                cells, labels, obstacles, radii if extra else None
            )
            extra = {"cluster_radii": radii, "cluster_velocities": velocities}
        cell_radii = radii[labels] if len(labels) else np.zeros(0)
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
        return rep, status, cells, cell_radii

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
        scans = None
        if self.config.scan_obstacles:
            if "scan" not in observation:
                raise ValueError(
                    f"scan_obstacles needs the observation's 'scan'; keys: {sorted(observation)}"
                )
            scans = np.asarray(observation["scan"], dtype=np.float64).reshape(n, -1)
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
            scan = scans[i] if scans is not None else None
            actions[i], memory[i], diagnostics = self.decide(
                grids[i], states[i], memory[i], rows, scan=scan
            )
            if i == 0:
                self.last_diagnostics = diagnostics
        return (actions[0] if single else actions), memory
