"""Routh-Hurwitz tables and the PI stability region (design.drive.routh, thesis Section 5.3.2)."""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from design.drive.routh import routh_stable, routh_table
from design.drive.routh_region import pi_characteristic_polynomial, stability_region
from sysid.errors import DataError

s = ct.tf("s")


# --------------------------------------------------------------------- explicit special cases
def test_hurwitz_cubic_is_stable_with_textbook_column():
    """(s+1)(s+2)(s+3) = s^3 + 6s^2 + 11s + 6: first column 1, 6, 10, 6 (rows scaled to
    max|entry| = 1, so compare ratios row by row)."""
    t = routh_table([1, 6, 11, 6])
    assert t.stable and t.rhp_roots == 0 and not t.special_cases
    assert t.powers == (3, 2, 1, 0)
    assert t.rows[0][0] / t.rows[0][1] == pytest.approx(1 / 11)
    assert t.rows[1][0] / t.rows[1][1] == pytest.approx(6 / 6)
    assert all(c > 0 for c in t.first_column)


@pytest.mark.parametrize("eps", [1e-3, 1e-5, 1e-7, 1e-9])
def test_zero_first_column_epsilon_case_independent_of_epsilon(eps):
    """s^4 + s^3 + 2s^2 + 2s + 3: the s^2 row starts with 0 (2 - 2), epsilon method gives two
    sign changes = two RHP roots, whatever the small epsilon."""
    t = routh_table([1, 1, 2, 2, 3], epsilon=eps)
    assert [c.kind for c in t.special_cases] == ["epsilon"]
    assert t.special_cases[0].power == 2
    assert t.rhp_roots == 2 and t.status == "unstable" and t.epsilon_consistent
    assert np.sum(np.roots([1, 1, 2, 2, 3]).real > 0) == 2


def test_zero_row_auxiliary_polynomial_unstable():
    """s^5 + 2s^4 + 24s^3 + 48s^2 - 25s - 50: the s^3 row vanishes; the auxiliary polynomial
    2s^4 + 48s^2 - 50 = 2(s^2 + 25)(s^2 - 1) gives the axis roots +-5j and one RHP root (+1)."""
    t = routh_table([1, 2, 24, 48, -25, -50])
    (sc,) = t.special_cases
    assert sc.kind == "zero_row" and sc.power == 3
    aux = np.array(sc.auxiliary)
    np.testing.assert_allclose(aux / aux[0], [1, 24, -25], rtol=1e-12)
    assert t.rhp_roots == 1 and t.status == "unstable"
    np.testing.assert_allclose(sorted(r.imag for r in t.imaginary_axis_roots), [-5, 5],
                               rtol=1e-12)


def test_zero_row_marginally_stable():
    """s^4 + 5s^2 + 4 = (s^2+1)(s^2+4): zero row at s^3, axis roots +-j, +-2j, marginal."""
    t = routh_table([1, 0, 5, 0, 4])
    assert t.status == "marginal" and t.marginal and not t.stable and t.rhp_roots == 0
    np.testing.assert_allclose(sorted(r.imag for r in t.imaginary_axis_roots), [-2, -1, 1, 2],
                               rtol=1e-12)


def test_repeated_axis_roots_are_unstable():
    """(s^2 + 1)^2: a nested zero row; double roots on the axis grow like t sin t."""
    t = routh_table([1, 0, 2, 0, 1])
    assert t.status == "unstable" and t.rhp_roots == 0
    assert [c.kind for c in t.special_cases] == ["zero_row", "zero_row"]


def test_root_at_origin_is_marginal():
    t = routh_table([1, 3, 2, 0])  # s(s+1)(s+2)
    assert t.status == "marginal"
    assert t.imaginary_axis_roots == (0j,)


def test_scaling_invariance_and_negative_leading():
    """Scaling by -1e6 leaves the roots and the verdict unchanged."""
    a, b = routh_table([1, 2, 3, 4, 5]), routh_table([-1e6, -2e6, -3e6, -4e6, -5e6])
    assert a.rhp_roots == b.rhp_roots == 2
    np.testing.assert_allclose(a.first_column, b.first_column)


def test_to_dict_json_and_bad_input():
    d = routh_table([1, 1, 2, 2, 3]).to_dict()
    json.dumps(d, allow_nan=False)
    assert d["special_cases"][0]["kind"] == "epsilon"
    for bad in ([], [0, 0], [1, float("nan")], [[1, 2], [3, 4]]):
        with pytest.raises(DataError):
            routh_table(bad)


# --------------------------------------------------------------------- property test
_MARGIN = 1e-3


@st.composite
def _polynomials(draw):
    degree = draw(st.integers(1, 10))
    if draw(st.booleans()):
        coeffs = draw(st.lists(st.integers(-9, 9), min_size=degree + 1, max_size=degree + 1))
    else:
        coeffs = draw(st.lists(st.floats(-10, 10, allow_nan=False, allow_infinity=False,
                                         allow_subnormal=False),
                               min_size=degree + 1, max_size=degree + 1))
    return [float(c) for c in coeffs]


@pytest.mark.slow  # 3000 hypothesis polynomials, ~12 s CPU (issue 23)
@settings(max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.filter_too_much,
                                                                   HealthCheck.too_slow])
@given(_polynomials())
def test_routh_agrees_with_eigenvalues(coeffs):
    """Routh's RHP count equals the count from np.roots (companion-matrix eigenvalues).

    Excluded (ill-conditioned for *both* methods): zero leading coefficient, a range of the
    non-zero coefficients above 1e6, and any root within _MARGIN * max(1, |r|) of the
    imaginary axis (1e-3 relative: far above np.roots' error for simple roots, ~1e-13, and
    above the ~1e-5 spread of a computed triple root); polynomials whose RHP count changes
    under a 1e-9 relative perturbation of the coefficients are excluded as well.
    """
    c = np.array(coeffs)
    nz = np.abs(c[c != 0])
    assume(c[0] != 0 and np.max(nz) < 1e6 * np.min(nz))   # coefficient range below 1e6
    r = np.roots(c)
    assume(np.all(np.abs(r.real) > _MARGIN * np.maximum(1.0, np.abs(r))))
    r2 = np.roots(c * (1 + 1e-9 * np.arange(1, c.size + 1)))
    assume(np.array_equal(np.sort(r.real > 0), np.sort(r2.real > 0)))
    t = routh_table(c)
    n_rhp = int(np.sum(r.real > 0))
    assert t.rhp_roots == n_rhp
    assert t.stable == (n_rhp == 0)


def test_epsilon_in_two_rows_does_not_miscount():
    """s^7 - s^3 - 2 s^2 - 3 (found by the property test below): epsilon enters the s^6 and
    the s^5 rows and the fixed-epsilon table shows 5 sign changes for 3 RHP roots (np.roots:
    0.50 +- 0.97j and 1.38). The count then comes from (s + 1) s^7 p(1/s), whose table has
    no special case."""
    c = [1.0, 0.0, 0.0, 0.0, -1.0, -2.0, 0.0, -3.0]
    t = routh_table(c)
    assert int(np.sum(np.roots(c).real > 0)) == 3
    assert t.sign_changes == 5 and t.rhp_roots == 3
    assert t.rhp_roots_from != "table" and t.status == "unstable"
    assert routh_table([1, 1, 2, 2, 3]).rhp_roots == 2


@pytest.mark.slow  # many Routh tables, ~3 s CPU (issue 23)
@settings(max_examples=1000, deadline=None)
@given(_polynomials())
def test_fast_routh_verdict_equals_table(coeffs):
    """routh_stable (the stability-region scans' fast path) gives routh_table(...).stable."""
    assume(coeffs[0] != 0)
    assert routh_stable(coeffs) == routh_table(coeffs).stable


# --------------------------------------------------------------------- stability region
def test_pi_characteristic_polynomial_matches_hand_expansion():
    """den*s + (k s + i)*num for G = 1/((s+1)(s+2)(s+3)): s^4 + 6s^3 + 11s^2 + (6+k)s + i."""
    char = pi_characteristic_polynomial(1 / ((s + 1) * (s + 2) * (s + 3)))
    np.testing.assert_allclose(char(7.0, 13.0), [1, 6, 11, 13, 13])


def test_stability_region_equals_analytic_routh_bound():
    """PI on G = 1/((s+1)(s+2)(s+3)): Routh on s^4 + 6s^3 + 11s^2 + (6+k)s + i gives
    b1 = (60 - k)/6 and c1 > 0 <=> i < (60 - k)(6 + k)/36 (with 0 < i, -6 < k < 60).
    The bisection runs to 1e-10 relative, so the bound is asserted to 1e-8."""
    char = pi_characteristic_polynomial(1 / ((s + 1) * (s + 2) * (s + 3)))
    ks = [0.0, 5.0, 10.0, 20.0, 40.0, 55.0, 59.0]
    region = stability_region(char, ks, i_max=40.0)
    analytic = [(60 - k) * (6 + k) / 36 for k in ks]
    np.testing.assert_allclose(region.i_upper, analytic, rtol=1e-8)
    assert region.status == ("bounded",) * len(ks)
    assert region.all_cross_checks_pass
    assert np.all(np.abs(region.max_real_part_at_boundary) < 1e-6)
    json.dumps(region.to_dict(), allow_nan=False)


def test_stability_region_no_stable_i_and_unbounded():
    """k = 60 makes b1 = 0 (no stable i); G = 1/(s+1) with PI is stable for every i > 0."""
    char = pi_characteristic_polynomial(1 / ((s + 1) * (s + 2) * (s + 3)))
    region = stability_region(char, [60.0, 80.0], i_max=10.0)
    assert region.status == ("none", "none")
    assert region.i_upper == (None, None)
    assert region.to_dict()["i_upper"] == [None, None]
    first = stability_region(pi_characteristic_polynomial(1 / (s + 1)), [1.0], i_max=1e3)
    assert first.status == ("at_i_max",) and first.i_upper[0] == 1e3


def test_stability_region_bad_input():
    char = pi_characteristic_polynomial(1 / (s + 1))
    with pytest.raises(DataError):
        stability_region(char, [1.0], i_max=0.0)
    with pytest.raises(DataError, match="continuous"):
        pi_characteristic_polynomial(ct.tf([1], [1, -0.5], 0.001))


def _eig_stable(G, k, i):
    """Closed-loop eigenvalues of the PI k + i/s on G, built by python-control."""
    C = ct.ss([[0.0]], [[1.0]], [[i]], [[k]])
    e = np.linalg.eigvals(ct.feedback(ct.series(C, G), 1).A)
    return bool(np.all(e.real < 0))


def test_torque_plant_region_includes_small_k_and_equals_eigenvalues():
    """Issue 11: the old scan started at i_max/64 and reported "no stable i" for k = 0.1, 1, 3
    on the default torque plant. The region is exact from i = 0: at every k of a grid that
    includes small k, the closed-loop eigenvalues are stable just below each reported bound
    and unstable just above it, and stable at every probe inside the interval."""
    from design.drive.plant import PIGains, torque_plant
    from sysid.models import DriveModel

    G = torque_plant(DriveModel.thesis(), PIGains(0.00312, 0.312), load="clamped")
    ks = [0.1, 0.3, 1.0, 3.0, 10.0, 30.0]
    region = stability_region(G, ks, i_max=1e5)
    assert region.status == ("bounded",) * len(ks) and region.all_cross_checks_pass
    for k, (iv,) in zip(ks, region.intervals, strict=True):
        lo, hi = iv
        assert lo == 0.0
        assert _eig_stable(G, k, hi * (1 - 1e-6)) and not _eig_stable(G, k, hi * (1 + 1e-6))
        for f in np.geomspace(1e-6, 0.999, 15):
            assert _eig_stable(G, k, f * hi)
    # small k: stable for i below a few hundred, as the eigenvalues show (not "none")
    assert 200 < region.i_upper[0] < 300 and region.i_upper[2] < region.i_upper[3]


@pytest.mark.slow  # ~2 s CPU (issue 23)
def test_region_with_two_stable_intervals_is_found_whole():
    """A plant whose stable i form two separate intervals for some k (hold-out: a lightly
    damped resonance that the integral gain first destabilises, then re-stabilises) is
    reported with both intervals; a dense eigenvalue scan over i agrees cell by cell."""
    G = ct.ss((s**2 + 0.5 * s + 2) / ((s + 1) * (s**2 + 0.04 * s + 1)))
    ks = [0.01, 0.2, 1.0, 5.0]
    region = stability_region(G, ks, i_max=500.0)
    assert [len(iv) for iv in region.intervals] == [2, 2, 2, 1]
    assert not region.contiguous[0] and region.status[0] == "at_i_max"
    for k, ivs in zip(ks, region.intervals, strict=True):
        probe = np.geomspace(1e-6, 500.0, 600)
        truth = np.array([_eig_stable(G, k, i) for i in probe])
        mine = np.array([any(lo < i < hi for lo, hi in ivs) for i in probe])
        # probes closer than 1e-6 relative to a bound may fall either way
        edges = np.array([b for iv in ivs for b in iv if b > 0])
        far = np.all(np.abs(probe[:, None] - edges[None, :]) > 1e-6 * probe[:, None], axis=1) \
            if edges.size else np.ones(probe.size, bool)
        assert np.array_equal(truth[far], mine[far]), (k, ivs)


def test_region_from_polynomial_agrees_with_routh_in_every_cell():
    char = pi_characteristic_polynomial(1 / ((s + 1) * (s + 2) * (s + 3)))
    region = stability_region(char, [0.0, 0.5, 5.0, 30.0], i_max=40.0)
    assert np.all(region.routh_agrees)
    d = region.to_dict()
    assert d["intervals"][0] == [[0.0, pytest.approx(10.0, rel=1e-9)]]
