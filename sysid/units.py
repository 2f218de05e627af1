"""The one units module of jointlab: unit strings are parsed by pint, not a hand table.

Every canonical signal has an SI unit (INTERFACE.md, "Canonical log signals"). A user's unit
string is converted to it with :func:`scale_to_si`, which checks the dimension first, so a speed
declared in ``N*m`` is an error instead of a silently wrong number.
"""

from __future__ import annotations

import functools
import math

import pint

from sysid.errors import UnitError

_UREG = pint.UnitRegistry()
# Duty cycle and other ratios: "1", "%", "percent" are all dimensionless.
_UREG.define("fraction = [] = frac")


@functools.cache
def parse(unit: str) -> pint.Unit:
    """Parse a unit string ("rpm", "mN*m", "deg", "ms", "mN·m") into a pint unit."""
    text = unit.strip().replace("·", "*").replace("⋅", "*").replace("²", "**2").replace("³", "**3")
    if text in ("", "1", "-"):
        return _UREG.dimensionless
    try:
        return _UREG.parse_units(text)
    except Exception as exc:  # noqa: BLE001 - pint's parser also fails with AssertionError,
        # KeyError, RecursionError ... on malformed text: every one is a bad unit string
        raise UnitError(f"unit {unit!r} is not a unit pint understands ({exc}); "
                        "write it like 'rpm', 'deg', 'mN*m', 'ms' or 'A'") from None


def scale_to_si(unit: str, si_unit: str, *, what: str = "value") -> float:
    """Factor that converts a quantity in ``unit`` to ``si_unit``; raises on a dimension mismatch.

    Only multiplicative units are accepted (no offsets such as degC): every log signal here is a
    linear quantity.
    """
    src = parse(unit)
    dst = parse(si_unit)
    try:
        return _factor(src, dst, unit, si_unit, what)
    except UnitError:
        raise
    except Exception as exc:  # noqa: BLE001 - overflow or a pint failure on an odd unit
        raise UnitError(f"{what}: unit {unit!r} cannot be converted to {si_unit!r} "
                        f"({type(exc).__name__}); write a plain unit like 'rpm' or 'mN*m'"
                        ) from None


def _factor(src, dst, unit: str, si_unit: str, what: str) -> float:
    # Angles are dimensionless in pint's SI: rad and 1 share a dimension, which would let
    # "rad" stand for a duty cycle. pint's root units keep the radian, so compare its power too.
    if _angle_power(src) != _angle_power(dst):
        raise UnitError(f"{what}: unit {unit!r} has dimension {_dim_text(src)}, "
                        f"expected a unit convertible to {si_unit!r} ({_dim_text(dst)})")
    try:
        factor = (1.0 * src).to(dst).magnitude
    except pint.errors.DimensionalityError:
        raise UnitError(f"{what}: unit {unit!r} has dimension {_dim_text(src)}, "
                        f"expected a unit convertible to {si_unit!r} ({_dim_text(dst)})") from None
    if not math.isfinite(factor) or factor == 0.0:
        raise UnitError(f"{what}: unit {unit!r} gives a conversion factor {factor}")
    return float(factor)


def _angle_power(unit: pint.Unit) -> float:
    return float((1.0 * unit).to_root_units()._units.get("radian", 0))


def _dim_text(unit: pint.Unit) -> str:
    text = str((1.0 * unit).dimensionality)
    power = _angle_power(unit)
    if power:
        angle = "[angle]" if power == 1 else f"[angle]^{power:g}"
        text = angle if text == "dimensionless" else f"{angle} * {text}"
    return text


def format_unit(unit: str) -> str:
    """A unit string in the short form used in reports ("N·m·s/rad")."""
    return unit.replace("*", "·")
