"""Speed/torque PI design and verdicts on the thesis drive (design.drive.loops, Table 5.8)."""

import control as ct
import numpy as np
import pytest

from design.drive.loops import (
    design_speed,
    design_torque,
    evaluate_speed,
    evaluate_torque,
    fig_5_13_pair,
    speed_loops,
    torque_loops,
)
from design.drive.plant import PDGains, PIGains
from design.drive.position import evaluate_position
from design.drive.responses import freqresp
from design.drive.specs import SpeedSpec, TorqueSpec
from design.drive.stability import analyse_loop
from sysid.models import DriveModel

M = DriveModel.thesis()
SPEED, TORQUE = PIGains(0.00312, 0.312), PIGains(10, 300)  # Table 5.8


@pytest.fixture(scope="module")
def speed_result():
    return evaluate_speed(M, SPEED)


@pytest.fixture(scope="module")
def torque_result():
    return evaluate_torque(M, SPEED, TORQUE, with_report=False)


def _spec(result, name):
    return next(s for s in result.specs if s.name == name)


def test_designed_speed_pi_reproduces_table_5_8():
    """Zero at 100 rad/s and the PM/crossover limits give k within 10 % of 0.00312 (the
    discrete crossover limit of 200 rad/s is what binds on this model)."""
    g = design_speed(M)
    assert g.k == pytest.approx(0.00312, rel=0.1)
    assert g.i / g.k == pytest.approx(100.0)


def test_designed_speed_gains_meet_specs_continuous_and_discrete():
    r = evaluate_speed(M, design_speed(M))
    for name in ("stable", "phase_margin", "overshoot", "settling_time"):
        for tag in ("continuous", "discrete"):
            assert _spec(r, f"{name} ({tag})").passed, name
    assert _spec(r, "crossover_frequency (continuous)").passed
    assert _spec(r, "crossover_frequency (discrete)").passed
    assert _spec(r, "control_signal_initial").passed
    assert _spec(r, "control_signal_final").passed


def test_table_5_8_speed_gains_specs(speed_result):
    """Overshoot ≤ 20 %, 5 % settling ≤ 100 ms in both domains; the crossover is 207 rad/s,
    3 % above the thesis's 200 rad/s limit (an honest FAIL, docs/design.md)."""
    assert _spec(speed_result, "overshoot (discrete)").passed
    assert _spec(speed_result, "settling_time (discrete)").passed
    c = _spec(speed_result, "crossover_frequency (continuous)")
    assert not c.passed and c.achieved == pytest.approx(206.6, rel=0.01)
    # initial/final value theorems: 0.00312·30 and 700·k_e/V
    assert _spec(speed_result, "control_signal_initial").achieved == pytest.approx(0.0936)
    assert _spec(speed_result, "control_signal_final").achieved == pytest.approx(
        700 * M.motor.k_e / M.motor.V_supply, rel=1e-4)  # + R d_L/(N² k_t V) from d_L


def _recompute_from_artifact(d):
    """python-control on the state space written to design.json: stability from the
    closed-loop eigenvalues, every (PM, crossover) pair from stability_margins(returnall) on
    python-control's own frequency response of that state space (control.frd on 20 000 log
    points up to Nyquist). stability_margins directly on a discrete system goes through its
    transfer-function polynomials and, for the 1 ms speed loop, reports crossovers at 306.7
    and 1913.6 rad/s where the state space has one at 213.7 rad/s."""
    from design.drive.realisation import state_space_from_dict

    L = state_space_from_dict(d)
    cl = np.linalg.eigvals(ct.feedback(L, 1).A)
    stable = bool(np.all(np.abs(cl) < 1) if L.dt else np.all(cl.real < 0))
    top = np.pi / L.dt if L.dt else 1e5
    F = ct.frd(L, np.geomspace(1e-2, top * (1 - 1e-9), 20000))
    _, pms, _, _, wgs, _ = ct.stability_margins(F, returnall=True)
    return L, stable, np.atleast_1d(pms), np.atleast_1d(wgs)


@pytest.mark.slow  # every loop's margins recomputed, ~12 s CPU (issue 23)
def test_reported_margins_equal_recomputation_from_state_space(speed_result, torque_result):
    """Issue 11: every loop written to design.json is reproduced by python-control from its
    state space (not from num/den, whose roots near z = 1 move by 5e-3 and gave 38.97 deg
    instead of 55.14 deg on some BLAS builds). The verdict's smallest phase margin is one of
    python-control's (PM, crossover) pairs: PM to 0.05 deg and crossover to 1e-4 relative
    (python-control interpolates between grid points 0.09 % apart; ours are Brent roots of
    the state-space response, so the difference is python-control's interpolation)."""
    for r in (speed_result, torque_result):
        ol = r.to_dict()["open_loop"]
        for tag, v in (("continuous", r.verdict_continuous), ("discrete", r.verdict_discrete)):
            d = ol[tag]
            assert d["order"] == len(d["A"]) and d["inputs"] and d["outputs"]
            L, stable, pms, wgs = _recompute_from_artifact(d)
            assert stable == v.stable
            j = int(np.argmin(np.abs(wgs - v.phase_margin_omega_rad_s)))
            assert wgs[j] == pytest.approx(v.phase_margin_omega_rad_s, rel=1e-4)
            assert pms[j] == pytest.approx(v.phase_margin_deg, abs=0.05)
            assert max(wgs) == pytest.approx(v.crossover_frequency_rad_s, rel=1e-4)
            if not d["tf_well_conditioned"]:
                assert d["num"] is None and d["den"] is None


def test_designed_torque_pi_near_table_5_8():
    """Zero at the 30 rad/s bandwidth target, k for a -3 dB bandwidth of 30 rad/s: within 10 %
    of Table 5.8's k_tau = 10, i_tau = 300."""
    g = design_torque(M, SPEED)
    assert g.k == pytest.approx(10, rel=0.1)
    assert g.i == pytest.approx(300, rel=0.1)


def test_torque_routh_agrees_with_eigenvalues(torque_result):
    routh = torque_result.report.routh
    assert routh.degree == 7
    assert routh.table.stable and routh.eigenvalues_agree
    assert routh.region.all_cross_checks_pass


def test_torque_loop_overshoot_is_unavoidable(torque_result):
    """Type-2 loop (integrating clamped plant + PI): ∫e dt = 0, so the step must overshoot;
    the thesis's 'no overshoot' cannot be met (docs/design.md)."""
    assert _spec(torque_result, "overshoot (continuous)").achieved > 0.3
    assert _spec(torque_result, "bandwidth (continuous)").achieved == pytest.approx(28.7, rel=0.02)


def test_fig_5_13_pair_and_routh_bound(torque_result):
    i_up = torque_result.report.routh.i_upper_at_k
    rows = fig_5_13_pair(M, SPEED, TORQUE, i_upper=i_up)
    assert rows[0].continuous.stable and rows[0].discrete.stable
    # doubling i_tau stays stable on this model (the thesis found it unstable)
    assert rows[1].continuous.stable
    assert not rows[2].continuous.stable and not rows[2].discrete.stable
    # eigenvalues just below/above the bound
    for f, want in ((0.99, True), (1.01, False)):
        Lc, _ = torque_loops(M, SPEED, PIGains(10, f * i_up))
        e = np.linalg.eigvals(ct.feedback(Lc, 1).A)
        assert (np.max(e.real) < 0) == want


def test_position_pd_ranges_of_table_5_8_stable_in_continuous_time():
    r = evaluate_position(M, SPEED, TORQUE, gains=PDGains(10, 0.1), n=4)
    assert _spec(r, "stable_over_range (continuous)").passed and r.order == 9
    assert _spec(r, "stable (continuous)").passed and _spec(r, "stable (discrete)").passed


def test_discrete_position_loop_is_gated_at_its_sample_time():
    """Issue 11: the 6 ms PD with its one-sample delay is evaluated like the speed and torque
    loops. d_p = 10 N·m·s/rad (the top of Table 5.8's range) is unstable when sampled (the
    one-sample delay of the derivative path); the verdict of every
    grid point equals the spectral radius of the sampled cascade, and without the position
    delay the same gains are stable again."""
    from design.drive.multirate import sampled_cascade
    from design.drive.specs import PositionSpec

    r = evaluate_position(M, SPEED, TORQUE, n=3)
    assert not _spec(r, "stable_over_range (discrete)").passed
    assert _spec(r, "stable_over_range (continuous)").passed
    rad = np.array(r.spectral_radius_discrete)
    assert np.array_equal(np.array(r.stable_discrete), rad < 1 - 1e-9)
    assert rad[:, -1].min() > 1.0 and r.d_p[-1] == 10.0 and rad[:, :-1].max() < 1.0
    assert r.period_discrete_s == pytest.approx(0.012) and r.delay_samples == 1
    # the position loop's computation delay is what the top of the d_p range cannot take:
    # without it the same 6 ms loop is stable
    assert not sampled_cascade(M, SPEED, TORQUE, PDGains(1, 10)).stable
    assert sampled_cascade(M, SPEED, TORQUE, PDGains(1, 10), position_delay=0).stable
    assert evaluate_position(M, SPEED, TORQUE, n=2, spec=PositionSpec(
        d_p_range=(0.001, 1.0))).passed


def test_sampled_cascade_without_position_is_the_discrete_torque_loop():
    """The periodic 1 ms model of design.drive.multirate, without the position law and on the
    clamped load, has the closed-loop eigenvalues of the lifted 4 ms torque loop of
    design.drive.loops (built independently by lifting and python-control interconnection)."""
    from design.drive.multirate import sampled_cascade

    c = sampled_cascade(M, SPEED, TORQUE, None, load="clamped")
    _, Ld = torque_loops(M, SPEED, TORQUE)
    ref = np.linalg.eigvals(ct.feedback(Ld, 1).A)
    got = c.eigenvalues[np.abs(c.eigenvalues) > 1e-9]
    ref = ref[np.abs(ref) > 1e-9]
    assert got.size == ref.size
    np.testing.assert_allclose(np.sort(np.abs(got)), np.sort(np.abs(ref)), rtol=1e-9)
    assert c.spectral_radius == pytest.approx(float(np.max(np.abs(ref))), rel=1e-12)


def test_speed_loops_discrete_has_sample_time():
    _, Ld = speed_loops(M, SPEED, spec=SpeedSpec(sample_time_s=2e-3))
    assert Ld.dt == 2e-3
    _, Lt = torque_loops(M, SPEED, TORQUE, spec=TorqueSpec())
    assert Lt.dt == 4e-3


def test_discrete_torque_loop_bandwidth_equals_closed_loop_state_space():
    """The 4 ms lifted torque loop of Section 5.3.2 (Table 5.8 gains): the verdict's -3 dB
    bandwidth (once 1e-5 rad/s from ill-conditioned polynomial roots) equals the first
    frequency where |T(e^{jwT})|, evaluated from the closed-loop state space, drops below
    |T(1)|/sqrt(2): within the 0.05 % spacing of a 20 000-point grid."""
    _, Ld = torque_loops(M, SPEED, TORQUE)
    v = analyse_loop(Ld)
    T = ct.feedback(Ld, 1)
    A, B, C, D = (np.asarray(x) for x in (T.A, T.B, T.C, T.D))
    n = A.shape[0]
    w = np.logspace(-3, np.log10(np.pi / Ld.dt) - 1e-6, 20000)
    z = np.exp(1j * w * Ld.dt)
    H = np.linalg.solve(z[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (w.size, n, 1)))
    mag = np.abs(H[:, :, 0] @ C[0] + D[0, 0])
    t0 = abs((C @ np.linalg.solve(np.eye(n) - A, B))[0, 0] + D[0, 0])
    i = int(np.flatnonzero(mag < t0 / np.sqrt(2))[0])
    assert v.stable and t0 == pytest.approx(1.0, rel=1e-9)   # type-2 loop: T(1) = 1
    assert w[i - 1] <= v.bandwidth_rad_s <= w[i]
    assert 24 < v.bandwidth_rad_s < 36                       # the 30 rad/s ± 20 % spec


def test_torque_bandwidth_spec_uses_the_verdict(torque_result):
    for tag in ("continuous", "discrete"):
        v = getattr(torque_result, f"verdict_{tag}")
        assert _spec(torque_result, f"bandwidth ({tag})").achieved == v.bandwidth_rad_s


def test_freqresp_equals_python_control():
    """The batched solve of design.drive.responses.freqresp equals control.frequency_response (1e-10
    relative: the same LU solves, different order of operations)."""
    for L in torque_loops(M, SPEED, TORQUE) + speed_loops(M, SPEED):
        top = np.pi / L.dt if L.dt else 1e4
        w = np.logspace(-1, np.log10(top) - 1e-3, 97)
        ref = np.asarray(ct.frequency_response(L, w).complex).reshape(-1)
        np.testing.assert_allclose(freqresp(L, w), ref, rtol=1e-10)


def test_fig_5_13_in_the_report_equals_the_recomputed_pair():
    """evaluate_torque reuses its own verdicts for the 'nominal' row of Fig. 5.13; the rows
    equal fig_5_13_pair's, which recomputes every loop."""
    from sysid.serial import plain

    r = evaluate_torque(M, SPEED, TORQUE)
    i_up = r.report.routh.i_upper_at_k
    assert plain(r.report.fig_5_13) == plain(
        fig_5_13_pair(M, SPEED, TORQUE, i_upper=i_up))
