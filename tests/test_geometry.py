"""The compiled geometry helpers against independent references (shapely, exact maths)."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
import shapely

from carnav_env.geometry import point_segment_distance, wrap_angle


def _python_wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=False)
def _wrap_compiled_loop(values, out):
    for i in range(values.shape[0]):
        out[i] = wrap_angle(values[i])


def test_wrap_angle_is_python_float_modulo_bit_for_bit():
    """Called from Python or inlined into a kernel, the wrap equals Python's float ``%``
    formula bit for bit (edge values included) and lands in [-π, π)."""
    rng = np.random.default_rng(0)
    k = np.arange(-6, 7)
    edges = np.concatenate(
        [
            k * math.pi,
            k * math.pi + np.nextafter(0.0, 1.0),
            np.nextafter(k * math.pi, np.inf),
            np.nextafter(k * math.pi, -np.inf),
            [0.0, -0.0, 1e-300, -1e-300, 1e6, -1e6, 2.0 * math.pi, -2.0 * math.pi],
        ]
    )
    values = np.concatenate([edges, rng.uniform(-50.0, 50.0, 5000)])
    compiled = np.empty_like(values)
    _wrap_compiled_loop(values, compiled)
    ref = np.array([_python_wrap(v) for v in values.tolist()])
    from_python = np.array([wrap_angle(v) for v in values.tolist()])
    assert from_python.tobytes() == ref.tobytes()  # bits, signed zeros included
    assert compiled.tobytes() == ref.tobytes()
    assert np.all((ref >= -math.pi) & (ref <= math.pi))
    assert np.sum(ref == math.pi) == 1  # only by rounding, just below -π (see the docstring)
    small = np.abs(values) < 3.0
    assert np.allclose(ref[small], values[small], rtol=0, atol=1e-15)  # identity inside


def test_point_segment_distance_against_shapely():
    rng = np.random.default_rng(1)
    for _ in range(3000):
        p, a = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)
        e = rng.uniform(-3, 3, 2) * (rng.random() > 0.05)  # some zero-length segments
        d = point_segment_distance(p[0], p[1], a[0], a[1], e[0], e[1])
        line = shapely.LineString([a, a + e]) if np.any(e != 0) else shapely.Point(a)
        assert d == pytest.approx(shapely.Point(p).distance(line), abs=1e-12)
    # Known answers: beside the middle, beyond either end, on the segment.
    assert point_segment_distance(1.0, 2.0, 0.0, 0.0, 3.0, 0.0) == 2.0
    assert point_segment_distance(-3.0, 4.0, 0.0, 0.0, 3.0, 0.0) == 5.0
    assert point_segment_distance(7.0, 3.0, 0.0, 0.0, 3.0, 0.0) == 5.0
    assert point_segment_distance(1.5, 0.0, 0.0, 0.0, 3.0, 0.0) == 0.0
