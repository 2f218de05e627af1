"""The one JSON converter of jointlab, and the typed round trip of result objects.

Holds :func:`plain` (python/numpy values and result objects to JSON-plain values), its inverse
:func:`decode` (JSON-plain values back to the type an annotation names), the :class:`Record`
mixin that gives a frozen dataclass ``to_dict()``/``from_dict()`` from its field annotations, and
:class:`Artifact`, a record written as one versioned JSON file. It imports only the standard
library, numpy and :mod:`sysid.errors`, so every package may import it.

The rule for numbers that JSON cannot hold (docs/interface.md, "Numbers in the artifacts"):

* ``inf`` and ``-inf`` are written as the strings ``"inf"`` and ``"-inf"``;
* NaN is written as ``null``; a ``float`` field reads ``null`` back as NaN, a ``float | None``
  field reads it back as ``None`` (so such a field uses ``None``, never NaN, for "not known");
* complex numbers are written as ``[re, im]``; numpy scalars and arrays as python numbers and
  lists; tuples as lists.

The round trip ``X.from_dict(x.to_dict()) == x`` holds for every :class:`Record` whose fields are
built from ``bool``, ``int``, ``float``, ``complex``, ``str``, ``None``, tuples, lists, dicts with
string keys, ``Literal`` values and other records (tests/test_serial.py checks it for every record
type of the four packages with hypothesis). numpy arrays are not record fields: a dataclass holding
an array has no working ``==``; such data are tuples of floats.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import PurePath
from typing import Any, ClassVar, TypeVar

import numpy as np

from sysid.errors import ArtifactError

__all__ = ["plain", "decode", "number", "dumps", "Record", "Artifact"]

_INF = {"inf": math.inf, "-inf": -math.inf}


def plain(value: Any) -> Any:
    """JSON-plain copy of ``value`` under the module's rule for inf, NaN and complex numbers.

    Objects with a ``to_dict()`` method are converted with it; other dataclasses field by field.
    """
    # fast paths for the bulk of an artifact (finite floats, lists of them): the same values
    # as the general branches below, without their chain of isinstance tests
    kind = type(value)
    if kind is float and math.isfinite(value):
        return value
    if kind is tuple or kind is list:
        return [v if type(v) is float and math.isfinite(v) else plain(v) for v in value]
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    if isinstance(value, complex | np.complexfloating):
        return [plain(float(value.real)), plain(float(value.imag))]
    if isinstance(value, enum.Enum):
        return plain(value.value)
    if isinstance(value, PurePath):
        return str(value)
    if hasattr(value, "to_dict"):
        return plain(value.to_dict())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, list | tuple | set | frozenset):
        return [plain(v) for v in value]
    raise TypeError(f"cannot convert {type(value).__name__} to JSON")


def dumps(value: Any) -> str:
    """``json.dumps(value, indent=2, allow_nan=False)``, the same characters, for what
    :func:`plain` returns: the standard library writes an indented document in pure Python,
    one generator step per number (the default run's identified.json and design.json hold
    ~10^5 of them); here a list of finite floats is one join of their ``repr``. Anything else
    (a non-finite float, a non-string key, a type JSON does not have) is left to
    ``json.dumps``, which then writes it or raises as always."""
    out: list[str] = []
    try:
        _dump(value, "\n", out)
    except _NotPlain:
        return json.dumps(value, indent=2, allow_nan=False)
    return "".join(out)


class _NotPlain(Exception):
    """A value :func:`dumps` leaves to ``json.dumps``."""


def _dump(v: Any, nl: str, out: list[str]) -> None:
    """``v`` at the indentation ``nl`` (a newline and the current indent) into ``out``."""
    t = type(v)
    if t is str:
        out.append(json.encoder.encode_basestring_ascii(v))
    elif t is float:
        if not math.isfinite(v):
            raise _NotPlain
        out.append(float.__repr__(v))
    elif v is None:
        out.append("null")
    elif v is True:
        out.append("true")
    elif v is False:
        out.append("false")
    elif t is int:
        out.append(int.__repr__(v))
    elif t is list or t is tuple:
        if not v:
            out.append("[]")
            return
        inner = nl + "  "
        kinds = set(map(type, v))
        if kinds == {float} and all(map(math.isfinite, v)):
            out.append("[" + inner + ("," + inner).join(map(float.__repr__, v)) + nl + "]")
            return
        if kinds <= {float, type(None)} and all(x is None or math.isfinite(x) for x in v):
            out.append("[" + inner + ("," + inner).join(
                "null" if x is None else float.__repr__(x) for x in v) + nl + "]")
            return
        out.append("[")
        for i, x in enumerate(v):
            out.append(inner if i == 0 else "," + inner)
            _dump(x, inner, out)
        out.append(nl + "]")
    elif t is dict:
        if not v:
            out.append("{}")
            return
        inner = nl + "  "
        out.append("{")
        for i, (k, x) in enumerate(v.items()):
            if type(k) is not str:
                raise _NotPlain
            out.append((inner if i == 0 else "," + inner)
                       + json.encoder.encode_basestring_ascii(k) + ": ")
            _dump(x, inner, out)
        out.append(nl + "}")
    else:
        raise _NotPlain


def number(value: Any, *, what: str = "value") -> float:
    """A float from its JSON-plain form (``"inf"``, ``"-inf"``, ``null`` → NaN, a number)."""
    if value is None:
        return math.nan
    if isinstance(value, str) and value in _INF:
        return _INF[value]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ArtifactError(f"{what}: expected a number, got {value!r}"[:200])
    return float(value)


T = TypeVar("T")


def decode(tp: Any, data: Any, *, what: str = "value") -> Any:
    """``data`` (JSON-plain) read back as the type ``tp`` names (an annotation)."""
    if tp is Any or tp is object:
        return data
    if tp is float:   # the bulk of an artifact: before the typing introspection below
        return data if type(data) is float else number(data, what=what)
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Union or origin is types.UnionType:
        if data is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:   # Optional[X]: X's own error says what is wrong
            return decode(options[0], data, what=what)
        errors = []
        for a in options:
            try:
                return decode(a, data, what=what)
            except (ArtifactError, TypeError, ValueError, KeyError) as exc:
                errors.append(str(exc))
        raise ArtifactError(f"{what}: {data!r} fits none of {tp}"[:300])
    if origin is typing.Literal:
        if data not in args:
            raise ArtifactError(f"{what}: {data!r} is not one of {args}")
        return data
    if tp is type(None):
        if data is not None:
            raise ArtifactError(f"{what}: expected null, got {data!r}"[:200])
        return None
    if tp is float:
        return number(data, what=what)
    if tp is complex:
        if not (isinstance(data, list) and len(data) == 2):
            raise ArtifactError(f"{what}: a complex number is [re, im], got {data!r}"[:200])
        return complex(number(data[0], what=what), number(data[1], what=what))
    if tp is bool:
        if not isinstance(data, bool):
            raise ArtifactError(f"{what}: expected true/false, got {data!r}"[:200])
        return data
    if tp is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise ArtifactError(f"{what}: expected an integer, got {data!r}"[:200])
        return data
    if tp is str:
        if not isinstance(data, str):
            raise ArtifactError(f"{what}: expected a string, got {data!r}"[:200])
        return data
    if origin in (tuple, list, Sequence) or tp in (tuple, list, Sequence):
        if not isinstance(data, list):
            raise ArtifactError(f"{what}: expected a list, got {type(data).__name__}")
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            if args[0] is float:   # a curve: the element's name only for an error message
                return tuple(v if type(v) is float else number(v, what=f"{what}[{i}]")
                             for i, v in enumerate(data))
            return tuple(decode(args[0], v, what=f"{what}[{i}]") for i, v in enumerate(data))
        if origin is tuple and args:
            if len(args) != len(data):
                raise ArtifactError(f"{what}: expected {len(args)} items, got {len(data)}")
            return tuple(decode(a, v, what=f"{what}[{i}]")
                         for i, (a, v) in enumerate(zip(args, data, strict=True)))
        item = args[0] if args else Any
        seq = [decode(item, v, what=f"{what}[{i}]") for i, v in enumerate(data)]
        return tuple(seq) if (origin is tuple or tp is tuple) else seq
    if origin in (dict, Mapping) or tp in (dict, Mapping):
        if not isinstance(data, dict):
            raise ArtifactError(f"{what}: expected an object, got {type(data).__name__}")
        vt = args[1] if len(args) == 2 else Any
        return {k: decode(vt, v, what=f"{what}.{k}") for k, v in data.items()}
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return tp(data)
    if isinstance(tp, type) and hasattr(tp, "from_dict"):
        if not isinstance(data, dict):
            raise ArtifactError(f"{what}: expected an object for {tp.__name__}, got "
                                f"{type(data).__name__}")
        return tp.from_dict(data)
    raise TypeError(f"{what}: cannot decode into {tp!r}")


def _hints(cls: type) -> dict[str, Any]:
    cached = cls.__dict__.get("_serial_hints")
    if cached is None:
        cached = typing.get_type_hints(cls)
        cls._serial_hints = cached  # type: ignore[attr-defined]
    return cached


class Record:
    """Mixin for frozen dataclasses: ``to_dict()`` and ``from_dict()`` from the field annotations.

    ``to_dict`` writes every init field under its name (JSON-plain, :func:`plain`); a subclass
    may add derived, read-only keys by overriding it and calling ``super().to_dict()``;
    ``from_dict`` ignores exactly those keys (``_derived_keys``) and rejects any other unknown key.
    """

    _derived_keys: ClassVar[frozenset[str]] = frozenset()

    def to_dict(self) -> dict[str, Any]:
        return {f.name: plain(getattr(self, f.name))
                for f in dataclasses.fields(self) if f.init}  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls: type[T], data: Mapping[str, Any]) -> T:
        if not isinstance(data, Mapping):
            raise ArtifactError(f"{cls.__name__}: expected an object, got {type(data).__name__}")
        hints = _hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
        unknown = set(data) - set(fields) - set(cls._derived_keys)  # type: ignore[attr-defined]
        if unknown:
            raise ArtifactError(f"{cls.__name__}: unknown key(s) {', '.join(sorted(unknown))}")
        kwargs = {}
        for name, f in fields.items():
            if name not in data:
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                    raise ArtifactError(f"{cls.__name__}: missing key {name!r}")
                continue
            kwargs[name] = decode(hints[name], data[name], what=f"{cls.__name__}.{name}")
        return cls(**kwargs)


class Artifact(Record):
    """A record written as one JSON file, with its name and format version in it.

    ``ARTIFACT`` is the file's kind (``"identified"``, ``"design"``, ...); ``VERSION`` its format
    version, raised whenever a field changes. Reading a file of another version, or of another
    kind, is a clear :class:`ArtifactError` that says how to remake it.
    """

    ARTIFACT: ClassVar[str] = ""
    VERSION: ClassVar[int] = 1

    def to_dict(self) -> dict[str, Any]:
        out = {"artifact": self.ARTIFACT, "version": self.VERSION, **super().to_dict()}
        run_id = getattr(self, "_run_id", None)
        return out if run_id is None else {**out, "run_id": run_id}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]):
        if not isinstance(data, Mapping):
            raise ArtifactError(f"{cls.ARTIFACT}.json: expected a JSON object")
        kind, version = data.get("artifact"), data.get("version")
        if kind != cls.ARTIFACT:
            raise ArtifactError(f"this file is not a jointlab {cls.ARTIFACT}.json (its artifact "
                                f"field is {kind!r}); give the {cls.ARTIFACT}.json that "
                                "jointlab wrote")
        if version != cls.VERSION:
            age = "an older" if isinstance(version, int) and version < cls.VERSION else "a newer"
            raise ArtifactError(
                f"{cls.ARTIFACT}.json has format version {version!r}, {age} format than this "
                f"jointlab reads (version {cls.VERSION}); remake it with this jointlab "
                "(jointlab run) or use the jointlab that wrote it")
        run_id = data.get("run_id")
        if run_id is not None and not isinstance(run_id, str):
            raise ArtifactError(f"{cls.ARTIFACT}.json: run_id is {run_id!r}, expected the "
                                "run's id (a string); regenerate it")
        # run_id: which run wrote it (jointlab.artifacts; absent in files of a single verb),
        # kept beside the fields (no part of the record's value) and written back by to_dict
        body = {k: v for k, v in data.items() if k not in ("artifact", "version", "run_id")}
        obj = super().from_dict.__func__(cls, body)  # type: ignore[attr-defined]
        if run_id is not None:
            object.__setattr__(obj, "_run_id", run_id)
        return obj
