"""Issue 11: every crossing of a hostile loop, against independent truth.

Truth is the closed-loop eigenvalues of ``k L`` on both sides of each reported critical gain,
100-digit evaluation of ``L(j omega)`` with mpmath, and dense evaluation from the state space.
The loops are chosen so that a sign change on a frequency grid misses or misplaces crossings:
a phase that dips below -180 deg between grid points (integrator + lightly damped notch),
notches of width 1e-5, near-cancelling pole/zero pairs, a lightly damped resonance at the
Nyquist edge, and gain margins of 1 +- 1e-6.
"""

from __future__ import annotations

import math

import control as ct
import mpmath as mp
import numpy as np
import pytest

from design import analyse_loop
from sysid.errors import SolverError

s = ct.tf("s")
mp.mp.dps = 100


def _mp_value(L, w):
    """L(j w) (continuous) or L(e^{j w dt}) to 100 digits from the TF coefficients (exact
    rationals of the floats given) - an evaluation independent of the state space."""
    num = [mp.mpf(float(c)) for c in np.asarray(L.num[0][0], float)]
    den = [mp.mpf(float(c)) for c in np.asarray(L.den[0][0], float)]
    x = mp.mpc(0, w) if not L.dt else mp.exp(mp.mpc(0, w * L.dt))
    return mp.polyval(num, x) / mp.polyval(den, x)


def _stable(L, k):
    A = np.asarray(ct.feedback(ct.ss(k * L), 1).A)
    e = np.linalg.eigvals(A)
    return bool(np.all(np.abs(e) < 1) if L.dt else np.all(e.real < 0))


def _check_upper_gm(L, v, rel=1e-6):
    """The upper gain margin is where the closed loop of k L changes from stable to
    unstable (eigenvalues just below / above), and |L| there is 1/GM to 100 digits."""
    k = v.gain_margin_upper
    assert math.isfinite(k)
    assert _stable(L, k * (1 - rel)) and not _stable(L, k * (1 + rel))
    val = _mp_value(L, v.gain_margin_upper_omega_rad_s)
    assert float(abs(mp.im(val))) <= 1e-7 * float(abs(val))      # on the real axis
    assert float(mp.re(val)) < 0
    assert float(1 / abs(val)) == pytest.approx(k, rel=1e-9)


def notch_loop(K, zz=0.001, zp=0.3, tau=0.02, w0=10.0):
    return K * (s**2 + 2 * zz * w0 * s + w0**2) / (s * (s**2 + 2 * zp * w0 * s + w0**2)) \
        / (tau * s + 1)


def test_integrator_with_notch_phase_dip_below_180_has_gm_1_12():
    """The issue's class 1: integrator plant, lightly damped notch near 10 rad/s; the phase
    dips below -180 deg in a band just below the notch, |L| is 1/1.12 at its lower edge.
    python-control finds GM 1.12 there; raising the gain by 13 % destabilises the loop."""
    probe = notch_loop(1.0)
    w = np.linspace(9.4, 10.0, 600001)
    H = np.asarray(ct.frequency_response(probe, w).complex).ravel()
    K = 1.0 / np.max(np.abs(H[np.degrees(np.unwrap(np.angle(H))) < -180])) / 1.12
    L = notch_loop(K)
    for sys in (L, ct.ss(L)):
        v = analyse_loop(sys)
        assert v.stable
        assert v.gain_margin_upper == pytest.approx(1.12, rel=1e-3)
        _check_upper_gm(L, v)
    gm, *_ = ct.stability_margins(L)
    assert gm == pytest.approx(v.gain_margin_upper, rel=1e-6)
    assert not _stable(L, 1.13)


def test_verdict_does_not_depend_on_the_gain_through_the_grid():
    """The old grid contained the closed-loop poles, so the grid depended on K: the critical
    gains K k* of the same loop must come out the same for every K (61 is beyond the first
    critical gain 57.77: unstable, same crossings)."""
    crit = []
    for K in (20.0, 40.0, 57.0, 61.0):
        v = analyse_loop(ct.ss(notch_loop(K)))
        crit.append(sorted(K * p.critical_gain for p in v.phase_crossovers))
        assert v.stable == (K < 57.77)
    np.testing.assert_allclose(crit, [crit[0]] * 4, rtol=1e-9)


@pytest.mark.parametrize("zz", [1e-4, 1e-5])
def test_narrow_notch_phase_crossings_found(zz):
    """Notch zeros of damping zz (relative width ~zz): the phase re-crosses -180 deg within
    ~zz of the notch frequency; both crossings of the band below -180 are found, each is on
    the negative real axis to 100 digits and flips the eigenvalue verdict."""
    L = notch_loop(20.0, zz=zz)
    v = analyse_loop(ct.ss(L))
    pcs = [p for p in v.phase_crossovers if 9.0 < p.omega_rad_s < 10.0]
    assert len(pcs) == 2
    assert 10.0 - pcs[1].omega_rad_s < 100 * zz * 10.0
    for p in pcs:
        val = _mp_value(L, p.omega_rad_s)
        assert float(abs(mp.im(val))) <= 1e-6 * float(abs(val)) and float(mp.re(val)) < 0
        k = p.critical_gain
        assert _stable(L, k * (1 - 1e-6)) != _stable(L, k * (1 + 1e-6))


def test_near_cancelling_pole_zero_pair():
    """A pole/zero pair 1e-7 apart at 3 rad/s (a near-uncontrollable mode) does not add or
    hide crossings: the margins equal those of the loop without the pair (to 1e-6) and the
    gain margin is confirmed by eigenvalues."""
    base = 8.0 / ((s + 1) * (s + 2) * (s + 4))
    pair = (s + 3.0) / (s + 3.0 + 1e-7)
    v0, v = analyse_loop(ct.ss(base)), analyse_loop(ct.ss(base * pair))
    assert v.gain_margin_upper == pytest.approx(v0.gain_margin_upper, rel=1e-6)
    assert v.phase_margin_deg == pytest.approx(v0.phase_margin_deg, abs=1e-4)
    _check_upper_gm(base * pair, v)


def test_lightly_damped_resonance_at_the_nyquist_edge():
    """Discrete loop with a resonance of damping 1e-3 at 0.98 Nyquist: the resonance peak
    crosses |L| = 1 twice in a band of ~0.2 % of Nyquist and the phase turns through -180
    there; every crossing is found (|L| = 1 to 100 digits) and the stability verdict equals
    the closed-loop eigenvalues."""
    dt = 1e-3
    wr = 0.98 * math.pi / dt
    G = ct.c2d(0.5 * wr**2 / (s**2 + 2e-3 * wr * s + wr**2) * 20 / (s + 20), dt, "zoh")
    L = ct.tf(G) * ct.tf([1.0], [1.0, -0.0], dt)
    v = analyse_loop(ct.ss(L))
    near = [g for g in v.gain_crossovers if g.omega_rad_s > 0.9 * math.pi / dt]
    assert len(near) >= 2
    for g in v.gain_crossovers:
        assert float(abs(_mp_value(L, g.omega_rad_s))) == pytest.approx(1.0, rel=1e-9)
    assert v.stable == _stable(L, 1.0)


@pytest.mark.parametrize("eps", [1e-6, -1e-6])
def test_gain_margin_one_plus_minus_1e6(eps):
    """L = k/(s+1)^3 with k = 8(1 + eps): GM = 1/(1 + eps) exactly (k* = 8); the verdict is
    stable for eps < 0 and unstable for eps > 0, as the eigenvalues say."""
    L = 8 * (1 + eps) / (s + 1) ** 3
    v = analyse_loop(ct.ss(L))
    assert v.stable == (eps < 0) == _stable(L, 1.0)
    crit = [p for p in v.phase_crossovers if p.omega_rad_s > 0]
    assert crit[0].omega_rad_s == pytest.approx(math.sqrt(3), rel=1e-12)
    assert crit[0].critical_gain == pytest.approx(1 / (1 + eps), rel=1e-12)
    if eps < 0:
        assert v.gain_margin_upper == pytest.approx(1 / (1 + eps), rel=1e-12)


@pytest.mark.slow  # dense evaluation of many loops, ~2.4 s CPU (issue 23)
def test_dense_state_space_evaluation_finds_no_more_crossings():
    """Hold-out loops of assorted shapes: the number of sign changes of |L| - 1 on a dense
    200 000-point grid evaluated from the state space (batched LU solves of design.drive.loops.
    freqresp) never exceeds what the verdict found (a grid can only miss crossings, never
    invent them)."""
    from design.drive.loops import freqresp

    rng = np.random.default_rng(11)
    for _ in range(12):
        n = int(rng.integers(3, 7))
        sysr = ct.rss(n, 1, 1, strictly_proper=True)
        sysr = ct.ss(sysr.A - 0.05 * np.eye(n), sysr.B, sysr.C, sysr.D)
        sysr = sysr * (1.0 / max(float(np.max(np.abs(ct.frequency_response(
            sysr, np.logspace(-2, 2, 50)).magnitude))), 1e-12)) * 2.0
        v = analyse_loop(sysr)
        w = np.logspace(-4, 4, 200001)
        m = np.abs(freqresp(sysr, w))
        dense = int(np.sum(np.diff(np.sign(m - 1.0)) != 0))
        assert dense <= len(v.gain_crossovers)
        for g in v.gain_crossovers:
            val = complex(ct.frequency_response(sysr, [g.omega_rad_s]).complex.ravel()[0])
            assert abs(val) == pytest.approx(1.0, rel=1e-8)


def test_ill_conditioned_transfer_function_raises_instead_of_guessing():
    """The lifted 4 ms torque loop (12 states, poles clustered within 1e-2 of z = 1) as a TF:
    where its coefficients do not determine stability the verdict is a SolverError saying
    so; where they do, it equals the state-space verdict."""
    from design.drive.loops import torque_loops
    from design.drive.plant import PIGains
    from sysid.models import DriveModel

    M = DriveModel.thesis()
    _, Ld = torque_loops(M, PIGains(0.00312, 0.312), PIGains(10, 300))
    ref = analyse_loop(Ld)
    tf = ct.tf(Ld)
    for k in (0.5, 1.0, 2.0):
        try:
            v = analyse_loop(k * tf)
        except SolverError as e:
            assert "ill-conditioned" in str(e) and "StateSpace" in str(e)
            continue
        assert v.stable == analyse_loop(k * Ld).stable
    assert ref.stable


def test_random_discrete_loops_against_eigenvalues_and_dense_evaluation():
    """Hold-out discrete loops (seeded random, 1 ms, peak |L| = 1.5): stability equals the
    closed-loop eigenvalues, a dense 100 000-point unit-circle evaluation shows no crossing
    the verdict lacks, and every finite upper gain margin flips the eigenvalue verdict
    between k*(1 - 1e-6) and k*(1 + 1e-6)."""
    from design.drive.loops import freqresp

    rng = np.random.default_rng(7)
    for _ in range(12):
        n, dt = int(rng.integers(2, 7)), 1e-3
        # ct.drss draws from numpy's global generator: seed it, or the loops depend on the
        # tests run before (a loop with a phase of ±π at Nyquist once came up that way)
        np.random.seed(int(rng.integers(2**31)))
        G = ct.drss(n, 1, 1)
        G = ct.ss(G.A, G.B, G.C, 0.0, dt)
        w = np.linspace(1e-3, np.pi / dt * (1 - 1e-9), 100001)
        H = freqresp(G, w)
        G = G * (1.5 / np.abs(H).max())
        v = analyse_loop(G)
        assert v.stable == _stable(G, 1.0)
        dense = int(np.sum(np.diff(np.sign(np.abs(H) * 1.5 / np.abs(H).max() - 1)) != 0))
        assert dense <= len(v.gain_crossovers)
        if v.stable and math.isfinite(v.gain_margin_upper):
            k = v.gain_margin_upper
            assert _stable(G, k * (1 - 1e-6)) and not _stable(G, k * (1 + 1e-6))
