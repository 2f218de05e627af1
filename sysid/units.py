"""The one units module of jointlab: unit strings are parsed by pint, not by a hand-written parser.

Every canonical signal has an SI unit (docs/interface.md, "Canonical log signals"). A user's unit
string is converted to it with :func:`scale_to_si`, which checks the dimension first, so a speed
declared in ``N*m`` is an error instead of a silently wrong number.

pint knows most spellings engineers write (``rpm``, ``deg``, ``mrad``, ``mA``, ``ms``, ``us``,
``N*m``, ``N.m``, ``%``). The registry below adds the few that drive logs and datasheets use and
pint does not: ``Nm`` with its prefixes (``mNm``, ``kNm``; pint alone reads ``Nm`` as
"number·metre"), ``Ncm``, ``Nmm``, ``RPM``, ``deg/s`` as ``degps``/``dps``, ``rev``, and encoder
``counts`` as a dimension of its own, turned into an angle by the experiment's
``counts_per_rev``. :data:`SPELLINGS`
is the table of docs/data.md; a test converts every row.

May import: pint, :mod:`sysid.errors` and the standard library.
"""

from __future__ import annotations

import difflib
import functools
import math
import re
from typing import TYPE_CHECKING

from sysid.errors import UnitError

if TYPE_CHECKING:
    import pint

#: one pint definition per line; names are case-sensitive as in pint (``nm`` is a nanometre)
DEFINITIONS = """
newton_meter = newton * meter = Nm
newton_centimeter = newton * centimeter = Ncm
newton_millimeter = newton * millimeter = Nmm
RPM = revolutions_per_minute
degree_per_second = degree / second = degps = dps
rev = turn
encoder_count = [encoder] = counts = cnt = cts = ticks = inc = increments = qc
"""

# "1/min" and "min^-1" are how drive datasheets write rpm (a speed, not a rate); "count" is pint's
# dimensionless count, so it is read as the encoder count it means in a log.
_PREPROCESSORS = (
    lambda s: re.sub(r"^\s*(1\s*/\s*min|min\s*(\^|\*\*)\s*-1|min⁻¹)\s*$", "rpm", s),
    lambda s: re.sub(r"\bcount\b", "counts", s),
    lambda s: s.replace("⋅", "*").replace("²", "**2").replace("³", "**3"),
)


@functools.cache
def _registry():
    """The unit registry (pint and its definitions: ≈ 0.45 s of CPU), built on the first unit
    that is not already the SI unit asked for (:func:`scale_to_si`): a run whose logs are all in
    SI does not pay for it."""
    import pint

    ureg = pint.UnitRegistry(preprocessors=list(_PREPROCESSORS))
    for line in DEFINITIONS.strip().splitlines():
        ureg.define(line)
    return ureg


def _errors():
    import pint

    return pint.errors

#: (spelling, meaning, SI unit, factor to SI) — the unit table of docs/data.md. ``counts`` rows
#: are given for counts_per_rev = 4096. Spellings a user may write; anything else pint parses
#: (``mN*m``, ``deg/ms``, ``krpm``) works too.
SPELLINGS: tuple[tuple[str, str, str, float], ...] = (
    ("s", "second", "s", 1.0),
    ("ms", "millisecond", "s", 1e-3),
    ("us", "microsecond (also `µs`)", "s", 1e-6),
    ("min", "minute", "s", 60.0),
    ("rad", "radian", "rad", 1.0),
    ("mrad", "milliradian", "rad", 1e-3),
    ("deg", "degree (also `degree`, `degrees`)", "rad", math.pi / 180),
    ("rev", "revolution (also `turn`)", "rad", 2 * math.pi),
    ("counts", "encoder counts, with counts_per_rev (here 4096; also `count`, `cnt`, `ticks`, "
     "`inc`, and `qc`, the EPOS quad counts)", "rad", 2 * math.pi / 4096),
    ("rad/s", "radian per second", "rad/s", 1.0),
    ("deg/s", "degree per second (also `degps`, `dps`)", "rad/s", math.pi / 180),
    ("rpm", "revolutions per minute (also `RPM`)", "rad/s", math.pi / 30),
    ("1/min", "revolutions per minute, the datasheet spelling (also `min^-1`)", "rad/s",
     math.pi / 30),
    ("rps", "revolutions per second", "rad/s", 2 * math.pi),
    ("counts/s", "encoder counts per second, with counts_per_rev (here 4096)", "rad/s",
     2 * math.pi / 4096),
    ("N*m", "newton metre (also `N.m`, `N·m`, `N m`)", "N*m", 1.0),
    ("Nm", "newton metre", "N*m", 1.0),
    ("mNm", "millinewton metre (also `mN*m`)", "N*m", 1e-3),
    ("kNm", "kilonewton metre", "N*m", 1e3),
    ("Ncm", "newton centimetre", "N*m", 1e-2),
    ("Nmm", "newton millimetre", "N*m", 1e-3),
    ("9.84e-5 N*m", "a scaled unit: here 1 % of a 9.84 mN·m nominal torque (EPOS torque in %)",
     "N*m", 9.84e-5),
    ("A", "ampere", "A", 1.0),
    ("mA", "milliampere", "A", 1e-3),
    ("V", "volt (no canonical signal is a voltage yet)", "V", 1.0),
    ("mV", "millivolt", "V", 1e-3),
    ("1", "ratio, duty cycle in [-1, 1] (also `-`)", "1", 1.0),
    ("%", "percent (also `percent`)", "1", 1e-2),
    ("m", "metre (linear axes)", "m", 1.0),
    ("mm", "millimetre", "m", 1e-3),
    ("um", "micrometre (also `µm`)", "m", 1e-6),
    ("m/s", "metre per second", "m/s", 1.0),
    ("mm/s", "millimetre per second", "m/s", 1e-3),
    ("N", "newton (force of a linear axis)", "N", 1.0),
    ("mN", "millinewton", "N", 1e-3),
    ("kN", "kilonewton", "N", 1e3),
)

_EXAMPLES = "write it like 'rpm', 'deg', 'mNm', 'mN*m', 'deg/s', 'ms' or 'A' (docs/data.md, Units)"


@functools.cache
def parse(unit: str) -> pint.Unit:
    """Parse a unit string ("rpm", "mNm", "deg", "ms", "mN·m") into a pint unit."""
    return quantity(unit).units


@functools.cache
def quantity(unit: str) -> pint.Quantity:
    """A unit string as a pint quantity: 1 of a unit ("rpm"), or a scaled unit ("9.84e-5 N*m").

    A scaled unit is what a log in "% of nominal torque" needs: one count of such a column is
    9.84e-5 N·m for a 9.84 mN·m motor. Every failure of pint's parser (it raises AssertionError or
    a tokenizer error on strings such as ``"m**"`` or ``"("``) becomes a UnitError that lists
    close spellings.
    """
    if not isinstance(unit, str):
        raise UnitError(f"unit {unit!r} must be a string such as 'rpm' or 'deg'")
    text = unit.strip()
    ureg = _registry()
    if text in ("", "1", "-"):
        return 1.0 * ureg.dimensionless
    try:
        return 1.0 * ureg.parse_units(text)
    except ValueError as exc:
        if "scaling factor" not in str(exc):
            raise UnitError(f"unit {unit!r} is not a unit expression pint can read"
                            f"{_close(text) or '; ' + _EXAMPLES}") from None
        return _scaled(unit, text)
    except _errors().UndefinedUnitError as exc:
        raise UnitError(f"unit {unit!r} is not a known unit ({_undefined(exc)} is not defined)"
                        f"{_close(text) or '; ' + _EXAMPLES}") from None
    except Exception:  # noqa: BLE001 - pint's parser raises AssertionError, TokenError, ...
        raise UnitError(f"unit {unit!r} is not a unit expression pint can read"
                        f"{_close(text) or '; ' + _EXAMPLES}") from None


def _scaled(unit: str, text: str) -> pint.Quantity:
    import pint

    try:
        q = _registry().parse_expression(text)
    except Exception:  # noqa: BLE001 - as in quantity()
        raise UnitError(f"unit {unit!r} is not a unit expression pint can read; "
                        f"{_EXAMPLES}") from None
    q = q if isinstance(q, pint.Quantity) else q * _registry().dimensionless
    magnitude = float(q.magnitude)
    if not (math.isfinite(magnitude) and magnitude > 0.0):
        raise UnitError(f"unit {unit!r} has the factor {magnitude:g}; a scaled unit needs a "
                        "factor > 0 (write '9.84e-5 N*m', not a negative or zero factor)")
    return q


def _undefined(exc: pint.errors.UndefinedUnitError) -> str:
    names = exc.unit_names if isinstance(exc.unit_names, list | tuple) else [exc.unit_names]
    return ", ".join(repr(n) for n in names)


def _close(text: str, *, si_unit: str | None = None) -> str:
    """'; did you mean 'rpm' or 'RPM'?' from the documented spellings (of the right dimension)."""
    pool = [s for s, _, si, _ in SPELLINGS if si_unit is None or si == si_unit]
    lowered = {s.lower(): s for s in pool}
    exact = [lowered[text.lower()]] if text.lower() in lowered and lowered[text.lower()] != text \
        else []
    near = [lowered[m] for m in difflib.get_close_matches(text.lower(), list(lowered), n=3,
                                                          cutoff=0.5)]
    matches = list(dict.fromkeys(exact + near))[:3]
    if not matches:
        return ""
    return "; did you mean " + " or ".join(repr(m) for m in matches) + "?"


def scale_to_si(unit: str, si_unit: str, *, what: str = "value",
                counts_per_rev: float | None = None) -> float:
    """Factor that converts a quantity in ``unit`` to ``si_unit``; raises on a dimension mismatch.

    Only multiplicative units are accepted (no offsets such as degC): every log signal here is a
    linear quantity. Encoder counts (``counts``, ``counts/s``) need ``counts_per_rev``.
    """
    if isinstance(unit, str) and unit.strip() == si_unit:
        return 1.0   # the SI unit itself (pint would say 1.0 too, after building its registry)
    src = quantity(unit)
    dst = parse(si_unit)
    power = src.dimensionality.get("[encoder]", 0)
    if power:
        if counts_per_rev is None:
            raise UnitError(f"{what}: unit {unit!r} is in encoder counts, which needs the "
                            "encoder's resolution: add counts_per_rev = <counts per revolution> "
                            "to the experiment")
        ureg = _registry()
        src = src * (ureg.turn / (counts_per_rev * ureg.encoder_count)) ** power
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
    mismatch = (f"{what}: unit {unit!r} has dimension {_dim_text(src)}, expected a unit "
                f"convertible to {si_unit!r} ({_dim_text(1.0 * dst)})"
                f"{_close(unit.strip(), si_unit=si_unit)}")
    if _angle_power(src) != _angle_power(1.0 * dst):
        raise UnitError(mismatch)
    try:
        factor = src.to(dst).magnitude
    except _errors().DimensionalityError:
        raise UnitError(mismatch) from None
    if not math.isfinite(factor) or factor == 0.0:
        raise UnitError(f"{what}: unit {unit!r} gives a conversion factor {factor}")
    return float(factor)


def _angle_power(q: pint.Quantity) -> float:
    return float(q.to_root_units()._units.get("radian", 0))


def _dim_text(q: pint.Quantity) -> str:
    text = str(q.dimensionality)
    power = _angle_power(q)
    if power:
        angle = "[angle]" if power == 1 else f"[angle]^{power:g}"
        text = angle if text == "dimensionless" else f"{angle} * {text}"
    return text


def format_unit(unit: str) -> str:
    """A unit string in the short form used in reports ("N·m·s/rad")."""
    return unit.replace("*", "·")


# --------------------------------------------------------------------------------------------
# unit hints in column names

#: lower-case name token -> (unit spelling, words for the message). Single letters (m, s, A, N,
#: V) are left out: in names such as theta_m or i_a they are not units.
HINT_TOKENS: dict[str, tuple[str, str]] = {
    **dict.fromkeys(("deg", "degree", "degrees"), ("deg", "degrees")),
    "rad": ("rad", "radians"),
    "mrad": ("mrad", "milliradians"),
    "urad": ("urad", "microradians"),
    **dict.fromkeys(("rev", "revs", "turns"), ("rev", "revolutions")),
    **dict.fromkeys(("counts", "count", "cnt", "cnts", "cts", "ticks", "inc", "incr", "qc"),
                    ("counts", "encoder counts")),
    "rpm": ("rpm", "revolutions per minute"),
    "rps": ("rps", "revolutions per second"),
    **dict.fromkeys(("degps", "dps", "degs"), ("deg/s", "degrees per second")),
    "radps": ("rad/s", "radians per second"),
    "nm": ("Nm", "newton metres"),
    "mnm": ("mNm", "millinewton metres"),
    "knm": ("kNm", "kilonewton metres"),
    "ncm": ("Ncm", "newton centimetres"),
    "nmm": ("Nmm", "newton millimetres"),
    "ma": ("mA", "milliamperes"),
    "ua": ("uA", "microamperes"),
    **dict.fromkeys(("amp", "amps", "ampere", "amperes"), ("A", "amperes")),
    "ms": ("ms", "milliseconds"),
    "us": ("us", "microseconds"),
    **dict.fromkeys(("sec", "secs", "seconds"), ("s", "seconds")),
    **dict.fromkeys(("pct", "percent"), ("%", "percent")),
    "mm": ("mm", "millimetres"),
    "um": ("um", "micrometres"),
    "cm": ("cm", "centimetres"),
    "mn": ("mN", "millinewtons"),
    "kn": ("kN", "kilonewtons"),
    "mv": ("mV", "millivolts"),
    "%": ("%", "percent"),
}
#: tokens that make "<token>_s" / "<token>_per_s" a speed
_PER_SECOND = ("deg", "rad", "mrad", "rev", "counts", "mm", "um")


_BRACKET = re.compile(r"[\[(]([^\[\]()]+)[\])]")
# what a unit in brackets looks like: it starts with a letter, % or °; "data(:,1)" (a MATLAB
# matrix column) or "x(2)" (an index) announce no unit
_UNITLIKE = re.compile(r"[A-Za-z%°µ][\w%°µ/*·^.\- ]*")


def unit_hint(column: str) -> tuple[str, str] | None:
    """The unit a column name announces, as (spelling, words), or None.

    Read from a bracketed unit anywhere in the name (``speed [rpm]``, ``angle(deg)``, parsed by
    pint) or from the last ``_``/``-``/space separated token (``defl_deg``, ``speed_RPM``,
    ``torque_mNm``; case does not matter), also ``<angle>_s`` and ``<angle>_per_s`` for speeds.
    """
    brackets = [b for b in _BRACKET.findall(column) if _UNITLIKE.fullmatch(b.strip())]
    if brackets:
        text = brackets[-1].strip()
        try:
            parse(text)
        except UnitError:
            pass
        else:
            token = HINT_TOKENS.get(text.lower())
            return (text, token[1] if token else text)
        if text.lower() in HINT_TOKENS:
            return HINT_TOKENS[text.lower()]
    tokens = [t.lower() for t in re.split(r"[_\-\s]+", _BRACKET.sub(" ", column)) if t]
    if len(tokens) < 2:  # a bare 'deg' or 'rpm' column is a name, not a hint
        return None
    for n_tail in (3, 2):
        tail = tokens[-n_tail:]
        if len(tokens) > n_tail and tail[-1] in ("s", "sec") and \
                (n_tail == 2 or tail[1] == "per") and tail[0] in _PER_SECOND:
            spelling, words = HINT_TOKENS[tail[0]]
            return (f"{spelling}/s", f"{words} per second")
    return HINT_TOKENS.get(tokens[-1])


_SI_WORDS = {"rad": "radians", "rad/s": "rad/s", "N*m": "N·m", "A": "amperes", "s": "seconds",
             "1": "a plain ratio", "m": "metres", "m/s": "m/s", "N": "newtons"}


def hint_problem(column: str, signal: str, si_unit: str, *, table: str,
                 counts_per_rev: float | None = None) -> str | None:
    """Why reading ``column`` as ``si_unit`` would be wrong when no unit is given, else None.

    The unit-hint rule (docs/data.md): a column whose name announces a unit that is not the
    signal's SI unit must get its unit in the project file; it is never read as SI silently. A
    hint that is the SI unit (``tau_Nm``, ``w_rad_s``) needs nothing. ``table`` is where the fix
    goes ("[experiments.friction]").
    """
    hint = unit_hint(column)
    if hint is None:
        return None
    spelling, words = hint
    si_words = _SI_WORDS.get(si_unit, si_unit)
    try:
        factor = scale_to_si(spelling, si_unit, counts_per_rev=counts_per_rev or 1.0)
    except UnitError:
        return (f"column {column!r} (mapped to {signal!r}) looks like {words}, which is not a "
                f"unit of {signal} ({si_unit}); map the right column with columns = "
                f"{{ {signal} = \"...\" }} in {table}, or, if the name misleads, add units = "
                f"{{ {signal} = \"{si_unit}\" }}")
    if math.isclose(factor, 1.0, rel_tol=1e-12) and "[encoder]" not in \
            parse(spelling).dimensionality:
        return None
    extra = " and counts_per_rev = <counts per revolution>" if "counts" in spelling else ""
    return (f"column {column!r} (mapped to {signal!r}) looks like {words} but no unit is given; "
            f"add units = {{ {signal} = \"{spelling}\" }}{extra} to {table} (or units = "
            f"{{ {signal} = \"{si_unit}\" }} if it really is {si_words})")
