"""The parametric cross-check (sysid.frequency.parametric): weighted frequency-domain least
squares recovers the parameters of the right model within its stated standard errors and finds
no structure; the two-mass model fitted to a three-mass drive is told what it lacks."""

from __future__ import annotations

import numpy as np
import pytest
from frequency_drive import B_M, D, J, K, T, modes, speed_pi, three_mass

from sysid.frequency.closedloop import plant_seen, simulate_closed_loop
from sysid.frequency.estimate import estimate_frf
from sysid.frequency.excitation import multisine
from sysid.frequency.multimass import mass_chain
from sysid.frequency.parametric import ParametricFit, fit_frf


@pytest.fixture(scope="module")
def frf():
    e = multisine(sample_time=T, period_s=2.0, band=(2.0, 400.0), lines=150, periods=6,
                  amplitude=0.1, phases="low_crest")
    log = simulate_closed_loop(three_mass(), speed_pi(), sample_time=T, excitation=e.values,
                               feedback="backward_difference", noise_std=0.05,
                               process_noise_std=0.001, seed=1)
    return estimate_frf(log.u, log.y, log.u_exc, sample_time=T).frf


def _seen(P, w):
    return plant_seen(P, sample_time=T, feedback="backward_difference")(np.exp(1j * w * T))


def test_right_model_recovers_its_parameters_and_leaves_noise(frf):
    def response(p, w):
        return _seen(mass_chain((J[0], J[1], p["J3"]), (K[0], p["k2"]), D, b_m=B_M), w)

    out = fit_frf(frf, response, model="three_mass", start={"J3": 3e-4, "k2": 70.0},
                  units={"J3": "kg*m^2", "k2": "N*m/rad"})
    for name, true in (("J3", J[2]), ("k2", K[1])):
        p = out.fit[name]
        assert p.stderr is not None and abs(p.value - true) < 4 * p.stderr
        assert p.stderr < 0.02 * true
    assert 0.8 < out.chi2_per_line < 1.6  # 4/3 expected for σ² estimated from 5 periods
    assert out.findings == (out.findings[0],) and "noise level" in out.findings[0]
    assert ParametricFit.from_dict(out.to_dict()) == out


def test_two_mass_model_is_told_it_lacks_the_third_mass_mode(frf):
    def response(p, w):
        return _seen(mass_chain((p["J1"], p["J2"]), (p["k"],), (p["d"],), b_m=p["b"]), w)

    out = fit_frf(frf, response, model="two_mass",
                  start={"J1": 1.5e-4, "J2": 4.5e-4, "k": 40.0, "d": 0.005, "b": 1e-4},
                  units={})
    assert out.chi2_per_line > 10
    res, anti = modes()
    top_res_hz, top_anti_hz = res[-1, 0] / 2 / np.pi, anti[-1, 0] / 2 / np.pi
    lacks = [f for f in out.findings if f.startswith("the model lacks a resonance near ")]
    assert len(lacks) == 1
    hz = float(lacks[0].split("near ")[1].split(" Hz")[0])
    assert hz == pytest.approx(top_res_hz, rel=0.03)
    anti_f = [f for f in out.findings if "lacks an antiresonance" in f]
    assert len(anti_f) == 1
    assert float(anti_f[0].split("near ")[1].split(" Hz")[0]) == pytest.approx(top_anti_hz,
                                                                                rel=0.03)


def test_parameters_the_frf_does_not_determine_are_named():
    """A parameter whose standard error exceeds half its value is reported as not determined
    (the default sweep's load inertia and ECM scale: relative σ ~160 %, correlation 0.995),
    a determined one is not named."""
    import numpy as np

    from sysid.frequency.parametric import _unidentifiable

    (text,) = _unidentifiable(["J_m_frf", "J_l_frf"], np.array([1.9e-5, 4.5e-5]),
                              np.array([4.0e-8, 7.1e-5]))
    assert "J_l_frf (158 %)" in text and "J_m_frf" not in text
    assert _unidentifiable(["J_m_frf"], np.array([1.9e-5]), np.array([4.0e-8])) == ()


def test_a_parameter_the_response_ignores_is_held_and_the_rest_converges(frf):
    """A parameter that does not enter the response (Cramér–Rao relative σ infinite at the
    start) is held at its start value: the fit converges on the others to the same truth,
    and the held one is named with the standard error it would have if freed."""
    def response(p, w):
        return _seen(mass_chain((J[0], J[1], p["J3"]), (K[0], p["k2"]), D, b_m=B_M), w)

    out = fit_frf(frf, response, model="three_mass",
                  start={"J3": 3e-4, "k2": 70.0, "unused": 2.5}, units={})
    assert out.fit.success and out.fit.status == "converged"
    assert out.fit.extra["held"] == ["unused"]
    assert out.fit["unused"].value == 2.5 and out.fit["unused"].stderr is None  # σ infinite
    # said as the gray-box fit says its held parameters (the report's identifiability warnings)
    assert out.fit.diagnostics == ("unused: not determined by this FRF, relative standard error "
                                   "if it were fitted infinite; held at its starting value 2.5",)
    for name, true in (("J3", J[2]), ("k2", K[1])):
        p = out.fit[name]
        assert abs(p.value - true) < 4 * p.stderr
    assert any("unused held at its start value" in f for f in out.findings)


def test_of_two_parameters_only_their_product_determines_one_is_held():
    """Only the product a·b enters: one of the two is held at its start, the other fitted, and
    the product comes back (an exact first-order lag, no noise but the FRF's own σ)."""
    from sysid.frequency.response import MeasuredFRF

    w = np.geomspace(1.0, 1e3, 60)
    G = 1.0 / (1.0 + 1j * w / 40.0)  # pole at a·b = 40 rad/s
    frf_ = MeasuredFRF(omega_rad_s=tuple(w), re=tuple(G.real), im=tuple(G.imag),
                       std=tuple(np.full(w.size, 1e-3)), coherence=None, method="periodic",
                       estimate="indirect", sample_time_s=1e-4)
    out = fit_frf(frf_, lambda p, om: 1.0 / (1.0 + 1j * om / (p["a"] * p["b"])),
                  model="lag", start={"a": 3.0, "b": 5.0}, units={})
    assert out.fit.success and len(out.fit.extra["held"]) == 1
    (held,) = out.fit.extra["held"]
    assert out.fit[held].value == {"a": 3.0, "b": 5.0}[held]
    assert out.fit["a"].value * out.fit["b"].value == pytest.approx(40.0, rel=1e-8)
