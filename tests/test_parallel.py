"""Ray fan-out (controllers.parallel): the local workers' scheduling priority."""

from __future__ import annotations

import os

import pytest

from controllers.parallel import ray_map


def test_local_ray_workers_run_at_the_drivers_niceness(monkeypatch):
    """Ray would raise its workers' niceness by 15; on a shared machine that starves them."""
    pytest.importorskip("ray")
    monkeypatch.delenv("RAY_worker_niceness", raising=False)
    try:
        got = ray_map(lambda _: os.nice(0), [(0,), (1,)], "local", 2, progress=False)
    finally:
        os.environ.pop("RAY_worker_niceness", None)
    assert got == [os.nice(0), os.nice(0)]
