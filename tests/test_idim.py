"""IDIM least squares and the EMPS closed-loop simulation.

Reference numbers: A. Janot, M. Gautier, M. Brunot, "Data Set and Reference Models of EMPS",
2019 Workshop on Nonlinear System Identification Benchmarks (EMPS_Description.pdf §3.4–4.2),
as listed in datasets/real/emps/README.md. The published values are printed to 4–5 significant
digits (M 95.1089), so a faithful reimplementation agrees to the last printed digit; 0.1 %
relative is the issue's tolerance and leaves room for BLAS/LAPACK differences, not for a different
processing (scipy's default decimate/filtfilt already moves M by 0.009 % and the relative error by
1.3 %, see the README).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import signal as sps
from scipy.integrate import solve_ivp

from sysid.data import Log, load_log
from sysid.emps import PUBLISHED_SIMULATION_ERRORS, _Axis, simulate_emps
from sysid.errors import DataError, NotFittedError
from sysid.friction_models import AsymmetricFriction
from sysid.idim import IDIMFit, process_axis, regressor
from sysid.signal import decimate_matlab, diffcent, filtfilt_matlab

COLUMNS = {"t": "t_s", "theta_m": "q_m_m", "tau_m": "F_motor_N"}


def _emps_dir() -> Path:
    path = Path(__file__).resolve().parents[1] / "datasets" / "real" / "emps"
    if not (path / "DATA_EMPS.csv").exists():
        pytest.fail(f"the bundled EMPS benchmark CSVs are missing from {path}")
    return path


@pytest.fixture(scope="module")
def emps_dir() -> Path:
    return _emps_dir()


@pytest.fixture(scope="module")
def emps_log(emps_dir) -> Log:
    return load_log(emps_dir / "DATA_EMPS.csv", kind="idim", motion="linear", columns=COLUMNS)


@pytest.fixture(scope="module")
def pulses_log(emps_dir) -> Log:
    return load_log(emps_dir / "DATA_EMPS_PULSES.csv", kind="idim", motion="linear",
                    columns=COLUMNS)


@pytest.fixture(scope="module")
def emps_raw(emps_dir) -> pd.DataFrame:
    return pd.read_csv(emps_dir / "DATA_EMPS.csv")


@pytest.fixture(scope="module")
def pulses_raw(emps_dir) -> pd.DataFrame:
    return pd.read_csv(emps_dir / "DATA_EMPS_PULSES.csv")


@pytest.fixture(scope="module")
def sym_fit(emps_log) -> IDIMFit:
    return IDIMFit().fit(emps_log)


def _close(actual: float, published: float, rel: float) -> bool:
    return abs(actual - published) <= rel * abs(published)


# ------------------------------------------------------------------ MATLAB-compatible helpers


def _filtfilt_matlab_reference(b, a, x):
    """MATLAB filtfilt.m written out with lfilter (independent of scipy's filtfilt)."""
    nfilt = max(len(a), len(b))
    nfact = 3 * (nfilt - 1)
    y = np.concatenate([2 * x[0] - x[nfact:0:-1], x, 2 * x[-1] - x[-2:-nfact - 2:-1]])
    zi = sps.lfilter_zi(b, a)
    y = sps.lfilter(b, a, y, zi=zi * y[0])[0][::-1]
    y = sps.lfilter(b, a, y, zi=zi * y[0])[0][::-1]
    return y[nfact:nfact + x.size]


def test_filtfilt_matlab_pads_three_times_order():
    """MATLAB filtfilt: odd reflection of 3·(nfilt − 1) samples, scaled zi (not scipy's 3·nfilt)."""
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.normal(size=400))
    b, a = sps.butter(4, 0.2)
    ours = filtfilt_matlab(b, a, x)
    np.testing.assert_allclose(ours, _filtfilt_matlab_reference(b, a, x), rtol=0, atol=1e-10)
    # scipy's default pad (3·nfilt = 15 instead of 12) differs visibly near the ends
    assert np.max(np.abs(ours - sps.filtfilt(b, a, x))) > 1e-6


def test_decimate_matlab_offset_keeps_last_sample():
    """MATLAB decimate: nbeg = r − (r·nout − nd) (1-based), so x[-1] is on the output grid.

    A ramp comes out of the zero-phase low pass as the ramp times the DC gain squared (an
    even-order Chebyshev-I has |H(0)| = 10^(−0.05/20)), away from the end transients; so the
    interior reveals which samples were picked, and an off-by-one would be off by ~1."""
    g_dc2 = 10 ** (-0.05 / 10)
    for nd, r in ((24792, 10), (1001, 10), (573, 4)):
        x = np.arange(nd, dtype=float)
        y = decimate_matlab(x, r)
        nout = math.ceil(nd / r)
        nbeg = r - (r * nout - nd)
        assert y.size == nout
        picked = x[nbeg - 1::r]
        assert picked[-1] == x[-1]
        inner = slice(15, -15)
        np.testing.assert_allclose(y[inner], g_dc2 * picked[inner], atol=0.05)


def test_diffcent_definition():
    """diffcent.m: [y2 − y1, (y(3:n) − y(1:n−2))/2, yn − yn−1]/pas, primes to see each term."""
    x = np.array([2.0, 3.0, 5.0, 7.0, 11.0, 13.0])
    d = diffcent(x, 0.5)
    np.testing.assert_allclose(d, [2.0, 3.0, 4.0, 6.0, 6.0, 4.0])


# ------------------------------------------------------------------ IDIM on EMPS


def test_idim_symmetric_matches_published_emps(sym_fit):
    """EMPS_Description.pdf §3.4: M 95.1089, Fv 203.5034, Fc 20.3935, OF −3.1648; cond 25.9883,
    error norm 108.7569 N, relative error 4.0834 %, std(err) 2.1843 N. Tolerance 0.1 %."""
    r = sym_fit.result_
    published = {"inertia": 95.1089, "F_vd": 203.5034, "F_vs": 20.3935, "offset": -3.1648}
    for name, value in published.items():
        assert _close(r[name].value, value, 1e-3), (name, r[name].value, value)
    assert r["inertia"].unit == "kg" and r["F_vd"].unit == "N*s/m" and r["F_vs"].unit == "N"
    assert _close(r.extra["cond"], 25.9883, 1e-3)
    assert _close(r.extra["error_norm"], 108.7569, 1e-3)
    assert _close(r.extra["relative_error_percent"], 4.0834, 1e-3)
    assert _close(r.extra["std_error"], 2.1843, 1e-3)
    assert r.n_samples == 2480  # README: N = 2480 decimated samples


def test_idim_stderr_matches_published_sigma(sym_fit):
    """Published σ: M 0.1085, Fv 1.1460, Fc 0.1012, OF 0.0444 (within 1 %).

    Ours is the OLS σ̂²(ΦᵀΦ)⁻¹ with σ̂² = ‖e‖²/(N − p); the script's std(e) (N − 1, mean removed)
    differs by √((N−1)/(N−p)) ≈ 1.0006 — both are within 1 %."""
    r = sym_fit.result_
    published = {"inertia": 0.1085, "F_vd": 1.1460, "F_vs": 0.1012, "offset": 0.0444}
    for name, sigma in published.items():
        assert _close(r[name].stderr, sigma, 1e-2), (name, r[name].stderr, sigma)
        assert _close(r.extra["stderr_script"][name], sigma, 1e-2)
    # relative standard deviation of M: 0.1141 %
    assert _close(r.extra["relative_stderr_percent"]["inertia"], 0.1141, 1e-2)
    cov = np.asarray(r.covariance)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), [p.stderr for p in r.params], rtol=1e-12)


def test_idim_asymmetric_matches_published_emps(emps_log):
    """Script_IDIM_LS_Asym_Fric.m: M 95.1540, Fv+ 166.7061, Fc+ 20.1440, Fv− 240.4236,
    Fc− 20.6277 (no offset column); error norm 82.8778, rel 3.1117 %, std 1.6646, cond 26.0197."""
    r = IDIMFit(model="coulomb_viscous_asym").fit(emps_log).result_
    published = {"inertia": 95.1540, "F_vd_pos": 166.7061, "F_vs_pos": 20.1440,
                 "F_vd_neg": 240.4236, "F_vs_neg": 20.6277}
    assert [p.name for p in r.params] == list(published)
    for name, value in published.items():
        assert _close(r[name].value, value, 1e-3), (name, r[name].value, value)
    assert _close(r.extra["error_norm"], 82.8778, 1e-3)
    assert _close(r.extra["relative_error_percent"], 3.1117, 1e-3)
    assert _close(r.extra["std_error"], 1.6646, 1e-3)
    assert _close(r.extra["cond"], 26.0197, 1e-3)


def test_idim_cross_test_on_pulses_matches_published(sym_fit, pulses_log):
    """Script_IDIM_LS_CTV.m on DATA_EMPS_PULSES with the symmetric θ: cond 26.0217, error norm
    169.4876, relative error 5.9824 %, std 3.4039 (0.1 %)."""
    ct = sym_fit.cross_test(pulses_log)
    assert _close(ct.relative_error_percent, 5.9824, 1e-3)
    assert _close(ct.error_norm, 169.4876, 1e-3)
    assert _close(ct.std_error, 3.4039, 1e-3)
    assert _close(ct.cond, 26.0217, 1e-3)
    json.dumps(ct.to_dict())


def test_idim_result_is_json_plain(sym_fit):
    d = sym_fit.result_.to_dict()
    text = json.dumps(d)
    assert "NaN" not in text
    assert set(d["params"]) == {"inertia", "F_vd", "F_vs", "offset"}
    assert d["fit_percent"]["tau_m"] > 90.0


# ------------------------------------------------------------------ synthetic rigid axis

# distinct (prime) coefficients, rotary axis: J kg·m², F_vd N·m·s/rad, F_vs N·m, offset N·m
TRUE = {"inertia": 0.97, "F_vd": 2.11, "F_vs": 0.23, "offset": -0.07}


def _synthetic_trajectory(n=6001, dt=1e-3):
    """Two sinusoids under a sin⁴ envelope: q, q̇, q̈ and the jerk vanish at both ends, so the
    record starts and ends at rest like the EMPS logs (filtfilt and diffcent end effects vanish)."""
    t = dt * np.arange(n)
    w1, w2, wt = 2 * np.pi * 0.7, 2 * np.pi * 1.9, np.pi / t[-1]
    g = 0.8 * np.sin(w1 * t) + 0.3 * np.sin(w2 * t + 0.4) + 0.5
    g1 = 0.8 * w1 * np.cos(w1 * t) + 0.3 * w2 * np.cos(w2 * t + 0.4)
    g2 = -0.8 * w1 ** 2 * np.sin(w1 * t) - 0.3 * w2 ** 2 * np.sin(w2 * t + 0.4)
    s, c = np.sin(wt * t), np.cos(wt * t)
    e, e1, e2 = s ** 4, 4 * wt * s ** 3 * c, wt ** 2 * (12 * s ** 2 * c ** 2 - 4 * s ** 4)
    return t, g * e, g1 * e + g * e1, g2 * e + 2 * g1 * e1 + g * e2


def test_idim_exact_recovery_noise_free():
    """τ built from the processed derivatives of a noise-free trajectory (so the model is exact
    for the regressor the IDIM builds): LS and the linear decimation recover θ to 1e-6."""
    t, q, _, _ = _synthetic_trajectory()
    log0 = Log.from_arrays(t=t, signals={"theta_m": q, "tau_m": np.zeros_like(q)}, kind="idim")
    p = process_axis(log0)
    theta = np.array(list(TRUE.values()))
    tau = regressor("coulomb_viscous", p.ddq_f, p.dq_f) @ theta
    log = Log.from_arrays(t=t, signals={"theta_m": q, "tau_m": tau}, kind="idim")
    r = IDIMFit().fit(log).result_
    for name, value in TRUE.items():
        assert abs(r[name].value - value) <= 1e-6 * abs(value), (name, r[name].value)
    assert r["inertia"].unit == "kg*m^2"


def test_idim_recovers_rigid_axis_from_analytic_force():
    """τ from the analytic q̈, q̇ (the physics, not the regressor). The model errors are the
    central-difference truncation (ω²dt²/6 ≈ 2e-5 at 1.9 Hz, twice), the Butterworth attenuation
    (< 1e-14 at 2 Hz for 100 Hz, order 4) and sign(q̇) near the many reversals at low speed,
    where the filtered velocity's sign can differ from the true one. So every parameter must lie
    within 3σ̂ of the truth (docs/architecture.md, tolerances from the estimate's uncertainty), and
    the well-excited M and F_vd within 1e-3 relative."""
    t, q, dq, ddq = _synthetic_trajectory()
    tau = (TRUE["inertia"] * ddq + TRUE["F_vd"] * dq + TRUE["F_vs"] * np.sign(dq)
           + TRUE["offset"])
    log = Log.from_arrays(t=t, signals={"theta_m": q, "tau_m": tau}, kind="idim")
    r = IDIMFit().fit(log).result_
    for name, value in TRUE.items():
        assert abs(r[name].value - value) <= 3 * r[name].stderr, (name, r[name].value)
    for name in ("inertia", "F_vd"):
        assert abs(r[name].value - TRUE[name]) <= 1e-3 * TRUE[name], (name, r[name].value)
    assert r.extra["relative_error_percent"] < 0.5


# ------------------------------------------------------------------ errors


def test_idim_too_short_log_raises_data_error():
    t = 1e-3 * np.arange(60)
    log = Log.from_arrays(t=t, signals={"theta_m": np.sin(t), "tau_m": np.cos(t)}, kind="idim")
    with pytest.raises(DataError, match="too few"):
        IDIMFit().fit(log)


def test_idim_unknown_model_and_not_fitted():
    t = 1e-3 * np.arange(3000)
    log = Log.from_arrays(t=t, signals={"theta_m": np.sin(t), "tau_m": np.cos(t)}, kind="idim")
    with pytest.raises(DataError, match="coulomb_viscous"):
        IDIMFit(model="coulomb").fit(log)
    est = IDIMFit()
    with pytest.raises(NotFittedError):
        est.result_  # noqa: B018
    with pytest.raises(NotFittedError):
        est.cross_test(log)


def test_idim_missing_signal_raises_data_error():
    t = 1e-3 * np.arange(3000)
    log = Log.from_arrays(t=t, signals={"theta_m": np.sin(t)}, kind="idim")
    with pytest.raises(DataError, match="tau_m"):
        IDIMFit().fit(log)


# ------------------------------------------------------------------ closed-loop simulation


def _reference_segment(fr: _Axis, q0, v0, force, h):
    """solve_ivp (RK45, rtol 1e-11) of M q̈ = F − Fv q̇ − Fc sign(q̇) − OF with a terminal event
    at q̇ = 0 and the stick/slip test there (independent of the closed-form exponentials)."""
    t, q, v = 0.0, q0, v0
    for _ in range(3):
        s = fr.direction(v, force)
        if s == 0:
            return q, 0.0
        fv, fc = fr.friction.branch(s)

        def rhs(_, y, fv=fv, fc=fc, s=s):
            return [y[1], (force - fr.offset - fc * s - fv * y[1]) / fr.mass]

        def stop(_, y):
            return y[1]
        stop.terminal = True
        stop.direction = -s  # q̇ reaching zero from the side it moves on
        sol = solve_ivp(rhs, (t, h), [q, v], rtol=1e-11, atol=1e-14, events=stop)
        q, v = sol.y[0, -1], sol.y[1, -1]
        if sol.status == 0:
            return q, v
        t, v = sol.t[-1], 0.0
    return q, v


def test_exact_segment_integration_agrees_with_solve_ivp():
    """The per-sample closed-form solution (moving, stopping, reversing, sticking) agrees with
    an event-located solve_ivp reference to 1e-9 (relative to the step's scale)."""
    fr = _Axis(95.1089, AsymmetricFriction(F_vd_pos=203.5034, F_vs_pos=20.3935,
                                           F_vd_neg=150.0, F_vs_neg=25.0), -3.1648)
    rng = np.random.default_rng(11)
    cases = [(0.0, 0.05, 300.0), (0.0, -0.05, -300.0), (0.0, 1e-4, -400.0),
             (0.0, -1e-4, 400.0), (0.0, 0.0, 10.0), (0.0, 0.0, 40.0), (0.0, 0.0, -40.0),
             (0.0, 2e-4, 0.0)]
    cases += [(0.0, rng.normal(0, 2e-3), rng.normal(0, 300)) for _ in range(40)]
    h = 1e-3
    for q0, v0, force in cases:
        q, v = fr.step(q0, v0, force, h)
        q_ref, v_ref = _reference_segment(fr, q0, v0, force, h)
        assert abs(v - v_ref) <= 1e-9 * (1 + abs(v_ref)) + 1e-12, (v0, force, v, v_ref)
        assert abs(q - q_ref) <= 1e-9 * h * (1 + abs(v_ref)) + 1e-15, (v0, force, q, q_ref)


def test_simulation_with_identified_params_tracks_emps(sym_fit, emps_log, emps_raw):
    """Closed loop with the identified θ on DATA_EMPS (defaults: exact integration, stiction,
    1-sample actuation delay, log time base). The published errors (position 0.0138 %, velocity
    0.229 %) bound what a rigid model can do; ours must be of that size: position < 0.01 %
    (0.0016 % here; the published 0.0138 % comes from the script's time base, tested below),
    velocity < 0.3 %, force < 7 %, acceleration < 10 %."""
    sim = simulate_emps(sym_fit.result_, emps_log, q_ref=emps_raw["q_ref_m"].to_numpy())
    e = sim.relative_errors
    assert e["position"] < 0.01
    assert e["velocity"] < 0.3
    assert e["acceleration"] < 10.0
    assert e["force"] < 7.0
    assert sim.q.size == emps_log.n_samples
    d = sim.summary().to_dict()
    json.dumps(d)
    assert set(d["relative_errors_percent"]) == {"position", "velocity", "acceleration", "force"}


def test_simulation_reproduces_published_emps_errors_with_simulink_semantics(emps_log, emps_raw):
    """Simulation_EMPS.m: position 0.013752, velocity 0.22911, acceleration 8.6036, force
    5.848 %. With the script's time base (tec = t(10) − t(9)), plain sign(q̇) integrated at
    Ts/10 (ode45, ZeroCross off) and a 1-sample actuation delay we reproduce them within 1 %
    relative (0.02 %, 0.2 %, 0.05 %, 0.2 % observed; the rest is ode45 vs RK4 near q̇ = 0)."""
    t = emps_raw["t_s"].to_numpy()
    params = {"inertia": 95.1089, "F_vd": 203.5034, "F_vs": 20.3935, "offset": -3.1648}
    sim = simulate_emps(params, emps_log, q_ref=emps_raw["q_ref_m"].to_numpy(),
                        sample_time=float(t[9] - t[8]), friction_at_rest="sign")
    for name, value in PUBLISHED_SIMULATION_ERRORS["DATA_EMPS"].items():
        assert _close(sim.relative_errors[name], value, 1e-2), (name, sim.relative_errors[name])


def test_simulation_pulses_needs_the_5v_input_pulses(sym_fit, pulses_log, pulses_raw):
    """DATA_EMPS_PULSES: the pulse column (0/5) enters as 5 V on the drive input (the logged vir
    jumps by 5.07 V at each edge). With it the errors are of the published size (position
    0.0080 %, velocity 0.479 %): position < 0.02 %, velocity < 0.6 %, force < 10 %; without it
    the loop misses 175 N steps and the velocity error is several times larger."""
    q_ref = pulses_raw["q_ref_m"].to_numpy()
    pulses = pulses_raw["F_pulse_N"].to_numpy()
    sim = simulate_emps(sym_fit.result_, pulses_log, q_ref=q_ref, input_disturbance_v=pulses)
    e = sim.relative_errors
    assert e["position"] < 0.02
    assert e["velocity"] < 0.6
    assert e["force"] < 10.0
    bare = simulate_emps(sym_fit.result_, pulses_log, q_ref=q_ref)
    assert bare.relative_errors["velocity"] > 3 * e["velocity"]


def test_simulation_bad_inputs_raise_data_error(emps_log, emps_raw):
    q_ref = emps_raw["q_ref_m"].to_numpy()
    with pytest.raises(DataError, match="inertia"):
        simulate_emps({"M": 1.0}, emps_log, q_ref=q_ref)
    params = {"inertia": 95.0, "F_vd": 200.0, "F_vs": 20.0, "offset": 0.0}
    with pytest.raises(DataError, match="q_ref"):
        simulate_emps(params, emps_log)
    with pytest.raises(DataError, match="q_ref"):
        simulate_emps(params, emps_log, q_ref=q_ref[:-1])
    with pytest.raises(DataError, match="friction_at_rest"):
        simulate_emps(params, emps_log, q_ref=q_ref, friction_at_rest="coulomb")
