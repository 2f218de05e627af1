"""Tests of sysid.models: ECM (Table 5.2), friction (eqs. 5.8, 5.9), gearbox (Table 5.5), motor,
and the rigid / two-mass (eq. 5.5) / three-mass (eqs. 5.2-5.4) LTI drive models."""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid.errors import ArtifactError, ProjectError, WorkbenchError
from sysid.friction_models import (
    FRICTION_MODELS,
    AsymmetricFriction,
    CoulombViscousFriction,
    StribeckFriction,
    ViscousFriction,
    friction_from_dict,
)
from sysid.models import ECM, CubicGearbox, DriveModel, LinearGearbox, Motor

# --------------------------------------------------------------------------------------------
# ECM, Section 5.1.2, Table 5.2
# --------------------------------------------------------------------------------------------


def test_ecm_static_stiffness_table_5_2():
    """ECM(0) = 1/(1/k1 + 1/k2 + 1/k3) = 21.93 N·m/rad for Table 5.2 (hand value 21.931)."""
    ecm = ECM()
    assert (ecm.k1, ecm.k2, ecm.k3, ecm.d1, ecm.d2) == (217.89, 32.30, 99.52, 124.42, 771.19)
    expected = 1.0 / (1 / 217.89 + 1 / 32.30 + 1 / 99.52)
    assert ecm.static_stiffness == pytest.approx(expected, rel=1e-12)
    assert ecm.static_stiffness == pytest.approx(21.93, abs=5e-3)  # 4 significant figures
    # the transfer function's DC gain is the same number (exact rational arithmetic, 1e-12)
    assert control.dcgain(ecm.tf()) == pytest.approx(expected, rel=1e-12)
    assert control.dcgain(ecm.state_space()) == pytest.approx(expected, rel=1e-12)


def test_ecm_tf_is_second_over_second_order_and_tends_to_k3():
    """ECM(s) is 2nd/2nd order; |ECM(jω) - k3| ~ k3²(1/d1 + 1/d2)/ω at high frequency."""
    ecm = ECM()
    tf = ecm.tf()
    assert len(tf.num[0][0]) == 3 and len(tf.den[0][0]) == 3
    w = 1e6
    val = ecm.frequency_response(w)
    # first-order expansion of 1/ECM = 1/k3 + 1/(j d1 w) + 1/(j d2 w) + O(1/w²)
    assert abs(val - ecm.k3) == pytest.approx(ecm.k3 ** 2 * (1 / ecm.d1 + 1 / ecm.d2) / w,
                                              rel=1e-3)
    assert abs(val - 99.52) < 1e-3
    assert ecm.high_frequency_stiffness == 99.52


def test_ecm_state_space_matches_tf_and_series_definition():
    """The Kelvin-Voigt state space, the tf and 1/ECM = Σ 1/(k_i + d_i s) + 1/k3 agree."""
    ecm = ECM()
    w = np.logspace(-3, 4, 200)
    direct = ecm.frequency_response(w)
    tf_resp = control.frequency_response(ecm.tf(), w).complex.ravel()
    ss_resp = control.frequency_response(ecm.state_space(), w).complex.ravel()
    np.testing.assert_allclose(tf_resp, direct, rtol=1e-10)
    np.testing.assert_allclose(ss_resp, direct, rtol=1e-10)
    assert ecm.state_space().state_labels == ["x1", "x2"]


def test_ecm_impedance_passive_on_dense_grid():
    """Re Z(jω) = Re ECM(jω)/(jω) >= 0 on 1e-4..1e6 rad/s (ECM passive, eq. 5.16 term)."""
    ecm = ECM()
    w = np.logspace(-4, 6, 5000)
    z = ecm.impedance(w)
    assert np.all(z.real > 0)
    # and the closed form Re Z = Im ECM / ω
    np.testing.assert_allclose(z.real, ecm.frequency_response(w).imag / w, rtol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(1e-2, 1e4), min_size=5, max_size=5),
       st.floats(-4, 6))
def test_ecm_passive_for_any_positive_parameters(p, logw):
    """Argument in ECM.impedance: Im(1/ECM) = -Σ d_i ω/(k_i² + d_i²ω²) <= 0 => Re Z >= 0."""
    ecm = ECM(k1=p[0], k2=p[1], k3=p[2], d1=p[3], d2=p[4])
    w = 10.0 ** logw
    assert ecm.impedance(w).real >= 0.0
    inv_im = -(p[3] * w / (p[0] ** 2 + p[3] ** 2 * w ** 2)
               + p[4] * w / (p[1] ** 2 + p[4] ** 2 * w ** 2))
    assert (1 / ecm.frequency_response(w)).imag == pytest.approx(inv_im, rel=1e-6, abs=1e-300)


@pytest.mark.parametrize("name", ["k1", "k2", "k3", "d1", "d2"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_ecm_rejects_bad_parameters_by_name(name, bad):
    with pytest.raises(ProjectError, match=repr(name)) as exc:
        ECM(**{name: bad})
    assert isinstance(exc.value, ValueError) and isinstance(exc.value, WorkbenchError)


def test_ecm_steady_state_gives_static_torque():
    ecm = ECM()
    x = ecm.steady_state(0.1)
    A, B, C, D = ecm.matrices()
    np.testing.assert_allclose(A @ x + B[:, 0] * 0.1, 0.0, atol=1e-12)
    assert float((C @ x)[0] + D[0, 0] * 0.1) == pytest.approx(0.1 * ecm.static_stiffness, rel=1e-12)


# --------------------------------------------------------------------------------------------
# friction, eqs. (5.8), (5.9), Tables 5.6 / 5.7
# --------------------------------------------------------------------------------------------


def test_friction_defaults_tables_5_6_and_5_7():
    assert ViscousFriction().F_vl == 3.47e-4                       # Table 5.6
    assert CoulombViscousFriction().F_vs == 4.3e-3                 # Table 5.7 (gray box)
    assert CoulombViscousFriction.table_5_6().F_vs == 3.65e-3      # Table 5.6
    assert CoulombViscousFriction().F_vd == 1.49e-4


def test_friction_torque_eq_5_8_5_9_vectorised():
    """Distinct (prime) coefficients so each term is visible."""
    w = np.array([-3.0, 0.0, 7.0])
    np.testing.assert_allclose(ViscousFriction(F_vl=11.0).torque(w), [-33.0, 0.0, 77.0])
    np.testing.assert_allclose(CoulombViscousFriction(F_vd=2.0, F_vs=5.0).torque(w),
                               [-6.0 - 5.0, 0.0, 14.0 + 5.0])
    a = AsymmetricFriction(F_vd_pos=2.0, F_vs_pos=5.0, F_vd_neg=11.0, F_vs_neg=3.0)
    np.testing.assert_allclose(a.torque(w), [-33.0 - 3.0, 0.0, 14.0 + 5.0], rtol=1e-15)
    assert a.stick_band() == (-3.0, 5.0)
    # equal viscous coefficients: the twin's held part is exactly the Coulomb level
    e = AsymmetricFriction(F_vd_pos=2.0, F_vs_pos=5.0, F_vd_neg=2.0, F_vs_neg=3.0)
    assert e.viscous == 2.0 and list(e.sliding(w)) == [-3.0, 0.0, 5.0]
    assert CoulombViscousFriction(F_vd=2.0, F_vs=5.0).torque(7.0) == pytest.approx(19.0)


@pytest.mark.parametrize("fr", [ViscousFriction(F_vl=3.0),
                                CoulombViscousFriction(F_vd=2.0, F_vs=5.0),
                                AsymmetricFriction(F_vd_pos=2.0, F_vs_pos=5.0, F_vd_neg=7.0,
                                                   F_vs_neg=3.0),
                                StribeckFriction(F_vd=2.0, F_vs=3.0, F_s=7.0, omega_s=0.5)])
def test_friction_slope_and_param_jacobian_are_the_derivatives_of_torque(fr):
    """slope = dτ/dω and param_jacobian = ∂τ/∂p against central differences (away from 0)."""
    w = np.array([-3.0, -0.4, 0.3, 2.0])
    h = 1e-6
    num = (fr.torque(w + h) - fr.torque(w - h)) / (2 * h)
    np.testing.assert_allclose(fr.slope(w), num, rtol=1e-7)
    assert isinstance(fr.slope(0.7), float)
    p = fr.vector
    cols = []
    for j in range(p.size):
        dp = np.zeros_like(p)
        dp[j] = h * max(abs(p[j]), 1.0)
        cols.append((type(fr).unchecked(p + dp).torque(w) - type(fr).unchecked(p - dp).torque(w))
                    / (2 * dp[j]))
    np.testing.assert_allclose(fr.param_jacobian(w), np.column_stack(cols), rtol=1e-6,
                               atol=1e-9)  # h·(rounding of the split viscous mean)
    if fr.LINEAR:
        np.testing.assert_allclose(fr.regressor(w) @ p, fr.torque(w), rtol=1e-14)
    assert tuple(f.name for f in dataclasses.fields(fr)) == fr.PARAMS
    assert FRICTION_MODELS[fr.kind] is type(fr)


def test_friction_slope_at_rest_is_an_error_for_a_coulomb_term():
    assert ViscousFriction(F_vl=3.0).slope(0.0) == 3.0
    with pytest.raises(ProjectError, match="omega = 0"):
        CoulombViscousFriction().slope(0.0)


def test_stribeck_limits():
    s = StribeckFriction(F_vd=2.0, F_vs=3.0, F_s=7.0, omega_s=0.5)
    assert float(s.torque(1e-9)) == pytest.approx(7.0, rel=1e-9)        # break-away level
    assert float(s.torque(100.0)) == pytest.approx(200.0 + 3.0, rel=1e-12)  # Coulomb level
    w = 0.5
    assert float(s.torque(-w)) == pytest.approx(-(2 * w + 3 + 4 * math.exp(-1.0)), rel=1e-12)
    assert s.stick_band() == (-7.0, 7.0)


@pytest.mark.parametrize("fr", [ViscousFriction(), CoulombViscousFriction(),
                                AsymmetricFriction(F_vd_neg=2e-4, F_vs_neg=1e-3),
                                StribeckFriction()])
def test_friction_round_trip(fr):
    d = json.loads(json.dumps(fr.to_dict()))
    assert friction_from_dict(d) == fr


def test_friction_from_dict_rejects_unknown_type_and_key():
    with pytest.raises(ArtifactError, match="type"):
        friction_from_dict({"type": "coulomb", "F_vd": 1.0})
    with pytest.raises(ArtifactError, match="F_vz"):
        friction_from_dict({"type": "coulomb_viscous", "F_vd": 1.0, "F_vz": 2.0})


# --------------------------------------------------------------------------------------------
# gearbox, Table 5.5; motor
# --------------------------------------------------------------------------------------------


def test_gearbox_models_table_5_5():
    lin, cub = LinearGearbox(), CubicGearbox()
    assert lin.k_fs == 5718 and cub.k_fs1 == 4834 and cub.k_fs3 == 4710e5
    d = np.array([-2e-3, 0.0, 1e-3])
    np.testing.assert_allclose(lin.torque(d), 5718 * d)
    np.testing.assert_allclose(cub.torque(d), 4834 * d + 4710e5 * d ** 3)
    np.testing.assert_allclose(cub.tangent_stiffness(d), 4834 + 3 * 4710e5 * d ** 2)
    # Section 5.2.1: the flexspline is ~50 times stiffer than the elastomer ("≈ 100", i.e. k3)
    assert 5718 / ECM().k3 == pytest.approx(57.5, abs=0.1)


def test_motor_mechanical_time_constant_is_11_8_ms():
    """Section 5.2.2 fn. 2: τ_m = R J/k_t² = 11.8 ms with J_eff of Table 5.7 (chosen R, k_t)."""
    model = DriveModel.thesis()
    assert model.mechanical_time_constant == pytest.approx(11.8e-3, rel=2e-3)  # R rounded to 0.01
    m = Motor()
    assert m.no_load_speed > 700.0                     # catalogue max speed reachable at 24 V
    assert model.N * m.tau_max == pytest.approx(15.0, rel=0.02)    # Table 5.1 max torque ~15 N·m
    assert m.electrical_time_constant == pytest.approx(0.5e-3 / 0.69)
    assert float(m.duty_for_torque(0.0, 24.0 / m.k_e)) == pytest.approx(1.0)


# --------------------------------------------------------------------------------------------
# drive model
# --------------------------------------------------------------------------------------------


def test_drive_defaults_table_5_7_and_cad_table_5_4():
    m = DriveModel.thesis()
    assert (m.J_m, m.J_g, m.J_l, m.N) == (18.64e-6, 4.35e-6, 5.21e-6, 100.0)
    assert m.J_eff == pytest.approx(18.64e-6 + 4.35e-6 / 1e4, rel=1e-15)
    c = DriveModel.cad()
    assert (c.J_m, c.J_g, c.J_l) == (15.8e-6, 3.7e-6, 4.3e-6)
    assert c.friction == CoulombViscousFriction(F_vd=1.49e-4, F_vs=3.65e-3)


@pytest.mark.parametrize("model", [DriveModel.thesis(), DriveModel.cad(model="three_mass"),
                                   DriveModel(friction=StribeckFriction(),
                                              gearbox=CubicGearbox(), model="rigid")])
def test_drive_json_round_trip(model):
    d = json.loads(json.dumps(model.to_dict()))
    assert DriveModel.from_dict(d) == model


def test_drive_from_dict_errors_name_the_key():
    d = DriveModel.thesis().to_dict()
    d["J_mm"] = 1.0
    with pytest.raises(ArtifactError, match="J_mm"):
        DriveModel.from_dict(d)
    with pytest.raises(ProjectError, match="'J_l'"):
        DriveModel(J_l=-1.0)
    with pytest.raises(ProjectError, match="model"):
        DriveModel(model="four_mass")


def test_state_space_signal_names():
    for kind in ("rigid", "two_mass", "three_mass"):
        sys = DriveModel.thesis(model=kind).state_space()
        assert sys.input_labels == ["tau_m", "tau_l"]
        assert sys.output_labels == ["theta_m", "omega_m", "theta_g", "theta_s", "theta_l",
                                     "omega_l", "tau_s"]
    assert DriveModel.thesis().state_space().state_labels == [
        "theta_m", "omega_m", "x1", "x2", "theta_l", "omega_l"]


def test_rigid_pole_is_minus_friction_over_inertia():
    """Rigid drive: pole -(F_vd + d_l/N²)/(J_eff + J_l/N²); with d_l = 0 it is -F_vd/J_eff up
    to J_l/(N² J_eff) = 2.8e-5 (relative)."""
    m = DriveModel.thesis(model="rigid")
    p = np.sort(control.poles(m.state_space()).real)
    expected = -(1.49e-4 + m.d_l / 1e4) / (m.J_eff + m.J_l / 1e4)
    assert p[0] == pytest.approx(expected, rel=1e-12)
    assert abs(p[1]) < 1e-12


def test_two_mass_low_frequency_pole_eq_5_5():
    """Eq. (5.5), load free: the motor-side pole is the rigid-body friction pole. Checked
    precisely: with d_l = 0 it equals -F_vd/(J_eff + J_l/N²) to 1e-6 (the ECM relaxation
    modes, -k1/d1 and -k2/d2, couple only through the tiny J_l), i.e. -F_vd/J_eff = -7.993 1/s
    to 3e-5."""
    m = DriveModel(d_l=0.0)
    poles = control.poles(m.state_space())
    real = poles[np.abs(poles.imag) < 1e-9].real
    target = -1.49e-4 / m.J_eff
    p = real[np.argmin(np.abs(real - target))]
    assert p == pytest.approx(-1.49e-4 / (m.J_eff + m.J_l / 1e4), rel=1e-6)
    assert p == pytest.approx(target, rel=3e-5)
    assert target == pytest.approx(-7.9934, rel=1e-4)
    # the other real poles: rigid-body integrator and the free-end ECM relaxations -k_i/d_i
    ecm = m.ecm
    for q in (0.0, -ecm.k1 / ecm.d1, -ecm.k2 / ecm.d2):
        assert np.min(np.abs(real - q)) < 1e-3 * max(1.0, abs(q))


def test_two_mass_clamped_load_dc_gain_is_gear_ratio():
    """Clamped output: at rest tau_M = tau_S/N (eq. 5.5), so tau_m -> tau_s has DC gain N and
    theta_m -> N² tau_m / ECM(0)."""
    m = DriveModel.thesis()
    sys = m.state_space(clamp="load")
    g = control.dcgain(sys)
    out = sys.output_labels
    assert g[out.index("tau_s"), 0] == pytest.approx(100.0, rel=1e-9)
    assert g[out.index("theta_m"), 0] == pytest.approx(1e4 / m.ecm.static_stiffness, rel=1e-9)


@pytest.mark.parametrize("kind", ["two_mass", "three_mass"])
def test_gearbox_clamp_dc_gain(kind):
    """Clamp test of Section 5.2.1 (output of the gearbox held): at rest τ_GL = N τ_M and
    θ_M = N² τ_M / k_FS (Table 5.5 linear model)."""
    sys = DriveModel.thesis(model=kind).state_space(clamp="gearbox")
    assert sys.state_labels == ["theta_m", "omega_m"]
    g = control.dcgain(sys)
    assert g[6, 0] == pytest.approx(100.0, rel=1e-12)
    assert g[0, 0] == pytest.approx(1e4 / 5718.0, rel=1e-12)


def test_three_mass_approaches_two_mass_as_kfs_grows():
    """Eqs. (5.2)-(5.4) -> (5.5) as k_FS -> ∞: the frequency response tau_m -> omega_m and
    tau_m -> tau_s (0.1..2000 rad/s) converges like 1/k_FS, and the slow poles coincide."""
    two = DriveModel.thesis()
    w = np.logspace(-1, np.log10(2000), 120)
    ref = control.frequency_response(two.state_space(), w)
    errs = []
    for k in (1e6, 1e8):
        three = DriveModel(gearbox=LinearGearbox(k_fs=k), model="three_mass")
        resp = control.frequency_response(three.state_space(), w)
        e = 0.0
        for o in (1, 6):   # omega_m, tau_s
            a = resp.complex[o, 0]
            b = ref.complex[o, 0]
            e = max(e, float(np.max(np.abs(a - b) / np.abs(b))))
        errs.append(e)
        p3 = np.sort_complex(control.poles(three.state_space()))
        p2 = np.sort_complex(control.poles(two.state_space()))
        slow3 = np.sort(p3[np.abs(p3) < 100].real)
        slow2 = np.sort(p2[np.abs(p2) < 100].real)
        np.testing.assert_allclose(slow3, slow2, rtol=1e-4, atol=1e-6)  # rigid-body 0 ± round-off
    assert errs[0] < 1e-2
    assert errs[1] < 1e-4
    assert errs[1] < errs[0] / 50     # ~1/k_FS convergence (100x per 100x stiffness)


def test_three_mass_default_gearbox_close_to_two_mass_at_low_frequency():
    """Section 5.2.1 argument: with k_FS = 5718 (57x k3) the gearbox compliance barely matters
    below the elastomer mode: |Δ| < 2 % on tau_m -> omega_m up to 100 rad/s."""
    w = np.logspace(-1, 2, 50)
    two = control.frequency_response(DriveModel.thesis().state_space(), w).complex[1, 0]
    three = control.frequency_response(DriveModel.thesis(model="three_mass").state_space(),
                                       w).complex[1, 0]
    assert np.max(np.abs(three - two) / np.abs(two)) < 0.02


def test_electrics_state_space_mechanical_time_constant():
    """Rigid drive with R-L electrics: v -> omega_m has DC gain 1/(k_e + R F/k_t) and, for
    L -> 0, the dominant pole -(1/τ_m + F/J) with τ_m = R J/k_t² (11.8 ms)."""
    m = DriveModel(model="rigid", d_l=0.0, motor=Motor(L=1e-9))
    sys = m.state_space(electrics=True)
    assert sys.input_labels[0] == "v"
    mot = m.motor
    J = m.J_eff + m.J_l / 1e4
    p = np.sort(control.poles(sys).real)
    dominant = p[np.argmin(np.abs(p + 1 / 0.0118))]
    assert dominant == pytest.approx(-(mot.k_t ** 2 / mot.R + 1.49e-4) / J, rel=1e-5)
    # theta_m is a pure integrator, so evaluate v -> omega_m at s = 1e-6j (error ~1e-7)
    s0 = 1e-6j
    g = (sys.C[1] @ np.linalg.solve(s0 * np.eye(sys.nstates) - sys.A, sys.B[:, 0])).real
    assert g == pytest.approx(1.0 / (mot.k_e + mot.R * 1.49e-4 / mot.k_t), rel=1e-6)
