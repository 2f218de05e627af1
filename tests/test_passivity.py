"""Passivity (positive realness) of one-port impedances (design.drive.passivity).

Impedances are force/velocity (torque/angular velocity), as in the joint impedance (5.16)
of the thesis, Z_L(s) = J s + d_L + ECM(s)/s, with the ECM of Table 5.2.
"""

from __future__ import annotations

import json
import math

import control as ct
import numpy as np
import pytest

from design.drive.passivity import impedance_frequency_response, passivity_test
from sysid.errors import DataError

s = ct.tf("s")


def test_inertia_plus_damper_is_passive():
    """Z = J s + d (J = 3, d = 7): Re Z = d = 7 for all omega; pole at infinity residue J > 0."""
    r = passivity_test(3 * s + 7)
    assert r.passive and r.failed_condition is None
    assert r.min_real_part == pytest.approx(7.0, rel=1e-12)
    assert r.relative_degree == -1


def test_spring_is_passive_with_positive_residue():
    """Z = k/s (k = 5): a simple pole at 0 with residue k > 0, Re Z = 0 (lossless)."""
    r = passivity_test(5 / s)
    assert r.passive and r.lossless
    (p,) = r.imaginary_axis_poles
    assert p.pole == 0j and p.residue == pytest.approx(5.0) and p.ok


def test_negative_spring_is_not_passive():
    r = passivity_test(-5 / s)
    assert not r.passive and r.failed_condition == "imaginary_axis_poles"
    assert "residue" in r.reasons[0]
    assert r.imaginary_axis_poles[0].residue == pytest.approx(-5.0)


def test_rhp_pole_is_not_passive():
    r = passivity_test(1 / (s - 1))
    assert not r.passive and r.failed_condition == "rhp_poles"
    assert r.rhp_poles[0] == pytest.approx(1.0)


def test_mass_spring_damper_is_passive():
    """Z = m s + d + k/s (m = 2, d = 3, k = 5): Re Z = d exactly."""
    r = passivity_test((2 * s**2 + 3 * s + 5) / s)
    assert r.passive
    assert r.min_real_part == pytest.approx(3.0, rel=1e-12)


def test_lossless_resonator_residue_at_j_omega():
    """Z = s/(s^2 + 4): poles +-2j with residue 1/2 each (real, positive): passive."""
    r = passivity_test(s / (s**2 + 4))
    assert r.passive and r.lossless
    (p,) = r.imaginary_axis_poles
    assert p.pole == pytest.approx(2j) and p.residue == pytest.approx(0.5)


def test_double_integrator_not_passive():
    r = passivity_test(1 / s**2)
    assert not r.passive and "imaginary_axis_poles" in r.failed_conditions
    assert r.min_real_part == -math.inf


def test_double_lead_network_narrow_negative_band_missed_by_grid():
    """Z = ((s+1)/(s+b))^2 leads by 2(atan sqrt(b) - atan(1/sqrt(b))) at omega = sqrt(b); this
    exceeds 90 deg (Re Z < 0) iff b > 3 + 2 sqrt(2). With b just above (by 1e-3) the negative
    band is ~3 % wide around sqrt(b) ~ 2.41 rad/s: the Hamiltonian crossings bracket it
    exactly; the independent dense check agrees."""
    b = 3 + 2 * math.sqrt(2) + 1e-3
    r = passivity_test(((s + 1) / (s + b)) ** 2)
    assert not r.passive and r.failed_condition == "real_part"
    (band,) = r.negative_bands_rad_s
    assert band[0] < math.sqrt(b) < band[1]
    assert (band[1] - band[0]) / math.sqrt(b) < 0.05
    assert r.min_real_part < 0
    assert r.grid_min_real_part >= r.min_real_part   # a grid never goes below the minimum
    assert r.grid_agrees
    # the band edges are the real roots of the real-part numerator: Re Z = 0 there
    resp = impedance_frequency_response(((s + 1) / (s + b)) ** 2, np.array(band))
    np.testing.assert_allclose(resp.real, 0.0, atol=1e-12)
    # just below the boundary b = 3 + 2 sqrt(2) the network is passive
    assert passivity_test(((s + 1) / (s + 3 + 2 * math.sqrt(2) - 1e-3)) ** 2).passive


def _ecm():
    """ECM of Table 5.2: two Kelvin-Voigt elements (k1, d1), (k2, d2) and the spring k3 in
    series, 1/ECM = 1/(k1 + d1 s) + 1/(k2 + d2 s) + 1/k3 (Section 5.1.2)."""
    k1, k2, k3, d1, d2 = 217.89, 32.30, 99.52, 124.42, 771.19
    return ct.minreal(1 / (1 / (k1 + d1 * s) + 1 / (k2 + d2 * s) + 1 / k3), verbose=False)


def test_ecm_spring_damper_series_network_is_passive():
    """ECM(s)/s is the impedance of a series network of springs and dampers: passive."""
    r = passivity_test(_ecm() / s)
    assert r.passive, r.reasons
    assert r.min_real_part >= 0
    (p,) = r.imaginary_axis_poles
    # residue at s = 0 is the static stiffness: 1/(1/k1 + 1/k2 + 1/k3)
    assert p.residue.real == pytest.approx(1 / (1 / 217.89 + 1 / 32.30 + 1 / 99.52), rel=1e-9)


def test_joint_impedance_5_16_is_passive():
    """Z_L = J s + d_L + ECM/s (5.16) with J = 4.3e-6 kg m^2 (the J_l start value of the
    project sketch) and a test value d_L = 1e-3 N m s/rad: Re Z_L -> d_L as omega -> inf."""
    Z = 4.3e-6 * s + 1e-3 + _ecm() / s
    r = passivity_test(Z)
    assert r.passive, r.reasons
    assert r.min_real_part == pytest.approx(1e-3, rel=1e-6)
    json.dumps(r.to_dict(), allow_nan=False)


def test_series_kelvin_voigt_networks_passive():
    """(k1 + d1 s)/s in series with (k2 + d2 s)/s (admittances add): passive."""
    Z1 = (3 + 2 * s) / s
    Z2 = (5 + 7 * s) / s
    Z = ct.minreal(1 / (1 / Z1 + 1 / Z2), verbose=False)
    assert passivity_test(Z).passive


def test_impedance_frequency_response_and_bad_input():
    resp = impedance_frequency_response(3 * s + 7, [0.0, 1.0, 10.0])
    np.testing.assert_allclose(resp.real, 7.0)
    np.testing.assert_allclose(resp.imag, [0, 3, 30])
    np.testing.assert_allclose(resp.magnitude, np.hypot(7, [0, 3, 30]))
    json.dumps(resp.to_dict(), allow_nan=False)
    with pytest.raises(DataError, match="continuous"):
        passivity_test(ct.tf([1], [1, -0.5], 0.01))
    with pytest.raises(DataError):
        impedance_frequency_response(s + 1, [-1.0])


# --- issue 11: passivity from the state space ------------------------------------------------
@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e6])
def test_constant_negative_real_part_is_not_passive_at_any_scale(scale):
    """Z = (s^2 - 0.01 s + 1e12)/s = s - 0.01 + 1e12/s: Re Z(j w) = -0.01 at every w (the
    polynomial test with an absolute threshold called it passive and lossless)."""
    r = passivity_test(scale * (s**2 - 0.01 * s + 1e12) / s)
    assert not r.passive and r.failed_conditions == ("real_part",) and not r.lossless
    assert r.min_real_part == pytest.approx(-0.01 * scale, rel=1e-9)
    assert r.negative_bands_rad_s == ((0.0, math.inf),)
    assert r.grid_agrees
    assert passivity_test(scale * (s**2 + 0.01 * s + 1e12) / s).passive


@pytest.mark.parametrize("zscale", [1e-6, 1e6])
@pytest.mark.parametrize("wscale", [1e-3, 1e3])
def test_verdict_invariant_to_impedance_and_frequency_scaling(zscale, wscale):
    """The double-lead network just beyond its passivity boundary (a 3 % band): scaling Z by
    1e+-6 scales min Re Z, scaling frequency (s -> s/a) scales the band edges, nothing else."""
    b = 3 + 2 * math.sqrt(2) + 1e-3
    ref = passivity_test(((s + 1) / (s + b)) ** 2)
    sa = s / wscale
    r = passivity_test(zscale * ((sa + 1) / (sa + b)) ** 2)
    assert r.passive == ref.passive is False
    assert r.min_real_part == pytest.approx(zscale * ref.min_real_part, rel=1e-6)
    assert r.omega_at_min_rad_s == pytest.approx(wscale * ref.omega_at_min_rad_s, rel=1e-5)
    (band,), (band0,) = r.negative_bands_rad_s, ref.negative_bands_rad_s
    np.testing.assert_allclose(band, np.array(band0) * wscale, rtol=1e-9)


def _project_admittance(kp, dp):
    from design.drive.plant import PDGains, PIGains, outer_closed_loop
    from sysid.models import DriveModel

    W = outer_closed_loop(DriveModel.thesis(), PIGains(0.00312, 0.312), PIGains(10, 300),
                          PDGains(kp, dp))
    i, j = W.input_labels.index("tau_l"), W.output_labels.index("omega_l")
    return ct.ss(W.A, W.B[:, i:i + 1], -W.C[[j]], -W.D[[j], i:i + 1])


@pytest.mark.parametrize("kp,dp", [(0.001, 0.1), (10.0, 0.1), (100.0, 1.0)])
def test_project_closed_loop_impedance_against_high_precision(kp, dp):
    """The project's 8th-order closed-loop impedance Z = -T_L/Omega_L (coefficients of its
    TF span 1..1e17): tested through the admittance state space. min Re Z and the band
    edges are checked against 50-digit evaluation of the state space (mpmath); there is no
    false negative band (the polynomial test reported Re Z < 0 above 454 rad/s where the
    state space gives Re Z(j 621.9) = +6.45e-4)."""
    import mpmath as mp

    Y = _project_admittance(kp, dp)
    r = passivity_test(Y, admittance=True)
    mp.mp.dps = 50
    A, B, C = (mp.matrix(np.asarray(M).tolist()) for M in (Y.A, Y.B, Y.C))
    n = Y.nstates

    def re_z(w):
        y = (C * mp.lu_solve(mp.mpc(0, w) * mp.eye(n) - A, B))[0]
        return float(mp.re(1 / y))

    assert (re_z(621.9) > 0) == r.passive
    assert r.grid_agrees
    if r.omega_at_min_rad_s not in (0.0, math.inf):
        assert re_z(r.omega_at_min_rad_s) == pytest.approx(r.min_real_part, rel=1e-8)
        for x in (0.97, 1.03):
            assert re_z(x * r.omega_at_min_rad_s) >= r.min_real_part
    for lo, hi in r.negative_bands_rad_s:
        for edge in (lo, hi):
            if 0 < edge < math.inf:
                assert abs(re_z(edge)) <= 1e-9 * max(abs(r.min_real_part), 1e-12)
        assert re_z(math.sqrt(lo * hi)) < 0
    assert r.passive == (kp < 50)


def test_state_space_and_transfer_function_forms_agree():
    """Z_L = J s + d_L + ECM/s (5.16) as a TF, and its proper part as a state space."""
    Z = 4.3e-6 * s + 1e-3 + _ecm() / s
    r_tf = passivity_test(Z)
    r_ss = passivity_test(ct.ss(1e-3 + _ecm() / s))
    assert r_tf.passive and r_ss.passive
    assert r_tf.min_real_part == pytest.approx(r_ss.min_real_part, rel=1e-9)
    assert r_tf.relative_degree == -1 and r_ss.relative_degree == 0
