"""Cubic spline of the Gaussian and its knot optimisation (Section 2.3.3, Tables 2.5 and 2.6)."""

import numpy as np
import pytest

from design.muscle.curves import TABLE_2_5, TABLE_2_6, SplineCurve, gaussian_x
from design.muscle.spline_fit import clamped_spline_values, fit_knots
from sysid.errors import WorkbenchError

# RMS over 1000 points with Table 2.5's own knots (the issue's reference values, 3 digits)
TABLE_KNOT_RMS = {4: 0.0414, 6: 0.00564, 8: 0.00367, 10: 0.00205}


@pytest.mark.parametrize("m", [4, 6, 8, 10])
def test_rms_of_table_2_5_knots(m):
    rms = SplineCurve.clamped(TABLE_2_5[m][0]).rms_error(n_points=1000)
    # the reference is rounded to 3 significant digits: half a unit of the last digit
    assert rms == pytest.approx(TABLE_KNOT_RMS[m], rel=1.3e-3)


def test_spline_is_clamped_and_interpolates():
    s = SplineCurve.clamped(TABLE_2_5[6][0])
    xs = np.array(s.breaks)
    assert np.allclose(s.value_x(xs), gaussian_x(xs), atol=1e-14)
    assert abs(s.slope_x(np.array([0.25]))[0]) < 1e-13
    assert abs(s.slope_x(np.array([1.75]))[0]) < 1e-13
    assert s.value_x(np.array([0.2, 1.8])).tolist() == [0.0, 0.0]
    # the fast solver used by the knot search is the same spline as scipy's
    x = np.linspace(0.25, 1.75, 997)
    assert np.max(np.abs(clamped_spline_values(xs, x) - s.value_x(x))) < 1e-13


def test_table_2_6_coefficients_from_table_2_5_knots():
    """Table 2.6 is the m = 6 spline in the power basis of x = L/L0. Its knots are printed with
    3 decimals, so coefficients agree to ~0.3 absolute (they are ill conditioned, up to 152) and
    the curves to 0.03."""
    mine = np.array(SplineCurve.clamped(TABLE_2_5[6][0]).power_coefficients())
    printed = np.array(TABLE_2_6)
    assert np.max(np.abs(mine - printed)) < 0.3
    x = np.linspace(0.25, 1.75, 1000)
    diff = SplineCurve.table_2_6().value_x(x) - SplineCurve.clamped(TABLE_2_5[6][0]).value_x(x)
    assert np.max(np.abs(diff)) < 0.03


@pytest.mark.parametrize("seed", range(4))
def test_spline_batch_rows_are_the_one_row_call_bit_for_bit(seed):
    """The knot search's finite-difference Jacobian evaluates z and its perturbations in one
    batch: each row must be the one-row call exactly (else the Jacobian is not the 2-point one),
    and both are scipy's clamped CubicSpline to rounding: knots on grid points, points outside
    the knots, unsorted points, 2 to 12 knots."""
    from scipy.interpolate import CubicSpline

    from design.muscle.spline_fit import clamped_spline_batch

    rng = np.random.default_rng(seed)
    grids = [np.linspace(0.25, 1.75, 1000), np.sort(rng.uniform(0.0, 2.0, 37)),
             rng.uniform(0.0, 2.0, 29), np.array([1.0])]
    for n in (2, 3, 5, 8, 12):
        inner = np.sort(rng.uniform(0.3, 1.7, (6, n - 2)), axis=1)
        inner[::2] = np.round(inner[::2], 3)  # on the 1000-point grid's spacing
        xs = np.concatenate([np.full((6, 1), 0.25), inner, np.full((6, 1), 1.75)], axis=1)
        xs = xs[np.all(np.diff(xs, axis=1) > 1e-3, axis=1)]
        for x in grids:
            batch = clamped_spline_batch(xs, x)
            rows = np.array([clamped_spline_values(row, x) for row in xs])
            assert batch.shape == (len(xs), x.size) and np.array_equal(batch, rows)
            for row, values in zip(xs, batch, strict=True):
                ref = CubicSpline(row, gaussian_x(row), bc_type="clamped")(x)
                assert np.max(np.abs(values - ref)) < 1e-12


@pytest.mark.parametrize("m", [4, 6, 8, 10])
def test_knot_optimiser_matches_or_beats_table_2_5(m):
    fit = fit_knots(m, n_random=3, seed=[4, 6, 8, 10].index(m))
    # the RMS of the table's own knots, and (m >= 6) the printed LMS column of Table 2.5
    assert fit.rms <= fit.rms_table_2_5
    if m >= 6:
        assert fit.rms <= TABLE_2_5[m][1]
    assert 1.0 in fit.knots and len(fit.knots) == m - 1
    assert all(0.25 < k < 1.75 for k in fit.knots)
    assert np.all(np.diff(fit.knots) > 0)
    # the reported RMS is the RMS of the returned knots
    assert SplineCurve.clamped(fit.knots).rms_error() == pytest.approx(fit.rms, rel=1e-10)


def test_bad_knots_raise():
    with pytest.raises(WorkbenchError, match="increasing"):
        SplineCurve.clamped([1.0, 0.8])
    with pytest.raises(WorkbenchError, match="even"):
        fit_knots(5)


def _rms(knots):
    x = np.linspace(0.25, 1.75, 1000)
    xs = np.concatenate([[0.25], knots, [1.75]])
    return float(np.sqrt(np.mean((gaussian_x(x) - clamped_spline_values(xs, x)) ** 2)))


@pytest.mark.slow  # exhaustive knot searches, 5-6 s CPU (issue 23)
def test_m4_with_l0_kept_is_the_exhaustive_optimum_above_the_printed_value():
    """Table 2.5, m = 4: with L0 a knot only two knots are free, so a dense grid over both (and
    over the splits with both knots on one side) gives the global optimum of eq. (2.26). The
    optimiser reaches it; it is 0.04117, above the printed 0.040926, which no two knots around
    L0 reach under this RMS (docs/muscles.md, ambiguity 5)."""
    fit = fit_knots(4, n_random=3)
    g = np.linspace(0.26, 1.74, 149)
    grid_best = min(_rms(sorted([a, 1.0, b])) for a in g for b in g
                    if abs(a - 1) > 5e-3 and abs(b - 1) > 5e-3 and abs(a - b) > 5e-3)
    assert fit.rms <= grid_best + 1e-9
    assert fit.rms == pytest.approx(0.0411672, abs=2e-7)
    assert fit.rms > TABLE_2_5[4][1]


@pytest.mark.slow  # exhaustive knot searches, 5-6 s CPU (issue 23)
def test_eq_2_26_with_every_knot_free_beats_the_printed_table_for_m4_and_m6():
    """Eq. (2.26) minimises over all m - 1 knots in (0.25, 1.75): with L0 free as well, m = 4
    reaches 0.03604 and beats the printed 0.040926 (m >= 6 beat it with L0 kept already)."""
    for m in (4, 6):
        fit = fit_knots(m, n_random=3, keep_l0=False)
        assert not fit.keep_l0 and len(fit.knots) == m - 1
        assert fit.rms <= TABLE_2_5[m][1]
        assert _rms(fit.knots) == pytest.approx(fit.rms, rel=1e-10)
    assert fit_knots(4, n_random=3, keep_l0=False).rms == pytest.approx(0.0360440, abs=2e-7)


@pytest.mark.parametrize(("n_left", "n_right"), [(0, 2), (2, 0), (1, 1), (0, 3), (3, 2)])
def test_every_layout_places_its_knots_and_inverts(n_left, n_right):
    """A layout with n_left knots left of L0 and n_right right of it maps its z to exactly that
    many knots on each side (with n_left = 0 the right half once read z from its second number
    and gave one knot too few) and z_of inverts it."""
    from design.muscle.spline_fit import _Layout

    lay = _Layout(n_left, n_right)
    z = np.random.default_rng(n_left + 7 * n_right).normal(size=lay.size)
    knots = lay.knots(z)
    assert np.sum(knots < 1.0) == n_left and np.sum(knots > 1.0) == n_right
    assert np.count_nonzero(knots == 1.0) == 1 and np.all(np.diff(knots) > 0)
    assert np.allclose(lay.knots(lay.z_of(knots)), knots, rtol=0, atol=1e-14)
    # the uniform start: equal gaps in each half
    assert np.allclose(np.diff(lay.knots(np.zeros(lay.size))[n_left:]), 0.75 / (n_right + 1))


def test_table_knots_are_among_the_starts():
    """A start at Table 2.5's own knots never ends worse than those knots (m = 8, whose table
    split 2 left / 4 right is inside the searched splits)."""
    fit = fit_knots(8, n_random=0, hops=0)
    assert fit.rms <= _rms(list(TABLE_2_5[8][0]))


def test_rounding_band_of_a_linear_metric_is_exact():
    """Independent truth: for metric = sum of the knots the band is value ± (free knots) · 5e-4
    (L0 = 1 stays fixed)."""
    from design.muscle.spline_evidence import rounding_band

    b = rounding_band(lambda k: float(np.sum(k)), [0.4, 1.0, 1.6])
    assert b.value == pytest.approx(3.0)
    assert (b.low, b.high) == (pytest.approx(3.0 - 1e-3), pytest.approx(3.0 + 1e-3))


def test_table_2_6_fixes_the_unrounded_m6_knots():
    """Table 2.6's 24 coefficients (2 decimals) are reproduced by the clamped spline on knots that
    round to Table 2.5's m = 6 row; the fit's largest residual, 0.0109, is about two half-units of
    the printed last digit (rms 0.0042 against 0.0029 for pure rounding)."""
    from design.muscle.spline_evidence import knots_from_table_2_6

    t = knots_from_table_2_6()
    assert np.max(np.abs(np.array(t.knots) - TABLE_2_5[6][0])) < 5e-4
    assert t.max_coefficient_residual < 0.011
    assert t.rms_coefficient_residual < 0.005


def test_printed_lms_column_against_our_rms():
    """docs/muscles.md, ambiguity 5: under our RMS (1000 points incl. ends) the printed LMS value
    of m = 6, 8, 10 lies inside the range the RMS takes over the 3-decimal rounding of their
    knots, and m = 4's does not (its range starts 1.04 % above it). At the unrounded m = 6 knots
    recovered from Table 2.6 (1-sigma 4e-6) our RMS is 0.96 % above the printed value too."""
    from design.muscle.spline_evidence import knots_from_table_2_6, rounding_band

    def ours(k):
        return SplineCurve.clamped(k).rms_error(n_points=1000)

    bands = {m: rounding_band(ours, TABLE_2_5[m][0]) for m in TABLE_2_5}
    for m in (6, 8, 10):
        assert bands[m].contains(TABLE_2_5[m][1])
    assert bands[4].low / TABLE_2_5[4][1] == pytest.approx(1.0104, abs=2e-4)
    at_2_6 = ours(knots_from_table_2_6().knots) / TABLE_2_5[6][1]
    assert at_2_6 == pytest.approx(1.0096, abs=3e-4)
