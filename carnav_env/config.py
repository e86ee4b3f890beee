"""Frozen, validated configuration dataclasses, one per component.

Units are given in brackets in each field's docstring. Every ``__post_init__``
rejects bad values with a ``ValueError`` that names the field and the value;
derived quantities are properties, never stored fields.

All angles inside the project are radians; fields whose name ends in ``_deg``
are degrees and say so.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

from carnav_env.validate import check, finite, in_range, non_negative, positive

T = TypeVar("T")


@dataclass(frozen=True)
class VehicleParams:
    """Geometry and actuation limits of the Ackermann ATV (docs/ALGORITHMS.md §4.1, §5.1).

    The car centre is the wheelbase midpoint and the centre of the rectangle.
    """

    length: float = 1.2
    """Body length [m]."""
    width: float = 0.8
    """Body width [m]."""
    wheelbase: float = 0.8
    """Distance rear axle → front axle, ℓ [m]."""
    max_steer: float = math.radians(35.0)
    """Steering-angle limit |φ| [rad]."""
    max_steer_rate: float = 1.5
    """Steering-angle rate limit |φ̇| [rad/s]."""
    max_speed: float = 2.0
    """Front-axle speed limit |u1| [m/s] (reverse allowed up to the same value)."""
    max_accel: float = math.inf
    """Limit on |du1/dt| [m/s²]; ``inf`` (the default) means no limit."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        positive(o, length=self.length, width=self.width, wheelbase=self.wheelbase)
        positive(o, max_steer_rate=self.max_steer_rate, max_speed=self.max_speed)
        check(
            0 < self.max_steer < math.pi / 2, o, "max_steer", self.max_steer, "must be in (0, π/2)"
        )
        check(
            isinstance(self.max_accel, (int, float)) and self.max_accel > 0,
            o,
            "max_accel",
            self.max_accel,
            "must be > 0 (inf for no limit)",
        )
        check(
            self.wheelbase <= self.length,
            o,
            "wheelbase",
            self.wheelbase,
            f"must not exceed length={self.length}",
        )

    @property
    def overhang(self) -> float:
        """Body overhang beyond each axle, (L − ℓ)/2 [m]."""
        return 0.5 * (self.length - self.wheelbase)

    @property
    def body_radius(self) -> float:
        """Radius r_b of the two axle discs covering the rectangle (docs/ALGORITHMS.md §4.2) [m]."""
        return math.hypot(max(0.5 * self.wheelbase, self.overhang), 0.5 * self.width)


@dataclass(frozen=True)
class LidarConfig:
    """A 180° planar laser scanner like the SICK LMS511.

    Beams run from ``-fov/2`` to ``+fov/2`` about the vehicle heading,
    counter-clockwise positive, in that order (beam 0 points to the right).
    """

    n_beams: int = 181
    """Number of beams, evenly spaced over the field of view (both ends included)."""
    fov: float = math.pi
    """Field of view [rad]."""
    max_range: float = 80.0
    """Maximum range [m]; a beam with no echo reports exactly this value."""
    mount_x: float = 0.4
    """Scanner position along the body x axis (forward) from the car centre [m]."""
    mount_y: float = 0.0
    """Scanner position along the body y axis (left) from the car centre [m]."""
    range_noise_std: float = 0.0
    """Standard deviation of additive Gaussian range noise [m]."""
    dropout_prob: float = 0.0
    """Probability that a beam returns no echo (reported as ``max_range``)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        check(
            isinstance(self.n_beams, int) and self.n_beams >= 2,
            o,
            "n_beams",
            self.n_beams,
            "must be an integer >= 2",
        )
        positive(o, fov=self.fov, max_range=self.max_range)
        check(self.fov <= 2 * math.pi, o, "fov", self.fov, "must be <= 2π")
        finite(o, mount_x=self.mount_x, mount_y=self.mount_y)
        non_negative(o, range_noise_std=self.range_noise_std)
        check(
            0.0 <= self.dropout_prob < 1.0,
            o,
            "dropout_prob",
            self.dropout_prob,
            "must be in [0, 1)",
        )

    @property
    def angle_increment(self) -> float:
        """Angle between neighbouring beams [rad]."""
        return self.fov / (self.n_beams - 1)


@dataclass(frozen=True)
class GnssConfig:
    """Simulated GNSS receiver (antenna position → latitude, longitude, height)."""

    origin_lat_deg: float = 14.036
    """Geodetic latitude of the tangent-plane origin [deg] (the paper's site)."""
    origin_lon_deg: float = 100.728
    """Geodetic longitude of the tangent-plane origin [deg]."""
    origin_h: float = 2.0
    """Ellipsoidal height of the origin [m]."""
    antenna_x: float = 0.0
    """Antenna position along the body x axis from the car centre [m]."""
    antenna_y: float = 0.0
    """Antenna position along the body y axis from the car centre [m]."""
    antenna_h: float = 1.0
    """Antenna height above the ground plane (which lies at ``origin_h`` − this) [m]."""
    noise_std: float = 0.0
    """Horizontal position noise, per axis [m]."""
    rate_hz: float = 0.0
    """Fix rate [Hz]; 0 means a fresh fix at every decision."""
    fix_loss_prob: float = 0.0
    """Probability per decision that the fix is lost (the last fix is held and flagged)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        finite(o, origin_lon_deg=self.origin_lon_deg, origin_h=self.origin_h)
        check(
            isinstance(self.origin_lat_deg, (int, float)) and -90 < self.origin_lat_deg < 90,
            o,
            "origin_lat_deg",
            self.origin_lat_deg,
            "must be in (-90, 90)",
        )
        finite(o, antenna_x=self.antenna_x, antenna_y=self.antenna_y, antenna_h=self.antenna_h)
        non_negative(o, noise_std=self.noise_std, rate_hz=self.rate_hz)
        check(
            0.0 <= self.fix_loss_prob < 1.0,
            o,
            "fix_loss_prob",
            self.fix_loss_prob,
            "must be in [0, 1)",
        )


@dataclass(frozen=True)
class ImuConfig:
    """Simulated attitude sensor reporting roll, pitch and NED yaw (docs/ALGORITHMS.md §1.3)."""

    noise_std: float = 0.0
    """Standard deviation of white noise on each Euler angle [rad]."""
    yaw_bias: float = 0.0
    """Constant bias added to the reported yaw [rad]."""
    roll_pitch_bias: float = 0.0
    """Constant bias added to the reported roll and pitch [rad]."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        non_negative(o, noise_std=self.noise_std)
        finite(o, yaw_bias=self.yaw_bias, roll_pitch_bias=self.roll_pitch_bias)


Normalisation = Literal["seen", "scans", "logodds"]
Placement = Literal["centred", "forward"]


@dataclass(frozen=True)
class GridConfig:
    """Global and local occupancy grids (docs/ALGORITHMS.md §2)."""

    cell: float = 0.5
    """Cell size c of the global grid, the local window and the observation crop [m]."""
    margin: float = 10.0
    """Margin added around a scenario's bounding box when sizing the global grid [m]."""
    local_length: float = 30.0
    """Local window length along the heading, L_x [m]."""
    local_width: float = 30.0
    """Local window width across the heading, L_y [m]."""
    placement: Placement = "centred"
    """Local window placement: ``centred`` on the vehicle or ``forward`` of it."""
    normalisation: Normalisation = "seen"
    """Probability of occurrence: ``seen`` (hits/seen), ``scans`` (hits/K, paper-literal)
    or ``logodds``."""
    threshold: float = 0.5
    """Obstacle threshold τ on the probability of occurrence (``seen`` and ``scans``)."""
    min_seen: int = 3
    """N_min: a cell seen fewer times than this has probability 0 (``seen`` normalisation)."""
    logodds_occ: float = 0.85
    """Log-odds increment of a hit cell."""
    logodds_free: float = -0.41
    """Log-odds increment of a traversed (free) cell."""
    logodds_clip: float = 4.0
    """Log-odds are clipped to ±this."""
    crop_size: int = 64
    """Side of the egocentric observation crop [cells]."""
    min_returns: int = 1
    """A cell with fewer laser returns than this in total (the paper's per-return
    occurrence count) has probability 0 (``seen`` and ``scans``): 2 rejects single
    spurious returns by construction."""
    logodds_threshold: float = 0.65
    """Obstacle threshold on P under ``logodds`` (unknown cells there have P = 0.5)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        positive(o, cell=self.cell, local_length=self.local_length, local_width=self.local_width)
        non_negative(o, margin=self.margin)
        check(
            self.placement in ("centred", "forward"),
            o,
            "placement",
            self.placement,
            "must be 'centred' or 'forward'",
        )
        check(
            self.normalisation in ("seen", "scans", "logodds"),
            o,
            "normalisation",
            self.normalisation,
            "must be 'seen', 'scans' or 'logodds'",
        )
        check(0 < self.threshold <= 1, o, "threshold", self.threshold, "must be in (0, 1]")
        check(
            isinstance(self.min_seen, int) and self.min_seen >= 1,
            o,
            "min_seen",
            self.min_seen,
            "must be an integer >= 1",
        )
        check(self.logodds_occ > 0, o, "logodds_occ", self.logodds_occ, "must be > 0")
        check(self.logodds_free < 0, o, "logodds_free", self.logodds_free, "must be < 0")
        positive(o, logodds_clip=self.logodds_clip)
        check(
            isinstance(self.crop_size, int) and self.crop_size >= 36,
            o,
            "crop_size",
            self.crop_size,
            "must be an integer >= 36 (SB3's minimum image size)",
        )
        check(
            isinstance(self.min_returns, int) and self.min_returns >= 1,
            o,
            "min_returns",
            self.min_returns,
            "must be an integer >= 1",
        )
        check(
            isinstance(self.logodds_threshold, (int, float)) and 0.5 < self.logodds_threshold < 1,
            o,
            "logodds_threshold",
            self.logodds_threshold,
            "must be in (0.5, 1)",
        )


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the named reward terms; the reward is their weighted sum.

    Terms (values in ``info["reward_terms"]``): ``progress`` = decrease of the
    distance to the goal this step [m]; ``collision`` = −1 on collision;
    ``goal`` = +1 on reaching the goal; ``time`` = −Δt [s]; ``smoothness`` =
    −‖a_t − a_{t−1}‖² of the normalised action; ``stall`` = −Δt [s] when the executed
    speed command |u1| is below ``stall_speed`` of the maximum (standing still), else 0.

    ``stall`` is a training signal against deadlocks (a deterministic policy whose speed
    command is 0 in a state stays in that state until the time limit); its weight is 0 by
    default, so the reward of every existing episode is unchanged.
    """

    progress: float = 1.0
    """Weight of ``progress`` [1/m]."""
    collision: float = 10.0
    """Weight of ``collision``."""
    goal: float = 10.0
    """Weight of ``goal``."""
    time: float = 0.1
    """Weight of ``time`` [1/s]."""
    smoothness: float = 0.01
    """Weight of ``smoothness``."""
    stall: float = 0.0
    """Weight of ``stall`` [1/s] (0: off)."""
    stall_speed: float = 0.05
    """``stall`` counts a decision whose |speed| / ``max_speed`` is below this, in [0, 1]."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        non_negative(
            o,
            progress=self.progress,
            collision=self.collision,
            goal=self.goal,
            time=self.time,
            smoothness=self.smoothness,
            stall=self.stall,
        )
        in_range(o, "stall_speed", self.stall_speed, 0.0, 1.0)


@dataclass(frozen=True)
class MapObservationConfig:
    """The optional ``map`` / ``map_pose`` observation keys (:mod:`carnav_env.observation`).

    A world-aligned window of the global occupancy grid (the ``seen`` byte map,
    docs/ALGORITHMS.md §2.3) around the *estimated* car position, for planners and CNN
    policies; :meth:`carnav_env.grid.OccupancyGrid.window` reads it.
    """

    size: int = 128
    """Side M of the window [cells] (one grid cell per pixel: 64 m at 0.5 m cells)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        check(
            isinstance(self.size, int) and 36 <= self.size <= MAX_MAP_SIZE,
            o,
            "size",
            self.size,
            f"must be an integer in [36, {MAX_MAP_SIZE}] (36: SB3's minimum image size)",
        )


MAX_MAP_SIZE = 2048
"""Largest ``map`` window side accepted [cells] (4 MB per observation)."""


@dataclass(frozen=True)
class CarNavConfig:
    """Everything that configures ``CarNav-v0`` besides the scenario name."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    gnss: GnssConfig = field(default_factory=GnssConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    physics_hz: float = 100.0
    """Physics (integration and contact) rate [Hz]."""
    decision_hz: float = 20.0
    """Decision (action) rate [Hz]; must divide ``physics_hz``."""
    integrator: Literal["rk4", "euler"] = "rk4"
    """Integrator of the car model."""
    goal_tolerance: float = 0.5
    """The goal is reached when the car centre is within this distance of the target [m]."""
    terminate_on_goal: bool = True
    """End the episode when the goal is reached; False lets it run on (to follow a
    moving target), ``goal_reached`` and the ``goal`` reward then hold on every step
    within ``goal_tolerance``."""
    map: MapObservationConfig | None = None
    """Add the ``map`` and ``map_pose`` observation keys (None: off, the four-key
    observation of every existing episode)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name, cls in (
            ("vehicle", VehicleParams),
            ("lidar", LidarConfig),
            ("gnss", GnssConfig),
            ("imu", ImuConfig),
            ("grid", GridConfig),
            ("reward", RewardConfig),
        ):
            value = getattr(self, name)
            check(isinstance(value, cls), o, name, value, f"must be a {cls.__name__}")
        check(
            self.map is None or isinstance(self.map, MapObservationConfig),
            o,
            "map",
            self.map,
            "must be None or a MapObservationConfig",
        )
        positive(o, physics_hz=self.physics_hz, decision_hz=self.decision_hz)
        ratio = self.physics_hz / self.decision_hz
        check(
            abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1,
            o,
            "decision_hz",
            self.decision_hz,
            f"must divide physics_hz={self.physics_hz}",
        )
        check(
            self.integrator in ("rk4", "euler"),
            o,
            "integrator",
            self.integrator,
            "must be 'rk4' or 'euler'",
        )
        positive(o, goal_tolerance=self.goal_tolerance)
        check(
            isinstance(self.terminate_on_goal, bool),
            o,
            "terminate_on_goal",
            self.terminate_on_goal,
            "must be a bool",
        )

    @property
    def substeps(self) -> int:
        """Physics steps per decision."""
        return round(self.physics_hz / self.decision_hz)

    @property
    def dt(self) -> float:
        """Decision period [s]."""
        return 1.0 / self.decision_hz

    @property
    def physics_dt(self) -> float:
        """Physics step [s]."""
        return 1.0 / self.physics_hz


def _optional_dataclass(cls: type, name: str) -> type | None:
    # The dataclass X of a field annotated ``X | None`` (a section that is off by default).
    tp = typing.get_type_hints(cls)[name]
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if len(args) == 1 and dataclasses.is_dataclass(args[0]):
        return args[0]
    return None


def from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Build a (nested) config dataclass from a plain dict, rejecting unknown keys.

    Raises:
        ValueError: naming an unknown or misspelt key.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise ValueError(f"unknown setting {key!r} for {cls.__name__}; known: {sorted(fields)}")
        default = fields[key].default_factory  # type: ignore[misc]
        if isinstance(value, dict) and default is not dataclasses.MISSING:
            sub = type(default())
            kwargs[key] = from_dict(sub, value)
        elif isinstance(value, dict) and (sub := _optional_dataclass(cls, key)) is not None:
            kwargs[key] = from_dict(sub, value)
        elif isinstance(value, list):
            kwargs[key] = tuple(value)
        else:
            kwargs[key] = value
    return cls(**kwargs)


def load_toml(cls: type[T], path: str | Path) -> T:
    """Load a config dataclass from a TOML file (unknown keys are errors)."""
    with open(path, "rb") as fh:
        return from_dict(cls, tomllib.load(fh))
