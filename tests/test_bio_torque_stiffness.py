"""Chapter 3: concurrent torque/stiffness control, node control, strategies on the optimal
setup (Figs. 3.2, 3.3, 3.8, 3.9, 3.13, 3.17) and their building blocks."""

import math

import numpy as np
import pytest

from design.bio.clamped import (
    distribute_overflow,
    four_muscle_node,
    inverse_model,
    newton_solve,
    optimal_setup,
)
from design.bio.strategies import response_time_comparison, strategy_surfaces
from design.bio.torque_stiffness import (
    node_control_runs,
    node_gradient,
    node_position,
    node_sign,
    select_node_muscle,
    two_muscle_runs,
)
from design.muscle.model import stiffness_eq_3_5
from design.muscle.nodes import node_eq_3_1


def test_node_position_is_eq_3_1():
    s = four_muscle_node()
    a = (0.3, 0.7, 0.2, 0.5)
    assert node_position(s, a) == pytest.approx(float(node_eq_3_1(s, *a)), rel=1e-12)


def test_node_gradient_eq_3_3_against_finite_differences():
    s = four_muscle_node()
    a = np.array([0.31, 0.53, 0.17, 0.71])
    g = node_gradient(s, a)
    h = 1e-7
    for j in range(4):
        da = a.copy()
        da[j] += h
        fd = (node_position(s, da) - node_position(s, a)) / h
        assert g[j] == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_node_sign_rule():
    """ε_node of Section 3.2.3: node left of the joint (α - α_node > 0) must move left, so a
    negative slope asks for an increase."""
    assert node_sign(-1.0, 0.1, 0.0) == 1
    assert node_sign(+1.0, 0.1, 0.0) == -1
    assert node_sign(+1.0, -0.1, 0.0) == 1
    assert node_sign(-1.0, -0.1, 0.0) == -1
    assert node_sign(+1.0, 0.0, 0.0) == 1     # tie: increase (docs)


def test_second_best_muscle_when_best_is_saturated():
    grad = np.array([0.5, -3.0, 0.2, 1.0])
    a = np.array([0.2, 1.0, 0.4, 0.3])
    # node left of the joint: the best (M2, slope < 0) must increase but is at 1 -> next: M4
    # (slope > 0 -> decrease, possible from 0.3)
    assert select_node_muscle(grad, a, 0.1, 0.0) == (3, -1)
    a[3] = 0.0                               # M4 cannot decrease either -> M1 (decrease)
    assert select_node_muscle(grad, a, 0.1, 0.0) == (0, -1)


def test_overflow_keeps_torque_and_spills():
    a = distribute_overflow(np.array([0.3]), np.array([1.4]))[0]
    # stiffness overflow 0.4 to both torque muscles (room: 1 - 0.3 = 0.7)
    np.testing.assert_allclose(a, [1.0, 1.0, 0.4, 0.7])
    a = distribute_overflow(np.array([1.6]), np.array([0.2]))[0]
    # torque overflow 0.6 to M2 (same side as M4)
    np.testing.assert_allclose(a, [0.2, 0.8, 0.0, 1.0])
    a = distribute_overflow(np.array([-0.5]), np.array([-0.3]))[0]
    # negative stiffness command taken from the torque pair as far as the lower (M4 = 0) allows
    np.testing.assert_allclose(a, [0.0, 0.0, 0.5, 0.0])


def test_inverse_model_round_trip_eqs_3_6_to_3_13():
    s = optimal_setup()
    for alpha, tau, k in ((0.0, 0.3, 0.5), (0.4, -0.2, 0.45), (-0.7, 0.1, 0.6)):
        ak, at = inverse_model(s, alpha, tau, k)
        # eq. (3.6): a3 = 0, a4 = a_tau for tau >= 0; the mirror case uses a3 (a_tau is
        # returned signed); the raw solution may leave [0, 1] (hence the overflow strategy)
        at = float(at)
        a = [float(ak), float(ak), 0.0, at] if tau >= 0 else [float(ak), float(ak), -at, 0.0]
        assert float(s.net_torque(alpha, 0.0, a)) == pytest.approx(tau, abs=1e-12)
        assert float(stiffness_eq_3_5(s, alpha, a)) == pytest.approx(k, abs=1e-12)


def test_newton_solves_piecewise_linear_loop():
    def fun(u):
        return np.stack([0.5 * np.clip(1 - u[:, 0], 0, None), 2.0 - 0.3 * u[:, 1]], axis=-1)
    u, res = newton_solve(fun, np.zeros((3, 2)))
    np.testing.assert_allclose(u[:, 0], 1 / 3, atol=1e-10)
    np.testing.assert_allclose(u[:, 1], 2 / 1.3, atol=1e-10)
    assert res < 1e-10


@pytest.fixture(scope="module")
def two():
    return two_muscle_runs()


def test_fig_3_2_and_3_3_claims(two):
    """Without a node the stiffness error is under 10 % (P offset 0.6 % here) and the torque
    error is the P offset ≈ 1/(1 + c_τ ∂τ/∂a2) ≈ 6 %; with the node at α = 0.05 the stiffness
    error exceeds 50 % (73 %: a1 = a2 = 1 give K = 0.4 against 1.5)."""
    no, node = two
    for run in two:
        for c in run.claims:
            assert c.holds, c.to_dict()
    assert no.final["stiffness_error_rel"] < 0.05
    assert node.final["stiffness_error_rel"] == pytest.approx(1 - 0.4 / 1.5, abs=1e-9)


@pytest.fixture(scope="module")
def node_runs():
    return node_control_runs()


def test_fig_3_8_and_3_9_claims(node_runs):
    off, on = node_runs
    for run in node_runs:
        for c in run.claims:
            assert c.holds, c.to_dict()
    # Fig. 3.9: the node controller acts on a3 (the thesis's "offset added to activation a_3")
    assert on.final["node_muscle"] == 3
    assert off.final["stiffness"] == pytest.approx(0.0, abs=1e-12)


def test_fig_3_17_inverse_model_faster():
    r = response_time_comparison()
    for c in r.claims:
        assert c.holds, c.to_dict()
    assert r.final["stiffness_rise_time_inverse_s"] < r.final["stiffness_rise_time_overflow_s"]


@pytest.mark.slow  # tens of seconds of CPU (issue 23: the fast inner loop)
def test_fig_3_13_surfaces():
    """Optimal max stiffness peak 2/π + 2/(4π) = 0.796 (fig. 3.11, 'almost 0.8'); the basic
    controller peaks lower (thesis 0.68 against 0.8; here 0.65)."""
    s = strategy_surfaces(n_angles=9)
    assert s.peak_max_stiffness["optimal"] == pytest.approx(2 / math.pi + 2 / (4 * math.pi),
                                                            abs=1e-9)
    for c in s.claims:
        assert c.holds, c.to_dict()
    assert 0.55 < s.peak_max_stiffness["basic"] < 0.75
    d = s.to_dict()
    assert set(d["strategies"]) == {"basic", "overflow", "inverse_open_loop",
                                    "inverse_closed_loop"}


def test_cases_in_one_batch_equal_their_own_runs():
    """simulate_clamped_cases (Figs. 3.13, 3.17: the strategies stepped as one batch) gives
    every case exactly (bit for bit) the numbers of its own simulate_clamped call: the algebraic
    loop is solved per case (newton_solve's groups), never across cases."""
    from design.bio.clamped import (
        ClampedCase,
        TorqueStiffnessGains,
        simulate_clamped,
        simulate_clamped_cases,
    )
    from design.bio.strategies import STRATEGIES

    setup = optimal_setup()
    rng = np.random.default_rng(3)
    cases = []
    for dist, ff, gains in STRATEGIES.values():
        n = int(rng.integers(1, 5))
        cases.append(ClampedCase(setup, rng.uniform(-1.2, 1.2, n), rng.uniform(-0.6, 0.6, n),
                                 rng.uniform(0.05, 0.7, n), TorqueStiffnessGains.of(*gains),
                                 dist, ff))
    kw = dict(duration=0.6, dt=0.01, t_torque_on=0.1, t_stiffness_on=0.2, record=True)
    together = simulate_clamped_cases(cases, **kw)
    for c, got in zip(cases, together, strict=True):
        alone = simulate_clamped(c.setup, c.alpha, c.tau_des, c.k_des, gains=c.gains,
                                 distribution=c.distribution, feedforward=c.feedforward, **kw)
        for key in ("tau", "k", "a"):
            np.testing.assert_array_equal(got[key], alone[key])
            np.testing.assert_array_equal(got["series"][key], alone["series"][key])
        assert got["residual"] == alone["residual"]


def test_cases_with_their_own_steps_equal_their_own_runs():
    """Cases with their own dt, duration and recording in one batch (Figs. 3.13 and 3.17 share
    one loop): each gets bit for bit the numbers of its own call, also while one case's loops
    are still off and the other's are on, and after a case has left the batch."""
    from design.bio.clamped import (
        ClampedCase,
        TorqueStiffnessGains,
        simulate_clamped,
        simulate_clamped_cases,
    )
    from design.bio.strategies import STRATEGIES

    setup = optimal_setup()
    rng = np.random.default_rng(5)
    own = [(0.01, 0.3, False), (0.005, 0.45, True), (0.02, 0.2, True)]
    cases = []
    for (dist, ff, gains), (dt, dur, rec) in zip(list(STRATEGIES.values())[1:], own,
                                                 strict=True):
        n = int(rng.integers(1, 4))
        cases.append(ClampedCase(setup, rng.uniform(-1.2, 1.2, n), rng.uniform(-0.6, 0.6, n),
                                 rng.uniform(0.05, 0.7, n), TorqueStiffnessGains.of(*gains),
                                 dist, ff, dt=dt, duration=dur, record=rec))
    kw = dict(t_torque_on=0.05, t_stiffness_on=0.1)
    together = simulate_clamped_cases(cases, duration=1.0, dt=0.1, **kw)
    for c, got in zip(cases, together, strict=True):
        alone = simulate_clamped(c.setup, c.alpha, c.tau_des, c.k_des, gains=c.gains,
                                 distribution=c.distribution, feedforward=c.feedforward,
                                 duration=c.duration, dt=c.dt, record=c.record, **kw)
        for key in ("tau", "k", "a"):
            np.testing.assert_array_equal(got[key], alone[key])
        assert ("series" in got) == c.record
        if c.record:
            assert got["series"]["t"].size == int(round(c.duration / c.dt)) + 1
            for key in ("t", "tau", "k", "a"):
                np.testing.assert_array_equal(got["series"][key], alone["series"][key])
        assert got["residual"] == alone["residual"]


def test_open_loop_case_is_its_first_step():
    """An open-loop case (inverse model only, Fig. 3.15) not recorded is computed from its
    first step: the same activations, torque, stiffness and residual, bit for bit, as stepping
    it all the way (a recorded run), and the recorded series is constant from the first step."""
    from design.bio.clamped import TorqueStiffnessGains, simulate_clamped

    setup = optimal_setup()
    rng = np.random.default_rng(11)
    n = 40
    args = (setup, rng.uniform(-1.4, 1.4, n), rng.uniform(-0.8, 0.8, n),
            rng.uniform(0.05, 0.8, n))
    kw = dict(gains=TorqueStiffnessGains.of(0.5, 2.0, 1.0, 3.0), distribution="overflow",
              feedforward="open_loop", duration=1.0, dt=0.01)
    short = simulate_clamped(*args, **kw)
    full = simulate_clamped(*args, record=True, **kw)
    for key in ("tau", "k", "a"):
        np.testing.assert_array_equal(short[key], full[key])
        np.testing.assert_array_equal(full["series"][key],
                                      np.broadcast_to(full[key], full["series"][key].shape))
    assert short["residual"] == full["residual"]


def test_newton_groups_stop_each_on_its_own_residual():
    """Two groups, one already solved at the start: its rows are left as given (0 iterations),
    the other converges; the residual comes back per group."""
    def fun(u):
        return np.stack([0.5 * np.clip(1 - u[:, 0], 0, None), 2.0 - 0.3 * u[:, 1]], axis=-1)
    u0 = np.array([[1 / 3, 2 / 1.3], [0.0, 0.0], [0.0, 0.0]])
    u0[0] = fun(u0[:1])[0]
    u0[0] = fun(u0[:1])[0]
    u, res = newton_solve(fun, u0.copy(), groups=np.array([0, 1, 1]), tol=1e-6)
    assert res.shape == (2,) and np.all(res < 1e-6)
    alone, _ = newton_solve(fun, u0[1:].copy(), tol=1e-6)
    np.testing.assert_array_equal(u[1:], alone)
    first, _ = newton_solve(fun, u0[:1].copy(), tol=1e-6)
    np.testing.assert_array_equal(u[:1], first)


def test_newton_2x2_step_is_lapacks_solve():
    """The 2x2 Newton step by partial pivoting equals np.linalg.solve to round-off (1e-12
    relative to the solution; bit for bit with the OpenBLAS this project pins), including
    rows that need the row swap and equal-magnitude pivots; a singular stack gives None."""
    from design.bio.clamped import _solve_2x2

    rng = np.random.default_rng(7)
    J = rng.normal(size=(5000, 2, 2)) * np.exp(rng.normal(size=(5000, 1, 1)))
    J[:50, 1, 0] = -J[:50, 0, 0]                  # |a10| == |a00|: no swap
    g = rng.normal(size=(5000, 2))
    ref = np.linalg.solve(J, g[:, :, None])[:, :, 0]
    got = _solve_2x2(J, g)
    scale = np.max(np.abs(ref), axis=1, keepdims=True)
    assert np.max(np.abs(got - ref) / scale) < 1e-12
    J[3] = [[1.0, 2.0], [2.0, 4.0]]
    assert _solve_2x2(J, g) is None


def test_newton_subset_and_stacked_give_the_same_numbers():
    """newton_solve evaluating only the groups still iterating (subset) and the perturbed
    copies in one call (stacked) returns exactly the u and residuals of the plain groups."""
    rng = np.random.default_rng(11)
    c = rng.uniform(0.2, 3.0, (9, 2))
    grp = np.repeat(np.arange(3), 3)

    def plain(u):
        return np.stack([0.5 * np.clip(1 - c[:, 0] * u[:, 0], 0, None),
                         2.0 - 0.3 * c[:, 1] * np.clip(u[:, 1], -1, 1.5)], axis=-1)

    def rowwise(u, rows):
        cc = c if rows is None else c[rows]
        cc = np.tile(cc, (u.shape[0] // cc.shape[0], 1))
        return np.stack([0.5 * np.clip(1 - cc[:, 0] * u[:, 0], 0, None),
                         2.0 - 0.3 * cc[:, 1] * np.clip(u[:, 1], -1, 1.5)], axis=-1)

    u0 = rng.uniform(-1, 1, (9, 2))
    u0[:3] = 0.0
    ref, res_ref = newton_solve(plain, u0.copy(), groups=grp)
    for stacked in (False, True):
        got, res = newton_solve(rowwise, u0.copy(), groups=grp, stacked=stacked, subset=True)
        np.testing.assert_array_equal(got, ref)
        np.testing.assert_array_equal(res, res_ref)
