"""Import rules: the adapter, drivers, codecs and safety layer never load the simulator."""

import subprocess
import sys

CORE = [
    "hw",
    "hw.types",
    "hw.clock",
    "hw.config",
    "hw.safety",
    "hw.observation",
    "hw.adapter",
    "hw.recorder",
    "hw.protocols.sopas",
    "hw.protocols.mip",
    "hw.protocols.nmea",
    "hw.drivers.lms5xx",
    "hw.drivers.gx3_45",
    "hw.drivers.nmea_gnss",
    "hw.drivers.actuators",
    "hw.drivers.daq_analog",
]


def test_core_hw_modules_do_not_import_the_simulator_and_have_no_side_effects():
    code = (
        "import sys, threading\n"
        + "".join(f"import {m}\n" for m in CORE)
        + "bad = sorted(m for m in sys.modules if m in ('pymunk', 'carnav_env.world', "
        "'carnav_env.env', 'carnav_env.scenarios') or m.startswith('hw.emulators'))\n"
        "print(','.join(bad) + '|' + str(threading.active_count()))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "|1"  # nothing forbidden loaded, no thread started
