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
import sys
import time
from pathlib import Path

from hw.config import HwConfig, load_hw_config


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``hw`` subcommand."""
    p = subparsers.add_parser(
        "hw",
        help="run a policy through the hardware adapter (real devices or --emulate)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--emulate", action="store_true", help="run against the protocol emulators")
    p.add_argument("--scenario", default="paper", help="emulated world (default: paper)")
    p.add_argument("--seed", type=int, default=0, help="seed of the emulated sensors and layout")
    p.add_argument("--policy", default="potential-field", help="policy name or model path")
    p.add_argument("--config", type=Path, help="HwConfig TOML (addresses, scaling, limits)")
    p.add_argument("--speedup", type=float, default=1.0, help="emulated time per wall second")
    p.add_argument("--lockstep", action="store_true", help="deterministic, as fast as possible")
    p.add_argument("--max-time", type=float, default=90.0, help="stop after this long [s]")
    p.add_argument("--raw-log", type=Path, help="write every device byte to this file")
    p.add_argument("--rrd", type=Path, help="save a rerun recording to this .rrd file")
    p.add_argument("--gnss-loss", choices=["stop", "degrade"], help="override safety.gnss_loss")
    p.add_argument("--position-source", choices=["nmea", "mip-gps", "mip-nav"])
    p.add_argument("--dialect", choices=["A", "B"], default="B", help="emulated CoLa dialect")
    p.add_argument("--replay", type=Path, help="decode a raw log (with --rrd: into rerun)")
    p.add_argument("--arm", action="store_true", help="vehicle: arm and drive once healthy")
    p.set_defaults(func=run)


def _config(args: argparse.Namespace) -> HwConfig:
    cfg = load_hw_config(args.config) if args.config else HwConfig()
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


def run_emulated(args: argparse.Namespace, cfg: HwConfig) -> int:
    """The ``--emulate`` path; returns 0 when the car reached the target."""
    import numpy as np

    from carnav_env.scenarios import make_scenario
    from controllers import make_policy
    from hw.adapter import RealTimeAdapter
    from hw.clock import ManualClock, MonotonicClock, ScaledClock
    from hw.emulators.vehicle import EmulatedVehicle, EmulationConfig, run_free, run_lockstep
    from hw.recorder import RawLogWriter

    rng = np.random.default_rng(args.seed)
    layout = make_scenario(args.scenario).sample(rng)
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


def run_vehicle(args: argparse.Namespace, cfg: HwConfig) -> int:
    """The real-device path; returns 2 when a device backend is unavailable."""
    from controllers import make_policy
    from hw.adapter import RealTimeAdapter, SensorHub
    from hw.clock import MonotonicClock
    from hw.drivers.actuators import BackendUnavailable, make_backend
    from hw.drivers.gx3_45 import Gx345Driver
    from hw.drivers.lms5xx import Lms5xxDriver
    from hw.drivers.nmea_gnss import NmeaGnssDriver
    from hw.recorder import RawLogWriter

    clock = MonotonicClock()
    try:
        actuators = make_backend(cfg.actuators, clock)
    except BackendUnavailable as exc:
        print(f"carnav hw: {exc}", file=sys.stderr)
        return 2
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


def run_replay(args: argparse.Namespace, cfg: HwConfig) -> int:
    """Decode a raw log through the drivers' decoders (and log it to rerun with ``--rrd``)."""
    from hw.recorder import RawLogReader, replay, replay_to_rerun

    header = RawLogReader(args.replay).header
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
    if not (args.speedup > 0):
        print(f"carnav hw: --speedup must be > 0, got {args.speedup}", file=sys.stderr)
        return 2
    cfg = _config(args)
    if args.replay:
        return run_replay(args, cfg)
    if args.emulate:
        return run_emulated(args, cfg)
    return run_vehicle(args, cfg)


def _per_call_us(fn, n: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Codec decode costs and the emulated stack's tick cost (``carnav bench`` rows)."""
    import numpy as np

    from carnav_env.scenarios import make_scenario
    from controllers import make_policy
    from hw.adapter import RealTimeAdapter
    from hw.clock import ManualClock
    from hw.emulators.lms5xx_server import geometry_for
    from hw.emulators.vehicle import EmulatedVehicle, run_lockstep
    from hw.protocols import mip, nmea, sopas

    n = 200 if quick else 2000
    cfg = HwConfig()
    g = geometry_for(cfg.env.lidar)
    rng = np.random.default_rng(0)
    raw = tuple(int(v) for v in rng.integers(1, 40000, g.n))
    tel = sopas.ScanTelegram(
        channels16=(sopas.Channel("DIST1", g.scale, 0.0, g.start_angle, g.step, raw),)
    )
    frame_b, frame_a = sopas.encode_scan(tel, "B"), sopas.encode_scan(tel, "A")
    nav = mip.encode_data(
        mip.NavData(
            status=mip.NavStatus(2, 2, 0),
            llh=mip.NavLlh(14.0, 100.0, 2.0, 1),
            euler=mip.NavVec3(0.0, 0.0, 1.0, 1),
        )
    )
    gga = nmea.build_gga(3600.0, 14.0361, 100.7281, 1, 9, 0.9, 28.5, -26.5)
    rows = [
        (
            "hw: CoLa B scan decode (181 beams)",
            _per_call_us(lambda: sopas.decode_frame(frame_b), n),
            "us",
        ),
        (
            "hw: CoLa A scan decode (181 beams)",
            _per_call_us(lambda: sopas.decode_frame(frame_a), n),
            "us",
        ),
        (
            "hw: MIP NAV packet decode",
            _per_call_us(lambda: mip.decode_data(mip.decode_packet(nav)), n),
            "us",
        ),
        ("hw: NMEA GGA parse (pynmea2)", _per_call_us(lambda: nmea.parse_line(gga), n), "us"),
    ]
    layout = make_scenario("paper").sample(rng)
    cfg = HwConfig(target=layout.target, bounds=layout.bounds)
    clock = ManualClock()
    sim = 3.0 if quick else 30.0
    with EmulatedVehicle(cfg, layout, clock, np.random.default_rng(0)) as veh:
        adapter = RealTimeAdapter(
            veh.config, make_policy("potential-field", cfg.env), veh.hub, veh.daq, clock
        )
        step = adapter.step
        spent = [0.0]

        def timed_step(overrun: bool = False):
            t0 = time.perf_counter()
            rec = step(overrun)
            spent[0] += time.perf_counter() - t0
            return rec

        adapter.step = timed_step  # type: ignore[method-assign]
        veh.start()
        adapter.fsm.start()
        res = run_lockstep(adapter, veh, sim)
    rows += [
        ("hw: adapter tick (perception+policy+safety)", spent[0] / res.ticks * 1e3, "ms"),
        ("hw: emulated stack, lock-step, per tick", res.wall_time / res.ticks * 1e3, "ms"),
        ("hw: emulated stack, lock-step, sim/wall", res.sim_time / res.wall_time, "x"),
    ]
    return rows
