"""``carnav hw``: run the policy through the hardware stack (real devices or emulated).

Examples::

    carnav hw --emulate --scenario paper --policy potential-field    # real time
    carnav hw --emulate --speedup 4 --raw-log out/hw.raw             # 4x, raw bytes logged
    carnav hw --emulate --lockstep --rrd out/hw.rrd                  # deterministic, max speed
    carnav hw --replay out/hw.raw --rrd out/replay.rrd               # decode a raw log again
    carnav hw --mission examples/campus_loop.gpx --emulate --lockstep --raw-log out/loop.raw
    carnav hw --config vehicle.toml --policy potential-field --arm   # the real ATV

On the vehicle, the adapter only monitors (DISARMED) unless ``--arm`` is given;
the NI-DAQmx runtime must be installed (a missing driver is reported and the
command exits with status 2). ``--emulate`` binds its scanner server to 127.0.0.1
and its serial devices to ptys only.

``--mission FILE`` (``.gpx``, ``.plan`` or ``.toml``) drives a GPS waypoint mission
(:mod:`hw.mission`): the tangent-plane origin, the workspace and the targets come from
the mission, a geofence breach latches a fault, the progress is logged, and with
``--raw-log X.raw`` the driven track is written to ``X.gpx``; ``--emulate`` generates the
emulated world along the route (``carnav_env.scenarios.MissionScenario``), and
``--replay X.raw`` reads the mission back from the log's header.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from benchmarks.options import (
    UsageError,
    add_dataclass_arguments,
    existing_file,
    options_from_args,
    user_input,
    writable_path,
)

if TYPE_CHECKING:
    from hw.config import HwConfig


@dataclass(frozen=True)
class HwOptions:
    """Options of ``carnav hw``."""

    emulate: bool = False
    """Run against the protocol emulators."""
    scenario: str = "paper"
    """Emulated world (a scenario name)."""
    mission: Path | None = None
    """Mission file (.gpx, .plan or .toml) to drive."""
    seed: int = 0
    """Seed of the emulated sensors and layout."""
    policy: str = "potential-field"
    """Policy name or model path."""
    config: Path | None = None
    """HwConfig TOML (addresses, scaling, limits)."""
    speedup: float = 1.0
    """Emulated time per wall second."""
    lockstep: bool = False
    """Deterministic, as fast as possible."""
    max_time: float | None = None
    """Stop after this long [s]; default 90 s, a mission's length-scaled time limit."""
    raw_log: Path | None = None
    """Write every device byte to this file."""
    rrd: Path | None = None
    """Save a rerun recording to this .rrd file."""
    gnss_loss: Literal["stop", "degrade"] | None = None
    """Override safety.gnss_loss."""
    position_source: Literal["nmea", "mip-gps", "mip-nav"] | None = None
    """Override the position source."""
    dialect: Literal["A", "B"] = "B"
    """Emulated CoLa dialect."""
    replay: Path | None = None
    """Decode a raw log (with --rrd: into rerun)."""
    arm: bool = False
    """Vehicle: arm and drive once healthy."""

    def __post_init__(self) -> None:
        from carnav_env.validate import integer, non_negative, positive

        o = type(self).__name__
        positive(o, speedup=self.speedup)
        if self.max_time is not None:
            non_negative(o, max_time=self.max_time)
        integer(o, "seed", self.seed, 0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``hw`` options."""
    add_dataclass_arguments(parser, HwOptions)


def _config(args: HwOptions) -> HwConfig:
    from hw.config import HwConfig, load_hw_config

    with user_input():
        cfg = load_hw_config(existing_file(args.config, "--config")) if args.config else HwConfig()
    if args.gnss_loss:
        cfg = dataclasses.replace(
            cfg, safety=dataclasses.replace(cfg.safety, gnss_loss=args.gnss_loss)
        )
    if args.position_source:
        cfg = dataclasses.replace(cfg, position_source=args.position_source)
    from controllers.registry import policy_env_config

    # the observation keys the policy reads (the map window for potential-field-global)
    return dataclasses.replace(cfg, env=policy_env_config(args.policy, cfg.env))


def _load_mission(args: HwOptions):  # noqa: ANN202 - a carnav_env.missions.Mission
    from carnav_env.missions import load_mission

    if args.mission is None:
        return None
    with user_input():
        return load_mission(existing_file(args.mission, "--mission"))


def _progress(adapter) -> str:  # noqa: ANN001
    p = adapter.progress
    if p is None:
        return ""
    return f"waypoints {p.index}/{p.n} complete={p.complete} "


def _write_track(args: HwOptions, mission, adapter, start_utc: float) -> None:  # noqa: ANN001
    if mission is None or args.raw_log is None:
        return
    from hw.mission import track_path, write_track

    path = write_track(track_path(args.raw_log), mission, adapter.records, start_utc)
    print(f"track written to {path}")


def _summary(res, adapter) -> str:
    states = ", ".join(f"{t:.2f}s {s.value} ({why})" for t, s, why in adapter.fsm.transitions[-6:])
    return _progress(adapter) + (
        f"reached={res.reached} collided={res.collided} distance={res.final_distance:.2f} m "
        f"sim_time={res.sim_time:.2f} s ticks={res.ticks} wall={res.wall_time:.2f} s "
        f"overruns={adapter.overruns} sync_misses={res.sync_misses}\ntransitions: {states}"
    )


def run_emulated(args: HwOptions, cfg: HwConfig) -> int:
    """The ``--emulate`` path; returns 0 when the car reached the target."""
    import numpy as np

    from carnav_env.scenarios import MissionScenario, make_scenario
    from controllers import make_policy, policy_kind
    from hw.adapter import RealTimeAdapter
    from hw.clock import ManualClock, MonotonicClock, ScaledClock
    from hw.emulators.vehicle import EmulatedVehicle, EmulationConfig, run_free, run_lockstep
    from hw.mission import mission_hw_config
    from hw.recorder import RawLogWriter

    mission = _load_mission(args)
    with user_input():
        scenario = MissionScenario(mission) if mission else make_scenario(args.scenario)
        policy_kind(args.policy)
    for flag, path in (("--raw-log", args.raw_log), ("--rrd", args.rrd)):
        if path:
            writable_path(path, flag)
    rng = np.random.default_rng(args.seed)
    layout = scenario.sample(rng)
    if mission is None:
        cfg = dataclasses.replace(cfg, target=layout.target, bounds=layout.bounds)
        max_time = 90.0 if args.max_time is None else args.max_time
    else:
        cfg = mission_hw_config(cfg, mission, bounds=layout.bounds)
        max_time = layout.time_limit if args.max_time is None else args.max_time
    if args.lockstep:
        clock = ManualClock()
    elif args.speedup == 1.0:
        clock = MonotonicClock()
    else:
        clock = ScaledClock(args.speedup)
    raw = None
    if args.raw_log:
        raw = RawLogWriter(
            args.raw_log,
            {
                "config": dataclasses.asdict(cfg),
                "scenario": "mission" if mission else args.scenario,
                "seed": args.seed,
                "emulated": True,
                **_mission_header(mission),
            },
        )
    viz = None
    if args.rrd:
        from carnav_env.viz import open_recorder

        viz = open_recorder(args.rrd, recording_id=f"hw__{args.seed}__{int(time.time())}")
    try:
        with EmulatedVehicle(
            cfg, layout, clock, rng, EmulationConfig(dialect=args.dialect), raw_sink=raw
        ) as veh:
            policy = make_policy(args.policy, cfg.env)
            adapter = RealTimeAdapter(
                veh.config,
                policy,
                veh.hub,
                veh.daq,
                clock,
                log=raw,
                viz=viz,
                truth_pose=lambda: veh.plant.pose,
                mission=mission,
            )
            veh.start()  # after the adapter's warm-up: no silence on the links
            if viz is not None:
                viz.begin_episode(
                    layout, cfg.env, adapter.spec, title=f"hw --emulate {args.scenario}"
                )
            adapter.fsm.start()
            start_utc = time.time()
            if args.lockstep:
                res = run_lockstep(adapter, veh, max_time)
            else:
                res = run_free(adapter, veh, max_time)
            print(_summary(res, adapter))
            _write_track(args, mission, adapter, start_utc)
            return 0 if res.reached else 1
    finally:
        if raw is not None:
            raw.close()
        if viz is not None:
            viz.close()


def run_vehicle(args: HwOptions, cfg: HwConfig) -> int:
    """The real-device path; a device backend that is unavailable is a usage error."""
    from controllers import make_policy, policy_kind
    from hw.adapter import RealTimeAdapter, SensorHub
    from hw.clock import MonotonicClock
    from hw.drivers.actuators import BackendUnavailable, make_backend
    from hw.drivers.gx3_45 import Gx345Driver
    from hw.drivers.lms5xx import Lms5xxDriver
    from hw.drivers.nmea_gnss import NmeaGnssDriver
    from hw.mission import mission_hw_config
    from hw.recorder import RawLogWriter

    mission = _load_mission(args)
    with user_input():
        policy_kind(args.policy)
    if mission is not None:
        cfg = mission_hw_config(cfg, mission)
    clock = MonotonicClock()
    try:
        actuators = make_backend(cfg.actuators, clock)
    except BackendUnavailable as exc:
        raise UsageError(str(exc)) from exc
    header = {"config": dataclasses.asdict(cfg), **_mission_header(mission)}
    raw = RawLogWriter(args.raw_log, header) if args.raw_log else None
    lms = Lms5xxDriver(cfg.scanner, clock, raw).start()
    gx = Gx345Driver(cfg.imu, clock, raw).start()
    nmea = NmeaGnssDriver(cfg.gnss, clock, raw).start() if cfg.position_source == "nmea" else None
    fix = {"nmea": nmea.fix if nmea else None, "mip-gps": gx.gps_fix, "mip-nav": gx.nav_fix}
    hub = SensorHub(lms.scans, gx.imu, fix[cfg.position_source], gx.ins)
    adapter = RealTimeAdapter(
        cfg, make_policy(args.policy, cfg.env), hub, actuators, clock, log=raw, mission=mission
    )
    max_time = 90.0 if args.max_time is None else args.max_time
    if args.arm:
        adapter.fsm.start()
    start_utc = time.time()
    try:
        adapter.run(max_time=max_time)
    except KeyboardInterrupt:
        adapter.fsm.stop()
        adapter.run(max_time=3.0, until=lambda r: r.command.speed == 0.0)
    finally:
        actuators.close()
        for d in (lms, gx, nmea):
            if d is not None:
                d.stop()
        if raw is not None:
            raw.close()
    print(_progress(adapter) + f"transitions: {adapter.fsm.transitions[-6:]}")
    _write_track(args, mission, adapter, start_utc)
    return 0


def _mission_header(mission) -> dict:  # noqa: ANN001
    """The raw log's header entry of a mission: its TOML text (``--replay`` reads it back)."""
    if mission is None:
        return {}
    from carnav_env.missions import mission_to_toml

    return {"mission": mission_to_toml(mission)}


def run_replay(args: HwOptions, cfg: HwConfig) -> int:
    """Decode a raw log through the drivers' decoders (and log it to rerun with ``--rrd``)."""
    from hw.recorder import RawLogReader, replay, replay_to_rerun

    with user_input():
        header = RawLogReader(existing_file(args.replay, "--replay")).header
    if args.rrd:
        writable_path(args.rrd, "--rrd")
    mission, layout = None, None
    if "mission" in header:
        from carnav_env.missions import parse_toml
        from carnav_env.scenarios import MissionScenario
        from hw.mission import mission_hw_config

        with user_input():
            mission = parse_toml(header["mission"], file=f"{args.replay} (header)")
        cfg = mission_hw_config(cfg, mission)
        layout = MissionScenario(mission, clutter=None).sample(None)  # the route, no world
    res = replay(args.replay, cfg)
    print(
        f"{res.records} records: {len(res.scans)} scans, {len(res.imu)} attitudes, "
        f"{len(res.nmea_fix)} NMEA / {len(res.gps_fix)} MIP GPS / {len(res.nav_fix)} NAV fixes, "
        f"{len(res.ticks)} ticks; scenario={header.get('scenario')}"
    )
    if mission is not None:
        for e in res.mission_events:
            print(
                f"  t={e['t']:.2f} s: waypoint {e['waypoint']} of {e['of']}, {e['left']:.1f} m left"
            )
        wp = max((t.get("wp", 0) for t in res.ticks), default=0)
        print(f"mission {mission.name!r}: {wp} of {len(mission.waypoints)} waypoints reached")
    if args.rrd:
        from carnav_env.viz import open_recorder

        with open_recorder(args.rrd) as rec:
            n = replay_to_rerun(args.replay, rec, cfg, layout)
        print(f"logged {n} steps to {args.rrd}")
    return 0


def run(args: argparse.Namespace) -> int:
    """Entry point of ``carnav hw``."""
    opts: HwOptions = options_from_args(HwOptions, args)
    cfg = _config(opts)
    if opts.replay:
        return run_replay(opts, cfg)
    if opts.emulate:
        return run_emulated(opts, cfg)
    return run_vehicle(opts, cfg)
