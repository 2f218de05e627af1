"""Four-muscle optimal setup (Section 3.3, Tables 3.4, 3.5, fig. 3.11)."""

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import linprog

from design.muscle.model import four_muscle_setup
from design.muscle.optimal import ACCEPTABLE, OptimalSetupNLP, screen_starts, solve_optimal_setup
from design.muscle.surfaces import (
    LOWER,
    SIDES,
    START_TABLE_3_4,
    TABLE_3_5,
    UPPER,
    GridEvaluator,
    exact_objectives,
    exact_surfaces,
    max_stiffness_at_torque,
    muscle_tables,
    region_angles,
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


def test_exact_patterns_attain_the_surfaces():
    """Each bin's max/min-stiffness pattern lies in [0, 1]^4, puts the torque in its bin and
    has exactly the stiffness reported (the NLP's starts are these patterns)."""
    ang, edges = region_angles(7), torque_edges()
    for x in (TABLE_3_5, LOWER + (UPPER - LOWER) * np.random.default_rng(2).uniform(size=12)):
        s = exact_surfaces(x, ang, edges, patterns=True)
        t, k, tp, kp = muscle_tables(x, ang)
        for a, target in ((s.a_max, s.s_max), (s.a_min, s.s_min)):
            assert np.all((a >= 0) & (a <= 1))
            tau = np.einsum("jbm,jm->jb", a, t) + tp[:, None]
            stiff = np.einsum("jbm,jm->jb", a, k) + kp[:, None]
            r = s.reachable
            assert np.all(tau[r] >= edges[:-1][None, :].repeat(7, 0)[r] - 1e-12)
            assert np.all(tau[r] <= edges[1:][None, :].repeat(7, 0)[r] + 1e-12)
            assert np.allclose(stiff[r], target[r], rtol=0, atol=1e-12)


def test_batched_exact_objectives_are_the_one_by_one_values_bit_for_bit():
    """The screening ranks 400 draws by E computed in chunks: every E (and so the ranking and
    the chosen starts) must equal the one-setup evaluation exactly, over chunk edges and for
    degenerate setups (no passive part, every muscle alike, Tables 3.4 and 3.5)."""
    rng = np.random.default_rng(11)
    xs = LOWER + (UPPER - LOWER) * rng.uniform(size=(70, 12))
    xs[:5, 8:] = 0.0
    xs[5:10, :4] = -math.pi / 2
    xs[10], xs[11] = TABLE_3_5, START_TABLE_3_4
    for ang in (region_angles(7), region_angles(4), np.array([0.3])):
        one = np.array([exact_surfaces(x, ang, torque_edges()).objective_with(1.0) for x in xs])
        for chunk in (1, 32, 70):
            batch = exact_objectives(xs, ang, torque_edges(), unreachable_penalty=1.0,
                                     chunk=chunk)
            assert np.array_equal(batch, one)
        tables = muscle_tables(xs, ang)
        for i in (0, 11, 69):
            assert all(np.array_equal(a[i], b)
                       for a, b in zip(tables, muscle_tables(xs[i], ang), strict=True))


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
    res, it = nlp.solve(START_TABLE_3_4, label="start", unreachable_penalty=1.0)
    start_e = exact_surfaces(START_TABLE_3_4, ang, edges).objective_with(1.0)
    assert res.status in ACCEPTABLE or res.status == "Maximum_Iterations_Exceeded"
    assert res.iterations > 0 and res.solve_time_s > 0
    assert res.exact_objective < start_e
    p = res.params.vector
    assert np.all(p >= LOWER - 1e-12) and np.all(p <= UPPER + 1e-12)
    # the activations the NLP returns respect [0, 1]
    acts = it.activations
    assert acts.shape == (2 * 4 * 3 * 40,)
    assert np.all(acts >= -1e-8) and np.all(acts <= 1 + 1e-8)


def test_solve_optimal_setup_result_is_json_plain():
    import json

    r = solve_optimal_setup(n_angles=2, eps=0.05, n_random=0, include_table_3_5_start=False,
                            include_table_3_4_start=True, max_iter=60)
    d = r.to_dict()
    json.dumps(d, allow_nan=False)
    assert len(d["params"]["L_off"]) == 4 and d["n_bins"] == 40 and d["starts"][0]["label"]


def test_lifted_quantities_are_the_exact_muscle_tables_as_eps_vanishes():
    """The lifted variables (t, k, passive torque/stiffness per angle) tend to muscle_tables()
    and tau_max/tau_min to the exact torque range as eps -> 0: smooth_pos differs from max(0, x)
    by at most eps/2, so at eps = 1e-9 the gap is below 1e-8 (angles near a border |u| = 1, where
    the smoothed slope is a step of width eps, are avoided by the random draw)."""
    rng = np.random.default_rng(11)
    ang = region_angles(5)
    nlp = OptimalSetupNLP(ang, torque_edges(), eps=0.01, max_iter=1)
    for _ in range(3):
        x = LOWER + (UPPER - LOWER) * rng.uniform(size=12)
        q = nlp.lifted_quantities(x, eps=1e-9)
        t, k, tp, kp = muscle_tables(x, ang)
        assert np.allclose(q[:, 0:4], t, atol=1e-8)
        assert np.allclose(q[:, 4:8], k, atol=1e-8)
        assert np.allclose(q[:, 8], tp, atol=1e-8) and np.allclose(q[:, 9], kp, atol=1e-8)
        assert np.allclose(q[:, 10], tp + np.maximum(t, 0).sum(axis=1), atol=1e-8)
        assert np.allclose(q[:, 11], tp + np.minimum(t, 0).sum(axis=1), atol=1e-8)
        # with eps = 0.01 the smoothed active force (-side * t) sits below the exact one by at
        # most eps/2 (smooth_pos is a lower bound of max(0, x), down to -eps/2 outside)
        q2 = nlp.lifted_quantities(x)
        gap = (-SIDES * t) - (-SIDES * q2[:, 0:4])
        assert np.all(gap >= -1e-12) and np.all(gap <= 0.005 + 1e-12)


@pytest.mark.slow  # several NLP solves, 2-3 s CPU (issue 23)
def test_warm_continuation_is_cheaper_than_a_cold_restart():
    """Continuation eps = 0.01 -> 0.003 from the converged primal-dual point (IPOPT warm start)
    needs far fewer iterations than a cold solve from the same primal point (19 against 117 on
    3 angles) and does not lose exact E (39.34 against 39.62 at eps = 0.01)."""
    ang, edges = region_angles(3), torque_edges()
    nlp = OptimalSetupNLP(ang, edges, eps=0.01)
    cold, it = nlp.solve(TABLE_3_5, label="cold", unreachable_penalty=1.0)
    warm, it_w = nlp.solve_warm(it, eps=0.003, label="warm", unreachable_penalty=1.0)
    again, _ = nlp.solve(None, x0=it.x, eps=0.003, unreachable_penalty=1.0)
    assert cold.status in ACCEPTABLE and warm.status in ACCEPTABLE
    assert warm.smoothing == 0.003 and cold.smoothing == 0.01
    assert warm.iterations < again.iterations / 2
    assert warm.exact_objective <= cold.exact_objective + 1e-6
    # the thesis's optimum is improved on this grid (E of Table 3.5 = 94.32 on 3 angles)
    assert cold.exact_objective < exact_surfaces(TABLE_3_5, ang, edges).objective_with(1.0)
    assert np.all(it_w.activations >= -1e-8) and np.all(it_w.activations <= 1 + 1e-8)


def test_screening_ranks_by_exact_objective_and_reports_the_table_starts():
    """Table 3.5's exact E on 7 angles is 175.53 (docs/muscles.md); Table 3.4's start values
    (every muscle alike: L_off 0, w_L0 1, K_p 1) score 278 = 280 - 2, worse than the best of 400
    seeded draws, which is why the default no longer solves from it."""
    ang, edges = region_angles(7), torque_edges()
    starts, summary = screen_starts(ang, edges, n_screen=400, n_best=3, seed=0,
                                    unreachable_penalty=1.0,
                                    extra=(("table_3_4_start", START_TABLE_3_4),
                                           ("table_3_5", TABLE_3_5)))
    e = [s[2] for s in starts]
    assert e == sorted(e) and len(e) == 3 and summary.best == e[0]
    assert e[0] == pytest.approx(exact_surfaces(starts[0][1], ang, edges).objective_with(1.0))
    assert summary.exact_objective["table_3_5"] == pytest.approx(175.528, abs=1e-3)
    assert summary.exact_objective["table_3_4_start"] == pytest.approx(278.0, abs=1e-9)
    assert e[0] < summary.exact_objective["table_3_4_start"]


@pytest.mark.slow  # several NLP solves, 2-3 s CPU (issue 23)
def test_solve_optimal_setup_takes_the_best_exact_objective_over_every_solve():
    r = solve_optimal_setup(n_angles=3, n_random=1, continuation=(0.003,),
                            smoothing_study=(0.1,), unreachable_penalty=1.0)
    every = [s.exact_objective for s in (*r.starts, *r.continuation, *r.smoothing_study)
             if s.status in ACCEPTABLE or s.status == "Maximum_Iterations_Exceeded"]
    assert r.objective == pytest.approx(min(every), abs=1e-12)
    assert [s.label for s in r.starts] == [r.starts[0].label, "table_3_5"]
    assert r.continuation[0].smoothing == 0.003 and r.smoothing_study[0].smoothing == 0.1
    d = r.to_dict()
    assert d["screening"]["n_screen"] == 400 and d["build_time_s"] > 0
    assert d["smoothing_study"][0]["smoothing"] == 0.1
    assert r.objective == pytest.approx(
        exact_surfaces(r.params.vector, region_angles(3), torque_edges()).objective_with(1.0),
        abs=1e-9)



@pytest.mark.slow  # several NLP solves, 2-3 s CPU (issue 23)
def test_coarse_first_solves_are_ranked_on_the_full_grid():
    """Grid continuation: every start solved on 2 angles (a subset of the 3), the coarse answers
    scored by their exact E on all 3 angles, the best one solved on 3 angles."""
    ang, edges = region_angles(3), torque_edges()
    r = solve_optimal_setup(n_angles=3, n_random=1, coarse_angles=2, refine_best=1,
                            unreachable_penalty=1.0)
    assert r.coarse_angles == 2 and len(r.coarse) == 2 and len(r.starts) == 1
    for c in r.coarse:
        assert c.exact_objective == pytest.approx(
            exact_surfaces(c.params.vector, ang, edges).objective_with(1.0), abs=1e-9)
    best_coarse = min(r.coarse, key=lambda c: c.exact_objective)
    assert r.starts[0].label == best_coarse.label.replace("(2 angles)", "via 2 angles")
    # the full solve starts from the coarse answer and ends near it (84.58 against 84.53 here)
    # and far below Table 3.5 (94.32 on 3 angles)
    assert r.objective <= best_coarse.exact_objective + 1.0
    assert r.objective < exact_surfaces(TABLE_3_5, ang, edges).objective_with(1.0) - 5.0
    # a coarse grid that is not coarser than the full one is skipped
    r2 = solve_optimal_setup(n_angles=2, n_random=0, coarse_angles=4, max_iter=30)
    assert r2.coarse_angles == 0 and r2.coarse == () and r2.starts[0].label == "table_3_5"
    assert r.to_dict()["coarse"][0]["label"].endswith("(2 angles)")
