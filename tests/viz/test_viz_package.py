"""The viz package's boundary: what ``import carnav_env`` pulls in, and what it re-exports."""

from __future__ import annotations

import subprocess
import sys

from viz_fixtures import REPO


def _imports(code: str) -> str:
    """Run ``code`` in a fresh interpreter at the repository root; return its stdout."""
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


def test_importing_carnav_env_does_not_import_rerun_or_the_viz_package():
    code = (
        "import sys, carnav_env, carnav_env.env\n"
        "print(sorted(m for m in sys.modules if m == 'rerun' or m.startswith('carnav_env.viz')))"
    )
    assert _imports(code) == "[]"


def test_the_package_reexports_its_public_names_from_their_modules():
    code = (
        "import sys, carnav_env.viz as v\n"
        "print('rerun' in sys.modules, *(f'{n}:{getattr(v, n).__module__}' for n in v.__all__ "
        "if hasattr(getattr(v, n), '__module__')))"
    )
    rerun_loaded, *origins = _imports(code).split()
    assert rerun_loaded == "True"
    assert sorted(origins) == [
        "EpisodeRecorder:carnav_env.viz.recorder",
        "GridSpecLike:carnav_env.viz.scene",
        "LayoutLike:carnav_env.viz.scene",
        "RecordEpisode:carnav_env.viz.wrapper",
        "RecorderConfig:carnav_env.viz.recorder",
        "has_display:carnav_env.viz.recorder",
        "make_blueprint:carnav_env.viz.blueprint",
        "open_recorder:carnav_env.viz.recorder",
    ]
