"""bench/tune.py's peers (issue 21) are right before they are fast: the vectorised brute force
(``|1 + k a + i b|²`` as a quadratic form in (k, i), one matrix product per block of gain
pairs) gives, for a family of random rows and gains, the smallest ``|1 + L| − |k c + i d|``
that a direct complex evaluation gives; SLSQP's constraint Jacobian is the finite-difference
one. The smoke run itself is in tests/test_bench_smoke.py."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from design.drive.plant import PIGains

_PATH = Path(__file__).resolve().parents[1] / "bench" / "tune.py"
_spec = importlib.util.spec_from_file_location("bench_tune", _PATH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def _rows(rng, n_plain=(30, 17), n_disc=11):
    def cplx(n, scale):
        return scale * (rng.normal(size=n) + 1j * rng.normal(size=n))

    rows = [bench.Rows(cplx(n, 3.0), cplx(n, 5.0)) for n in n_plain]
    rows.append(bench.Rows(cplx(n_disc, 3.0), cplx(n_disc, 5.0), np.abs(cplx(n_disc, 0.2)) + 0j,
                           cplx(n_disc, 0.2)))
    return rows


def _direct(rows, k, i):
    out = np.full(k.size, np.inf)
    for j in range(k.size):
        for r in rows:
            m = np.abs(1 + k[j] * r.a + i[j] * r.b)
            if r.c is not None:
                m = m - np.abs(k[j] * r.c + i[j] * r.d)
            out[j] = min(out[j], m.min())
    return out


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), block=st.integers(1, 70))
def test_worst_margins_is_the_direct_minimum(seed, block):
    """Any block size, any rows: the quadratic-form brute force equals the direct minimum to
    1e-9 (relative to the terms' size); negative squares from round-off clip at zero."""
    rng = np.random.default_rng(seed)
    rows = _rows(rng)
    k, i = rng.uniform(0, 1, 57), rng.uniform(0, 1, 57)
    got = bench.worst_margins(rows, k, i, block=block)
    want = _direct(rows, k, i)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * (1 + np.abs(want).max()))


def test_worst_margins_finds_the_critical_point():
    """A row with 1 + L = 0 at the chosen gains has margin 0 there (the brute force does not
    lose the exact root to the square root's clipping)."""
    a, b = np.array([-2.0 + 0j]), np.array([-1.0 + 0j])     # 1 + 0.25·a + 0.5·b = 0
    m = bench.worst_margins([bench.Rows(a, b)], np.array([0.25, 0.0]), np.array([0.5, 0.0]))
    assert m == pytest.approx([0.0, 1.0], abs=1e-12)


def test_slsqp_jacobian_is_the_finite_difference_one(rng):
    """The exact Jacobian SLSQP gets, against central differences at a generic point."""
    from scipy.optimize import minimize

    rows = _rows(rng)
    start = PIGains(0.3, 0.4)
    captured = {}

    def spy(*args, **kw):
        captured.update(kw["constraints"][0])
        return minimize(*args, **kw)

    bench_minimize = bench.minimize
    bench.minimize = spy
    try:
        bench._slsqp(rows, start, k_max=10.0)
    finally:
        bench.minimize = bench_minimize
    fun, jac = captured["fun"], captured["jac"]
    x = np.array([0.7, 1.3])
    h = 1e-6
    fd = np.column_stack([(fun(x + h * e) - fun(x - h * e)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(jac(x), fd, rtol=1e-5, atol=1e-7)
