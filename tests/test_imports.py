"""The import law: what each entry point may import, checked in fresh interpreters.

``carnav --help`` and ``carnav <sub> --help`` import none of the heavy optional stacks,
a rollout with a classical policy imports neither torch nor stable-baselines3, and the
three packages import no learning or plotting stack. Each case runs in a subprocess
(``sys.modules`` of a fresh interpreter), so an eager import anywhere on the path fails it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.cli import SUBCOMMANDS
from controllers import policy_names

ROOT = Path(__file__).resolve().parent.parent

HELP_FORBIDDEN = ("torch", "stable_baselines3", "ray", "matplotlib", "scipy.stats", "rerun")
"""Never imported by ``carnav --help`` or ``carnav <sub> --help``."""
ROLLOUT_FORBIDDEN = ("torch", "stable_baselines3")
"""Never imported by ``carnav rollout`` with a classical (registered) policy."""
PACKAGE_FORBIDDEN = ("torch", "stable_baselines3", "ray", "matplotlib")
"""Never imported by ``import carnav_env``, ``import controllers`` or ``import hw``."""

DRIVER = """
import json, sys
what, args = sys.argv[1], json.loads(sys.argv[2])
if what == "import":
    __import__(args[0])
else:
    from benchmarks.cli import main
    try:
        status = main(args)
    except SystemExit as exc:  # --help exits 0 through argparse
        status = exc.code
    if status not in (0, None):
        sys.exit(f"carnav {args} exited with status {status}")
print(json.dumps(sorted(sys.modules)))
"""


def loaded_modules(what: str, args: list[str], cwd: Path) -> set[str]:
    """``sys.modules`` after ``carnav ARGS`` (``what="carnav"``) or ``import ARGS[0]``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", DRIVER, what, json.dumps(args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return set(json.loads(proc.stdout.splitlines()[-1]))


def offenders(modules: set[str], forbidden: tuple[str, ...]) -> list[str]:
    """The forbidden packages present in ``modules`` (a package or any of its submodules)."""
    return [f for f in forbidden if any(m == f or m.startswith(f + ".") for m in modules)]


@pytest.mark.parametrize(
    "args", [["--help"]] + [[c.name, "--help"] for c in SUBCOMMANDS], ids=" ".join
)
def test_help_imports_no_heavy_stack(args, tmp_path):
    modules = loaded_modules("carnav", args, tmp_path)
    if len(args) == 2:
        module = next(c.module for c in SUBCOMMANDS if c.name == args[0])
        assert module in modules  # the subcommand's own parser was built
        others = {c.module for c in SUBCOMMANDS} - {module}
        assert not others & modules  # and no other subcommand was imported
    assert offenders(modules, HELP_FORBIDDEN) == []


@pytest.mark.parametrize("policy", policy_names())
def test_classical_rollout_imports_neither_torch_nor_sb3(policy, tmp_path):
    modules = loaded_modules(
        "carnav", ["rollout", "--scenario", "empty", "--policy", policy], tmp_path
    )
    assert "controllers.evaluation" in modules  # the rollout ran
    assert offenders(modules, ROLLOUT_FORBIDDEN) == []


@pytest.mark.parametrize("package", ["carnav_env", "controllers", "hw"])
def test_packages_import_no_learning_or_plotting_stack(package, tmp_path):
    modules = loaded_modules("import", [package], tmp_path)
    assert package in modules
    assert offenders(modules, PACKAGE_FORBIDDEN) == []


def test_offenders_sees_submodules():
    assert offenders({"scipy", "scipy.stats._stats"}, ("scipy.stats",)) == ["scipy.stats"]
    assert offenders({"torchvision", "rerun_bindings"}, ("torch", "rerun")) == []
