"""Plants of the cascade (design.drive.plant; thesis Sections 5.3-5.3.4, docs/design.md)."""

import control as ct
import numpy as np
import pytest

from design.drive.plant import (
    PDGains,
    PIGains,
    PlantOptions,
    closed_loop_impedance,
    intrinsic_impedance,
    speed_plant,
    torque_closed_loop,
)
from sysid.models import DriveModel

M = DriveModel.thesis()
SPEED, TORQUE = PIGains(0.00312, 0.312), PIGains(10, 300)  # Table 5.8


def test_duty_speed_plant_dc_gain_is_v_over_ke():
    """Friction compensated (Section 5.3.1): G_omega(0) = k_t V/(R d_L/N² + k_t k_e) (only the
    output bearing's d_L remains): 727.2 rad/s per unit duty, 1/G(0) = -57 dB, the '≈ -60 dB'
    of Fig. 5.11; tolerance: round-off only."""
    mot = M.motor
    g0 = ct.dcgain(speed_plant(M))
    expect = mot.k_t * mot.V_supply / (mot.R * M.d_l / M.N ** 2 + mot.k_t * mot.k_e)
    assert g0 == pytest.approx(expect, rel=1e-9)
    assert -20 * np.log10(g0) == pytest.approx(-57.23, abs=0.01)


def test_duty_speed_plant_with_viscous_friction():
    """Without the feed-forward: G(0) = k_t V/(R F_vd + k_t k_e) (steady state of the R-L motor)."""
    mot = M.motor
    g0 = ct.dcgain(speed_plant(M, options=PlantOptions(friction_compensated=False)))
    F = M.friction.F_vd + M.d_l / M.N ** 2
    expect = mot.k_t * mot.V_supply / (mot.R * F + mot.k_t * mot.k_e)
    assert g0 == pytest.approx(expect, rel=1e-9)
    assert g0 == pytest.approx(664.5, rel=1e-3)


def test_free_load_speed_plant_has_no_rigid_body_pole():
    G = speed_plant(M)
    assert G.nstates == 6  # omega_m, x1, x2, theta_s, omega_l, i_m
    assert np.min(np.abs(ct.poles(G))) > 1e-3


def test_torque_closed_loop_is_seventh_order_clamped_with_electrics():
    """Section 5.3.2: 'the seventh order denominator of the t.f. between tau_des and tau_hat':
    clamped load, duty actuation (motor R-L) -> theta_m, omega_m, x1, x2, i_m + two PI states."""
    W = torque_closed_loop(M, SPEED, TORQUE, load="clamped")
    assert W.nstates == 7


def test_torque_closed_loop_free_load_torque_actuation_is_seventh_order():
    W = torque_closed_loop(M, SPEED, PIGains(10, 300), load="free",
                           options=PlantOptions(actuation="torque"))
    assert W.nstates == 7  # 8 states minus the rigid-body mode


def test_pd_impedance_is_eighth_order_with_ideal_current_loop():
    """Section 5.3.4: 'the impedance transfer function is a 8th order system'."""
    Z = closed_loop_impedance(M, PIGains(0.00312, 0.312), PIGains(10, 300), PDGains(10, 0.1),
                              options=PlantOptions(actuation="torque"))
    assert len(np.trim_zeros(Z.num[0][0], "f")) - 1 == 8


def test_intrinsic_impedance_eq_5_16():
    Z = intrinsic_impedance(M)
    w = np.array([0.7, 13.0, 1.1e3])
    s = 1j * w
    expect = M.J_l * s + M.d_l + M.ecm.frequency_response(w) / s
    got = np.polyval(Z.num[0][0], s) / np.polyval(Z.den[0][0], s)
    np.testing.assert_allclose(got, expect, rtol=1e-10)


def test_pd_impedance_matches_output_inertia_at_high_frequency():
    """Fig. 5.14b: at high frequency the impedance is the output inertia J_L ω."""
    Z = closed_loop_impedance(M, SPEED, TORQUE, PDGains(100, 1.0))
    w = 1e5
    z = abs(np.polyval(Z.num[0][0], 1j * w) / np.polyval(Z.den[0][0], 1j * w))
    assert z == pytest.approx(M.J_l * w, rel=0.05)  # k3/ω and d_L are < 5 % of J_L ω there


@pytest.mark.parametrize("gains", [PDGains(0.001, 0.001), PDGains(10, 0.1), PDGains(200, 10)])
@pytest.mark.parametrize("actuation", ["duty", "torque"])
def test_pd_closed_loop_fast_path_equals_interconnect(gains, actuation):
    """The PD law (eq. 5.12) closed by state-space algebra on the cached open cascade equals
    control.interconnect of the same blocks: same states in the same order, matrices to
    1e-12 relative (round-off of one product)."""
    from design.drive.plant import _cascade_parts, _connect, _rename, outer_closed_loop

    opts = PlantOptions(actuation=actuation)
    W = outer_closed_loop(M, SPEED, TORQUE, gains, options=opts)
    parts = _cascade_parts(M, SPEED, TORQUE, "free", opts,
                           ("omega_m", "tau_s", "theta_l", "omega_l"))
    parts.append(ct.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((1, 0)),
                       [[gains.k_p, -gains.k_p, -gains.d_p]],
                       inputs=["theta_ref", "theta_l", "omega_l"], outputs=["tau_des"],
                       name="K"))
    R = _rename(_connect(parts, ["theta_ref", "tau_l"],
                         ["theta_l", "omega_l", "tau_s", "tau_des"], "W_p"),
                {"tau_s": "tau_hat"}, "W_p")
    assert W.state_labels == R.state_labels
    assert W.input_labels == R.input_labels and W.output_labels == R.output_labels
    for a, b in ((W.A, R.A), (W.B, R.B), (W.C, R.C), (W.D, R.D)):
        a, b = np.asarray(a), np.asarray(b)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(b))))
