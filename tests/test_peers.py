import math
import sys

import pytest

from benchmarks.speed import peers


def test_bench_without_irsim_returns_not_installed_row(monkeypatch):
    monkeypatch.setitem(sys.modules, "irsim", None)  # makes ``import irsim`` raise ImportError
    rows = peers.bench(quick=True)
    assert len(rows) == 1
    name, value, unit = rows[0]
    assert name == "ir-sim not installed (pip install 'carnav[peers]')"
    assert math.isnan(value)
    assert unit == ""


def test_irsim_steps_per_second_is_finite_and_positive():
    pytest.importorskip("irsim")
    rate = peers.irsim_steps_per_second(200)
    assert math.isfinite(rate)
    assert rate > 0
