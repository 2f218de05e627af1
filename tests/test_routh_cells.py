"""The batched cell verdicts of the (k, i) stability region (Section 5.3.2, Fig. 5.13) equal the
one-matrix-at-a-time path they replace: ``_eigvals_small_refined`` + ``classify_poles`` per cell,
exactly (the same LAPACK routines on the same matrices), over a family of random PI loops whose
scans include the cells near i = 0 where the integrator pole is refined from the inverse."""

import numpy as np
import pytest

from design.drive.routh_region import (
    _affine_from_poly,
    _eigvals_small_refined,
    _stable_cells,
    pi_characteristic_polynomial,
)
from design.drive.siso import classify_poles


def _scalar(A0, A1, mids):
    out = []
    for m in mids:
        e = _eigvals_small_refined(A0 + float(m) * A1)
        out.append(e is not None and classify_poles(e, dt=None, scale=0.0) == "stable")
    return np.array(out)


@pytest.mark.parametrize("seed", range(12))
def test_batched_cells_equal_the_scalar_path(seed):
    import control as ct

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    den = np.poly(-rng.uniform(0.1, 50.0, n) * rng.choice([1, 1, 1, -0.05], n))
    num = rng.uniform(0.5, 5.0, int(rng.integers(1, n)))
    char = pi_characteristic_polynomial(ct.tf(num, den))
    mids = np.concatenate([[0.0], np.geomspace(1e-7, 1e5, 60)])
    for k in (0.01, 1.0, 30.0):
        A0, A1 = _affine_from_poly(char, k)
        got = _stable_cells(A0, A1, mids)
        assert got.dtype == bool
        np.testing.assert_array_equal(got, _scalar(A0, A1, mids))


def test_no_cells():
    A0, A1 = np.diag([-1.0, -2.0]), np.eye(2)
    assert _stable_cells(A0, A1, np.zeros(0)).size == 0


def test_a_singular_cell_is_not_stable():
    """A zero eigenvalue (``A(i)`` singular): not stable, as in the scalar path (None)."""
    A0, A1 = np.array([[0.0, 1.0], [0.0, -1.0]]), np.zeros((2, 2))
    assert not _stable_cells(A0, A1, np.array([1.0, 2.0])).any()
    assert not _scalar(A0, A1, [1.0, 2.0]).any()


def test_region_without_the_routh_cross_check_is_the_same_region():
    """check_routh=False (the robust gate's band) leaves the region as it is and only drops
    the per-cell Routh cross-check (routh_agrees None)."""
    import control as ct

    from design.drive.routh_region import stability_region

    char = pi_characteristic_polynomial(ct.tf([2.0, 1.0], [1.0, 0.5, 4.0, 0.2]))
    full = stability_region(char, np.logspace(-1, 2, 5), i_max=1e3, n_scan=40)
    bare = stability_region(char, np.logspace(-1, 2, 5), i_max=1e3, n_scan=40,
                            check_routh=False)
    assert all(full.routh_agrees) and bare.routh_agrees is None
    assert bare.to_dict() == {**full.to_dict(), "routh_agrees": None}

