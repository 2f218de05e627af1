"""Property: every sysid result record reads back equal from its JSON, ``from_dict(to_dict(x))
== x`` (issue 13), through real JSON text (inf as "inf", NaN never generated)."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid.fit_records import (
    CrossTest,
    ECMDiscretisationCheck,
    EMPSSummary,
    FrequencyResponseBand,
    GrayboxStart,
    HysteresisLoop,
    SignalPair,
    ValidationFit,
    ValidationRun,
)
from sysid.friction_models import FRICTION_MODELS, friction_from_dict
from sysid.identified import (
    ElastomerExperiment,
    ExperimentResult,
    FrictionExperiment,
    GrayboxExperiment,
    IdentifiedArtifact,
    IDIMExperiment,
    Selection,
    StiffnessExperiment,
)
from sysid.models import ECM, CubicGearbox, DriveModel, LinearGearbox, Motor
from sysid.plateaus import PlateauTable
from sysid.results import FitResult, Param

FLOATS = st.floats(allow_nan=False)                       # inf allowed
FINITE = st.floats(allow_nan=False, allow_infinity=False)
POSITIVE = st.floats(1e-6, 1e6)
NAMES = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=12)
FLOAT_MAP = st.dictionaries(NAMES, FLOATS, max_size=4)


def _json(record):
    return json.loads(json.dumps(record.to_dict(), allow_nan=False))


@st.composite
def plateau_tables(draw):
    n = draw(st.integers(0, 6))
    opt = st.none() | FINITE
    return PlateauTable(
        t_start=tuple(draw(st.lists(opt, min_size=n, max_size=n))),
        t_end=tuple(draw(st.lists(opt, min_size=n, max_size=n))),
        omega=tuple(draw(st.lists(FINITE, min_size=n, max_size=n))),
        tau=tuple(draw(st.lists(FINITE, min_size=n, max_size=n))),
        omega_se=tuple(draw(st.lists(st.none() | FLOATS, min_size=n, max_size=n))),
        tau_se=tuple(draw(st.lists(st.none() | FLOATS, min_size=n, max_size=n))),
        n_samples=tuple(draw(st.lists(st.integers(0, 10 ** 6), min_size=n, max_size=n))),
        source=draw(NAMES), motion=draw(st.sampled_from(["rotary", "linear"])),
        rule=draw(NAMES), dropped=tuple(draw(st.lists(NAMES, max_size=3))))


@st.composite
def validation_runs(draw):
    n = draw(st.integers(0, 5))
    series = st.lists(FLOATS, min_size=n, max_size=n).map(tuple)
    signals = draw(st.dictionaries(NAMES, st.builds(SignalPair, measured=series,
                                                    simulated=series), max_size=3))
    return ValidationRun(file=draw(NAMES), fit_percent=draw(FLOAT_MAP),
                         fit_percent_mean=draw(FLOATS), t=draw(series), signals=signals)


@st.composite
def hysteresis_loops(draw):
    n = draw(st.integers(0, 5))
    series = st.lists(FLOATS, min_size=n, max_size=n).map(tuple)
    return HysteresisLoop(file=draw(NAMES), t=draw(series), theta_s=draw(series),
                          tau_measured=draw(series), tau_model=draw(series))


@st.composite
def frequency_responses(draw):
    n = draw(st.integers(0, 5))
    series = st.lists(FLOATS, min_size=n, max_size=n).map(tuple)
    band = st.none() | series
    return FrequencyResponseBand(
        omega_rad_s=draw(series), magnitude=draw(series), phase_deg=draw(series),
        n_sigma=draw(FLOATS), magnitude_lower=draw(band), magnitude_upper=draw(band),
        phase_lower_deg=draw(band), phase_upper_deg=draw(band),
        relative_sigma_magnitude=draw(band), sigma_phase_deg=draw(band))


JSON_VALUES = st.none() | st.booleans() | st.integers(-10 ** 9, 10 ** 9) | FINITE | NAMES | \
    st.lists(FINITE, max_size=3)

RECORDS = st.one_of(
    plateau_tables(),
    validation_runs(),
    st.builds(ValidationFit, file=NAMES, fit_percent=FLOAT_MAP),
    st.builds(GrayboxStart, values=FLOAT_MAP, friction_from=NAMES, ecm_from=NAMES),
    st.builds(CrossTest, file=NAMES, cond=FLOATS, error_norm=FLOATS,
              relative_error_percent=FLOATS, std_error=FLOATS, fit_percent=FLOATS,
              n_decimated=st.integers(0, 10 ** 6)),
    st.builds(EMPSSummary, source=NAMES, relative_errors_percent=FLOAT_MAP, params=FLOAT_MAP,
              settings=st.dictionaries(NAMES, JSON_VALUES, max_size=4),
              n_samples=st.integers(0, 10 ** 6), n_saturated=st.integers(0, 10 ** 6),
              n_stuck=st.integers(0, 10 ** 6)),
    hysteresis_loops(),
    frequency_responses(),
    st.builds(ECMDiscretisationCheck, num=st.lists(FLOATS, max_size=3).map(tuple),
              den=st.lists(FLOATS, max_size=3).map(tuple), dt=FLOATS, method=NAMES,
              band_rad_s=st.tuples(FLOATS, FLOATS), max_relative_error=FLOATS,
              omega_check_rad_s=FLOATS, max_relative_error_to_omega=FLOATS,
              estimator_coefficient_difference=FLOATS),
)


@settings(max_examples=300, deadline=None)
@given(RECORDS)
def test_every_sysid_record_round_trips_through_json(record):
    assert type(record).from_dict(_json(record)) == record


DISCRETE_CHECKS = st.builds(
    ECMDiscretisationCheck, num=st.lists(FINITE, max_size=3).map(tuple),
    den=st.lists(FINITE, max_size=3).map(tuple), dt=POSITIVE, method=NAMES,
    band_rad_s=st.tuples(POSITIVE, POSITIVE), max_relative_error=FINITE,
    omega_check_rad_s=POSITIVE, max_relative_error_to_omega=FINITE,
    estimator_coefficient_difference=FINITE)


@st.composite
def experiments(draw):
    """An experiment of each kind (sysid.identified.KINDS) with its typed parts."""
    models = {m: FitResult(m, (Param("a", draw(FINITE), "1", stderr=draw(st.none() | POSITIVE)),),
                           cost=draw(POSITIVE), n_samples=draw(st.integers(0, 10 ** 6)))
              for m in draw(st.lists(NAMES, min_size=1, max_size=3, unique=True))}
    common = {"models": models, "plausible": draw(st.booleans()),
              "plausibility": tuple(draw(st.lists(NAMES, max_size=2))),
              "selected": Selection(model=draw(st.sampled_from(sorted(models))),
                                    reason=draw(NAMES),
                                    criterion=draw(st.none() | NAMES))}
    kind = draw(st.sampled_from(["friction_steps", "gearbox_clamp", "stiffness", "elastomer",
                                 "graybox", "idim"]))
    if kind == "friction_steps":
        return FrictionExperiment(plateaus=draw(plateau_tables()), **common)
    if kind in ("gearbox_clamp", "stiffness"):
        return StiffnessExperiment(kind=kind, torsion=draw(NAMES), **common)
    if kind == "elastomer":
        return ElastomerExperiment(
            band_rad_s=draw(st.tuples(POSITIVE, POSITIVE)),
            loops=tuple(draw(st.lists(hysteresis_loops(), max_size=2))),
            frequency_response=draw(frequency_responses()), discrete=draw(DISCRETE_CHECKS),
            validation=tuple(draw(st.lists(st.builds(ValidationFit, file=NAMES,
                                                     fit_percent=FLOAT_MAP), max_size=2))),
            **common)
    if kind == "graybox":
        return GrayboxExperiment(
            start=draw(st.builds(GrayboxStart, values=FLOAT_MAP, friction_from=NAMES,
                                 ecm_from=NAMES)),
            sample_time_s=draw(POSITIVE),
            validation=tuple(draw(st.lists(validation_runs(), max_size=2))), **common)
    cross = st.builds(CrossTest, file=NAMES, cond=FLOATS, error_norm=FLOATS,
                      relative_error_percent=FLOATS, std_error=FLOATS, fit_percent=FLOATS,
                      n_decimated=st.integers(0, 10 ** 6))
    emps = st.builds(EMPSSummary, source=NAMES, relative_errors_percent=FLOAT_MAP,
                     params=FLOAT_MAP, settings=st.dictionaries(NAMES, FINITE, max_size=2),
                     n_samples=st.integers(0, 10 ** 6), n_saturated=st.integers(0, 10 ** 6),
                     n_stuck=st.integers(0, 10 ** 6))
    return IDIMExperiment(sample_time_s=draw(POSITIVE),
                          validation=tuple(draw(st.lists(cross, max_size=2))),
                          simulation=draw(st.none() | emps), **common)


@pytest.mark.slow  # every experiment kind identified, ~4 s CPU (issue 23)
@settings(max_examples=200, deadline=None)
@given(st.dictionaries(NAMES, experiments(), max_size=3))
def test_every_experiment_kind_reads_back_as_its_type(entries):
    """identified.json's entries read back equal and as the type of their ``kind``."""
    for entry in entries.values():
        back = ExperimentResult.from_dict(_json(entry))
        assert type(back) is type(entry) and back == entry
    artifact = IdentifiedArtifact(experiments=entries)
    assert IdentifiedArtifact.from_dict(_json(artifact)) == artifact


@st.composite
def frictions(draw):
    cls = draw(st.sampled_from(sorted(FRICTION_MODELS.values(), key=lambda c: c.kind)))
    return cls(**{n: draw(POSITIVE) for n in cls.PARAMS})


@st.composite
def drive_models(draw):
    gearbox = draw(st.one_of(st.builds(LinearGearbox, k_fs=POSITIVE, d_fs=POSITIVE),
                             st.builds(CubicGearbox, k_fs1=POSITIVE, k_fs3=POSITIVE,
                                       d_fs=POSITIVE)))
    return DriveModel(N=draw(POSITIVE), J_m=draw(POSITIVE), J_g=draw(POSITIVE),
                      J_l=draw(POSITIVE), d_l=draw(POSITIVE), friction=draw(frictions()),
                      ecm=draw(st.builds(ECM, k1=POSITIVE, k2=POSITIVE, k3=POSITIVE,
                                         d1=POSITIVE, d2=POSITIVE)),
                      gearbox=gearbox, motor=draw(st.builds(Motor, R=POSITIVE, L=POSITIVE)),
                      model=draw(st.sampled_from(["rigid", "two_mass", "three_mass"])))


@settings(max_examples=100, deadline=None)
@given(drive_models())
def test_drive_model_and_its_parts_round_trip_through_json(model):
    assert DriveModel.from_dict(_json(model)) == model
    assert friction_from_dict(_json(model.friction)) == model.friction
