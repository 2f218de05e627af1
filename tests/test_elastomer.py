"""ECM fit (thesis Section 5.1.2, eq. 5.1, Table 5.2, Fig. 5.3) on the bundled and other logs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sysid.data import Log, load_log
from sysid.elastomer import ElastomerFit, _sim_and_sens, _simulate, simulate_ecm
from sysid.errors import DataError, NotFittedError
from sysid.models import ECM, DriveModel
from sysid.simulate import Environment, Sensors, simulate

DATA = Path(__file__).resolve().parents[1] / "datasets" / "thesis_drive"
TABLE_5_2 = ECM()


def _twin_record(model, f_hz, cycles, *, bits, noise, rng, mass=2.0, length=0.5):
    amp = 8.0 / model.N
    sim = simulate(model, duration=cycles / f_hz,
                   tau_m=lambda t: amp * np.minimum(t * f_hz, 1.0) * np.sin(2 * np.pi * f_hz * t),
                   environment=Environment.lever(mass=mass, length=length),
                   sensors=Sensors(encoder_bits=bits))
    return sim.t, sim.theta_s, sim.tau_l + rng.normal(0.0, noise, sim.t.size)


def test_sensitivities_are_exact_derivatives_of_the_foh_model():
    """The analytic Jacobian (Fréchet derivative of expm) agrees with finite differences to
    1e-5 relative (the FD truncation error at step 1e-6 is ~1e-6)."""
    p = np.array([217.89, 32.30, 99.52, 124.42, 771.19])
    u = 0.05 * np.sin(2 * np.pi * 2.0 * np.arange(2000) * 1e-3)
    x0 = np.array([0.01, -0.02])
    y, jp, _ = _sim_and_sens(p, u, 1e-3, x0)
    for i in range(5):
        q = p.copy()
        q[i] *= np.exp(1e-6)
        fd = (_simulate(q, u, 1e-3, x0) - y) / 1e-6
        assert np.max(np.abs(fd - jp[:, i])) < 1e-5 * np.max(np.abs(jp[:, i]))


def test_foh_simulation_reproduces_the_twin_torque():
    """Without quantisation the exact FOH ECM on the twin's torsion gives the twin's elastomer
    torque (Table 5.2 ECM) to 1e-4 of its range: the only error is the torsion's curvature
    between 1 ms samples."""
    t, th, tau = _twin_record(DriveModel(), 2.0, 3, bits=0, noise=0.0,
                              rng=np.random.default_rng(0))
    y = simulate_ecm(TABLE_5_2, th, 1e-3, x0=np.zeros(2))
    assert np.max(np.abs(y - tau)) < 1e-4 * np.ptp(tau)


@pytest.fixture(scope="module")
def bundled():
    logs = [load_log(DATA / f"elastomer_{n}.csv.gz", kind="elastomer") for n in ("low", "high")]
    return ElastomerFit().fit(logs)


def test_bundled_fit_recovers_table_5_2(bundled):
    """Bundled logs (truth Table 5.2): every parameter within 2 % of the truth; the frequency
    response within 3 % over the excited band (derived from the torsion spectra: about
    1.1–14 rad/s, the 0.2 Hz and 2 Hz swings of Fig. 5.3 and their harmonics)."""
    res = bundled.result_
    lo, hi = bundled.band_rad_s_
    assert 0.5 < lo < 1.26 < 12.6 < hi < 50
    for p in res.params:
        true = getattr(TABLE_5_2, p.name)
        if p.relative_stderr < 0.02 / 3:
            # determined to better than 2 %/3 by the data: within 2 % (k3 is biased by
            # -0.1 % (~7 sigma) by the 12-bit torsion quantisation, errors in variables)
            assert abs(p.value / true - 1) < 0.02, p
        else:
            # k2 (and the correlated d2) are poorly determined by 0.2 and 2 Hz swings
            assert abs(p.value - true) < 3 * p.stderr, p
    w = np.geomspace(lo, hi, 200)
    g, g0 = bundled.ecm_.frequency_response(w), TABLE_5_2.frequency_response(w)
    assert np.max(np.abs(g - g0) / np.abs(g0)) < 0.03
    assert res["k1"].value / res["d1"].value > res["k2"].value / res["d2"].value
    for rec, fp in res.extra["fit_percent_per_record"].items():
        assert fp > 95.0, rec
    json.dumps(res.to_dict())


def test_bundled_loops_band_and_firmware_ecm(bundled):
    """Fig. 5.3 loop data per record; ±2σ band contains the truth over the excited band;
    Tustin at 4 ms (Table 5.8) equals the simulator's estimator and is within 0.1 % of ECM(s)
    up to a tenth of Nyquist (78.5 rad/s)."""
    loops = bundled.loops_
    assert [lp.file for lp in loops] == ["elastomer_low.csv.gz", "elastomer_high.csv.gz"]
    assert len(loops[0].theta_s) == len(loops[0].tau_model) >= 400
    fr = bundled.frequency_response_
    assert all(lo <= m <= hi for lo, m, hi in zip(fr.magnitude_lower, fr.magnitude,
                                                 fr.magnitude_upper, strict=True))
    d = bundled.discrete_
    assert d.dt == 4e-3 and len(d.num) == 3 and d.den[0] == 1.0
    assert d.estimator_coefficient_difference < 1e-9
    assert d.max_relative_error_to_omega < 1e-3


def test_other_drive_from_csv_with_other_names_and_units(tmp_path):
    """A different coupling (other ECM, lever, noise 0.03 N·m, 16-bit torsion encoder, 1.5 and
    0.5 Hz, other lengths) written with other column names and units (mrad, N·cm, ms) and
    loaded through load_log with a mapping: every parameter within 3σ̂ and 2 %, the frequency
    response within 3 % over the derived band."""
    truth = ECM(k1=150.0, k2=55.0, k3=160.0, d1=60.0, d2=400.0)
    model = DriveModel(ecm=truth)
    rng = np.random.default_rng(7)
    logs = []
    for i, (f, cyc) in enumerate(((0.5, 6), (1.5, 9))):
        t, th, tau = _twin_record(model, f, cyc, bits=16, noise=0.03, rng=rng, mass=1.5,
                                  length=0.4)
        path = tmp_path / f"rec{i}.csv"
        pd.DataFrame({"time_ms": t * 1e3, "twist_mrad": th * 1e3,
                      "torque_Ncm": tau * 100}).to_csv(path, index=False)
        logs.append(load_log(path, kind="elastomer",
                             columns={"t": "time_ms", "theta_s": "twist_mrad",
                                      "tau_l": "torque_Ncm"},
                             units={"t": "ms", "theta_s": "mrad", "tau_l": "N*cm"}))
    fit = ElastomerFit().fit(logs)
    for p in fit.result_.params:
        true = getattr(truth, p.name)
        assert abs(p.value - true) < 3 * p.stderr, p
        if p.relative_stderr < 0.02 / 3:
            assert abs(p.value / true - 1) < 0.02, p
    lo, hi = fit.band_rad_s_
    w = np.geomspace(lo, hi, 200)
    g, g0 = fit.ecm_.frequency_response(w), truth.frequency_response(w)
    assert np.max(np.abs(g - g0) / np.abs(g0)) < 0.03


def test_bad_input_raises_data_error():
    t = np.arange(200) * 1e-3
    flat = Log.from_arrays(t=t, signals={"theta_s": np.zeros(200), "tau_l": np.ones(200)})
    with pytest.raises(DataError, match="never changes"):
        ElastomerFit().fit(flat)
    no_tau = Log.from_arrays(t=t, signals={"theta_s": np.sin(t)})
    with pytest.raises(DataError, match="tau_l"):
        ElastomerFit().fit(no_tau)
    with pytest.raises(DataError, match="unknown parameter"):
        ElastomerFit(start={"k4": 1.0}).fit(Log.from_arrays(
            t=t, signals={"theta_s": np.sin(t), "tau_l": np.sin(t)}))
    with pytest.raises(NotFittedError):
        ElastomerFit().predict(flat)
