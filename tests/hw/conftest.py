"""Shared fixtures of the hw tests: one emulated end-to-end CLI run per session."""

import contextlib
import io

import pytest

from benchmarks.cli import main


@pytest.fixture(scope="session")
def emulated_run(tmp_path_factory):
    """``carnav hw --emulate --scenario paper --policy potential-field --lockstep`` with a raw log.

    Returns ``(exit code, stdout, raw log path)``.
    """
    raw = tmp_path_factory.mktemp("hw") / "paper.raw"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(
            [
                "hw",
                "--emulate",
                "--scenario",
                "paper",
                "--policy",
                "potential-field",
                "--lockstep",
                "--max-time",
                "60",
                "--raw-log",
                str(raw),
            ]
        )
    return rc, out.getvalue(), raw
