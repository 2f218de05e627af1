"""Robust verdicts (docs/robust.md): the batched verdicts against
design.drive.stability.analyse_loop on the same draws, the uncertain model's draws (σ scaling, σ =
0), Kharitonov/edges against dense eigenvalue sampling of the box, and the delta method against the
Monte Carlo."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from design.drive.loops import speed_loops, torque_loops
from design.drive.plant import PIGains
from design.drive.robust import linearised, montecarlo, worstcase
from design.drive.robust.loops import LoopSetup, evaluate
from design.drive.robust.uncertainty import uncertain_model
from design.drive.stability import analyse_loop
from jointlab import pipeline
from jointlab.design_steps import _specs, drive_model_for_design
from sysid.identified import IdentifiedArtifact

PM = "speed.continuous.phase_margin_deg"


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """identified.json of the default project (its bundled logs)."""
    out = tmp_path_factory.mktemp("ident")
    path = pipeline.identify(pipeline.load(None), out=out)
    return IdentifiedArtifact.from_dict(json.loads(path.read_text()))


@pytest.fixture(scope="module")
def problem(identified):
    project = pipeline.load(None)
    model, sources = drive_model_for_design(project, identified)
    ss, ts, _ = _specs(project)
    setup = LoopSetup(PIGains(0.00312, 0.312), PIGains(10, 300), ss, ts)   # Table 5.8
    return model, sources, setup


@pytest.mark.slow  # box searches and dense sampling, 2-3 s CPU (issue 23)
def test_uncertain_model_records_every_parameter(problem, identified):
    model, sources, _ = problem
    um = uncertain_model(model, sources, identified)
    by = {p.name: p for p in um.parameters}
    # J_g, J_l are held by the gray-box fit (not identifiable): intervals within its bounds
    for name in ("J_g", "J_l"):
        assert by[name].distribution == "uniform"
        assert by[name].lower == pytest.approx(0.8 * by[name].nominal)
        assert by[name].upper == pytest.approx(1.2 * by[name].nominal)
    assert by["J_m"].distribution == "lognormal" and by["J_m"].group == "graybox"
    assert by["k1"].group == "elastomer" and by["d_l"].distribution == "fixed"
    draws = um.sample(500, seed=3)
    assert np.all(draws > 0)                       # positivity of every physical parameter
    j = um.names.index("J_g")
    assert draws[:, j].min() >= by["J_g"].lower and draws[:, j].max() <= by["J_g"].upper
    # the ECM draws carry the fit's correlation (lognormal with small σ: ~ the same)
    names, corr = um.correlations["elastomer"]
    idx = [um.names.index(n) for n in names]
    emp = np.corrcoef(np.log(um.sample(4000, seed=5)[:, idx]).T)
    assert np.allclose(emp, corr, atol=0.06)      # 4000 draws: sd of r ≈ 1/sqrt(n) = 0.016
    json.dumps(um.to_dict())


def test_batched_verdicts_agree_with_analyse_loop(problem, identified):
    """Same draws, two implementations: every number of analyse_loop. Frequency-domain numbers
    are both brentq/bisection-refined (1e-7); discrete step metrics are exact at the samples;
    continuous step metrics of analyse_loop come from a sampled response (≥ 4000 samples over
    10/σ of a slow pole at 0.04 1/s, ~1.3 ms apart against a settling time of 11 ms) and are
    compared within that sampling (0.5 %)."""
    model, sources, setup = problem
    um = uncertain_model(model, sources, identified)
    draws = um.sample(3, seed=11)
    models = um.models(draws)
    got = evaluate(models, setup)
    for j, m in enumerate(models):
        pairs = {"speed": speed_loops(m, setup.speed, spec=setup.speed_spec),
                 "torque": torque_loops(m, setup.speed, setup.torque, spec=setup.torque_spec)}
        for loop, (Lc, Ld) in pairs.items():
            for tag, L in (("continuous", Lc), ("discrete", Ld)):
                v = analyse_loop(L)
                k = f"{loop}.{tag}."
                assert got[k + "stability_degree"][j] == pytest.approx(v.stability_degree,
                                                                       rel=1e-6)
                assert got[k + "phase_margin_deg"][j] == pytest.approx(v.phase_margin_deg,
                                                                       rel=1e-7)
                assert got[k + "delay_margin_s"][j] == pytest.approx(v.delay_margin_s, rel=1e-6)
                assert got[k + "gain_margin_upper"][j] == pytest.approx(v.gain_margin_upper,
                                                                        rel=1e-6)
                assert got[k + "crossover_first_rad_s"][j] == pytest.approx(
                    min(g.omega_rad_s for g in v.gain_crossovers), rel=1e-7)
                assert got[k + "bandwidth_rad_s"][j] == pytest.approx(v.bandwidth_rad_s,
                                                                      rel=1e-7)
                tol = 1e-9 if tag == "discrete" else 5e-3
                assert got[k + "settling_time_s"][j] == pytest.approx(v.step.settling_time_s,
                                                                      rel=tol)
                assert got[k + "overshoot"][j] == pytest.approx(v.step.overshoot, rel=tol,
                                                                abs=1e-9)


def test_unstable_draws_fail_every_number(problem):
    """A torque integral gain far above the Routh bound: not stable, every number NaN."""
    model, _, setup = problem
    bad = dataclasses.replace(setup, torque=PIGains(10, 3e5))
    got = evaluate([model], bad, loops=("torque",))
    assert not got["torque.continuous.stability_degree"][0] > 0
    assert np.isnan(got["torque.continuous.phase_margin_deg"][0])
    v = analyse_loop(torque_loops(model, bad.speed, bad.torque, spec=bad.torque_spec)[0])
    assert not v.stable


def _scaled(identified, factor, *, free_held=True):
    """identified.json with every standard error × factor; the held J_g, J_l get a small
    standard error instead of their interval (so that all spread scales)."""
    d = identified.to_dict()
    for entry in d["experiments"].values():
        fit = entry["models"][entry["selected"]["model"]]
        held = fit.get("extra", {}).get("held", [])
        for name, p in fit["params"].items():
            if free_held and name in held:
                p["stderr"] = 2e-3 * p["value"]
            if p.get("stderr") is not None:
                p["stderr"] *= factor
        if free_held:
            fit.get("extra", {})["held"] = []
    return IdentifiedArtifact.from_dict(d)


def _pm_interval(problem, ident, n=120):
    model, sources, setup = problem
    um = uncertain_model(model, sources, ident)
    r = montecarlo.run(um, setup, samples=n, seed=7, scheduler="serial")
    q = np.quantile(r.metrics[PM], [0.05, 0.95])
    return q, r.metrics[PM]


@pytest.mark.slow  # box searches and dense sampling, 2-3 s CPU (issue 23)
def test_stderr_scaling_widens_the_interval_and_zero_collapses_it(problem, identified):
    (lo1, hi1), _ = _pm_interval(problem, _scaled(identified, 1.0))
    (lo4, hi4), _ = _pm_interval(problem, _scaled(identified, 4.0))
    # same seed, same standard normals: the spread scales with σ while f is ~linear in θ
    assert (hi4 - lo4) / (hi1 - lo1) == pytest.approx(4.0, rel=0.05)
    _, pm0 = _pm_interval(problem, _scaled(identified, 0.0), n=20)
    nominal = analyse_loop(speed_loops(problem[0], problem[2].speed,
                                       spec=problem[2].speed_spec)[0]).phase_margin_deg
    assert np.ptp(pm0) == 0.0 and pm0[0] == pytest.approx(nominal, rel=1e-9)


def test_linearised_and_monte_carlo_agree_on_the_default_project(problem, identified):
    """Small relative errors: the PM is linear over the spread, so the delta-method standard
    deviation matches the Monte Carlo one (200 draws: sampling error of an sd ≈ 5 %)."""
    model, sources, setup = problem
    um = uncertain_model(model, sources, identified)
    lin = linearised.delta_method(um, setup)
    r = montecarlo.run(um, setup, samples=200, seed=1, scheduler="serial")
    for key in (PM, "torque.continuous.bandwidth_rad_s"):
        assert np.std(r.metrics[key]) == pytest.approx(lin.stderr[key], rel=0.2)


@pytest.mark.slow  # box searches and dense sampling, 2-3 s CPU (issue 23)
def test_kharitonov_against_dense_eigenvalue_sampling(problem, identified):
    """Kharitonov's theorem on the coefficient hull of the continuous torque loop over the box,
    checked against the eigenvalues of 1500 random drives in the box and its vertices: the
    hull contains every sampled coefficient vector and every sampled loop is stable."""
    model, sources, setup = problem
    um = uncertain_model(model, sources, identified)
    lin = linearised.delta_method(um, setup)
    box = worstcase.make_box(um, 3.0, lin.sensitivity)
    res = worstcase.robust_stability_torque(um, setup, box)
    assert res["method"] == "kharitonov" and res["verdict"] == "robustly stable"
    rng = np.random.default_rng(0)
    U = np.vstack([box.vertices(), rng.random((1500, len(box.names)))])
    P = worstcase.torque_characteristic(um, setup, box.point(U))
    lo, hi = np.array(res["coefficients_lower"]), np.array(res["coefficients_upper"])
    scale = np.maximum(np.abs(lo), np.abs(hi))
    assert np.all(P >= lo - 1e-9 * scale) and np.all(P <= hi + 1e-9 * scale)
    assert max(np.max(np.roots(p).real) for p in P) < 0


@pytest.mark.slow  # box searches and dense sampling, 2-3 s CPU (issue 23)
def test_edge_search_finds_an_unstable_box(problem, identified):
    """Integral gain on the nominal Routh bound: the bound moves by ~±0.3 % over the box, so
    parts of the box are unstable; the verdict must say so, as dense sampling does."""
    model, sources, setup = problem
    from design.drive.loops import _routh_data
    _, _, i_up = _routh_data(model, setup.speed, setup.torque, setup.torque_spec,
                             setup.options)
    near = dataclasses.replace(setup, torque=PIGains(10, i_up))
    um = uncertain_model(model, sources, identified)
    box = worstcase.make_box(um, 3.0, linearised.delta_method(um, near).sensitivity)
    res = worstcase.robust_stability_torque(um, near, box, edge_points=5)
    rng = np.random.default_rng(1)
    U = np.vstack([box.vertices(), rng.random((400, len(box.names)))])
    P = worstcase.torque_characteristic(um, near, box.point(U))
    some_unstable = max(np.max(np.roots(p).real) for p in P) > 0
    assert some_unstable
    assert res["verdict"] == "unstable in the box"


@pytest.mark.slow  # box searches and dense sampling, 2-3 s CPU (issue 23)
def test_worst_case_search_bounds_dense_sampling_of_the_box(problem, identified):
    """The worst phase margin and crossover found over the box (vertices + L-BFGS-B) are not
    beaten by 200 random drives inside the box."""
    model, sources, setup = problem
    um = uncertain_model(model, sources, identified)
    box = worstcase.make_box(um, 3.0, linearised.delta_method(um, setup).sensitivity)
    keys = [(PM, "min"), ("speed.continuous.crossover_first_rad_s", "max")]
    wc = worstcase.worst_values(um, setup, box, keys, maxiter=2)
    U = np.random.default_rng(2).random((200, len(box.names)))
    got = evaluate(um.models(box.point(U)), setup, loops=("speed",), tags=("continuous",))
    assert wc[PM + "|min"].value <= got[PM].min() + 1e-9
    cross = "speed.continuous.crossover_first_rad_s"
    assert wc[cross + "|max"].value >= got[cross].max() - 1e-9
    assert set(wc[PM + "|min"].at) == set(box.names)
