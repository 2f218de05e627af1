"""Gearbox torsional stiffness (thesis Section 5.2.1, Table 5.5) and the SEA spring tests.

Synthetic clamp tests are made here with numpy (seeded): a slow sinusoidal torsion whose peak
torque is ±8 N·m (the thesis's clamp test range), the motor angle θ_M = N·(x + θ_G) quantised by a
motor encoder, torque-sensor noise. A "different drive" has another gear ratio, a measured
output angle θ_G, other parameters, noise, length, column names and units.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from sysid.data import Log, load_log
from sysid.errors import DataError, NotFittedError
from sysid.gearbox import StiffnessFit
from sysid.results import newey_west_covariance

# Thesis Table 5.5
K_FS1, K_FS3, K_FS = 4834.0, 4710e5, 5718.0
N_GEAR = 100


def _sea_dir() -> Path:
    path = Path(__file__).resolve().parents[1] / "datasets" / "real" / "sea_spring"
    if not (path / "stiffness_results_reproduced.csv").exists():
        pytest.fail(f"the bundled SEA spring data are missing from {path}")
    return path


def _peak_torsion(k1: float, k3: float, tau_max: float) -> float:
    """Torsion at which k1·x + k3·x³ = tau_max (the single real root)."""
    roots = np.roots([k3, 0.0, k1, -tau_max])
    return float(roots[np.argmin(np.abs(roots.imag))].real)


def clamp_arrays(rng, *, k1=K_FS1, k3=K_FS3, n_gear=N_GEAR, tau_max=8.0, n=4000, dt=5e-3,
                 counts=16384, noise=0.02, theta_g=None):
    """t, θ_M, θ_G (or None), τ_L of a quasi-static clamp test (two sine cycles)."""
    t = np.arange(n) * dt
    x = _peak_torsion(k1, k3, tau_max) * np.sin(2 * math.pi * 2 * t / t[-1])
    tau = k1 * x + k3 * x ** 3 + rng.normal(0.0, noise, n)
    g = np.zeros(n) if theta_g is None else theta_g(t)
    q = 2 * math.pi / counts
    theta_m = np.round(n_gear * (x + g) / q) * q
    return t, theta_m, (None if theta_g is None else g), tau


def clamp_log(rng, **kw) -> Log:
    t, theta_m, g, tau = clamp_arrays(rng, **kw)
    sig = {"theta_m": theta_m, "tau_l": tau}
    if g is not None:
        sig["theta_g"] = g
    return Log.from_arrays(t=t, kind="gearbox_clamp", signals=sig)


def assert_close(result, truth: dict, *, rel=0.02, n_sigma=3.0):
    """|p̂ − p| < 3σ̂ and < 2 % of p (the issue's acceptance rule)."""
    for name, value in truth.items():
        p = result[name]
        assert p.stderr is not None and p.stderr > 0, name
        assert abs(p.value - value) < n_sigma * p.stderr, (name, p.value, value, p.stderr)
        assert abs(p.value - value) < rel * abs(value), (name, p.value, value)


def test_cubic_round_trip_table_5_5():
    """Cubic truth of Table 5.5 (k_FS1 = 4834, k_FS3 = 4710e5), ±8 N·m: within 3σ̂ and 2 %."""
    rng = np.random.default_rng(55)
    fit = StiffnessFit(gear_ratio=N_GEAR).fit(clamp_log(rng))
    assert fit.selected_ == "cubic"
    assert_close(fit.results_["cubic"], {"k_fs1": K_FS1, "k_fs3": K_FS3})
    assert fit.results_["cubic"].fit_percent["tau_l"] > 99.0
    assert fit.results_["cubic"]["k_fs3"].unit == "N*m/rad^3"
    json.dumps(fit.to_result().to_dict())


def test_linear_round_trip_table_5_5():
    """Linear truth k_FS = 5718: within 3σ̂ and 2 %; the linear model is selected (the cubic term
    is not significant: BIC penalises it)."""
    rng = np.random.default_rng(56)
    fit = StiffnessFit(gear_ratio=N_GEAR).fit(clamp_log(rng, k1=K_FS, k3=0.0))
    assert_close(fit.results_["linear"], {"k_fs": K_FS})
    assert fit.selected_ == "linear"


def test_linear_fit_of_cubic_data_is_the_analytic_projection():
    """Through the origin, the LS slope of τ = k1·x + k3·x³ is k1 + k3·Σx⁴/Σx² exactly (no noise,
    fine encoder); this is why Table 5.5's k_FS (5718) exceeds k_FS1 (4834)."""
    rng = np.random.default_rng(0)
    t, theta_m, _, tau = clamp_arrays(rng, noise=0.0, counts=2 ** 40)
    log = Log.from_arrays(t=t, kind="gearbox_clamp", signals={"theta_m": theta_m, "tau_l": tau})
    fit = StiffnessFit(models=("linear",), gear_ratio=N_GEAR).fit(log)
    x = theta_m / N_GEAR
    expected = K_FS1 + K_FS3 * np.sum(x ** 4) / np.sum(x ** 2)
    assert fit.results_["linear"]["k_fs"].value == pytest.approx(expected, rel=1e-9)
    # sinusoidal torsion: Σx⁴/Σx² = 0.75·A², so k_FS = 4834 + 4710e5·0.75·A²
    a = _peak_torsion(K_FS1, K_FS3, 8.0)
    assert fit.results_["linear"]["k_fs"].value == pytest.approx(K_FS1 + K_FS3 * 0.75 * a ** 2,
                                                                 rel=1e-3)


def test_different_drive_csv_with_output_angle_other_units(tmp_path):
    """N = 160, measured θ_G (a moving clamp), deg and mN·m, other names: same accuracy."""
    rng = np.random.default_rng(77)
    truth = {"k_fs1": 11_300.0, "k_fs3": 2.9e9}
    t, theta_m, g, tau = clamp_arrays(rng, k1=truth["k_fs1"], k3=truth["k_fs3"], n_gear=160,
                                      tau_max=25.0, n=7000, dt=2e-3, counts=4096 * 4,
                                      noise=0.05, theta_g=lambda t: 0.01 * np.sin(0.7 * t))
    pd.DataFrame({"zeit_s": t, "motor_deg": np.degrees(theta_m), "out_deg": np.degrees(g),
                  "T_mNm": tau * 1e3}).to_csv(tmp_path / "clamp.csv", index=False)
    log = load_log(tmp_path / "clamp.csv", kind="gearbox_clamp",
                   columns={"t": "zeit_s", "theta_m": "motor_deg", "theta_g": "out_deg",
                            "tau_l": "T_mNm"},
                   units={"theta_m": "deg", "theta_g": "deg", "tau_l": "mN*m"})
    fit = StiffnessFit(gear_ratio=160).fit(log)
    assert "theta_g" in fit.torsion_
    assert fit.selected_ == "cubic"
    assert_close(fit.results_["cubic"], truth)


def test_offset_option_estimates_the_torque_intercept():
    rng = np.random.default_rng(3)
    t, theta_m, _, tau = clamp_arrays(rng, k1=K_FS, k3=0.0)
    log = Log.from_arrays(t=t, kind="gearbox_clamp",
                          signals={"theta_m": theta_m, "tau_l": tau + 0.37})
    res = StiffnessFit(models=("linear",), gear_ratio=N_GEAR, offset=True).fit(log).results_
    assert_close(res["linear"], {"k_fs": K_FS, "tau_0": 0.37})


def test_newey_west_equals_ols_for_white_noise_and_exceeds_it_for_correlated():
    """HAC covariance ≈ OLS for white residuals; larger for a residual random walk."""
    rng = np.random.default_rng(4)
    n = 5000
    X = np.column_stack([np.sin(np.linspace(0, 20, n)), np.ones(n)])
    white = rng.normal(0, 1, n)
    ols = np.linalg.inv(X.T @ X) * white.var() * n / (n - 2)
    hac = newey_west_covariance(X, white)
    # for white noise the lag terms average out: diagonal within 15 %
    np.testing.assert_allclose(np.diag(hac), np.diag(ols), rtol=0.15)
    corr = np.convolve(white, np.ones(50) / math.sqrt(50), mode="same")
    assert np.all(np.diag(newey_west_covariance(X, corr))
                  > 3 * np.diag(np.linalg.inv(X.T @ X) * corr.var()))


def test_sea_spring_linregress_matches_reference_on_all_27_files():
    """stiffness_results_reproduced.csv: k = slope of linregress(defl_deg, torque_out)·180/π.

    The linear model with offset (an OLS line with intercept) reproduces it to 1e-6 relative.
    """
    d = _sea_dir()
    ref = pd.read_csv(d / "stiffness_results_reproduced.csv")
    assert len(ref) == 27
    for _, row in ref.iterrows():
        log = load_log(d / f"{row['file']}.csv", kind="stiffness",
                       columns={"theta_s": "defl_rad", "tau_l": "tau_meas_ATI_Nm", "t": "t_s"})
        fit = StiffnessFit(models=("linear",), offset=True).fit(log)
        k = fit.results_["linear"]["k_fs"].value
        assert k == pytest.approx(row["k_linregress_Nm_per_rad"], rel=1e-6), row["file"]
        assert fit.torsion_ == "theta_s"
    # cross-check of the reference definition on the last file with scipy's linregress
    frame = pd.read_csv(d / f"{row['file']}.csv")
    slope = stats.linregress(frame["defl_deg"], frame["tau_meas_ATI_Nm"]).slope * 180 / math.pi
    assert k == pytest.approx(slope, rel=1e-6)


def test_sea_spring_2_mean_stiffness_matches_readme():
    """README: the mean of all 15 spring-2 tests is 2155.4 N·m/rad."""
    d = _sea_dir()
    ref = pd.read_csv(d / "stiffness_results_reproduced.csv")
    ks = []
    for name in ref.loc[ref["spring_id"] == 2, "file"]:
        log = load_log(d / f"{name}.csv", kind="stiffness",
                       columns={"theta_s": "defl_rad", "tau_l": "tau_meas_ATI_Nm", "t": "t_s"})
        ks.append(StiffnessFit(models=("linear",), offset=True).fit(log).results_["linear"]
                  ["k_fs"].value)
    assert len(ks) == 15
    assert np.mean(ks) == pytest.approx(2155.4, abs=0.05)


def test_errors_are_data_errors():
    rng = np.random.default_rng(1)
    log = clamp_log(rng)
    with pytest.raises(DataError, match="gear ratio"):
        StiffnessFit().fit(log)
    with pytest.raises(DataError, match="unknown stiffness models"):
        StiffnessFit(models=("quadratic",), gear_ratio=N_GEAR).fit(log)
    t = np.arange(100) * 0.01
    const = Log.from_arrays(t=t, kind="gearbox_clamp",
                            signals={"theta_m": np.zeros(100), "tau_l": rng.normal(0, 1, 100)})
    with pytest.raises(DataError, match="constant"):
        StiffnessFit(gear_ratio=N_GEAR).fit(const)
    tiny = Log.from_arrays(t=t[:3], kind="gearbox_clamp",
                           signals={"theta_m": [0.0, 1.0, 2.0], "tau_l": [0.0, 1.0, 2.1]})
    with pytest.raises(DataError, match="needs at least"):
        StiffnessFit(gear_ratio=N_GEAR).fit(tiny)
    with pytest.raises(DataError, match="positive number"):
        StiffnessFit(gear_ratio=-3).fit(log)
    with pytest.raises(NotFittedError):
        StiffnessFit().predict([0.001])


def test_predict_and_json():
    rng = np.random.default_rng(2)
    fit = StiffnessFit(gear_ratio=N_GEAR).fit(clamp_log(rng))
    x = 1e-3
    assert fit.predict(x, model="cubic") == pytest.approx(K_FS1 * x + K_FS3 * x ** 3, rel=0.01)
    d = json.loads(json.dumps(fit.to_result().to_dict()))
    assert d["selected"]["model"] == "cubic"
    assert set(d["models"]["cubic"]["params"]) == {"k_fs1", "k_fs3"}
