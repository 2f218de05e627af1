"""Tests of the drive twin (sysid.simulate): exact discretisation, friction steady states
(eq. 5.7), stick-slip, sensors (Section 5.1.1), the discrete cascade (Section 5.3, Table 5.8)."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from sysid.errors import DataError, ProjectError
from sysid.firmware import Cascade, DiscreteECM, DiscretePI
from sysid.friction_models import CoulombViscousFriction, StribeckFriction, ViscousFriction
from sysid.models import ECM, CubicGearbox, DriveModel
from sysid.simulate import (
    CANONICAL_SIGNALS,
    Environment,
    Sensors,
    simulate,
    simulate_cascade,
    step_sequence,
)

EXACT = Sensors(encoder_bits=0)


def _reference(model: DriveModel, w_seq: np.ndarray, dt: float, x0: np.ndarray, **kw):
    """Piecewise-constant inputs integrated step by step with DOP853 (explicit 8th-order
    Runge-Kutta, adaptive step, rtol 1e-11): independent of the twin's matrix exponential."""
    lin = model.linear_plant(**kw)
    x = x0.astype(float).copy()
    out = [x.copy()]
    for w in w_seq[:-1]:
        sol = solve_ivp(lambda _t, y, w=w: lin.A @ y + lin.B @ w, (0.0, dt), x,
                        method="DOP853", rtol=1e-11, atol=1e-14)
        x = sol.y[:, -1]
        out.append(x.copy())
    return lin, np.array(out)


# --------------------------------------------------------------------------------------------
# exact discretisation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["two_mass", "three_mass"])
def test_exact_discretisation_matches_fine_reference(kind):
    """ZOH matrix exponential vs DOP853 (rtol 1e-11) on 0.1 s with the stiff elastomer mode
    (≈ 4.4e3 rad/s) and, three-mass, the gearbox mode (≈ 3.6e4 rad/s). Motor speed stays
    positive, so the held Coulomb friction F_vs is exact. Observed agreement ≈ 1e-11 of each
    signal's range (DOP853's rtol 1e-11 accumulated over 100 steps); asserted 1e-9."""
    model = DriveModel.thesis(model=kind)
    dt, n = 1e-3, 100
    rng = np.random.default_rng(3)
    tau = 0.02 + 0.01 * rng.standard_normal(n)
    tau_l = 0.5 * rng.standard_normal(n)
    res = simulate(model, duration=n * dt, tau_m=tau, tau_l=tau_l, sensors=EXACT,
                   x0={"omega_m": 30.0})
    assert np.all(res.omega_m_true > 0)
    lin = model.linear_plant()
    x0 = np.zeros(len(lin.states))
    x0[lin.index("omega_m")] = 30.0
    w = np.column_stack([tau, tau_l, np.full(n, model.friction.F_vs), np.zeros(n)])
    lin, ref = _reference(model, w, dt, x0)
    for name, sim in (("theta_m", res.theta_m_true), ("omega_m", res.omega_m_true)):
        r = ref[:, lin.index(name)]
        assert np.max(np.abs(sim - r)) < 1e-9 * np.ptp(r), name
    th_l = ref[:, lin.index("theta_l")]
    assert np.max(np.abs(res.theta_l_true - th_l)) < 1e-9 * np.ptp(th_l)
    tau_s = ref @ lin.C[6]
    assert np.max(np.abs(res.tau_l - tau_s)) < 1e-9 * np.ptp(tau_s)


def test_exact_discretisation_with_motor_electrics():
    """Duty-cycle input, R-L electrics (L/R = 0.72 ms, below the 1 ms step): same check."""
    # tolerance as in test_exact_discretisation_matches_fine_reference
    model = DriveModel.thesis()
    dt, n = 1e-3, 80
    u = np.clip(0.2 + 0.1 * np.sin(np.arange(n) * 0.3), -1, 1)
    res = simulate(model, duration=n * dt, u=u, sensors=EXACT, x0={"omega_m": 20.0})
    assert np.all(res.omega_m_true > 0)
    lin = model.linear_plant(electrics=True)
    x0 = np.zeros(len(lin.states))
    x0[lin.index("omega_m")] = 20.0
    w = np.column_stack([24.0 * u, np.zeros(n), np.full(n, model.friction.F_vs), np.zeros(n)])
    lin, ref = _reference(model, w, dt, x0, electrics=True)
    i_ref = ref[:, lin.index("i_m")]
    assert np.max(np.abs(res.i_m_true - i_ref)) < 1e-9 * np.ptp(i_ref)
    assert np.max(np.abs(res.omega_m_true - ref[:, 1])) < 1e-9 * np.ptp(ref[:, 1])
    assert res.available.count("u") == 1 and "omega_m_ref" not in res.available


@pytest.mark.slow  # long or fine-step simulations, 3-4 s CPU (issue 23)
def test_cubic_gearbox_clamp_matches_nonlinear_ode():
    """Gearbox clamp (Section 5.2.1) with the cubic model of Table 5.5, viscous friction only
    (smooth ODE), torque ramp to 0.08 N·m (8 N·m at the output). The twin's tangent
    linearisation (0.1 % stiffness grid, remainder held) vs DOP853 on the nonlinear ODE: the
    torque through the clamp agrees within 5e-5 of its range (observed 2e-6: the held
    remainder's error is second order in the torsion change over a step)."""
    fr = ViscousFriction(F_vl=3.47e-4)
    model = DriveModel(friction=fr, gearbox=CubicGearbox())
    dt, n = 1e-3, 600
    t = np.arange(n) * dt
    tau = 0.08 * np.minimum(t / 0.5, 1.0)
    res = simulate(model, duration=n * dt, tau_m=tau, sensors=EXACT,
                   environment=Environment.clamped(at="gearbox"))
    gb, N, J = model.gearbox, model.N, model.J_m

    def rhs(tt, y):
        k = min(int(tt / dt), n - 1)
        d = y[0] / N
        tgl = float(gb.torque(d)) + gb.d_fs * y[1] / N
        return [y[1], (tau[k] - tgl / N - fr.F_vl * y[1]) / J]

    sol = solve_ivp(rhs, (0, t[-1]), [0.0, 0.0], t_eval=t, method="DOP853", rtol=1e-10,
                    atol=1e-12, max_step=dt / 4)
    tgl = gb.torque(sol.y[0] / N) + gb.d_fs * sol.y[1] / N
    assert np.max(np.abs(res.tau_l - tgl)) < 5e-5 * np.ptp(tgl)
    # at the end of the ramp the clamp carries ≈ N τ_M = 8 N·m and the cubic term matters
    d_end = res.theta_m_true[-1] / N
    assert res.tau_l[-1] == pytest.approx(8.0, rel=0.05)
    assert gb.k_fs3 * d_end ** 3 > 0.05 * res.tau_l[-1]
    assert np.all(np.isnan(res.theta_s_true) | (res.theta_s_true == 0.0))


# --------------------------------------------------------------------------------------------
# friction: steady states and stick-slip
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["rigid", "two_mass", "three_mass"])
def test_constant_torque_steady_speed_is_friction_inverse(kind):
    """Eq. (5.9) under constant τ_M, load free: ω = (τ_M - F_vs)/(F_vd + d_l/N²) after the
    mechanical transient (J_eff/F_vd = 0.125 s; 3 s -> e^-24)."""
    model = DriveModel.thesis(model=kind)
    res = simulate(model, duration=3.0, tau_m=0.011, sensors=EXACT)
    expected = (0.011 - 4.3e-3) / (1.49e-4 + model.d_l / 1e4)
    assert res.omega_m_true[-1] == pytest.approx(expected, rel=1e-6)
    # and the motor torque equals the friction model at that speed (eq. 5.7)
    assert res.tau_m_true[-1] == pytest.approx(
        float(model.friction.torque(res.omega_m_true[-1])) + model.d_l / 1e4 * expected,
        rel=1e-6)


@pytest.mark.parametrize("omega", [-30.0, -5.0, 2.5, 20.0])
def test_speed_control_motor_torque_equals_friction_eq_5_7(omega):
    """Friction experiment of Section 5.2.2: at constant speed under the 1 ms speed PI,
    τ_M ≈ τ_DF (eq. 5.7). With the 12-bit encoder the speed estimate is quantised to
    1.53 rad/s steps; the mean over the last second of a 2.5 s step averages that out to
    0.5 % (+ the load bearing d_l ω/N², < 0.1 %)."""
    model = DriveModel.thesis()
    res = simulate_cascade(model, duration=2.5, omega_ref=omega)
    tail = slice(-1000, None)
    assert np.mean(res.omega_m_true[tail]) == pytest.approx(omega, rel=5e-3)
    assert np.mean(res.tau_m[tail]) == pytest.approx(float(model.friction.torque(omega)),
                                                     rel=5e-3)


def test_stick_below_static_friction_no_chatter():
    """|τ_M| < F_vs from rest: static friction holds, the motor speed is exactly 0 at every
    sample (no sign chatter); above F_vs it breaks away."""
    model = DriveModel.thesis()
    t = np.arange(2000) * 1e-3
    res = simulate(model, duration=2.0, tau_m=0.0042 * np.sin(2 * np.pi * 3 * t))
    assert np.all(res.omega_m_true == 0.0)
    assert np.all(res.omega_m == 0.0)
    res = simulate(model, duration=0.5, tau_m=0.0044, sensors=EXACT)
    assert res.omega_m_true[-1] > 0.0


def test_stick_slip_reversal_converges_with_step():
    """Stick-slip under a slow sinusoid (amplitude 2 F_vs): the 1 ms twin and a 0.1 ms twin
    agree on the motor angle within 1 % of its range (observed 0.2 %: friction is averaged
    within a step), and the motor dwells at rest near each reversal."""
    model = DriveModel.thesis()
    amp = 2 * model.friction.F_vs

    def torque(tt):
        return amp * np.sin(2 * np.pi * 1.0 * np.asarray(tt))

    coarse = simulate(model, duration=2.0, tau_m=torque, sensors=EXACT)
    fine = simulate(model, duration=2.0, dt=1e-4, tau_m=torque, sensors=EXACT)
    th_c = coarse.theta_m_true
    th_f = fine.theta_m_true[::10]
    assert np.max(np.abs(th_c - th_f)) < 0.01 * np.ptp(th_f)
    stuck = coarse.omega_m_true == 0.0
    assert 0.1 < stuck.mean() < 0.6   # |sin| < 1/2 for 1/3 of the time, plus the stopping


def test_stribeck_breakaway_level():
    """Stribeck friction: at rest, torque between F_vs and F_s does not move the motor."""
    fr = StribeckFriction(F_vd=1.49e-4, F_vs=4.3e-3, F_s=6e-3, omega_s=1.0)
    model = DriveModel(friction=fr)
    assert np.all(simulate(model, duration=0.5, tau_m=5.5e-3).omega_m_true == 0.0)
    assert simulate(model, duration=0.5, tau_m=6.5e-3).omega_m_true[-1] > 1.0


def test_free_response_decays():
    """No input: the mechanical energy ½J_eff ω_m² + ½J_l ω_l² + ECM spring energy never grows
    at the samples (it is non-increasing in continuous time) and decays."""
    model = DriveModel.thesis(model="two_mass")
    res = simulate(model, duration=5.0, tau_m=0.0, sensors=EXACT,
                   x0={"omega_m": 40.0, "theta_l": -0.02, "x1": 0.01, "x2": -0.01})
    lin = model.linear_plant()
    assert res.states == lin.states == ("theta_m", "omega_m", "x1", "x2", "theta_l", "omega_l")
    X = res.x
    np.testing.assert_allclose(X[:, 1], res.omega_m_true)
    tau_s = X @ lin.C[6]
    np.testing.assert_allclose(tau_s, res.tau_l, rtol=1e-12, atol=1e-15)
    energy = (0.5 * model.J_eff * X[:, 1] ** 2 + 0.5 * model.J_l * X[:, 5] ** 2
              + model.ecm.energy(X[:, 2], X[:, 3], tau_s))
    energy = np.array(energy)
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])   # round-off only
    assert energy[-1] < 0.5 * energy[0]
    assert res.omega_m_true[-1] == 0.0      # Coulomb friction stops the motor in finite time


# --------------------------------------------------------------------------------------------
# sensors
# --------------------------------------------------------------------------------------------


def test_encoders_are_12_bit_and_speed_is_backward_difference():
    """Section 5.1.1: 12-bit absolute encoders (2π/4096); ω̂_M = Δθ̂_M/T at 1 ms."""
    res = simulate(DriveModel.thesis(), duration=0.5, tau_m=0.01)
    q = 2 * np.pi / 4096
    for sig in (res.theta_m, res.theta_s, res.theta_l):
        np.testing.assert_allclose(sig / q, np.round(sig / q), atol=1e-9)
    assert np.max(np.abs(res.theta_m - res.theta_m_true)) <= q / 2 + 1e-12
    np.testing.assert_allclose(res.omega_m[1:], np.diff(res.theta_m) / 1e-3, rtol=1e-12)
    np.testing.assert_allclose(res.theta_g, res.theta_s + res.theta_l, atol=1e-15)


def test_current_noise_needs_seeded_rng_and_is_reproducible():
    model = DriveModel.thesis()
    sens = Sensors(current_noise_std=0.05)
    with pytest.raises(ProjectError, match="rng"):
        simulate(model, duration=0.1, tau_m=0.01, sensors=sens)
    a = simulate(model, duration=0.5, tau_m=0.01, sensors=sens, rng=np.random.default_rng(7))
    b = simulate(model, duration=0.5, tau_m=0.01, sensors=sens, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.i_m, b.i_m)
    noise = a.i_m - a.i_m_true
    assert np.std(noise) == pytest.approx(0.05, rel=0.1)   # 500 samples: σ̂ within ±10 % (3σ)
    np.testing.assert_allclose(a.tau_m, model.motor.k_t * a.i_m)


# --------------------------------------------------------------------------------------------
# controller pieces and the cascade
# --------------------------------------------------------------------------------------------


def test_discrete_ecm_tustin_matches_python_control():
    """τ̂_L = ECM(z) θ_S with Tustin at 4 ms (Section 5.3.2): step response equals
    control.sample_system(..., 'tustin') and its DC gain is ECM(0) = 21.93 N·m/rad."""
    ecm = ECM()
    d = DiscreteECM(ecm, dt=4e-3)
    y = np.array([d.step(1.0) for _ in range(2000)])
    ref = control.step_response(control.sample_system(ecm.tf(), 4e-3, method="tustin"),
                                T=np.arange(2000) * 4e-3).outputs
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-9)
    assert y[0] == pytest.approx(float(np.polyval(ecm.num, 1.0 / 1e-3 * 0.5)
                                       / np.polyval(ecm.den, 0.5 / 1e-3)), rel=1e-9)
    assert control.dcgain(d.tf()) == pytest.approx(ecm.static_stiffness, rel=1e-9)
    d.reset(0.2)
    assert d.step(0.2) == pytest.approx(0.2 * ecm.static_stiffness, rel=1e-12)


def test_discrete_pi_matches_tf_and_does_not_wind_up():
    """Eq. (5.10) at 1 ms, backward Euler: C(z) = k + i T z/(z-1); clamping anti-windup."""
    pi = DiscretePI(kp=0.00312, ki=0.312, dt=1e-3)
    e = np.random.default_rng(1).standard_normal(50)
    y = [pi.step(v) for v in e]
    ref = control.forced_response(pi.tf(), T=np.arange(50) * 1e-3, U=e).outputs
    np.testing.assert_allclose(y, ref, rtol=1e-12, atol=1e-15)
    sat = DiscretePI(kp=1.0, ki=100.0, dt=1e-3, limit=0.5)
    for _ in range(1000):
        assert sat.step(1.0) == 0.5
    assert sat.integral == 0.0      # saturated from the first step: never integrated
    assert sat.step(-0.1) < 0.5                          # leaves saturation at once


def test_firmware_state_space_is_what_step_runs():
    """DiscretePI.state_space() and DiscreteECM.state_space() are the discrete systems the
    firmware's step() runs (same outputs sample by sample) at their period, and the PI's equals
    its transfer function."""
    e = np.random.default_rng(3).standard_normal(200)
    pi = DiscretePI(kp=10.0, ki=300.0, dt=4e-3)
    ss = pi.state_space()
    assert ss.dt == 4e-3 and ss.nstates == 1
    y_ss = control.forced_response(ss, T=np.arange(200) * 4e-3, U=e).outputs
    np.testing.assert_allclose([pi.step(v) for v in e], y_ss, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(control.ss2tf(ss).num[0][0], pi.tf().num[0][0], rtol=1e-14)
    est = DiscreteECM(ECM(), dt=4e-3)
    ss = est.state_space()
    assert ss.dt == 4e-3 and ss.nstates == 2
    u = 0.01 * np.cumsum(e)
    y_ss = control.forced_response(ss, T=np.arange(200) * 4e-3, U=u).outputs
    np.testing.assert_allclose([est.step(v) for v in u], y_ss, rtol=1e-12, atol=1e-12)
    assert control.dcgain(ss) == pytest.approx(ECM().static_stiffness, rel=1e-12)


def test_cascade_torque_loop_clamped_output_tracks_reference():
    """Torque PI (eq. 5.11, k_τ = 10, i_τ = 300 at 4 ms) on the ECM estimate, clamped output
    (Table 5.8 gains): the transmitted torque settles at τ_des, within 2 % after 1 s, without
    encoder quantisation. (The no-overshoot spec of Section 5.3.2 is for the loaded drive; with
    a clamped output the loop gain is higher and the twin overshoots, ≈ 40 %.)"""
    model = DriveModel.thesis()
    res = simulate_cascade(model, duration=3.0, tau_des=2.0, sensors=EXACT,
                           environment=Environment.clamped())
    assert res.tau_l[-1] == pytest.approx(2.0, rel=1e-3)
    assert np.all(np.abs(res.tau_l[1000:] - 2.0) < 0.04)
    assert res.mode == "tau_des"


def test_cascade_tau_des_saturates_at_8_nm():
    res = simulate_cascade(DriveModel.thesis(), duration=0.1, tau_des=20.0,
                           environment=Environment.clamped())
    assert np.nanmax(res.tau_des) == 8.0


def test_cascade_position_pd_holds_lever_against_gravity():
    """PD position law (eq. 5.12; k_p = 10 as in Section 5.4.1, d_p = 0.5 within the Table 5.8
    range: with d_p = 0.1 the lever rings for > 10 s) with a lever and mass: at rest
    k_p e_p = m g l sin θ_L (the torque loop's integral removes its error)."""
    env = Environment.lever(mass=0.5, length=0.1)
    res = simulate_cascade(DriveModel.thesis(), duration=10.0, theta_ref=0.3, environment=env,
                           sensors=EXACT, cascade=Cascade(k_p=10.0, d_p=0.5))
    th = res.theta_l_true[-1]
    assert 10.0 * (0.3 - th) == pytest.approx(float(env.gravity_torque(th)), rel=0.02)
    assert res.theta_l_ref[-1] == 0.3


def test_cascade_torque_control_against_environment_spring():
    """Torque control against an environment spring k_env = 50 N·m/rad: at rest
    τ_S = k_env θ_L = τ_des, so θ_L = 0.04 rad (observed within 0.1 % after 3 s)."""
    res = simulate_cascade(DriveModel.thesis(), duration=3.0, tau_des=2.0, sensors=EXACT,
                           environment=Environment.spring(stiffness=50.0))
    assert res.theta_l_true[-1] == pytest.approx(2.0 / 50.0, rel=5e-3)
    assert res.tau_ext[-1] == pytest.approx(res.tau_l[-1], rel=1e-3)


def test_cascade_custom_law_is_called_at_6_ms():
    calls = []

    def law(t, meas):
        calls.append(t)
        return 0.0

    simulate_cascade(DriveModel.thesis(), duration=0.06, law=law)
    np.testing.assert_allclose(np.diff(calls), 6e-3, rtol=1e-9)
    assert len(calls) == 10


def test_cascade_duty_actuation_reaches_speed():
    """Duty-cycle actuation (u = (R τ/k_t + k_e ω̂)/V, electrics simulated) under the speed PI."""
    res = simulate_cascade(DriveModel.thesis(), duration=2.0, omega_ref=30.0, actuation="duty")
    assert np.mean(res.omega_m_true[-500:]) == pytest.approx(30.0, rel=5e-3)
    assert np.all(np.abs(res.u) <= 1.0)
    mot = DriveModel.thesis().motor
    u_ss = (mot.R * float(DriveModel.thesis().friction.torque(30.0)) / mot.k_t
            + mot.k_e * 30.0) / mot.V_supply
    assert np.mean(res.u[-500:]) == pytest.approx(u_ss, rel=0.02)


def test_friction_steps_scenario_and_frame():
    """Speed steps of 2.5 s (Section 5.2.2), SimResult frame has the canonical columns."""
    prof = step_sequence([-30, -10, 10, 30], step_duration=2.5)
    res = simulate_cascade(DriveModel.thesis(), duration=10.0, omega_ref=prof)
    df = res.to_frame()
    assert list(df.columns) == list(CANONICAL_SIGNALS)
    assert len(df) == 10000
    assert df["omega_m_ref"].iloc[0] == -30 and df["omega_m_ref"].iloc[-1] == 30
    d = json.loads(json.dumps(res.to_dict()))
    assert d["tau_des"][0] is None and "tau_des" not in d["available"]


@pytest.mark.slow  # long or fine-step simulations, 3-4 s CPU (issue 23)
def test_hundred_seconds_at_1_khz_runs():
    """100 s at 1 kHz: full cascade with PD, lever, quantised sensors (timing in bench/)."""
    env = Environment.lever(mass=0.3, length=0.15)
    res = simulate_cascade(DriveModel.thesis(), duration=100.0,
                           theta_ref=lambda t: 0.4 * np.sign(np.sin(2 * np.pi * 0.1 * t)),
                           environment=env)
    assert res.t.size == 100_000
    assert np.all(np.isfinite(res.theta_l_true))


def test_three_mass_cubic_gearbox_cascade_is_stable():
    """Three-mass model with the cubic gearbox (stiff 3.6e4 rad/s mode) under the cascade."""
    model = DriveModel.thesis(model="three_mass")
    model = DriveModel(**{**model.__dict__, "gearbox": CubicGearbox()})
    res = simulate_cascade(model, duration=2.0, tau_des=5.0, environment=Environment.clamped(),
                           sensors=EXACT)
    assert res.tau_l[-1] == pytest.approx(5.0, rel=1e-2)


def test_input_validation():
    model = DriveModel.thesis()
    with pytest.raises(ProjectError, match="exactly one"):
        simulate(model, duration=1.0)
    with pytest.raises(ProjectError, match="exactly one"):
        simulate_cascade(model, duration=1.0, omega_ref=1.0, tau_des=1.0)
    with pytest.raises(DataError, match="tau_m"):
        simulate(model, duration=1.0, tau_m=np.zeros(10))
    with pytest.raises(ProjectError, match="clamp"):
        simulate(model, duration=1.0, tau_m=0.0, tau_l=1.0,
                 environment=Environment.clamped())
    with pytest.raises(ProjectError, match="integer multiple"):
        simulate_cascade(model, duration=1.0, omega_ref=1.0,
                         cascade=Cascade(dt_torque=4.5e-3))
    with pytest.raises(ProjectError, match="x0"):
        simulate(model, duration=0.1, tau_m=0.0, x0={"omega_q": 1.0})


@settings(max_examples=25, deadline=None)
@given(st.floats(0.0, 0.99), st.floats(0.5, 20.0), st.floats(0.0, 6.28))
def test_stick_holds_for_any_torque_inside_the_band(frac, freq, phase):
    """Property: from rest, any torque with |τ_M| <= frac·F_vs < F_vs never moves the motor."""
    model = DriveModel.thesis()
    amp = frac * model.friction.F_vs
    res = simulate(model, duration=0.3,
                   tau_m=lambda t: amp * np.sin(2 * np.pi * freq * np.asarray(t) + phase))
    assert np.all(res.omega_m_true == 0.0)


def test_configuration_objects_are_json_plain():
    for obj in (Cascade(), Cascade(friction_ff=None, ecm=ECM()), Sensors(),
                Environment.lever(mass=0.5, length=0.1), Environment.clamped(at="gearbox")):
        json.dumps(obj.to_dict())


def test_coulomb_friction_default_is_table_5_7():
    assert DriveModel.thesis().friction == CoulombViscousFriction(F_vd=1.49e-4, F_vs=4.3e-3)
    assert Cascade().friction_ff == CoulombViscousFriction(F_vd=1.49e-4, F_vs=3.65e-3)
