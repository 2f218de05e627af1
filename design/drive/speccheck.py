"""One specification check of a loop: what is required, what is achieved, pass or fail and why.

Holds :class:`SpecCheck` (the row of design.json, checks.json and the JUnit report) and
:func:`check_spec`. May import numpy and :mod:`sysid`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from sysid.errors import DataError
from sysid.serial import Record

#: what a spec requires or achieves: a bound, a (lo, hi) range, a flag; None when undefined
SpecValue = bool | float | tuple[float, float] | None


@dataclass(frozen=True)
class SpecCheck(Record):
    """One specification check: ``passed`` (``"pass"`` in JSON) and why (``note``)."""

    name: str
    kind: Literal["max", "min", "range", "equal"]
    required: SpecValue
    achieved: SpecValue
    passed: bool
    unit: str
    note: str

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        # the JSON key is "pass" (checks.json, the JUnit rows); the field cannot be named so
        return {k if k != "passed" else "pass": v for k, v in d.items()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SpecCheck:
        if not isinstance(data, Mapping) or "pass" not in data:
            return super().from_dict(data)
        return super().from_dict({k if k != "pass" else "passed": v for k, v in data.items()})


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def check_spec(name: str, *, required: Any, achieved: Any,
               kind: Literal["max", "min", "range", "equal"] = "max", unit: str = "",
               note: str = "") -> SpecCheck:
    """Check one spec: ``max`` (achieved <= required), ``min`` (achieved >= required),
    ``range`` (required = (lo, hi), lo <= achieved <= hi) or ``equal`` (e.g. ``stable``).

    An undefined achieved value (None or NaN) fails: a spec that cannot be evaluated is never
    reported as passed.
    """
    if kind not in ("max", "min", "range", "equal"):
        raise DataError(f"spec {name!r}: kind must be 'max', 'min', 'range' or 'equal', "
                        f"got {kind!r}")
    if kind == "range":
        if (not isinstance(required, (tuple, list)) or len(required) != 2
                or not all(_is_number(r) for r in required) or required[0] > required[1]):
            raise DataError(f"spec {name!r}: a range needs required = (lo, hi) with lo <= hi, "
                            f"got {required!r}")
        required = (float(required[0]), float(required[1]))
    elif kind in ("max", "min") and not _is_number(required):
        raise DataError(f"spec {name!r}: required must be a number for kind {kind!r}, "
                        f"got {required!r}")
    undefined = achieved is None or (_is_number(achieved) and math.isnan(float(achieved)))
    if undefined:
        passed = False
        note = note or "achieved value is undefined"
    elif kind == "equal":
        passed = bool(achieved == required)
    elif not _is_number(achieved):
        raise DataError(f"spec {name!r}: achieved must be a number, got {achieved!r}")
    elif kind == "max":
        passed = float(achieved) <= float(required)
    elif kind == "min":
        passed = float(achieved) >= float(required)
    else:
        passed = required[0] <= float(achieved) <= required[1]
    if _is_number(achieved):
        achieved = float(achieved)
    if _is_number(required):
        required = float(required)
    return SpecCheck(name=name, kind=kind, required=required, achieved=achieved,
                     passed=bool(passed), unit=unit, note=note)
