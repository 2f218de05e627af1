"""Spline knot optimisation (thesis Section 2.3.3, eqs. 2.25-2.26, Table 2.5).

For m subintervals of [0.25, 1.75] (in x = L / L0) the m - 1 interior knots of the clamped cubic
spline through the Gaussian (w = 0.5) are chosen to minimise the sum of squared residuals over
n = 1000 uniform points (eq. 2.26). L0 (x = 1) is kept as a knot; how many knots lie left of it is
free (Table 2.5 itself puts 3 of m = 8's 7 knots left and 4 right). Table 2.5's "LMS error" is the
root-mean-square of those residuals (its own knots give 0.0414, 0.00564, 0.00367, 0.00205).

Knots are parametrised by softmax gaps inside each half ([0.25, 1] and [1, 1.75]), which keeps them
ordered and inside the domain; scipy's ``least_squares`` solves from several seeded starts
(uniform spacing plus random ones) for every split, and the best fit is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from design.muscle.curves import (
    SPLINE_X0,
    SPLINE_XM,
    TABLE_2_5,
    SplineCurve,
    gaussian_x,
)
from sysid.errors import SolverError, WorkbenchError


@dataclass(frozen=True)
class KnotFit:
    """Optimal interior knots for one m, with the RMS error and Table 2.5's reference."""

    m: int
    knots: tuple[float, ...]
    rms: float
    rms_table_2_5: float
    rms_printed_table_2_5: float
    knots_table_2_5: tuple[float, ...]
    n_left: int
    starts: int
    evaluations: int

    @property
    def spline(self) -> SplineCurve:
        return SplineCurve.clamped(self.knots)

    def to_dict(self) -> dict:
        return {"m": self.m, "knots": list(self.knots), "rms": self.rms,
                "rms_table_2_5": self.rms_table_2_5,
                "rms_printed_table_2_5": self.rms_printed_table_2_5,
                "knots_table_2_5": list(self.knots_table_2_5), "n_left": self.n_left,
                "starts": self.starts, "evaluations": self.evaluations,
                "beats_table_2_5": self.rms <= self.rms_table_2_5}


def _softmax_points(z, lo, hi):
    """k points strictly inside (lo, hi) from k + 1 free numbers (cumulative softmax gaps)."""
    e = np.exp(z - np.max(z))
    gaps = e / e.sum()
    return lo + (hi - lo) * np.cumsum(gaps)[:-1]


def _knots(z, n_left, n_right):
    left = _softmax_points(z[: n_left + 1], SPLINE_X0, 1.0) if n_left else np.empty(0)
    right = _softmax_points(z[n_left + 1:], 1.0, SPLINE_XM) if n_right else np.empty(0)
    return np.concatenate([left, [1.0], right])


def _inverse_softmax(points, lo, hi):
    edges = np.concatenate([[lo], points, [hi]])
    return np.log(np.diff(edges))


def clamped_spline_values(xs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Values at ``x`` of the clamped cubic spline through the Gaussian at knots ``xs``.

    A direct second-derivative (moment) solve, the same spline as scipy's
    ``CubicSpline(bc_type="clamped")`` but with far less overhead inside the knot search.
    """
    ys = gaussian_x(xs)
    h = np.diff(xs)
    n = xs.size
    a = np.zeros((n, n))
    rhs = np.zeros(n)
    d = np.diff(ys) / h
    a[0, 0], a[0, 1], rhs[0] = 2 * h[0], h[0], 6 * d[0]
    a[-1, -2], a[-1, -1], rhs[-1] = h[-1], 2 * h[-1], -6 * d[-1]
    for i in range(1, n - 1):
        a[i, i - 1], a[i, i], a[i, i + 1] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
        rhs[i] = 6 * (d[i] - d[i - 1])
    mom = np.linalg.solve(a, rhs)
    i = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, n - 2)
    t = x - xs[i]
    b = d - h * (2 * mom[:-1] + mom[1:]) / 6
    return ys[i] + t * (b[i] + t * (0.5 * mom[i] + t * (mom[i + 1] - mom[i]) / (6 * h[i])))


def fit_knots(m: int, *, n_points: int = 1000, n_random: int = 8, split_spread: int = 1,
              seed: int = 0, max_nfev: int = 3000) -> KnotFit:
    """Knots minimising eq. (2.26) for ``m`` subintervals (m even, >= 2).

    ``split_spread``: how far from the symmetric split (m/2 - 1 knots left of L0) the number of
    knots left of L0 may go; every split is solved from a uniform and ``n_random`` seeded starts.
    """
    if m < 2 or m % 2:
        raise WorkbenchError(f"m must be an even number >= 2 (Section 2.3.3), found {m}")
    rng = np.random.default_rng(seed)
    x = np.linspace(SPLINE_X0, SPLINE_XM, n_points)
    y = gaussian_x(x)
    best = None
    evaluations = 0
    starts = 0
    half = m // 2 - 1
    for n_left in range(max(0, half - split_spread), min(m - 2, half + split_spread) + 1):
        n_right = m - 2 - n_left
        n_z = (n_left + 1 if n_left else 0) + (n_right + 1 if n_right else 0)

        def resid(z, n_left=n_left, n_right=n_right):
            xs = np.concatenate([[SPLINE_X0], _knots(z, n_left, n_right), [SPLINE_XM]])
            if np.any(np.diff(xs) <= 1e-6):
                return np.full(n_points, 1.0)
            return y - clamped_spline_values(xs, x)

        z0s = [np.zeros(n_z)] + [rng.normal(scale=0.7, size=n_z) for _ in range(n_random)]
        for z0 in z0s:
            if n_z == 0:
                continue
            starts += 1
            try:
                sol = least_squares(resid, z0, method="lm", xtol=1e-12, ftol=1e-14,
                                    max_nfev=max_nfev)
            except ValueError as exc:  # pragma: no cover - scipy input errors
                raise SolverError(f"knot fit m = {m} failed: {exc}") from None
            evaluations += sol.nfev
            knots = _knots(sol.x, n_left, n_right)
            rms = float(np.sqrt(np.mean(resid(sol.x) ** 2)))
            if best is None or rms < best[0]:
                best = (rms, knots, n_left)
    if best is None:
        raise SolverError(f"knot fit m = {m}: no start succeeded")
    rms, knots, n_left = best
    table_knots, printed = TABLE_2_5.get(m, ((), float("nan")))
    rms_table = (SplineCurve.clamped(table_knots).rms_error(n_points=n_points)
                 if table_knots else float("nan"))
    return KnotFit(m=m, knots=tuple(float(k) for k in knots), rms=rms,
                   rms_table_2_5=float(rms_table), rms_printed_table_2_5=float(printed),
                   knots_table_2_5=tuple(table_knots), n_left=int(n_left), starts=starts,
                   evaluations=int(evaluations))


def fit_all(ms=(4, 6, 8, 10), *, n_points: int = 1000, n_random: int = 8, split_spread: int = 1,
            seed: int = 0) -> tuple[KnotFit, ...]:
    """:func:`fit_knots` for every m of Table 2.5."""
    return tuple(fit_knots(m, n_points=n_points, n_random=n_random, split_spread=split_spread,
                           seed=seed + i)
                 for i, m in enumerate(ms))
