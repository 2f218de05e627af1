"""Four-muscle optimal setup (Section 3.3, Tables 3.4, 3.5, fig. 3.11)."""

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import linprog

from design.muscle.model import four_muscle_setup
from design.muscle.optimal import (
    ACCEPTABLE,
    LOWER,
    START_TABLE_3_4,
    TABLE_3_5,
    UPPER,
    GridEvaluator,
    OptimalSetupNLP,
    exact_surfaces,
    max_stiffness_at_torque,
    muscle_tables,
    region_angles,
    solve_optimal_setup,
    torque_edges,
)


def test_table_3_5_max_stiffness_at_zero_torque_is_2_5_over_pi():
    """Fig. 3.11: "for zero net-torque the maximum stiffness reaches almost 0.8". At alpha = 0 all
    four muscles sit at dl = -pi/2: k = pi/w^2 per unit activation, 1/pi (short) and 1/(4 pi)
    (long); all four fully active give zero torque, so K_max = 2/pi + 2/(4 pi) = 2.5/pi."""
    assert max_stiffness_at_torque(TABLE_3_5, 0.0, 0.0) == pytest.approx(2.5 / math.pi,
                                                                         abs=1e-14)


def test_muscle_tables_match_the_muscle_model():
    rng = np.random.default_rng(3)
    x = LOWER + (UPPER - LOWER) * rng.uniform(size=12)
    ang = np.array([-1.1, 0.2, 1.3])
    t, k, tp, kp = muscle_tables(x, ang)
    s = four_muscle_setup(L_off=x[:4], w_L0=x[4:8], K_p=x[8:12])
    a = rng.uniform(size=4)
    assert np.allclose(t @ a + tp, s.net_torque(ang, 0.0, list(a)), atol=1e-13)
    assert np.allclose(k @ a + kp, s.stiffness(ang, 0.0, list(a)), atol=1e-13)


def test_exact_surfaces_equal_scipy_linprog():
    """The vertex enumeration is the LP optimum (checked against HiGHS on random cells)."""
    rng = np.random.default_rng(5)
    x = LOWER + (UPPER - LOWER) * rng.uniform(size=12)
    ang, edges = region_angles(3), torque_edges()
    s = exact_surfaces(x, ang, edges)
    t, k, tp, kp = muscle_tables(x, ang)
    for j, b in itertools.product(range(3), range(0, 40, 3)):
        a_ub = np.vstack([t[j], -t[j]])
        b_ub = np.array([edges[b + 1] - tp[j], -(edges[b] - tp[j])])
        hi = linprog(-k[j], A_ub=a_ub, b_ub=b_ub, bounds=[(0, 1)] * 4, method="highs")
        lo = linprog(k[j], A_ub=a_ub, b_ub=b_ub, bounds=[(0, 1)] * 4, method="highs")
        assert s.reachable[j, b] == (hi.status == 0)
        if hi.status == 0:
            assert s.s_max[j, b] == pytest.approx(-hi.fun + kp[j], abs=1e-9)
            assert s.s_min[j, b] == pytest.approx(lo.fun + kp[j], abs=1e-9)


def test_brute_force_grid_is_inside_the_exact_envelope():
    """Activations in steps of 0.1 are a subset of [0, 1]^4: grid S_max <= exact S_max and
    grid S_min >= exact S_min in every bin the grid reaches, so E_grid >= E_exact here."""
    ang, edges = region_angles(5), torque_edges()
    ex = exact_surfaces(TABLE_3_5, ang, edges)
    gr = GridEvaluator(ang, edges).surfaces(TABLE_3_5)
    assert np.all(ex.reachable[gr.reachable])
    m = gr.reachable
    assert np.all(gr.s_max[m] <= ex.s_max[m] + 1e-12)
    assert np.all(gr.s_min[m] >= ex.s_min[m] - 1e-12)
    assert gr.objective >= ex.objective - 1e-9


def test_grid_evaluator_equals_a_plain_loop():
    ang, edges = region_angles(2), torque_edges()
    ge = GridEvaluator(ang, edges, step=0.25)
    s = four_muscle_setup(L_off=TABLE_3_5[:4], w_L0=TABLE_3_5[4:8])
    smax = np.full((2, 40), -np.inf)
    for a in itertools.product([0, 0.25, 0.5, 0.75, 1.0], repeat=4):
        for j, al in enumerate(ang):
            tau = s.net_torque(al, 0.0, list(a))
            b = int(np.floor((tau + 2.0) / 0.1 + 1e-9))
            if 0 <= b < 40:
                smax[j, b] = max(smax[j, b], s.stiffness(al, 0.0, list(a)))
    g = ge.surfaces(TABLE_3_5)
    assert np.array_equal(g.reachable, np.isfinite(smax))
    assert np.allclose(g.s_max[g.reachable], smax[np.isfinite(smax)], atol=1e-12)


def test_nlp_improves_the_table_3_4_start_and_reports_status():
    ang, edges = region_angles(3), torque_edges()
    nlp = OptimalSetupNLP(ang, edges, eps=0.03, max_iter=80)
    res, xs = nlp.solve(START_TABLE_3_4, label="start", unreachable_penalty=1.0)
    start_e = exact_surfaces(START_TABLE_3_4, ang, edges).objective_with(1.0)
    assert res.status in ACCEPTABLE or res.status == "Maximum_Iterations_Exceeded"
    assert res.iterations > 0 and res.solve_time_s > 0
    assert res.exact_objective < start_e
    p = np.array(res.params)
    assert np.all(p >= LOWER - 1e-12) and np.all(p <= UPPER + 1e-12)
    # the activations the NLP returns respect [0, 1]
    assert np.all(xs[12:] >= -1e-8) and np.all(xs[12:] <= 1 + 1e-8)


def test_solve_optimal_setup_result_is_json_plain():
    import json

    r = solve_optimal_setup(n_angles=2, eps=0.05, n_random=0, include_table_3_5_start=False,
                            max_iter=60)
    d = r.to_dict()
    json.dumps(d, allow_nan=False)
    assert len(d["L_off"]) == 4 and d["n_bins"] == 40 and d["starts"][0]["label"]
