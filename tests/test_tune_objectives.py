"""The tuner's objectives (issue 21, ``[design.<loop>.tune] objective``): ``iae`` (the
integrated absolute error of the discrete loop's unit step, from check's own step response,
design.drive.stepmetrics.step_iae) and ``bandwidth`` (the first gain crossover of the discrete
loop), each against the default ``integral_gain`` (MIGO) result on the thesis drive
(DriveModel.thesis(), Table 5.7) under the same constraints; all pass check."""

import math

import control as ct
import pytest

from design.drive.loops import _first_crossover, evaluate_speed
from design.drive.specs import SpeedSpec
from design.drive.stepmetrics import step_iae
from design.drive.tune import OBJECTIVES, objective_of, tune_speed
from sysid.errors import DataError
from sysid.models import DriveModel

SPEC = SpeedSpec(bandwidth_max_rad_s=220)    # the default project's speed specs


def test_step_iae_of_first_order_loops_is_analytic():
    """IAE of T = a/(s + a) is ∫exp(-a t) dt = 1/a; of the discrete T = (1 - p)/(z - p)
    (y_k = 1 - p^k) it is dt Σ p^k = dt/(1 - p). The step response is check's own
    (stepmetrics): its horizon is 10 time constants of the slowest pole, so the tail beyond
    it, e^-10 = 4.5e-5 of the integral, is missing (the tolerance 1e-4)."""
    a = 50.0
    assert step_iae(ct.tf([a], [1, a])) == pytest.approx(1 / a, rel=1e-4)
    dt, p = 1e-3, 0.9
    assert step_iae(ct.tf([1 - p], [1, -p], dt)) == pytest.approx(dt / (1 - p), rel=1e-4)
    # the error is against the steady state: a DC gain of 2 gives the same IAE
    assert step_iae(ct.tf([2 * a], [1, a])) == pytest.approx(1 / a, rel=1e-4)


def test_unknown_objective_is_one_line():
    with pytest.raises(DataError, match="objective = 'fast' is not one of integral_gain"):
        tune_speed(DriveModel.thesis(), spec=SPEC, objective="fast")
    assert set(OBJECTIVES) == {"integral_gain", "bandwidth", "iae"}


@pytest.fixture(scope="module")
def model():
    return DriveModel.thesis()


@pytest.fixture(scope="module")
def migo(model):
    return tune_speed(model, spec=SPEC, ms_max=1.7, bisections=6)


def _passes(model, gains):
    e = evaluate_speed(model, gains, spec=SPEC, with_report=False)
    return [c.name for c in e.specs if not c.passed]


@pytest.mark.slow
def test_iae_tuned_is_at_most_the_migo_iae_and_passes_check(model, migo):
    r = tune_speed(model, spec=SPEC, ms_max=1.7, bisections=6, objective="iae")
    assert not _passes(model, r.gains)
    iae_migo = objective_of("iae", model, migo.gains, spec=SPEC)
    assert r.objective_value == pytest.approx(objective_of("iae", model, r.gains, spec=SPEC))
    assert r.objective_value <= iae_migo * (1 + 1e-12)
    # the IAE NLP moves: a stronger proportional action than MIGO's (the step's error is
    # the rise, which k sets; i matters for the load disturbance)
    assert r.objective_value < 0.97 * iae_migo
    assert r.gains.k > migo.gains.k


@pytest.mark.slow
def test_bandwidth_tuned_crossover_is_at_least_migos_and_passes_check(model, migo):
    r = tune_speed(model, spec=SPEC, ms_max=1.7, bisections=6, objective="bandwidth")
    assert not _passes(model, r.gains)
    wc = _first_crossover(evaluate_speed(model, r.gains, spec=SPEC,
                                         with_report=False).verdict.discrete)
    wc_migo = _first_crossover(evaluate_speed(model, migo.gains, spec=SPEC,
                                              with_report=False).verdict.discrete)
    assert r.objective_value == pytest.approx(wc)
    assert wc >= wc_migo * (1 - 1e-12)
    assert math.isfinite(wc) and wc <= SPEC.bandwidth_max_rad_s


@pytest.mark.slow
def test_infeasible_specs_are_one_line_for_every_objective(model):
    """3 ms settling is out of reach of any PI here (test_tune.py): the iae and bandwidth
    objectives stop at the same one line naming the binding spec."""
    spec = SpeedSpec(bandwidth_max_rad_s=220, settling_time_max_s=0.003)
    for objective in ("iae", "bandwidth"):
        with pytest.raises(DataError, match=r"no speed PI passes check.*settling_time") as exc:
            tune_speed(model, spec=spec, ms_max=1.7, bisections=3, objective=objective)
        assert "\n" not in str(exc.value)
