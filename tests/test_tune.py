"""The speed-PI tuner on the model (design.drive.tune, issue 21): MIGO (largest integral gain
under max|S| <= Ms, Åström and Hägglund) against a brute-force (k, i) grid on the same dense
frequency grid, the verdict of check on the tuned gains, the loop's filters inside, and the
one-line errors."""

import math

import numpy as np
import pytest

from design.drive.filters import lowpass
from design.drive.loops import design_speed, evaluate_speed
from design.drive.plant import DEFAULT_OPTIONS, PIGains
from design.drive.specs import SpeedSpec
from design.drive.tune import _responses, _tune_at, grid_sensitivity_peaks, tune_speed
from sysid.errors import DataError
from sysid.models import DriveModel

SPEC = SpeedSpec(bandwidth_max_rad_s=220)    # the default project's speed specs


@pytest.fixture(scope="module")
def model():
    return DriveModel.thesis()


def _dense(model, spec):
    T = spec.sample_time_s
    return _responses(model, spec, DEFAULT_OPTIONS,
                      np.logspace(-1, math.log10(10 * math.pi / T), 9000),
                      np.logspace(-1, math.log10(math.pi / T) - 1e-6, 7000))


@pytest.mark.slow
def test_ms_nlp_is_the_best_of_a_brute_force_grid(model):
    """At max|S| <= 1.7 the NLP's integral gain is the largest any (k, i) of a 40 × 400 grid
    reaches with the same constraint on the same dense frequency grid (within the grid's
    0.5 % step in i), and the grid finds nothing better than the NLP (1e-3)."""
    start = design_speed(model, spec=SPEC)
    dense = _dense(model, SPEC)
    k_max = 1.0 / SPEC.speed_step_rad_s
    gains, peaks, status, ok, *_ = _tune_at(model, SPEC, DEFAULT_OPTIONS, start, 1.7, k_max,
                                            300, 6, dense)
    assert ok and max(peaks[0], peaks[2]) <= 1.7 * (1 + 1e-4)
    best = 0.0
    ks = gains.k * np.linspace(0.5, 1.5, 40)
    i_grid = gains.i * np.exp(np.linspace(math.log(0.5), math.log(1.5), 400))   # 0.28 % steps
    for k in ks:
        feas = np.ones(i_grid.size, bool)
        for a, b in ((dense.a_c, dense.b_c), (dense.a_d, dense.b_d)):
            s = np.abs(1.0 + k * a[None, :] + i_grid[:, None] * b[None, :])
            feas &= np.min(s, axis=1) >= 1 / 1.7
        if feas.any():
            best = max(best, float(i_grid[feas].max()))
    assert best <= gains.i * (1 + 1e-3)
    assert best >= gains.i * (1 - 0.005)


@pytest.mark.slow
def test_tuned_gains_pass_check_and_beat_the_thesis_design(model):
    """On the default project's specs the tuned PI passes every spec of check (the same
    evaluate_speed), keeps max|S| <= 1.7 on the dense grid and has a larger integral gain than
    the thesis-style design it starts from (the bisection lands on the discrete overshoot)."""
    r = tune_speed(model, spec=SPEC, ms_max=1.7)
    e = evaluate_speed(model, r.gains, spec=SPEC, with_report=False)
    assert all(c.passed for c in e.specs), [c.name for c in e.specs if not c.passed]
    assert r.objective_value > r.objective_start * 1.03
    mc, _, md, _ = grid_sensitivity_peaks(_dense(model, SPEC), r.gains)
    assert max(mc, md) <= 1.7 * (1 + 1e-3)
    assert r.active and r.status == "Solve_Succeeded"
    assert type(r).from_dict(r.to_dict()) == r


@pytest.mark.slow
def test_tuner_sees_the_loops_filters(model):
    """A 150 Hz second-order low-pass costs phase near the crossover: the tuned integral gain
    with it is lower, and its gains still pass check with the filter in the loop."""
    spec_f = SpeedSpec(bandwidth_max_rad_s=220,
                       filters=(lowpass(150.0, order=2, sample_time_s=1e-3),))
    r0 = tune_speed(model, spec=SPEC, ms_max=1.7)
    r = tune_speed(model, spec=spec_f, ms_max=1.7)
    assert r.objective_value < r0.objective_value
    e = evaluate_speed(model, r.gains, spec=spec_f, with_report=False)
    assert all(c.passed for c in e.specs)


def test_a_bound_at_or_below_one_is_refused(model):
    with pytest.raises(DataError, match="modulus_margin_max = 1.0 must be > 1"):
        tune_speed(model, spec=SPEC, ms_max=1.0)


@pytest.mark.slow
def test_infeasible_specs_are_one_line_errors(model):
    # 3 ms settling is out of reach of any PI here: the error names the failing spec
    spec = SpeedSpec(bandwidth_max_rad_s=220, settling_time_max_s=0.003)
    with pytest.raises(DataError, match=r"no speed PI passes check.*settling_time") as exc:
        tune_speed(model, spec=spec, ms_max=1.7, start=design_speed(model, spec=SPEC),
                   bisections=3)
    assert "\n" not in str(exc.value)


def test_scenario_row_exchange_equals_the_full_problem(model):
    """The scenario rows by exchange (design.drive.tune._tune_loop_at): with 12 drives of
    ±20 % load and motor inertia as extra rows, the answer satisfies every row of every drive
    (dense check, 1e-4 relative like the grid's exchange) and equals the NLP that holds all
    rows at once (_solve with the whole blocks) to IPOPT's tolerance; the exchange's NLP holds
    far fewer rows than the blocks have."""
    import dataclasses

    from design.drive import tune as tn

    spec = dataclasses.replace(SPEC, bandwidth_max_rad_s=math.inf)
    start = design_speed(model, spec=spec)
    T = spec.sample_time_s
    w_c, w_d = tn._grids(T, 120)
    drives = [dataclasses.replace(model, J_l=model.J_l * f, J_m=model.J_m * g)
              for f in (0.8, 1.0, 1.2) for g in (0.8, 0.9, 1.1, 1.2)]
    extra = []
    for m in drives:
        r = _responses(m, spec, DEFAULT_OPTIONS, w_c, w_d)
        extra += [tn._Block(a=r.a_c, b=r.b_c), tn._Block(a=r.a_d, b=r.b_d)]
    dense = _dense(model, spec)
    k_max = 1.0 / spec.speed_step_rad_s
    gains, peaks, status, ok, *_ = _tune_at(model, spec, DEFAULT_OPTIONS, start, 1.7, k_max,
                                            300, 6, dense, tuple(extra))
    assert ok, status
    for blk in extra:
        assert tn._slack(blk, gains, 1.7, []).min() >= -1e-4
    # the whole problem in one NLP, on the grid the exchange ended with (dense enough: the
    # nominal rows are those of a 300-point grid plus the exchange's, a superset check below)
    r = _responses(model, spec, DEFAULT_OPTIONS, *tn._grids(T, 300))
    x, st, ok_full, *_ = tn._solve(r, start, np.array([1.0, 1.0]), 1.7, k_max, tuple(extra))
    assert ok_full, st
    full = PIGains(start.k * x[0], start.i * x[1])
    # the exchange's grid holds the 300 points and more: its optimum is at most the full one's
    assert gains.i <= full.i * (1 + 1e-6)
    assert gains.i == pytest.approx(full.i, rel=2e-3)
    held = tn._watch(tn._slack(extra[0], start, 1.7, []))
    assert held.size < extra[0].a.size / 4


def test_an_unbounded_crossover_spec_adds_no_row(model):
    """bandwidth_max_rad_s = inf (no crossover limit) tunes: no constraint row at ω = inf
    (a bug: the row was evaluated there, IPOPT stopped with Invalid_Number_Detected)."""
    import dataclasses

    from design.drive.tune import _speed_loop

    spec = dataclasses.replace(SPEC, bandwidth_max_rad_s=math.inf)
    assert _speed_loop(spec, DEFAULT_OPTIONS, model).band == ()
    assert _speed_loop(SPEC, DEFAULT_OPTIONS, model).band[0][0] == pytest.approx(0.99 * 220)
