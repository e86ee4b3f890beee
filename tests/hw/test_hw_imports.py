"""Import rules: the adapter, drivers, codecs and safety layer never load the simulator."""

import ast
import subprocess
import sys
from pathlib import Path

import hw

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
    "hw.protocols.analog",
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


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_the_volt_scaling_is_a_protocol_that_breaks_the_backend_cycle():
    drivers = Path(hw.__file__).parent / "drivers"
    daq, interface = _imports(drivers / "daq_analog.py"), _imports(drivers / "actuators.py")
    assert "hw.drivers.actuators" not in daq and "hw.protocols.analog" in daq
    assert "hw.drivers.daq_analog" in interface  # the factory's lazy import: one way only
