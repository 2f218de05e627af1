"""Validation helpers and the JSON round trip shared by the drive model's parts.

Holds :func:`check_positive`, :func:`check_finite` (a number or a :class:`ProjectError` naming
the parameter) and :class:`Part`, the mixin that gives a flat frozen dataclass of floats with a
``type`` tag its ``to_dict()``/``from_dict()``. Used by :mod:`sysid.models` (ECM, gearbox, motor)
and :mod:`sysid.friction_models`. Imports only the standard library and :mod:`sysid.errors`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any, ClassVar

from sysid.errors import ArtifactError, ProjectError

__all__ = ["Part", "check_positive", "check_finite"]


def check_positive(owner: str, name: str, value: Any, *, allow_zero: bool = False) -> float:
    """Return ``value`` as float or raise ProjectError naming the parameter."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ProjectError(f"{owner}: parameter {name!r} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        need = "non-negative" if allow_zero else "positive"
        raise ProjectError(f"{owner}: parameter {name!r} must be finite and {need}, got {v!r}; "
                           f"check the [drive] table or identified.json")
    return v


def check_finite(owner: str, name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ProjectError(f"{owner}: parameter {name!r} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ProjectError(f"{owner}: parameter {name!r} must be finite, got {v!r}")
    return v


def _params_from_dict(cls: type, data: Mapping[str, Any], *, tag: str | None) -> dict[str, Any]:
    """Check keys of a part's dict (``type`` tag plus its parameter fields) and return kwargs."""
    if not isinstance(data, Mapping):
        raise ArtifactError(f"{cls.__name__}: expected a JSON object, got {type(data).__name__}")
    names = [f.name for f in fields(cls)]
    allowed = set(names) | ({"type"} if tag is not None else set())
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ArtifactError(f"{cls.__name__}: unknown key(s) {unknown}; allowed keys are "
                            f"{sorted(allowed)}")
    if tag is not None and data.get("type", tag) != tag:
        raise ArtifactError(f"{cls.__name__}: 'type' must be {tag!r}, got {data['type']!r}")
    return {k: data[k] for k in names if k in data}


class Part:
    """Mixin: JSON round trip of a flat dataclass of floats with an optional ``type`` tag."""

    kind: ClassVar[str | None] = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.kind} if self.kind is not None else {}
        for f in fields(self):  # type: ignore[arg-type]
            out[f.name] = float(getattr(self, f.name))
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]):
        return cls(**_params_from_dict(cls, data, tag=cls.kind))
