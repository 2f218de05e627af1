"""Gray-box two-mass fit (thesis Section 5.2.3, eq. 5.5, Table 5.7)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from sysid.cluster_covariance import hac_covariance, jackknife_covariance
from sysid.data import Log
from sysid.errors import DataError, NotFittedError
from sysid.friction_models import CoulombViscousFriction
from sysid.graybox import GrayboxFit
from sysid.graybox import _record as gb_record
from sysid.models import DriveModel
from sysid.simulate import Sensors, simulate, simulate_cascade
from sysid.twomass import PARAMS, TwoMassSimulator, augmented_derivatives, drive_with

REPO = Path(__file__).resolve().parents[1]
BUNDLED = REPO / "datasets" / "thesis_drive"


def _lam(m: DriveModel) -> np.ndarray:
    return np.array([m.J_m, m.J_g, m.J_l, m.friction.F_vd, m.friction.F_vs])


def _sticky_record():
    """3 s of a torque that hovers around the breakaway torque F_vs = 4.3e-3 N·m (Table 5.7):
    the motor sticks and slips hundreds of times."""
    t = np.arange(3000) * 1e-3
    return 0.0065 * np.sin(2 * np.pi * 1.3 * t) + 0.002 * np.sin(2 * np.pi * 7.1 * t)


def test_vectorised_simulator_equals_the_sequential_twin():
    """Exact ZOH + stick-slip fixed point = the twin's sequential loop (1e-9 relative)."""
    m = DriveModel()
    sim = simulate(m, duration=3.0, tau_m=lambda t: 0.02 * np.sin(2 * np.pi * t)
                   + 0.01 * np.sign(np.sin(2 * np.pi * 0.3 * t)),
                   sensors=Sensors(encoder_bits=0))
    x, _, _ = TwoMassSimulator(m, 1e-3).simulate(sim.tau_m, np.zeros(6), None,
                                                 jacobi_passes=1)
    assert np.max(np.abs(x[:, 1] - sim.omega_m_true)) < 1e-9 * np.max(np.abs(sim.omega_m_true))


def test_sticky_record_is_the_sequential_twin_whatever_the_friction_guess():
    """The time-ordered corrections reach the same friction sequence from a wrong guess
    (zero friction) as from the sign of the response (the result is unique)."""
    m = DriveModel()
    tau = _sticky_record()
    sim = TwoMassSimulator(m, 1e-3)
    x1, f1, c1 = sim.simulate(tau, np.zeros(6))
    x2, f2, c2 = sim.simulate(tau, np.zeros(6), np.zeros(tau.size))
    assert sim.stick_steps(x1, f1).sum() > 300 and c1 > 0 and c2 > 0
    # 1e-12 rad/s: both are the same sums in a different order
    assert np.max(np.abs(x1[:, 1] - x2[:, 1])) < 1e-12 * np.max(np.abs(x1[:, 1])) + 1e-12


def test_augmented_derivatives_match_finite_differences_of_linear_plant():
    """∂[A B]/∂ln λ of eq. (5.5) (rows scaled by 1/J_eff, 1/J_l; F_vd viscous) against central
    differences of DriveModel.linear_plant: [A B] is rational in λ, so a relative step of 1e-5
    leaves a truncation error ~1e-10 of the largest entry."""
    base = DriveModel(N=80.0, J_m=23e-6, J_g=7e-6, J_l=11e-6,
                      friction=CoulombViscousFriction(F_vd=3e-4, F_vs=5e-3))
    lam = _lam(base)

    def aug(v):
        lin = drive_with(base, v).linear_plant(model="two_mass")
        M = np.zeros((8, 8))
        M[:6, :6] = lin.A
        M[:6, 6:] = lin.B[:, [0, 2]]
        return M, lin.states

    M, states = aug(lam)
    d = augmented_derivatives(drive_with(base, lam), M, states)
    h = 1e-5
    for j in range(5):
        up, dn = lam.copy(), lam.copy()
        up[j] *= np.exp(h)
        dn[j] *= np.exp(-h)
        fd = (aug(up)[0] - aug(dn)[0]) / (2 * h)
        assert np.max(np.abs(fd - d[j])) <= 1e-8 * np.max(np.abs(M)), PARAMS[j]
    assert not np.any(d[PARAMS.index("F_vs")])  # Coulomb friction is an input, not in [A B]


def _sequential_sensitivities(model: DriveModel, tau, dt):
    """Reference: the sensitivity recursion sample by sample, Φ and ∂Φ from scipy's own
    ``expm_frechet`` (not the block-matrix shortcut), friction from the vectorised simulator."""
    sim = TwoMassSimulator(model, dt)
    x, f, _ = sim.simulate(tau, np.zeros(6))
    stick = sim.stick_steps(x, f)
    lin = model.linear_plant(model="two_mass")
    M = np.zeros((8, 8))
    M[:6, :6] = lin.A
    M[:6, 6:] = lin.B[:, [0, 2]]
    dM = augmented_derivatives(model, M, lin.states)
    E = scipy.linalg.expm(M * dt)
    Phi, Gf = E[:6, :6], E[:6, 7]
    dE = np.array([scipy.linalg.expm_frechet(M * dt, dM[j] * dt, compute_expm=False)
                   for j in range(5)])
    iw = lin.states.index("omega_m")
    S = np.zeros((tau.size, 6, 5))
    for k in range(tau.size - 1):
        W = np.einsum("jab,b->aj", dE[:, :6, :6], x[k]) + dE[:, :6, 6].T * tau[k] \
            + dE[:, :6, 7].T * f[k]
        nxt = Phi @ S[k] + W
        if stick[k]:
            df = -nxt[iw] / Gf[iw]  # ω_{k+1} = 0 for every λ
        else:
            df = np.zeros(5)
            df[PARAMS.index("F_vs")] = f[k]
        S[k + 1] = nxt + np.outer(Gf, df)
    return sim, x, f, S


def _assert_sequential(S, S_ref, rows):
    """S (rows, 5, n) equals the sequential reference: 1e-9 of each sensitivity's peak, J_l's
    1e-8 of its row's largest sensitivity (see the test below)."""
    for a, r in enumerate(rows):
        scale = np.max(np.abs(S_ref[:, r, :]))
        for j in range(5):
            ref = S_ref[:, r, j]
            tol = 1e-8 * scale if PARAMS[j] == "J_l" else 1e-9 * np.max(np.abs(ref))
            assert np.max(np.abs(S[a, j] - ref)) <= tol, (r, PARAMS[j])


def test_sensitivities_equal_the_sequential_recursion_through_hundreds_of_sticks():
    """Modal-filter sensitivities (block-triangular expm, stick steps by superposition) equal
    the sample-by-sample recursion for all five ln λ on θ_m, ω_m and θ_l. Both are exact; the
    difference is rounding: 1e-9 of each sensitivity's peak (found ~1e-12), except J_l's, which
    is ~1e-3 of the others and rounding-limited by the stiff elastomer mode: 1e-8 of the
    row's largest sensitivity (found ~4e-9)."""
    m = DriveModel()
    tau = _sticky_record()
    sim_ref, x, f, S_ref = _sequential_sensitivities(m, tau, 1e-3)
    sim = TwoMassSimulator(m, 1e-3, sensitivities=True)
    x2, f2, _ = sim.simulate(tau, np.zeros(6))
    assert sim.stick_steps(x2, f2).sum() > 300
    rows = [0, 1, 4]
    _assert_sequential(sim.sensitivities(tau, x2, f2, range(5), rows), S_ref, rows)


def test_sensitivities_with_few_sticks_superpose_on_one_pass(monkeypatch):
    """With few sticking steps (here 18, at most twomass._SUPERPOSE_MAX) their friction
    impulses are superposed on the rows of one filter pass instead of a second pass: the same
    sensitivities as the sequential recursion (tolerances of the test above) and as the
    two-pass route to rounding (1e-12 of each sensitivity's peak)."""
    import sysid.twomass as twomass

    m = DriveModel()
    t = np.arange(3000) * 1e-3
    tau = 0.02 * np.sin(2 * np.pi * 1.3 * t) + 0.004 * np.sin(2 * np.pi * 7.1 * t)
    _, _, _, S_ref = _sequential_sensitivities(m, tau, 1e-3)
    sim = TwoMassSimulator(m, 1e-3, sensitivities=True)
    x, f, _ = sim.simulate(tau, np.zeros(6))
    assert 0 < sim.stick_steps(x, f).sum() <= twomass._SUPERPOSE_MAX
    rows = [0, 1, 4]
    S = sim.sensitivities(tau, x, f, range(5), rows)
    monkeypatch.setattr(twomass, "_SUPERPOSE_MAX", 0)
    S2 = sim.sensitivities(tau, x, f, range(5), rows)
    _assert_sequential(S, S_ref, rows)
    assert np.all(np.max(np.abs(S - S2), axis=2) <= 1e-12 * np.max(np.abs(S2), axis=2))


def test_sensitivities_match_central_differences():
    """∂x/∂ln λ against central differences of the simulator for J_m, F_vd, F_vs (step 1e-5 with
    the stick pattern unchanged: truncation ~1e-10, rounding ~1e-7 of the peak; tolerance
    1e-5), and the exact identity ∂/∂ln J_g = (J_g/N²/J_m)·∂/∂ln J_m (J_g enters eq. 5.5 only
    through J_eff)."""
    m = DriveModel()
    lam = _lam(m)
    tau = _sticky_record()
    sim = TwoMassSimulator(m, 1e-3, sensitivities=True)
    x, f, _ = sim.simulate(tau, np.zeros(6))
    stick = sim.stick_steps(x, f)
    S = sim.sensitivities(tau, x, f, range(5), [0, 1])
    h = 1e-5
    for j in (0, 3, 4):
        xs = []
        for sgn in (1, -1):
            v = lam.copy()
            v[j] *= np.exp(sgn * h)
            s2 = TwoMassSimulator(drive_with(m, v), 1e-3)
            xv, fv, _ = s2.simulate(tau, np.zeros(6), f * v[4] / lam[4])
            assert np.array_equal(s2.stick_steps(xv, fv), stick)
            xs.append(xv)
        fd = (xs[0] - xs[1]) / (2 * h)
        for a, r in enumerate((0, 1)):
            assert np.max(np.abs(fd[:, r] - S[a, j])) <= 1e-5 * np.max(np.abs(fd[:, r]))
    ratio = (m.J_g / m.N ** 2) / m.J_m
    assert np.max(np.abs(S[:, 1] - ratio * S[:, 0])) <= 1e-10 * np.max(np.abs(S[:, 1]))


@pytest.mark.parametrize("speed_output,window", [("backward_difference", 1.0),
                                                  ("state", None)])
def test_residual_jacobian_matches_central_differences(speed_output, window):
    """∂(weighted, windowed residuals)/∂ln λ assembled from the sensitivities (θ_m, ω_m as a
    backward difference or the state, θ_l; windows or absolute positions) against central
    differences of the residuals (step 1e-5, friction pattern unchanged; tolerance 1e-5 of each
    column's largest entry) for the three visible parameters."""
    truth = DriveModel()
    sim = simulate_cascade(truth, duration=2.0, omega_ref=lambda t: 10 * np.sin(
        2 * np.pi * 0.7 * t) + 3, sensors=Sensors(current_noise_std=0.005),
        rng=np.random.default_rng(3))
    log = Log.from_arrays(t=sim.t, kind="graybox", signals={
        "theta_m": sim.theta_m, "omega_m": sim.omega_m, "tau_m": sim.tau_m,
        "theta_l": sim.theta_l})
    fit = GrayboxFit(start=dict(zip(PARAMS, _lam(truth) * 1.05, strict=True)),
                     speed_output=speed_output, position_window_s=window)
    lam, outs, base = fit._settings([log])
    recs = [gb_record(log, outs, window, base.N)]
    weights = {o: 1.0 / np.std(recs[0].y[o]) for o in outs}
    sims = fit._evaluate(lam, recs, base)
    guess = [sims[0].f / lam[4]]
    J = fit._jacobian(sims, recs, outs, weights, [0, 3, 4])
    h = 1e-5
    for a, j in enumerate((0, 3, 4)):
        rs = []
        for sgn in (1, -1):
            v = lam.copy()
            v[j] *= np.exp(sgn * h)
            rs.append(fit._residuals(fit._evaluate(v, recs, base, guess), recs, outs, weights))
        fd = (rs[0] - rs[1]) / (2 * h)
        assert np.max(np.abs(fd - J[:, a])) <= 1e-5 * np.max(np.abs(fd)), PARAMS[j]


def test_hac_covariance_is_the_bartlett_sum_over_per_sample_scores(rng):
    """Newey-West with the FFT autocovariances = the direct double sum, the scores summed over
    the outputs of one sample; with 0 lags it is the HC0 sandwich."""
    n, q, p, L = 200, 2, 3, 7
    J = rng.normal(size=(n * q, p)) * np.array([2.0, 3.0, 5.0])
    r = rng.normal(size=n * q)
    cov, used = hac_covariance(J, r, [(n, q)], n_params=p, lags=L)
    assert used == L
    g = (J * r[:, None]).reshape(q, n, p).sum(axis=0)
    S = g.T @ g
    for lag in range(1, L + 1):
        G = g[lag:].T @ g[:-lag]
        S += (1 - lag / (L + 1)) * (G + G.T)
    S *= n / (n - p)
    B = np.linalg.inv(J.T @ J)
    np.testing.assert_allclose(cov, B @ S @ B, rtol=1e-10)
    cov0, _ = hac_covariance(J, r, [(n, q)], n_params=p, lags=0)
    np.testing.assert_allclose(cov0, B @ (g.T @ g) * n / (n - p) @ B, rtol=1e-10)


def test_jackknife_covariance_equals_delete_one_cluster_refits_of_linear_least_squares(rng):
    """For linear least squares the one-step leave-one-cluster-out move is exact: the
    jackknife equals (C−1)/C Σ (β̂₋c − mean)(β̂₋c − mean)ᵀ from actual refits (1e-10)."""
    n, p, C = 120, 3, 8
    X = rng.normal(size=(n, p)) + np.array([0.0, 1.0, 2.0])
    y = X @ np.array([1.0, -2.0, 3.0]) + rng.normal(size=n)
    beta = np.linalg.lstsq(X, y, rcond=None)[0]
    r = y - X @ beta
    clusters = np.array_split(np.arange(n), C)
    cov = jackknife_covariance(X, r, clusters)
    refits = np.array([np.linalg.lstsq(np.delete(X, c, 0), np.delete(y, c), rcond=None)[0]
                       for c in clusters])
    dev = refits - refits.mean(axis=0)
    np.testing.assert_allclose(cov, (C - 1) / C * dev.T @ dev, rtol=1e-10)


@pytest.fixture(scope="module")
def other_drive():
    """A different drive (J_m 25e-6, F_vd 2.2e-4, F_vs 6e-3, N = 80), 8 s speed-loop record with a
    multi-level reference, 14-bit encoder, current noise 5 mA."""
    truth = DriveModel(N=80.0, J_m=25e-6, J_g=5e-6, J_l=8e-6,
                       friction=CoulombViscousFriction(F_vd=2.2e-4, F_vs=6e-3))
    rng = np.random.default_rng(11)
    sim = simulate_cascade(truth, duration=8.0, omega_ref=lambda t: 12 * np.sin(
        2 * np.pi * 0.4 * t) + 6 * np.sin(2 * np.pi * 2.3 * t) + 4,
        sensors=Sensors(encoder_bits=14, current_noise_std=0.005), rng=rng)
    log = Log.from_arrays(t=sim.t, kind="graybox", signals={
        "theta_m": sim.theta_m, "omega_m": sim.omega_m, "tau_m": sim.tau_m})
    start = dict(J_m=22e-6, J_g=4.5e-6, J_l=7e-6, F_vd=2.0e-4, F_vs=5.5e-3)
    base = DriveModel(N=80.0)
    return truth, GrayboxFit(start=start, drive=base).fit(log)


def test_other_drive_identifiable_parameters_and_flags(other_drive):
    """J_m, F_vd, F_vs within 3σ̂ and 2 %; J_g, J_l held and reported as not identifiable
    (sensitivity below 1e-3) with the numbers in the diagnostics."""
    truth, fit = other_drive
    res = fit.result_
    for name, true in (("J_m", truth.J_m), ("F_vd", truth.friction.F_vd),
                       ("F_vs", truth.friction.F_vs)):
        p = res[name]
        assert abs(p.value - true) < 3 * p.stderr, name
        assert abs(p.value / true - 1) < 0.02, name
    assert set(fit.held_) == {"J_g", "J_l"}
    text = " ".join(res.diagnostics)
    assert "J_g: not identifiable" in text and "sensitivity" in text
    assert res.extra["sensitivity_start"]["J_g"] < 1e-3
    json.dumps(res.to_dict())
    # the combination F_vd*|omega| + F_vs at the record's mean |speed| is within 2 %
    w = 10.0
    f_hat = res["F_vd"].value * w + res["F_vs"].value
    assert abs(f_hat / (truth.friction.F_vd * w + truth.friction.F_vs) - 1) < 0.02


def test_iteration_starts_from_the_equation_error_estimate(other_drive):
    """The motor equation integrated over 50 ms windows (no simulation) puts J_m, F_vd, F_vs
    within 2 % of the other drive's truth from a start 10 % off, so the iteration starts there
    (its cost is below the given start's); the held J_g, J_l stay at their start."""
    truth, fit = other_drive
    extra = fit.result_.extra
    assert extra["iteration_start_from"] == "equation-error estimate"
    it = extra["iteration_start"]
    for name in ("J_m", "F_vd", "F_vs"):
        assert abs(it[name] / _lam(truth)[PARAMS.index(name)] - 1) < 0.02, (name, it[name])
        assert abs(extra["start"][name] / _lam(truth)[PARAMS.index(name)] - 1) > 0.05
    for name in ("J_g", "J_l"):
        assert it[name] == extra["start"][name]


def test_iteration_keeps_a_given_start_better_than_the_equation_error_estimate(other_drive):
    """Started at the optimum itself, the fit keeps its start (the estimate's cost is higher)
    and ends where it started."""
    _, fit = other_drive
    again = GrayboxFit(start=dict(zip(PARAMS, fit.lam_.tolist(), strict=True)),
                       drive=fit.base_).fit(Log.from_arrays(
                           t=np.arange(fit.records_[0].tau.size) * fit.records_[0].dt,
                           kind="graybox", signals={"tau_m": fit.records_[0].tau,
                                                    **fit.records_[0].y}))
    assert again.result_.extra["iteration_start_from"] == "given start"
    np.testing.assert_allclose(again.lam_, fit.lam_, rtol=1e-4)


def test_cost_is_the_fitted_criterion(other_drive):
    """GrayboxFit.cost (the bench's common yardstick) reproduces the reported cost at λ̂ and is
    larger at the start values."""
    _, fit = other_drive
    assert fit.cost(fit.lam_) == pytest.approx(fit.result_.cost, rel=1e-9)
    start = np.array([fit.result_.extra["start"][n] for n in PARAMS])
    assert fit.cost(start) > 1.5 * fit.result_.cost


@pytest.fixture(scope="module")
def bundled_entry():
    """The project's ``graybox`` step on the bundled thesis-drive logs (friction and ECM from
    the project's own experiments, as ``jointlab identify`` does)."""
    from jointlab import identify_steps
    from jointlab.pipeline import load_logs
    from jointlab.project import load_project

    project = load_project(BUNDLED / "project.toml")
    loaded = load_logs(project)
    quiet = lambda _msg: None  # noqa: E731
    earlier = {name: identify_steps.STEPS[loaded[name].experiment.kind](
        project, loaded[name], quiet, {}) for name in ("friction", "elastomer")}
    entry = identify_steps.graybox(project, loaded["graybox"], quiet, earlier)
    truth = json.loads((BUNDLED / "graybox_estimation.json").read_text())["truth"]
    return entry, truth


def test_bundled_record_recovers_table_5_7_within_3_sigma_and_2_percent(bundled_entry):
    """J_m, F_vd, F_vs of the twin's truth (Table 5.7 values in the sidecar JSON) within 3σ̂ and
    2 %. σ̂ is the delete-one-window jackknife: on 40 Monte Carlo records like this one it is
    0.86/1.00/1.01 of the empirical spread (docs/identification_dynamic.md), so 3σ̂ is a
    ~3σ test; the 2 % is the accuracy asked of the fit (the errors are ≈ 0.3 % or less)."""
    entry, truth = bundled_entry
    fit = entry.models["two_mass"]
    ref = {"J_m": truth["J_m"], "F_vd": truth["friction"]["F_vd"],
           "F_vs": truth["friction"]["F_vs"]}
    for name, value in ref.items():
        p = fit[name]
        assert p.stderr is not None and p.stderr > 0, name
        assert abs(p.value - value) < 3 * p.stderr, (name, p, value)
        assert abs(p.value / value - 1) < 0.02, (name, p, value)
        assert not p.at_bound, name


def test_bundled_record_flags_J_g_and_J_l_as_not_identifiable(bundled_entry):
    """J_g and J_l (seen through N = 100: (J_g + J_l)/N²/J_m ≈ 5e-5) are held and named, with
    the sensitivity in the diagnostic; J_g's would-be standard error is infinite (it enters
    eq. 5.5 only through J_eff)."""
    entry, _ = bundled_entry
    res = entry.models["two_mass"]
    assert sorted(res.extra["held"]) == ["J_g", "J_l"]
    text = " ".join(res.diagnostics)
    for name in ("J_g", "J_l"):
        assert f"{name}: not identifiable" in text
        assert res.extra["sensitivity_start"][name] < 1e-3
    assert "J_g, J_l" in entry.selected.reason
    assert "infinite" in text
    data = json.loads(json.dumps(entry.to_dict()))
    assert data["models"]["two_mass"]["params"]["J_g"]["stderr"] is None  # infinite: JSON null


def test_bundled_validation_fit_on_both_records(bundled_entry):
    """Free-run fit percent (Section 5.2.3's BF) on validation data 1 and 2, every output. The
    logs come from the twin with the fitted structure, so the fit is far above the thesis'
    73.86 %/75.74 % on the real drive; > 90 % (the values are 94–97 %) catches a broken
    validation simulation (wrong start state, units, windows)."""
    entry, _ = bundled_entry
    val = entry.validation
    assert [v.file for v in val] == ["graybox_validation_1.csv.gz",
                                     "graybox_validation_2.csv.gz"]
    for v in val:
        assert set(v.fit_percent) == {"theta_m", "omega_m", "theta_l"}
        for output, fp in v.fit_percent.items():
            assert 90.0 < fp < 100.0, (v.file, output, fp)


def test_bad_input():
    t = np.arange(500) * 1e-3
    log = Log.from_arrays(t=t, signals={"theta_m": t, "omega_m": np.ones(500),
                                        "tau_m": np.zeros(500)})
    start = dict(J_m=1e-5, J_g=1e-6, J_l=1e-6, F_vd=1e-4, F_vs=1e-3)
    with pytest.raises(DataError, match="never changes"):
        GrayboxFit(start=start).fit(log)
    with pytest.raises(DataError, match="missing"):
        GrayboxFit(start={"J_m": 1e-5}).fit(log)
    with pytest.raises(DataError, match="covariance"):
        GrayboxFit(start=start, covariance="sandwich").fit(log)
    with pytest.raises(NotFittedError):
        GrayboxFit(start=start).validate([log])
    with pytest.raises(NotFittedError):
        GrayboxFit(start=start).cost(list(start.values()))
