"""Gray-box two-mass fit (thesis Section 5.2.3, eq. 5.5, Table 5.7)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sysid.data import Log
from sysid.errors import DataError, NotFittedError
from sysid.graybox import GrayboxFit, TwoMassSimulator
from sysid.models import CoulombViscousFriction, DriveModel
from sysid.simulate import Sensors, simulate, simulate_cascade


def test_vectorised_simulator_equals_the_sequential_twin():
    """Exact ZOH + stick-slip fixed point = the twin's sequential loop (1e-9 relative)."""
    m = DriveModel()
    sim = simulate(m, duration=3.0, tau_m=lambda t: 0.02 * np.sin(2 * np.pi * t)
                   + 0.01 * np.sign(np.sin(2 * np.pi * 0.3 * t)),
                   sensors=Sensors(encoder_bits=0))
    x, _, _ = TwoMassSimulator(m, 1e-3).simulate(sim.tau_m, np.zeros(6), None,
                                                 jacobi_passes=1)
    assert np.max(np.abs(x[:, 1] - sim.omega_m_true)) < 1e-9 * np.max(np.abs(sim.omega_m_true))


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
    """J_m within 3σ̂ and 2 %; J_g, J_l held and reported as not identifiable (sensitivity
    below 1e-3) with the numbers in the diagnostics."""
    truth, fit = other_drive
    res = fit.result_
    jm = res["J_m"]
    assert abs(jm.value - truth.J_m) < 3 * jm.stderr
    assert abs(jm.value / truth.J_m - 1) < 0.02
    assert set(fit.held_) == {"J_g", "J_l"}
    text = " ".join(res.diagnostics)
    assert "J_g: not identifiable" in text and "sensitivity" in text
    assert res.extra["sensitivity_start"]["J_g"] < 1e-3
    json.dumps(res.to_dict())
    # the combination F_vd*|omega| + F_vs at the record's mean |speed| is within 2 %
    w = 10.0
    f_hat = res["F_vd"].value * w + res["F_vs"].value
    assert abs(f_hat / (truth.friction.F_vd * w + truth.friction.F_vs) - 1) < 0.02


def test_bad_input():
    t = np.arange(500) * 1e-3
    log = Log.from_arrays(t=t, signals={"theta_m": t, "omega_m": np.ones(500),
                                        "tau_m": np.zeros(500)})
    start = dict(J_m=1e-5, J_g=1e-6, J_l=1e-6, F_vd=1e-4, F_vs=1e-3)
    with pytest.raises(DataError, match="never changes"):
        GrayboxFit(start=start).fit(log)
    with pytest.raises(DataError, match="missing"):
        GrayboxFit(start={"J_m": 1e-5}).fit(log)
    with pytest.raises(NotFittedError):
        GrayboxFit(start=start).validate([log])
