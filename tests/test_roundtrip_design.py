"""``X.from_dict(x.to_dict()) == x`` for every result record of the drive's loop design and
verdicts (docs/interface.md, "Numbers in the artifacts"), through JSON text: hypothesis builds
each type from its field annotations (floats without NaN, inf allowed); and the design.json and
checks.json of a real default run read back into their objects and write the identical JSON."""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Mapping, Sequence

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from design.drive import (
    artifacts,
    impedance,
    loopresult,
    passivity,
    plant,
    position,
    realisation,
    responses,
    rigid,
    rootlocus,
    routh,
    routh_region,
    speccheck,
    specs,
    stability,
    stepmetrics,
    tune_artifact,
)
from design.drive.robust import artifact as robust_artifact
from design.drive.robust import uncertainty
from sysid.errors import WorkbenchError
from sysid.serial import Record

MODULES = (artifacts, impedance, loopresult, passivity, plant, position, realisation, responses,
           rigid, rootlocus, routh, routh_region, speccheck, specs, stability, stepmetrics,
           uncertainty, robust_artifact, tune_artifact)

#: every Record defined in the loop-design modules (found, not listed: a new one is covered)
RECORDS = sorted({obj for m in MODULES for obj in vars(m).values()
                  if isinstance(obj, type) and issubclass(obj, Record) and obj.__module__ ==
                  m.__name__ and dataclasses.is_dataclass(obj)}, key=lambda c: c.__name__)

_JSON_LEAF = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                       st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=4))
# a string that reads back as a number under the inf rule is not a label anyone writes
_TEXT = st.text(max_size=6).filter(lambda s: s not in ("inf", "-inf"))


def _strategy(tp):
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is typing.Any:
        return _JSON_LEAF
    if origin is typing.Union or origin is types.UnionType:
        return st.one_of(*(_strategy(a) for a in args))
    if origin is typing.Literal:
        return st.sampled_from(args)
    if tp is type(None):
        return st.none()
    if tp is float:
        return st.floats(allow_nan=False)
    if tp is complex:
        return st.complex_numbers(allow_nan=False)
    if tp is bool:
        return st.booleans()
    if tp is int:
        return st.integers(-10**6, 10**6)
    if tp is str:
        return _TEXT
    if origin in (tuple, Sequence):
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            return st.tuples(*(_strategy(a) for a in args))
        return st.lists(_strategy(args[0]), max_size=3).map(tuple)
    if origin in (dict, Mapping):
        return st.dictionaries(_TEXT, _strategy(args[1]), max_size=2)
    if isinstance(tp, type) and issubclass(tp, Record):
        return _record(tp)
    raise TypeError(f"no strategy for {tp!r}")


_POSITIVE = st.floats(min_value=1e-9, max_value=1e9)
_ANGLE = st.floats(min_value=1.0, max_value=89.0)
#: fields whose type admits values the record's own validation rejects: valid values only
OVERRIDES = {
    (plant.PlantOptions, "actuation"): st.sampled_from(plant.ACTUATIONS),
    (plant.PlantOptions, "J_extra"): st.floats(min_value=0.0, max_value=1e3),
    (plant.PIGains, "k"): st.floats(min_value=0.0, max_value=1e6),
    (plant.PIGains, "i"): st.floats(min_value=0.0, max_value=1e6),
    (plant.PDGains, "k_p"): st.floats(min_value=0.0, max_value=1e6),
    (plant.PDGains, "d_p"): st.floats(min_value=0.0, max_value=1e6),
    (rigid.RigidAxis, "inertia"): _POSITIVE,
    (rigid.RigidAxis, "viscous"): st.floats(min_value=0.0, max_value=1e6),
    (rigid.RigidAxis, "coulomb"): st.floats(min_value=0.0, max_value=1e6),
    (rigid.RigidAxis, "motion"): st.sampled_from(sorted(rigid.UNITS)),
    (rigid.RigidSpec, "sample_time_s"): _POSITIVE,
    (rigid.RigidSpec, "speed_phase_margin_deg"): _ANGLE,
    (rigid.RigidSpec, "position_phase_margin_deg"): _ANGLE,
    (rigid.RigidSpec, "speed_zero_ratio"): st.floats(min_value=1.5, max_value=100.0),
}


@st.composite
def _build(draw, cls):
    hints = typing.get_type_hints(cls)
    kw = {f.name: draw(OVERRIDES[cls, f.name] if (cls, f.name) in OVERRIDES
                       else _strategy(hints[f.name]))
          for f in dataclasses.fields(cls) if f.init}
    try:
        return cls(**kw)
    except WorkbenchError:   # a value the type's own validation rejects (e.g. a gain < 0)
        return None


_CACHE: dict[type, st.SearchStrategy] = {}


def _record(cls):
    if cls not in _CACHE:
        _CACHE[cls] = st.deferred(lambda: _build(cls).filter(lambda x: x is not None))
    return _CACHE[cls]


def test_every_record_type_is_found():
    names = {c.__name__ for c in RECORDS}
    assert {"LoopVerdict", "LoopResult", "PositionResult", "DesignArtifact", "ChecksArtifact",
            "RouthTable", "StabilityRegion", "RootLocus", "ImpedanceResult", "RigidDesign",
            "SpecCheck", "CheckRow", "StateSpaceData", "PassivityResult", "RobustArtifact",
            "RobustMetric", "BodeBand", "RouthBand", "MonteCarloRun", "Uncertainty"} <= names


#: records whose generated instances take 1.5-10 s of CPU to build and round-trip (issue 23)
SLOW_RECORDS = {"DesignArtifact", "LoopDesign", "LoopResult", "RigidDesign", "RobustArtifact",
                "TorqueReport"}


@pytest.mark.parametrize("cls", [pytest.param(c, marks=pytest.mark.slow)
                                 if c.__name__ in SLOW_RECORDS else c for c in RECORDS],
                         ids=lambda c: c.__name__)
def test_round_trip_through_json(cls):
    @settings(max_examples=25, deadline=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                     HealthCheck.data_too_large, HealthCheck.large_base_example])
    @given(_record(cls))
    def check(x):
        text = json.dumps(x.to_dict(), allow_nan=False)
        y = cls.from_dict(json.loads(text))
        assert y == x
        assert json.dumps(y.to_dict(), allow_nan=False) == text

    check()


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """design.json and checks.json of ``jointlab run`` on the default project."""
    from jointlab.cli import main

    out = tmp_path_factory.mktemp("run")
    code = main(["run", "--out", str(out)])
    assert code in (0, 1)
    return out


@pytest.mark.slow  # fixture default_run: a whole jointlab run, ~70 s CPU (issue 23)
@pytest.mark.parametrize(("name", "cls"), [("design.json", artifacts.DesignArtifact),
                                           ("checks.json", artifacts.ChecksArtifact)])
def test_real_artifacts_read_back_and_write_identical_json(default_run, name, cls):
    from jointlab.artifacts import write_json

    text = (default_run / name).read_text()
    obj = cls.from_dict(json.loads(text))
    again = write_json(default_run / f"again_{name}", obj)   # as the pipeline writes it
    assert again.read_text() == text
    assert cls.from_dict(json.loads(again.read_text())) == obj


@pytest.mark.slow  # fixture default_run: a whole jointlab run, ~70 s CPU (issue 23)
def test_a_run_names_the_identified_json_where_it_ends_up(default_run):
    """``jointlab run`` stages its artifacts in a temporary folder that becomes ``--out``;
    design.json and checks.json name the identified.json in ``--out`` (they named the staging
    folder, which no longer exists after the run)."""
    expected = str(default_run / "identified.json")
    for name in ("design.json", "checks.json"):
        assert json.loads((default_run / name).read_text())["identified_from"] == expected, name
    assert (default_run / "identified.json").is_file()
