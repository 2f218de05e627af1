"""Friction from constant-speed steps (thesis Section 5.2.2, eqs. (5.6)–(5.9), Table 5.6).

Synthetic logs are made here with numpy (seeded), not by the drive twin: a staircase speed
reference of 2.5 s steps over −30…30 rad/s (Fig. 5.6(a)), a first-order speed transient at every
step, the inertia torque J·ω̇ during the transient (eq. (5.6)), measurement noise on speed and
torque (white or AR(1)). A second, "different drive" has other parameters, noise, step length,
sampling time, no speed reference, other column names and units.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.signal import lfilter

from sysid.data import Log, load_log
from sysid.errors import DataError, NotFittedError
from sysid.friction import FrictionFit, friction_torque, runs_test
from sysid.plateaus import PlateauTable, batch_means_se, detect_plateaus, plateaus_from_table

# Thesis Table 5.6
F_VD, F_VS, F_VL = 1.49e-4, 3.65e-3, 3.47e-4
# Thesis Table 5.7 (motor-side inertia after gray-box identification), for the transient torque
J_M = 18.64e-6

THESIS_LEVELS = np.r_[np.arange(-30.0, 0.0, 2.5), np.arange(2.5, 30.01, 2.5)]


def _datasets() -> Path:
    base = Path(__file__).resolve().parents[1] / "datasets" / "real"
    if not (base / "rvim_friction").exists():
        pytest.fail(f"the bundled real data sets are missing from {base}")
    return base


def synth_steps(rng, *, model="coulomb_viscous", params=None, levels=THESIS_LEVELS, step=2.5,
                dt=1e-3, T=0.02, J=J_M, noise_tau=2e-4, noise_w=0.05, ar=0.0):
    """Arrays t, omega_ref, omega, tau of a speed-step friction experiment (eq. (5.6))."""
    params = params or {"F_vd": F_VD, "F_vs": F_VS}
    n_step = int(round(step / dt))
    t = np.arange(len(levels) * n_step) * dt
    ref = np.repeat(levels, n_step)
    w = np.empty_like(t)
    wd = np.empty_like(t)
    prev = 0.0
    tt = np.arange(n_step) * dt
    for k, level in enumerate(levels):
        sl = slice(k * n_step, (k + 1) * n_step)
        w[sl] = level + (prev - level) * np.exp(-tt / T)
        wd[sl] = -(prev - level) / T * np.exp(-tt / T)
        prev = level
    tau = J * wd + friction_torque(model, params, w)
    e = rng.normal(0.0, noise_tau, t.size)
    if ar:
        e = lfilter([math.sqrt(1 - ar ** 2)], [1.0, -ar], e)  # AR(1) with std noise_tau
    return t, ref, w + rng.normal(0.0, noise_w, t.size), tau + e


def thesis_log(rng, **kw) -> Log:
    t, ref, w, tau = synth_steps(rng, **kw)
    return Log.from_arrays(t=t, kind="friction_steps",
                           signals={"omega_m": w, "tau_m": tau, "omega_m_ref": ref})


def assert_close(result, truth: dict, *, rel=0.02, n_sigma=3.0):
    """|p̂ − p| < 3σ̂ and < 2 % of p for every named parameter (the issue's acceptance rule)."""
    for name, value in truth.items():
        p = result[name]
        assert p.stderr is not None and p.stderr > 0, name
        assert abs(p.value - value) < n_sigma * p.stderr, (name, p.value, value, p.stderr)
        assert abs(p.value - value) < rel * abs(value), (name, p.value, value)


# ------------------------------------------------------------------------------------------
# plateaus


def test_detect_plateaus_thesis_staircase_finds_every_step_and_drops_zero_speed():
    """Fig. 5.6(a): 2.5 s steps; the zero-speed step is dropped (sign of ω undefined)."""
    rng = np.random.default_rng(11)
    levels = np.r_[THESIS_LEVELS[:12], 0.0, THESIS_LEVELS[12:]]
    log = thesis_log(rng, levels=levels)
    tab = detect_plateaus(log)
    assert len(tab) == 24
    assert len(tab.dropped) == 1 and "away from zero" in tab.dropped[0]
    # settled part only: each plateau starts 40 % (1 s) into its 2.5 s step
    starts = np.array(tab.t_start)
    step_start = np.floor(starts / 2.5) * 2.5
    np.testing.assert_allclose(starts - step_start, 1.0, atol=2e-3)
    # the mean speeds are the reference levels (noise 0.05 rad/s over 1500 samples -> SE 1.3e-3)
    np.testing.assert_allclose(tab.omega, THESIS_LEVELS, atol=6 * 0.05 / math.sqrt(1500))
    json.dumps(tab.to_dict())


def test_detect_plateaus_without_reference_matches_reference_rule():
    """The speed-only segmentation finds the same plateaus as the reference-based one."""
    rng = np.random.default_rng(12)
    t, ref, w, tau = synth_steps(rng)
    with_ref = detect_plateaus(Log.from_arrays(t=t, signals={"omega_m": w, "tau_m": tau,
                                                             "omega_m_ref": ref}))
    no_ref = detect_plateaus(Log.from_arrays(t=t, signals={"omega_m": w, "tau_m": tau}))
    assert len(no_ref) == len(with_ref) == 24
    # speed-only segments start once the transient is inside the tolerance (≈ 5T = 0.1 s later),
    # so the plateaus agree within their standard errors (a few SE; T = 20 ms is fully settled)
    d = np.abs(np.array(no_ref.tau) - np.array(with_ref.tau))
    assert np.all(d < 4 * np.array(with_ref.tau_se))


def test_batch_means_se_is_honest_for_ar1_noise():
    """SE of the mean of AR(1) noise: σ·√((1+a)/(1−a))/√n analytically; σ/√n is 6× too small."""
    rng = np.random.default_rng(3)
    a, n = 0.95, 200_000
    x = lfilter([math.sqrt(1 - a ** 2)], [1.0, -a], rng.normal(0, 1, n))
    exact = math.sqrt((1 + a) / (1 - a)) / math.sqrt(n)
    se = batch_means_se(x, n_batches=20)
    # 20 batches: the SE estimate has ≈16 % relative spread; 40 % is 2.5 of those
    assert abs(se / exact - 1) < 0.4
    assert se > 3 / math.sqrt(n)  # the naive value 1/√n would be far too small


# ------------------------------------------------------------------------------------------
# round trips


def test_coulomb_viscous_round_trip_table_5_6():
    """Table 5.6 truth (F_vd, F_vs), AR(1) torque noise: within 3σ̂ and 2 %; model selected."""
    rng = np.random.default_rng(2024)
    log = thesis_log(rng, ar=0.9, noise_tau=3e-4)
    fit = FrictionFit().fit(log)
    assert_close(fit.results_["coulomb_viscous"], {"F_vd": F_VD, "F_vs": F_VS})
    assert fit.selected_ == "coulomb_viscous"
    assert "BIC" in fit.selection_reason_ and "runs test" in fit.selection_reason_
    # the viscous line through Coulomb data leaves structured residuals (one run per side)
    assert fit.runs_["viscous"]["p"] < 0.05
    json.dumps(fit.to_result().to_dict())


@pytest.mark.slow  # a full viscous round trip, ~7 s CPU (issue 23)
def test_viscous_round_trip_table_5_6():
    """Eq. (5.8) truth F_vl = 3.47e-4: within 3σ̂ and 2 %; the viscous model is usually selected.

    BIC with 24 plateaus prefers the nested coulomb_viscous falsely when F_vs comes out beyond
    √(ln 24) ≈ 1.8σ by chance (P ≈ 7.5 %), so selection is checked as a frequency over 12
    records: at least 9 of 12 (the binomial probability of fewer at a 10 % error rate is 2.6 %;
    asym/stribeck false choices are rarer still).
    """
    chosen = []
    for seed in range(12):
        rng = np.random.default_rng(700 + seed)
        fit = FrictionFit().fit(thesis_log(rng, model="viscous", params={"F_vl": F_VL}))
        assert_close(fit.results_["viscous"], {"F_vl": F_VL})
        chosen.append(fit.selected_)
    assert chosen.count("viscous") >= 9, chosen


def _write_other_drive_csv(path: Path, rng, *, model, params, levels, noise_tau=1.1e-3):
    """A 'different drive': 4 s steps at 2 ms, T = 50 ms, no speed reference, rpm and mN·m."""
    t, _, w, tau = synth_steps(rng, model=model, params=params, levels=levels, step=4.0,
                               dt=2e-3, T=0.05, J=4.1e-5, noise_tau=noise_tau, noise_w=0.3,
                               ar=0.7)
    pd.DataFrame({"time_ms": t * 1e3, "speed_rpm": w * 30 / math.pi,
                  "torque_mNm": tau * 1e3}).to_csv(path, index=False)
    return load_log(path, kind="friction_steps",
                    columns={"t": "time_ms", "omega_m": "speed_rpm", "tau_m": "torque_mNm"},
                    units={"t": "ms", "omega_m": "rpm", "tau_m": "mN*m"})


def test_different_drive_csv_no_reference_other_units(tmp_path):
    """Other parameters, noise, lengths, column names and units: same accuracy, no retuning."""
    rng = np.random.default_rng(99)
    truth = {"F_vd": 6.1e-4, "F_vs": 1.73e-2}
    levels = np.r_[-np.geomspace(3, 50, 9)[::-1], np.geomspace(3, 50, 9)]
    log = _write_other_drive_csv(tmp_path / "other.csv", rng, model="coulomb_viscous",
                                 params=truth, levels=levels)
    fit = FrictionFit().fit(log)
    assert len(fit.plateaus_) == 18
    assert_close(fit.results_["coulomb_viscous"], truth)
    assert fit.selected_ == "coulomb_viscous"


def test_stribeck_round_trip_selects_stribeck(tmp_path):
    """A drive with a Stribeck dip (F_s = 2.3·F_vs, ω_s = 2.9 rad/s): all four parameters."""
    rng = np.random.default_rng(5)
    truth = {"F_vd": 2.3e-4, "F_vs": 5.3e-3, "F_s": 1.23e-2, "omega_s": 2.9}
    mags = np.array([0.5, 1, 1.5, 2, 2.5, 3, 4, 5, 6, 8, 10, 14, 20, 30])
    levels = np.r_[-mags[::-1], mags]
    log = _write_other_drive_csv(tmp_path / "stribeck.csv", rng, model="stribeck",
                                 params=truth, levels=levels, noise_tau=4e-4)
    fit = FrictionFit().fit(log)
    assert fit.selected_ == "stribeck"
    assert_close(fit.results_["stribeck"], truth)
    assert not any(p.at_bound for p in fit.results_["stribeck"].params)


def test_asymmetric_drive_selects_asym_model():
    """Direction-dependent friction (offset 0.4 mN·m): the asymmetric model wins and is exact."""
    rng = np.random.default_rng(17)
    truth = {"F_vd_pos": 1.31e-4, "F_vs_pos": 4.05e-3, "F_vd_neg": 1.67e-4, "F_vs_neg": 3.25e-3}
    log = thesis_log(rng, model="coulomb_viscous_asym", params=truth)
    fit = FrictionFit().fit(log)
    assert fit.selected_ == "coulomb_viscous_asym"
    assert_close(fit.results_["coulomb_viscous_asym"], truth)
    derived = fit.results_["coulomb_viscous_asym"].extra["derived"]
    assert derived["offset"] == pytest.approx(0.4e-3, rel=0.05)


def test_wild_torque_samples_move_robust_fit_less_than_1_percent():
    """Six wild torque samples (+2 N·m, ~500× F_vs) on the plateaus: robust fit moves < 1 %.

    Ordinary least squares on plain plateau means (robust=False, weighted=False) moves by more
    than 1 % on the same data, so the test can fail.
    """
    rng = np.random.default_rng(31)
    t, ref, w, tau = synth_steps(rng)
    clean = Log.from_arrays(t=t, signals={"omega_m": w, "tau_m": tau, "omega_m_ref": ref})
    wild = tau.copy()
    idx = rng.choice(np.flatnonzero((t % 2.5) > 1.2), size=6, replace=False)
    wild[idx] += 2.0
    dirty = Log.from_arrays(t=t, signals={"omega_m": w, "tau_m": wild, "omega_m_ref": ref})
    for robust, moves in ((True, False), (False, True)):
        kw = {"models": ("coulomb_viscous",), "robust": robust, "weighted": robust}
        a = FrictionFit(**kw).fit(clean)
        b = FrictionFit(**kw).fit(dirty)
        change = max(abs(b.results_["coulomb_viscous"][k].value
                         / a.results_["coulomb_viscous"][k].value - 1) for k in ("F_vd", "F_vs"))
        assert (change > 0.01) is moves, (robust, change)


def test_robust_irls_downweights_a_wild_plateau():
    """One plateau shifted by 20 SE: the Huber IRLS keeps the estimate within 3σ̂ and 2 %."""
    rng = np.random.default_rng(8)
    tab = detect_plateaus(thesis_log(rng))
    tau = np.array(tab.tau)
    tau[5] += 20 * tab.tau_se[5] + 5e-4
    bad = PlateauTable(t_start=tab.t_start, t_end=tab.t_end, omega=tab.omega, tau=tuple(tau),
                       omega_se=tab.omega_se, tau_se=tab.tau_se, n_samples=tab.n_samples)
    fit = FrictionFit(models=("coulomb_viscous",)).fit(bad)
    res = fit.results_["coulomb_viscous"]
    assert_close(res, {"F_vd": F_VD, "F_vs": F_VS})
    assert min(res.extra["robust_weights"]) < 0.2


# ------------------------------------------------------------------------------------------
# the RViM screw-drive friction maps (measured)


@pytest.mark.parametrize("drive, expected", [
    ("driveNo1", (2.554e-3, 2.109e-5, 3.230e-3, 2.584e-5)),
    ("driveNo2", (4.621e-3, 2.387e-5, 4.903e-3, 1.892e-5)),
])
def test_rvim_friction_map_per_direction_ls_matches_readme(drive, expected):
    """README "derived here": per-direction unweighted LS τ = Fc·sgn(ω) + Fv·ω, 3 significant
    figures (the README prints four)."""
    tab = plateaus_from_table(_datasets() / "rvim_friction" / drive / "friction_map.csv")
    fit = FrictionFit(models=("coulomb_viscous_asym",), robust=False, weighted=False).fit(tab)
    v = fit.results_["coulomb_viscous_asym"].values
    got = (v["F_vs_pos"], v["F_vd_pos"], v["F_vs_neg"], v["F_vd_neg"])
    for g, e in zip(got, expected, strict=True):
        assert float(f"{g:.3g}") == float(f"{e:.3g}"), (g, e)


def test_rvim_drive1_model_choice_is_asymmetric_and_reasoned():
    """Drive 1 has a direction offset (Fc 2.55 vs 3.23 mN·m): the asymmetric model is chosen
    and the reason quotes BIC values and runs tests."""
    tab = plateaus_from_table(_datasets() / "rvim_friction" / "driveNo1" / "friction_map.csv")
    fit = FrictionFit().fit(tab)
    assert fit.selected_ in ("coulomb_viscous_asym",)
    assert fit.selection_reason_.count("BIC") >= 4
    assert fit.criteria_["coulomb_viscous_asym"] < fit.criteria_["coulomb_viscous"]


def test_plateaus_from_table_units_and_columns():
    """A table in rpm and mN·m with other column names gives the same plateaus in SI."""
    frame = pd.DataFrame({"n_rpm": [-300.0, -100.0, 100.0, 300.0], "T_mNm": [-9.0, -5.0, 5.0, 9.0],
                          "n_sd": [1.0] * 4, "T_sd": [0.1] * 4, "N": [400] * 4})
    tab = plateaus_from_table(frame, columns={"omega": "n_rpm", "tau": "T_mNm",
                                              "omega_std": "n_sd", "tau_std": "T_sd",
                                              "n_samples": "N"},
                              units={"omega": "rpm", "tau": "mN*m"})
    np.testing.assert_allclose(tab.omega, np.array([-300, -100, 100, 300]) * math.pi / 30)
    np.testing.assert_allclose(tab.tau, [-9e-3, -5e-3, 5e-3, 9e-3])
    np.testing.assert_allclose(tab.tau_se, 0.1e-3 / 20)
    # exact data on a Coulomb+viscous line: F_vd = 4 mN·m per 200 rpm, F_vs = 3 mN·m
    fit = FrictionFit(models=("coulomb_viscous",), robust=False).fit(tab)
    assert fit.results_["coulomb_viscous"]["F_vd"].value == pytest.approx(
        2e-3 / (100 * math.pi / 30), rel=1e-9)
    assert fit.results_["coulomb_viscous"]["F_vs"].value == pytest.approx(3e-3, rel=1e-9)


# ------------------------------------------------------------------------------------------
# contract: units, errors, JSON


def test_runs_test_counts_runs():
    r = np.array([1, 1, -1, -1, 1, -1.0])
    out = runs_test(r, np.arange(6))
    assert out["runs"] == 4 and out["n_pos"] == 3 and out["n_neg"] == 3
    assert runs_test(np.ones(6), np.arange(6))["p"] == pytest.approx(2 * 0.5 ** 6)


def test_linear_axis_units():
    tab = PlateauTable(t_start=(None,) * 4, t_end=(None,) * 4, omega=(-0.2, -0.1, 0.1, 0.2),
                       tau=(-7.0, -5.0, 5.0, 7.0), omega_se=(None,) * 4, tau_se=(None,) * 4,
                       n_samples=(0,) * 4, motion="linear")
    res = FrictionFit(models=("coulomb_viscous",), robust=False).fit(tab).results_
    assert res["coulomb_viscous"]["F_vd"].unit == "N*s/m"
    assert res["coulomb_viscous"]["F_vs"].unit == "N"
    assert res["coulomb_viscous"]["F_vd"].value == pytest.approx(20.0)


def _table(omega, tau):
    n = len(omega)
    return PlateauTable(t_start=(None,) * n, t_end=(None,) * n, omega=tuple(omega),
                        tau=tuple(tau), omega_se=(None,) * n, tau_se=(None,) * n,
                        n_samples=(0,) * n)


def test_errors_are_data_errors_with_clear_messages():
    with pytest.raises(DataError, match="needs at least 5 plateaus"):
        FrictionFit(models=("stribeck",)).fit(_table([-2, -1, 1, 2], [-3, -2, 2, 3]))
    with pytest.raises(DataError, match="no sign change"):
        FrictionFit(models=("coulomb_viscous",)).fit(_table([1, 2, 3, 4], [2, 3, 4, 5]))
    with pytest.raises(DataError, match="same speed"):
        FrictionFit(models=("viscous",)).fit(_table([2, 2, 2], [1, 1.1, 0.9]))
    with pytest.raises(DataError, match="unknown friction models"):
        FrictionFit(models=("coulomb",)).fit(_table([-1, 1, 2], [-1, 1, 2]))
    with pytest.raises(DataError, match="criterion"):
        FrictionFit(criterion="r2").fit(_table([-1, 1, 2], [-1, 1, 2]))
    with pytest.raises(DataError, match="NaN"):
        _table([np.nan, 1.0], [1.0, 2.0])
    with pytest.raises(DataError, match="no finite values"):
        plateaus_from_table(pd.DataFrame({"w_mean_rad_s": [np.nan] * 3,
                                          "tau_mean_Nm": [np.nan] * 3}))
    t = np.arange(5000) * 1e-3
    with pytest.raises(DataError, match="constant"):
        detect_plateaus(Log.from_arrays(t=t, signals={"omega_m": np.full(t.size, 3.0),
                                                      "tau_m": np.ones(t.size)}))
    with pytest.raises(DataError, match="Log or a PlateauTable"):
        FrictionFit().fit([1, 2, 3])
    with pytest.raises(NotFittedError):
        FrictionFit().predict([1.0])
    with pytest.raises(NotFittedError):
        _ = FrictionFit().selected_ if False else FrictionFit().result_


def test_predict_and_json_round_trip():
    rng = np.random.default_rng(1)
    fit = FrictionFit(models=("viscous", "coulomb_viscous")).fit(thesis_log(rng))
    np.testing.assert_allclose(fit.predict([10.0]), F_VD * 10 + F_VS, rtol=0.01)
    d = json.loads(json.dumps(fit.to_result().to_dict()))
    assert d["selected"]["model"] == "coulomb_viscous"
    assert d["models"]["coulomb_viscous"]["params"]["F_vd"]["unit"] == "N*m*s/rad"


def test_plateau_mean_unbiased_under_quantised_speed_loop():
    """Bug: a Huber location (c = 1.345) biased the plateau torques of the bundled friction log
    (speed loop on a 12-bit encoder: skewed, spiky torque samples) by up to 30 %.

    The plateau means must equal eq. (5.9) at the plateau speeds (Table 5.7 truth of the bundled
    log) to 0.5 % — the plain means of the settled samples do (see datasets/README.md).
    """
    from conftest import REPO
    from jointlab.project import load_project

    proj = load_project(REPO / "datasets" / "thesis_drive" / "project.toml")
    exp = proj.experiments["friction"]
    table = detect_plateaus(proj.load(exp, exp.files[0]))
    omega, tau = np.asarray(table.omega), np.asarray(table.tau)
    truth = 1.49e-4 * omega + 4.3e-3 * np.sign(omega)
    assert np.max(np.abs(tau / truth - 1)) < 5e-3
