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



def test_plant_rows_are_cached_on_the_matrices_with_the_fresh_numbers():
    """Two regions of one plant with k sets that share values (the designed and the firmware
    torque gains of the design, Fig. 5.13) reuse the shared rows: the regions equal those of a
    cold cache, and another plant's matrices are not mistaken for them."""
    import control as ct

    from design.drive import routh_region
    from design.drive.routh_region import stability_region

    G = ct.ss(ct.tf([2.0, 30.0], [1.0, 3.0, 40.0, 10.0]))
    ks = [0.5, 1.0, 3.0]
    routh_region._plant_row.cache_clear()
    cold = [stability_region(G, ks + [x], i_max=1e4) for x in (2.0, 2.5)]
    assert routh_region._plant_row.cache_info().hits == 3
    routh_region._plant_row.cache_clear()
    assert stability_region(G, ks + [2.5], i_max=1e4) == cold[1]
    other = stability_region(ct.ss(ct.tf([2.0, 30.0], [1.0, 3.0, 20.0, 10.0])), ks,
                             i_max=1e4)
    assert other.i_upper != cold[0].i_upper[:3]
