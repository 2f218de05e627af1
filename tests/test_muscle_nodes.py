"""Regions and stiffness nodes: fig. 2.10, eqs. 2.18-2.24, 3.1, 3.2, Table 2.4, Section 2.3.4."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from design.muscle.curves import TABLE_2_5, GaussianCurve, SplineCurve
from design.muscle.model import four_muscle_setup, two_muscle_setup
from design.muscle.nodes import (
    all_active_node_quadratic,
    find_nodes,
    node_1_exists_eq_2_22,
    node_eq_3_1,
    node_prediction_study,
    regions,
    two_muscle_nodes_quadratic,
)
from design.muscle.surfaces import TABLE_3_5


def test_table_2_4_node_at_0_05_for_ratio_1_5_eq_2_21():
    s = two_muscle_setup()          # Table 2.4 "Node occurrence": L_off2 = -0.025, w = 0.5
    n1, n2, n3 = two_muscle_nodes_quadratic(s, 1.5)
    assert n1.exists and n1.alpha == pytest.approx(0.05, abs=1e-15)
    assert not n2.exists and not n3.exists
    # the numeric finder agrees with the analytic root on the quadratic curve
    found = find_nodes(s, [1.5, 1.0])
    assert [n.region for n in found] == [1]
    assert found[0].alpha == pytest.approx(0.05, abs=1e-9)


def test_table_2_4_gaussian_and_spline_nodes_are_near_the_quadratic_one():
    """Fig. 2.12(b): the Gaussian node deviates a little from the quadratic one."""
    s = two_muscle_setup()
    g = find_nodes(s.with_curve(GaussianCurve()), [1.5, 1.0])
    sp = find_nodes(s.with_curve(SplineCurve.clamped(TABLE_2_5[6][0])), [1.5, 1.0])
    assert len(g) == 1 and g[0].region == 1 and 0.05 < g[0].alpha < 0.15
    assert len(sp) == 1 and abs(sp[0].alpha - g[0].alpha) < 0.02
    # the stiffness really does not change with co-activation at the node (eq. 2.17)
    sg = s.with_curve(GaussianCurve())
    k = [sg.stiffness(g[0].alpha, 0.0, [1.5 * a, a]) for a in (0.2, 0.4, 0.6)]
    assert np.ptp(k) < 1e-10


def test_table_2_4_no_node_column_has_no_node():
    s = two_muscle_setup(L_off=(0.0, -0.3))
    assert not any(n.exists for n in two_muscle_nodes_quadratic(s, 1.5))
    assert find_nodes(s, [1.5, 1.0]) == ()


def test_region_borders_fig_2_10():
    r = regions(two_muscle_setup(L_off=(0.0, -0.3)))
    # M1: |alpha| < 0.5; M2: |-0.3 - alpha| < 0.5 -> (-0.8, 0.2)
    assert r.active_ranges[0] == pytest.approx((-0.5, 0.5))
    assert r.active_ranges[1] == pytest.approx((-0.8, 0.2))
    assert r.region_1 == pytest.approx((-0.5, 0.2))
    assert [s.active for s in r.segments] == [(1,), (0, 1), (0,)]


def test_table_3_5_region_1_is_minus_to_plus_half_pi():
    s = four_muscle_setup(L_off=TABLE_3_5[:4], w_L0=TABLE_3_5[4:8])
    assert regions(s).region_1 == pytest.approx((-math.pi / 2, math.pi / 2))


def test_eq_3_1_equals_general_node_and_satisfies_eq_3_2():
    s = four_muscle_setup(L_off=(0.0, 0.0, -0.025, 0.0), w_L0=(0.5, 0.8, 0.5, 1.0))  # Table 3.2
    a = (0.7, 0.3, 0.9, 0.2)
    n = all_active_node_quadratic(s, a)
    assert n.alpha == pytest.approx(node_eq_3_1(s, *a), rel=1e-13)
    assert n.exists
    # the node is a root of sum a_i dK/da_i (eq. 2.17 generalised)
    assert np.dot(a, s.stiffness_gradient(n.alpha)) == pytest.approx(0.0, abs=1e-12)
    assert find_nodes(s, a)[0].alpha == pytest.approx(n.alpha, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(c1=st.floats(0.1, 1.5), w1=st.floats(0.3, 1), w2=st.floats(0.3, 1),
       l1=st.floats(-1.5, 1.5), l2=st.floats(-1.5, 1.5))
def test_exact_existence_implies_eq_2_22(c1, w1, w2, l1, l2):
    """Property: the region check of eq. (2.21)'s node implies eq. (2.22) (read with "or"),
    which is necessary but not sufficient (docs/muscles.md)."""
    s = two_muscle_setup(L_off=(l1, l2), w_L0=(w1, w2))
    n1 = two_muscle_nodes_quadratic(s, c1)[0]
    if n1.exists:
        assert node_1_exists_eq_2_22(s, c1)


def test_eq_2_22_is_not_sufficient_counter_example():
    # equal widths, q = 0.5 < 1: the printed bound |S| < w2 (1 - q)/q = 0.5 lets S = 0.3 pass,
    # but the node alpha = S/(1-q) - L_off1 = 0.6 lies outside M1's range |alpha| < 0.5
    s = two_muscle_setup(L_off=(0.0, 0.3), w_L0=(0.5, 0.5))
    assert node_1_exists_eq_2_22(s, 0.5)
    assert not two_muscle_nodes_quadratic(s, 0.5)[0].exists


def test_node_prediction_study_small_grid():
    """Section 2.3.4 on a 2 x 2 x 2 x 5 x 5 sub-grid of Table 2.7 (the full 4356 run is in
    tests/test_muscle_analysis.py): both predictors are close to the Gaussian nodes."""
    res = node_prediction_study(SplineCurve.clamped(TABLE_2_5[6][0]), n_c1=2, n_w=2, n_loff=5,
                                n_grid=1501)
    assert res.combinations == 200
    assert 0 < res.mean_error_quadratic < 0.1 and 0 < res.mean_error_spline < 0.1
    assert res.fraction_spline_below_0_1 > 0.9   # "in most of the cases lower than 0.1 rad"


_roots = st.lists(st.floats(-2.0, 2.0, allow_nan=False), max_size=4).map(
    lambda xs: np.array(sorted(xs)))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(_roots, _roots), min_size=1, max_size=6))
def test_flat_root_pairing_equals_the_pairwise_minimum(rows):
    """The node study pairs every predicted node with the nearest Gaussian node of the same
    combination and region (_FlatRoots, all combinations at once); for any roots it must give
    the per-combination pairwise minimum |g - x| exactly (the study's means depend on it bit
    for bit), and no partner (inf) where the region holds no Gaussian node."""
    from design.muscle.nodes import _FlatRoots, _label_two

    n = len(rows)
    w1, w2 = np.full(n, 0.6), np.full(n, 0.9)
    l1, l2 = np.linspace(-0.5, 0.5, n), np.linspace(0.3, -0.3, n)
    gauss, pred = [r[0] for r in rows], [r[1] for r in rows]
    got = _FlatRoots.of(gauss, w1, w2, l1, l2).nearest(
        (p := _FlatRoots.of(pred, w1, w2, l1, l2)).key, p.value)
    want = []
    for i, (g, x) in enumerate(rows):
        gl = _label_two(g, w1[i], w2[i], l1[i], l2[i])
        for xv, lab in zip(x, _label_two(x, w1[i], w2[i], l1[i], l2[i]), strict=True):
            same = g[gl == lab]
            want.append(float(np.min(np.abs(same - xv))) if same.size else np.inf)
    assert got.tolist() == want


def test_spline_slope_gathered_by_piece_equals_the_masked_form():
    """The numpy fast path of SplineCurve.slope_x (one gather) against the per-piece masked sum
    it replaces (any ops object other than NP takes that form): equal bit for bit, also on the
    breaks, next to them and outside the domain."""
    from design.muscle.ops import NumpyOps

    spline = SplineCurve.clamped(TABLE_2_5[10][0])
    br = np.asarray(spline.breaks)
    x = np.concatenate([np.random.default_rng(1).uniform(-0.5, 2.5, 20_000), br,
                        np.nextafter(br, 9.0), np.nextafter(br, -9.0)])
    fast = spline.slope_x(x)
    masked = spline.slope_x(x, NumpyOps())
    assert np.array_equal(fast, masked)
    assert np.all(fast[(x < br[0]) | (x > br[-1])] == 0.0)


def test_node_study_shared_scan_equals_the_per_row_scan(monkeypatch):
    """The study evaluates the curve terms once for its n_c1 blocks of rows; without that
    (every row's scan computed on its own) every number is the same."""
    import design.muscle.nodes as nodes

    spline = SplineCurve.clamped(TABLE_2_5[6][0])
    kw = {"n_c1": 3, "n_w": 2, "n_loff": 4, "n_grid": 301}
    shared = node_prediction_study(spline, **kw).to_dict()
    plain = nodes.find_roots
    monkeypatch.setattr(nodes, "find_roots",
                        lambda fun, lo, hi, scan=None, **k: plain(fun, lo, hi, **k))
    assert node_prediction_study(spline, **kw).to_dict() == shared
