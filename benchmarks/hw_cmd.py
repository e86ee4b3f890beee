"""``carnav hw``: run the policy through the hardware stack (real devices or emulated).

Examples::

    carnav hw --emulate --scenario paper --policy potential-field    # real time
    carnav hw --emulate --speedup 4 --raw-log out/hw.raw             # 4x, raw bytes logged
    carnav hw --emulate --lockstep --rrd out/hw.rrd                  # deterministic, max speed
    carnav hw --replay out/hw.raw --rrd out/replay.rrd               # decode a raw log again
    carnav hw --config vehicle.toml --policy potential-field --arm   # the real ATV

On the vehicle, the adapter only monitors (DISARMED) unless ``--arm`` is given;
the NI-DAQmx runtime must be installed (a missing driver is reported and the
command exits with status 2). ``--emulate`` binds its scanner server to 127.0.0.1
and its serial devices to ptys only.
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
    max_time: float = 90.0
    """Stop after this long [s]."""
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
    return cfg


def _summary(res, adapter) -> str:
    states = ", ".join(f"{t:.2f}s {s.value} ({why})" for t, s, why in adapter.fsm.transitions[-6:])
    return (
        f"reached={res.reached} collided={res.collided} distance={res.final_distance:.2f} m "
        f"sim_time={res.sim_time:.2f} s ticks={res.ticks} wall={res.wall_time:.2f} s "
        f"overruns={adapter.overruns} sync_misses={res.sync_misses}\ntransitions: {states}"
    )


def run_emulated(args: HwOptions, cfg: HwConfig) -> int:
    """The ``--emulate`` path; returns 0 when the car reached the target."""
    import numpy as np

    from carnav_env.scenarios import make_scenario
    from controllers import make_policy, policy_kind
    from hw.adapter import RealTimeAdapter
    from hw.clock import ManualClock, MonotonicClock, ScaledClock
    from hw.emulators.vehicle import EmulatedVehicle, EmulationConfig, run_free, run_lockstep
    from hw.recorder import RawLogWriter

    with user_input():
        scenario = make_scenario(args.scenario)
        policy_kind(args.policy)
    for flag, path in (("--raw-log", args.raw_log), ("--rrd", args.rrd)):
        if path:
            writable_path(path, flag)
    rng = np.random.default_rng(args.seed)
    layout = scenario.sample(rng)
    cfg = dataclasses.replace(cfg, target=layout.target, bounds=layout.bounds)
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
                "scenario": args.scenario,
                "seed": args.seed,
                "emulated": True,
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
            )
            veh.start()  # after the adapter's warm-up: no silence on the links
            if viz is not None:
                viz.begin_episode(
                    layout, cfg.env, adapter.spec, title=f"hw --emulate {args.scenario}"
                )
            adapter.fsm.start()
            if args.lockstep:
                res = run_lockstep(adapter, veh, args.max_time)
            else:
                res = run_free(adapter, veh, args.max_time)
            print(_summary(res, adapter))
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
    from hw.recorder import RawLogWriter

    with user_input():
        policy_kind(args.policy)
    clock = MonotonicClock()
    try:
        actuators = make_backend(cfg.actuators, clock)
    except BackendUnavailable as exc:
        raise UsageError(str(exc)) from exc
    raw = RawLogWriter(args.raw_log, {"config": dataclasses.asdict(cfg)}) if args.raw_log else None
    lms = Lms5xxDriver(cfg.scanner, clock, raw).start()
    gx = Gx345Driver(cfg.imu, clock, raw).start()
    nmea = NmeaGnssDriver(cfg.gnss, clock, raw).start() if cfg.position_source == "nmea" else None
    fix = {"nmea": nmea.fix if nmea else None, "mip-gps": gx.gps_fix, "mip-nav": gx.nav_fix}
    hub = SensorHub(lms.scans, gx.imu, fix[cfg.position_source], gx.ins)
    adapter = RealTimeAdapter(
        cfg, make_policy(args.policy, cfg.env), hub, actuators, clock, log=raw
    )
    if args.arm:
        adapter.fsm.start()
    try:
        adapter.run(max_time=args.max_time)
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
    print("transitions:", adapter.fsm.transitions[-6:])
    return 0


def run_replay(args: HwOptions, cfg: HwConfig) -> int:
    """Decode a raw log through the drivers' decoders (and log it to rerun with ``--rrd``)."""
    from hw.recorder import RawLogReader, replay, replay_to_rerun

    with user_input():
        header = RawLogReader(existing_file(args.replay, "--replay")).header
    if args.rrd:
        writable_path(args.rrd, "--rrd")
    res = replay(args.replay, cfg)
    print(
        f"{res.records} records: {len(res.scans)} scans, {len(res.imu)} attitudes, "
        f"{len(res.nmea_fix)} NMEA / {len(res.gps_fix)} MIP GPS / {len(res.nav_fix)} NAV fixes, "
        f"{len(res.ticks)} ticks; scenario={header.get('scenario')}"
    )
    if args.rrd:
        from carnav_env.viz import open_recorder

        with open_recorder(args.rrd) as rec:
            n = replay_to_rerun(args.replay, rec, cfg)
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
