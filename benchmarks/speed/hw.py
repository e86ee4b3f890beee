"""Hardware-stack speed: codec decode costs and the emulated stack's tick cost (``hw`` extra)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def _per_call_us(fn: Callable[[], Any], n: int) -> float:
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
    from controllers.registry import policy_env_config
    from hw.adapter import RealTimeAdapter
    from hw.clock import ManualClock
    from hw.config import HwConfig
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
    sim = 3.0 if quick else 30.0
    for policy in ("potential-field", "potential-field-global"):
        env = policy_env_config(policy, HwConfig().env)
        cfg = HwConfig(env=env, target=layout.target, bounds=layout.bounds)
        clock = ManualClock()
        with EmulatedVehicle(cfg, layout, clock, np.random.default_rng(0)) as veh:
            adapter = RealTimeAdapter(
                veh.config, make_policy(policy, cfg.env), veh.hub, veh.daq, clock
            )
            step = adapter.step
            ticks: list[float] = []

            def timed_step(overrun: bool = False, _step=step, _ticks=ticks):
                t0 = time.perf_counter()
                rec = _step(overrun)
                _ticks.append(time.perf_counter() - t0)
                return rec

            adapter.step = timed_step  # type: ignore[method-assign]
            veh.start()
            adapter.fsm.start()
            res = run_lockstep(adapter, veh, sim)
        t = np.array(ticks)
        if policy == "potential-field":
            rows += [
                ("hw: adapter tick (perception+policy+safety)", t.mean() * 1e3, "ms"),
                ("hw: emulated stack, lock-step, per tick", res.wall_time / res.ticks * 1e3, "ms"),
                ("hw: emulated stack, lock-step, sim/wall", res.sim_time / res.wall_time, "x"),
            ]
        else:
            rows += [
                (f"hw: adapter tick with {policy}, mean", t.mean() * 1e3, "ms"),
                (f"hw: adapter tick with {policy}, max", t.max() * 1e3, "ms"),
                (
                    f"hw: ticks of {policy} over the {adapter.dt * 1e3:.0f} ms period",
                    float(np.sum(t > adapter.dt)),
                    f"of {len(t)}",
                ),
            ]
    return rows
