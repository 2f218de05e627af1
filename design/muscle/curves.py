"""Hill-type muscle curves (thesis Section 2.1.1, 2.1.3 and 2.3.3).

Each curve is written once against an ``ops`` namespace (:mod:`design.muscle.ops`) so that the same
formula is evaluated by numpy and by casadi. Lengths are the effective deviation from the optimal
length, ``dl = ΔL_eff = L - L0`` (eq. 2.6), and ``w`` is the half width ``w_L0 = w L0`` (the pair
that always turns up together, Section 2.1.3).

Active force-length curves (normalised, maximum 1 at ``dl = 0``):

* :class:`QuadraticCurve`  eq. (2.3)/(2.9)   ``1 - (dl/w)^2`` for ``|dl| < w``, else 0
* :class:`GaussianCurve`   eq. (2.2)/(2.8)   ``exp(c |dl/w|^3)``, ``c = ln 0.05``
* :class:`SplineCurve`     eq. (2.27)/(2.28) clamped cubic spline of the Gaussian (w = 0.5) in
  ``x = L/L0 = 1 + dl/(2 w)`` on ``[0.25, 1.75]``, zero outside; Table 2.6 holds its coefficients

Passive curve eq. (2.4)/(2.10) and force-velocity curve eq. (2.5) are plain functions.

May import: numpy, scipy, :mod:`design.muscle.ops`, :mod:`sysid.errors`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.interpolate import CubicSpline

from design.muscle.ops import NP
from sysid.errors import WorkbenchError
from sysid.serial import Record

#: c = ln(0.05) of eq. (2.2): the Gaussian is 0.05 at ``L0 (1 ± w)``.
GAUSS_C = math.log(0.05)

#: Domain of the spline interpolation in x = L / L0 (Section 2.3.3).
SPLINE_X0 = 0.25
SPLINE_XM = 1.75
#: w of the Gaussian that the spline interpolates (Section 2.3.3: active range 0.5 L0 .. 1.5 L0).
SPLINE_W = 0.5

#: Table 2.5, interior knots x_j (in units of L0) for m = 4, 6, 8, 10 and the printed "LMS error".
TABLE_2_5 = {
    4: ((0.446, 1.0, 1.56), 0.040926),
    6: ((0.624, 0.777, 1.0, 1.195, 1.404), 0.0056325),
    8: ((0.607, 0.833, 1.0, 1.17, 1.237, 1.416, 1.584), 0.00371426),
    10: ((0.396, 0.583, 0.807, 1.0, 1.188, 1.345, 1.4, 1.545, 1.729), 0.00198698),
}

#: Table 2.6, power-basis coefficients p0..p3 (in x = L/L0) of the six polynomials a..f.
TABLE_2_6 = (
    (-0.23, 2.43, -8.29, 9.15),
    (11.89, -55.81, 85.01, -40.67),
    (-12.79, 39.45, -37.59, 11.93),
    (13.15, -38.35, 40.2, -14.0),
    (-62.57, 151.72, -118.83, 30.35),
    (50.95, -90.76, 53.82, -10.62),
)


def gaussian_x(x, ops=NP):
    """The Gaussian of eq. (2.2) with w = 0.5 as a function of x = L / L0 (spline target)."""
    u = (x - 1.0) / SPLINE_W
    return ops.exp(GAUSS_C * ops.abs(u) ** 3)


@dataclass(frozen=True)
class QuadraticCurve(Record):
    """Quadratic active force-length curve, eq. (2.3)/(2.9)."""

    name: Literal["quadratic"] = "quadratic"

    def value(self, dl, w, ops=NP):
        u = dl / w
        return ops.where(ops.abs(u) < 1.0, 1.0 - u * u, 0.0 * u)

    def slope(self, dl, w, ops=NP):
        """d F_La / d dl (closed form used by eqs. 2.14, 2.16, 3.5)."""
        u = dl / w
        return ops.where(ops.abs(u) < 1.0, -2.0 * u / w, 0.0 * u)


@dataclass(frozen=True)
class GaussianCurve(Record):
    """Gaussian active force-length curve, eq. (2.2)/(2.8), ``c = ln(0.05)``."""

    name: Literal["gaussian"] = "gaussian"

    def value(self, dl, w, ops=NP):
        u = dl / w
        return ops.exp(GAUSS_C * ops.abs(u) ** 3)

    def slope(self, dl, w, ops=NP):
        """d F_La / d dl = 3 c u |u| / w * F_La, u = dl / w (C^2 in dl)."""
        u = dl / w
        return 3.0 * GAUSS_C * u * ops.abs(u) / w * ops.exp(GAUSS_C * ops.abs(u) ** 3)


@dataclass(frozen=True)
class SplineCurve(Record):
    """Cubic spline approximation of the Gaussian, eqs. (2.27)/(2.28).

    ``breaks`` are the m + 1 knots in x = L / L0 (from 0.25 to 1.75), ``coefficients`` the m rows
    ``(c0, c1, c2, c3)`` of the local polynomials ``P_i(x) = c0 + c1 t + c2 t^2 + c3 t^3`` with
    ``t = x - breaks[i]`` (better conditioned than the power basis of Table 2.6, which
    :meth:`power_coefficients` gives back). Outside [0.25, 1.75] the curve is 0 (the Gaussian is
    4.2e-5 there).
    """

    breaks: tuple[float, ...]
    coefficients: tuple[tuple[float, float, float, float], ...]
    name: Literal["spline"] = "spline"

    # construction -------------------------------------------------------------------------
    @classmethod
    def clamped(cls, interior_knots) -> SplineCurve:
        """The clamped cubic spline (zero end slopes, Section 2.3.3) through the Gaussian
        (w = 0.5) at ``0.25, *interior_knots, 1.75``."""
        knots = np.asarray(interior_knots, dtype=float)
        xs = np.concatenate([[SPLINE_X0], knots, [SPLINE_XM]])
        if np.any(np.diff(xs) <= 0):
            raise WorkbenchError(
                f"spline knots must be strictly increasing inside ({SPLINE_X0}, {SPLINE_XM}), "
                f"found {knots.tolist()}")
        spline = CubicSpline(xs, gaussian_x(xs), bc_type="clamped")
        coef = spline.c[::-1].T  # rows (c0, c1, c2, c3) in the local variable
        return cls(breaks=tuple(float(x) for x in xs),
                   coefficients=tuple(tuple(float(v) for v in row) for row in coef))

    @classmethod
    def table_2_6(cls) -> SplineCurve:
        """The spline exactly as printed in Table 2.6 (power basis), on Table 2.5's m = 6 knots."""
        xs = (SPLINE_X0, *TABLE_2_5[6][0], SPLINE_XM)
        rows = []
        for xi, p in zip(xs[:-1], TABLE_2_6, strict=True):
            local = np.polynomial.Polynomial(p)(np.polynomial.Polynomial([xi, 1.0]))
            c = np.zeros(4)
            c[: len(local.coef)] = local.coef
            rows.append(tuple(float(v) for v in c))
        return cls(breaks=tuple(float(x) for x in xs), coefficients=tuple(rows))

    # evaluation ---------------------------------------------------------------------------
    @property
    def m(self) -> int:
        return len(self.coefficients)

    def value_x(self, x, ops=NP):
        """The spline as a function of x = L / L0 (zero outside the domain)."""
        total = 0.0 * x
        last = self.m - 1
        for i, (c0, c1, c2, c3) in enumerate(self.coefficients):
            lo, hi = self.breaks[i], self.breaks[i + 1]
            inside = ops.and_(x >= lo, (x <= hi) if i == last else (x < hi))
            t = x - lo
            total = total + ops.where(inside, c0 + t * (c1 + t * (c2 + t * c3)), 0.0 * x)
        return total

    def slope_x(self, x, ops=NP):
        if ops is NP:
            return self._slope_x_np(np.asarray(x, dtype=float))
        total = 0.0 * x
        last = self.m - 1
        for i, (_c0, c1, c2, c3) in enumerate(self.coefficients):
            lo, hi = self.breaks[i], self.breaks[i + 1]
            inside = ops.and_(x >= lo, (x <= hi) if i == last else (x < hi))
            t = x - lo
            total = total + ops.where(inside, c1 + t * (2.0 * c2 + 3.0 * c3 * t), 0.0 * x)
        return total

    def _slope_x_np(self, x: np.ndarray) -> np.ndarray:
        """:meth:`slope_x` in numpy with each point's polynomial gathered by its piece (one pass
        instead of one masked pass per piece; the same operations on each point, so the same
        values bit for bit: the node study's root finder evaluates it on 4.4 M points)."""
        br = np.asarray(self.breaks)
        coef = np.asarray(self.coefficients)
        i = np.clip(np.searchsorted(br, x, side="right") - 1, 0, self.m - 1)
        inside = (x >= br[0]) & (x <= br[-1])
        t = x - br[i]
        c1, c2, c3 = coef[:, 1], 2.0 * coef[:, 2], 3.0 * coef[:, 3]
        return np.where(inside, c1[i] + t * (c2[i] + c3[i] * t), 0.0 * x)

    def value(self, dl, w, ops=NP):
        """Eq. (2.28): ``x = (dl + 2 w) / (2 w)``."""
        return self.value_x(1.0 + dl / (2.0 * w), ops)

    def slope(self, dl, w, ops=NP):
        return self.slope_x(1.0 + dl / (2.0 * w), ops) / (2.0 * w)

    def power_coefficients(self) -> list[list[float]]:
        """Coefficients p0..p3 in the power basis of x, the layout of Table 2.6."""
        out = []
        for xi, c in zip(self.breaks[:-1], self.coefficients, strict=True):
            glob = np.polynomial.Polynomial(c)(np.polynomial.Polynomial([-xi, 1.0]))
            p = np.zeros(4)
            p[: len(glob.coef)] = glob.coef
            out.append([float(v) for v in p])
        return out

    def rms_error(self, *, n_points: int = 1000) -> float:
        """RMS error to the Gaussian over ``n_points`` uniform points of [0.25, 1.75]
        (Table 2.5's "LMS error", eq. 2.26 divided by n under a square root)."""
        x = np.linspace(SPLINE_X0, SPLINE_XM, n_points)
        r = gaussian_x(x) - self.value_x(x)
        return float(np.sqrt(np.mean(r * r)))


def passive_force(dl, k_p, ops=NP):
    """Passive force-length curve, eq. (2.4)/(2.10): ``K_p dl^2`` for ``dl >= 0``."""
    return ops.where(dl >= 0.0, k_p * dl * dl, 0.0 * dl)


def passive_slope(dl, k_p, ops=NP):
    """d F_Lp / d dl = ``2 K_p dl`` for ``dl >= 0``."""
    return ops.where(dl >= 0.0, 2.0 * k_p * dl, 0.0 * dl)


def force_velocity(v, v_max, n_n, k_v, ops=NP):
    """Force-velocity curve, eq. (2.5); ``v`` is the shortening velocity (> 0 shortening).

    ``V = 0`` belongs to the lengthening branch, as in eq. (2.5); both branches give 1 there.
    """
    short = (v_max - v) / (v_max + k_v * v)
    lengthen = n_n + (n_n - 1.0) * (v_max + v) / (7.56 * k_v * v - v_max)
    return ops.where(v > 0.0, short, lengthen)


def force_velocity_slope(v, v_max, n_n, k_v, ops=NP):
    """d F_V / d V. Eq. (2.5) has a kink at V = 0: the shortening branch gives
    ``-(1 + K_v)/V_max``, the lengthening branch ``-(N_n - 1)(1 + 7.56 K_v)/V_max``; at V = 0 this
    returns the lengthening branch, consistently with :func:`force_velocity` (and with casadi's
    derivative of it)."""
    short = -(v_max + k_v * v + k_v * (v_max - v)) / (v_max + k_v * v) ** 2
    d = 7.56 * k_v * v - v_max
    lengthen = (n_n - 1.0) * (d - 7.56 * k_v * (v_max + v)) / (d * d)
    return ops.where(v > 0.0, short, lengthen)


CURVES = {"quadratic": QuadraticCurve, "gaussian": GaussianCurve}


def curve_from_name(name: str, *, spline: SplineCurve | None = None):
    """"quadratic", "gaussian", "spline" (needs ``spline``) or "spline_table_2_6"."""
    if name == "quadratic":
        return QuadraticCurve()
    if name == "gaussian":
        return GaussianCurve()
    if name == "spline_table_2_6":
        return SplineCurve.table_2_6()
    if name == "spline":
        if spline is None:
            raise WorkbenchError("curve 'spline' needs a SplineCurve (e.g. from the knot fit)")
        return spline
    raise WorkbenchError(f"unknown force-length curve {name!r}; use quadratic, gaussian, "
                         "spline or spline_table_2_6")
