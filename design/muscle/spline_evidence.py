"""What Table 2.5's printed knots can and cannot tell (thesis Section 2.3.3, Tables 2.5, 2.6).

Table 2.5 prints its knots with 3 decimals, so any error metric evaluated at them is known only
within the range it takes over the rounding box (every knot other than L0 within ±0.0005):
:func:`rounding_band`. Table 2.6 prints the m = 6 spline's 24 power-basis coefficients with 2
decimals; they fix the unrounded m = 6 knots far tighter than Table 2.5 does:
:func:`knots_from_table_2_6`. ``bench/spline_lms_metric.py`` uses both to test candidate
readings of the "LMS error" column (docs/muscles.md, ambiguity 5).

May import: numpy, scipy, :mod:`design.muscle.curves`, :mod:`sysid.serial`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from design.muscle.curves import TABLE_2_5, TABLE_2_6, SplineCurve
from sysid.serial import Record

#: Half a unit of the last printed knot decimal (Table 2.5: 3 decimals).
KNOT_HALF_UNIT = 5e-4


@dataclass(frozen=True)
class Band(Record):
    """A metric at the printed knots and its range over the knots' rounding box."""

    value: float
    low: float
    high: float

    def contains(self, v: float) -> bool:
        return self.low <= v <= self.high


def rounding_band(metric: Callable[[np.ndarray], float], knots: Sequence[float], *,
                  half_unit: float = KNOT_HALF_UNIT, step: float = 1e-6) -> Band:
    """``metric(knots)`` and its low/high over the box ``knots ± half_unit`` (L0 = 1 fixed).

    The metric is smooth and the box small (the gradient changes by < 1 % across it), so the
    extremes are at the corners the gradient's signs point to; both corners are evaluated
    exactly, not extrapolated."""
    k0 = np.asarray(knots, dtype=float)
    free = ~np.isclose(k0, 1.0)
    grad = np.zeros_like(k0)
    for i in np.flatnonzero(free):
        e = np.zeros_like(k0)
        e[i] = step
        grad[i] = (metric(k0 + e) - metric(k0 - e)) / (2 * step)
    corner = half_unit * np.sign(grad) * free
    return Band(float(metric(k0)), float(metric(k0 - corner)), float(metric(k0 + corner)))


@dataclass(frozen=True)
class Table26Knots(Record):
    """Interior m = 6 knots whose clamped spline best reproduces Table 2.6 (least squares over
    the 24 printed coefficients)."""

    knots: tuple[float, ...]
    max_coefficient_residual: float
    rms_coefficient_residual: float


def knots_from_table_2_6() -> Table26Knots:
    """The unrounded m = 6 knots behind Table 2.6 (L0 kept as the middle knot).

    Adjacent polynomials of a C2 cubic spline differ by ``c (x - x_j)^3``, so every printed
    coefficient constrains the knots; a least-squares fit of the 4 free knots to the 24
    coefficients, from Table 2.5's printed knots, recovers them."""
    printed = np.array(TABLE_2_6)
    k0 = np.array(TABLE_2_5[6][0])
    free = ~np.isclose(k0, 1.0)

    def resid(z):
        k = k0.copy()
        k[free] = z
        return (np.array(SplineCurve.clamped(k).power_coefficients()) - printed).ravel()

    sol = least_squares(resid, k0[free], x_scale=1e-3, xtol=1e-12, ftol=1e-14)
    k = k0.copy()
    k[free] = sol.x
    return Table26Knots(tuple(float(v) for v in k), float(np.max(np.abs(sol.fun))),
                        float(np.sqrt(np.mean(sol.fun ** 2))))
