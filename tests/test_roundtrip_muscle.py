"""muscle.json is typed: ``from_dict(to_dict(x)) == x`` for every result record of
design/muscle and design/bio (hypothesis, through JSON text), and the muscle.json of a real
default run reads back into a MuscleArtifact that writes the identical JSON."""

from __future__ import annotations

import dataclasses
import importlib
import json
import pkgutil
import types
import typing
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import design.bio
import design.muscle
from design.bio.artifact import MuscleArtifact
from sysid.serial import Record

#: floats of the records: any finite value or ±inf (NaN is not ==-comparable)
FLOATS = st.floats(allow_nan=False, allow_infinity=True)
#: what a ``dict[str, Any]`` field holds (another package's own JSON form): JSON values
JSON_VALUES = st.none() | st.booleans() | st.integers(-1000, 1000) | st.text(max_size=5) | \
    st.floats(allow_nan=False, allow_infinity=False)
SMALL = {"max_size": 3}


def record_types() -> list[type]:
    """Every Record subclass defined in design.muscle and design.bio."""
    found = {}
    for pkg in (design.muscle, design.bio):
        for info in pkgutil.iter_modules(pkg.__path__, pkg.__name__ + "."):
            mod = importlib.import_module(info.name)
            for obj in vars(mod).values():
                if isinstance(obj, type) and issubclass(obj, Record) and \
                        dataclasses.is_dataclass(obj) and obj.__module__ == mod.__name__:
                    found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return [found[k] for k in sorted(found)]


def positive(lo: float = 1e-3, hi: float = 1e3):
    return st.floats(min_value=lo, max_value=hi)


def _overrides() -> dict[type, st.SearchStrategy]:
    """Records whose constructors validate their fields: valid values only."""
    from design.bio.controller import BioGains
    from design.muscle.curves import QuadraticCurve
    from design.muscle.model import Muscle, MuscleSet

    muscle = st.builds(Muscle, side=st.sampled_from((1, -1)), L_off=FLOATS, w_L0=positive(),
                       F_max=FLOATS, K_p=FLOATS, V_max=positive(), N_n=FLOATS, K_v=FLOATS,
                       curve=st.deferred(lambda: strategy(typing.get_type_hints(Muscle)["curve"])),
                       name=st.text(max_size=5))
    gains = {f.name: positive(0.0, 1e3) for f in dataclasses.fields(BioGains)
             if f.name != "inhibition"}
    return {
        BioGains: st.builds(BioGains, inhibition=st.sampled_from(("spindle", "error")),
                            **gains),
        Muscle: muscle,
        MuscleSet: st.builds(MuscleSet, muscles=st.lists(muscle, min_size=1, max_size=2).map(
            tuple), r=positive(), J=FLOATS, M=FLOATS, l=FLOATS, g=FLOATS),
        QuadraticCurve: st.just(QuadraticCurve()),
    }


_CACHE: dict[Any, st.SearchStrategy] = {}
_OVERRIDES: dict[type, st.SearchStrategy] = {}


def strategy(tp) -> st.SearchStrategy:
    """A hypothesis strategy for the (resolved) annotation ``tp``."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return JSON_VALUES
    if origin is typing.Union or origin is types.UnionType:
        return st.one_of(*(st.none() if a is type(None) else strategy(a) for a in args))
    if origin is typing.Literal:
        return st.sampled_from(args)
    if tp is float:
        return FLOATS
    if tp is int:
        return st.integers(-10**6, 10**6)
    if tp is bool:
        return st.booleans()
    if tp is str:
        return st.text(max_size=8)
    if tp is complex:
        return st.complex_numbers(allow_nan=False, max_magnitude=1e300)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return st.lists(strategy(args[0]), **SMALL).map(tuple)
        return st.tuples(*(strategy(a) for a in args))
    if origin is dict:
        return st.dictionaries(st.text(max_size=6), strategy(args[1]), **SMALL)
    if isinstance(tp, type) and issubclass(tp, Record):
        return record_strategy(tp)
    raise TypeError(f"no strategy for {tp!r}")


def record_strategy(cls: type) -> st.SearchStrategy:
    if cls in _CACHE:
        return _CACHE[cls]
    if not _OVERRIDES:
        _OVERRIDES.update(_overrides())
    over = _OVERRIDES
    if cls in over:
        _CACHE[cls] = over[cls]
        return over[cls]
    hints = typing.get_type_hints(cls)
    fields = {f.name: st.deferred(lambda h=hints[f.name]: strategy(h))
              for f in dataclasses.fields(cls) if f.init}
    _CACHE[cls] = st.builds(cls, **fields)
    return _CACHE[cls]


TYPES = record_types()


def test_every_result_type_of_the_slice_is_covered():
    """The muscle.json type and the records it is made of are all in the property test."""
    names = {t.__name__ for t in TYPES}
    assert {"MuscleArtifact", "MuscleAnalysis", "BioAnalysis", "KnotFit", "NodePrediction",
            "OptimalSetup", "StartResult", "StiffnessGrid", "ControlRun", "StrategySurfaces",
            "DriveRun", "Fig49Result", "StabilityAnalysis", "ImpedanceComparison", "Claim",
            "Series", "NotReproduced", "MuscleConfig", "BioConfig"} <= names


@pytest.mark.parametrize("cls", TYPES, ids=lambda c: c.__name__)
@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.filter_too_much])
@given(data=st.data())
def test_from_dict_of_to_dict_is_the_object(cls, data):
    x = data.draw(record_strategy(cls))
    text = json.dumps(x.to_dict(), allow_nan=False)
    back = cls.from_dict(json.loads(text))
    assert back == x
    assert json.dumps(back.to_dict(), allow_nan=False) == text


def test_reading_another_artifact_or_version_is_a_clear_error():
    from sysid.errors import ArtifactError

    with pytest.raises(ArtifactError, match="not a jointlab muscle.json"):
        MuscleArtifact.from_dict({"artifact": "design", "version": 1})
    with pytest.raises(ArtifactError, match="newer format"):
        MuscleArtifact.from_dict({"artifact": "muscle", "version": 99})


@pytest.mark.slow
def test_real_default_muscle_json_reads_back_and_writes_identical_json(tmp_path, monkeypatch):
    """jointlab muscle with the packaged muscle file: the artifact it writes is a
    MuscleArtifact whose to_dict gives the same file byte for byte."""
    from jointlab import runner
    from jointlab.artifacts import write_json

    monkeypatch.setenv("JOINTLAB_CACHE", "off")
    (tmp_path / "a").mkdir()
    path = runner.muscle(None, out=tmp_path / "a")
    art = MuscleArtifact.from_dict(json.loads(path.read_text(encoding="utf-8")))
    again = write_json(tmp_path / "b.json", art)
    assert again.read_bytes() == path.read_bytes()
    # the acceptance numbers are the objects' fields
    assert art.muscle.node_table_2_4.alpha == pytest.approx(0.05, abs=1e-12)
    assert art.bio.stability.a2_low == pytest.approx(0.21, abs=0.03)
