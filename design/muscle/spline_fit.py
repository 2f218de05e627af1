"""Spline knot optimisation (thesis Section 2.3.3, eqs. 2.25-2.26, Table 2.5).

For m subintervals of [0.25, 1.75] (in x = L / L0) the m - 1 interior knots of the clamped cubic
spline through the Gaussian (w = 0.5) are chosen to minimise the sum of squared residuals over
n = 1000 uniform points (eq. 2.26). L0 (x = 1) is kept as a knot; how many knots lie left of it is
free (Table 2.5 itself puts 2 of m = 8's 7 knots left of L0 and 4 right). We report the
root-mean-square of those residuals (Table 2.5's own knots give 0.0414, 0.00564, 0.00367,
0.00205); it reproduces the printed "LMS error" of m = 6, 8, 10 within the rounding of their knots
but not m = 4's, and no other reading tried does (docs/muscles.md, ambiguity 5).

Knots are parametrised by softmax gaps inside each half ([0.25, 1] and [1, 1.75]), which keeps them
ordered and inside the domain. The search is global (multistart from the uniform knots, Table 2.5's
own knots and seeded random ones, then monotonic basin hopping) for every split; the best fit is
kept. With L0 kept as a knot, m = 4 cannot reach the printed 0.040926: the exhaustive optimum of
the two free knots is 0.041167 (tests/test_muscle_spline.py); eq. (2.26) read literally (all knots
free, ``keep_l0=False``) gives 0.0360 and beats every printed value.

May import: numpy, scipy, :mod:`design.muscle.curves`, :mod:`sysid.errors`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import leastsq

from design.muscle.curves import (
    SPLINE_X0,
    SPLINE_XM,
    TABLE_2_5,
    SplineCurve,
    gaussian_x,
)
from sysid.errors import SolverError, WorkbenchError
from sysid.serial import Record


@dataclass(frozen=True)
class KnotFit(Record):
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
    keep_l0: bool = True

    _derived_keys = frozenset({"beats_table_2_5", "beats_printed_table_2_5"})

    @property
    def spline(self) -> SplineCurve:
        return SplineCurve.clamped(self.knots)

    @property
    def beats_table_2_5(self) -> bool:
        """Our knots' RMS error is no larger than that of Table 2.5's printed knots."""
        return self.rms <= self.rms_table_2_5

    @property
    def beats_printed_table_2_5(self) -> bool:
        """Our RMS error is no larger than Table 2.5's printed "LMS error"."""
        return self.rms <= self.rms_printed_table_2_5

    def to_dict(self) -> dict:
        return {**super().to_dict(), "beats_table_2_5": self.beats_table_2_5,
                "beats_printed_table_2_5": self.beats_printed_table_2_5}


def _softmax_points(z, lo, hi):
    """k points strictly inside (lo, hi) from k + 1 free numbers (cumulative softmax gaps);
    ``z`` of shape ``(..., k + 1)`` gives one row of points per row (row by row the same
    operations as for one vector, so bit for bit the same points)."""
    e = z - z.max(axis=-1, keepdims=True)
    np.exp(e, out=e)
    e /= e.sum(axis=-1, keepdims=True)                      # the gaps
    points = e.cumsum(axis=-1)[..., :-1]
    points *= hi - lo                                       # lo + (hi - lo) * cumsum, in place
    points += lo
    return points


def _inverse_softmax(points, lo, hi):
    edges = np.concatenate([[lo], points, [hi]])
    return np.log(np.diff(edges))


@dataclass(frozen=True)
class _Layout:
    """How the free numbers z map to the interior knots: with L0 kept, softmax gaps inside each
    half ([0.25, 1] with ``n_left`` knots, [1, 1.75] with ``n_right``); without, one softmax over
    the whole domain (``n_left = -1``)."""

    n_left: int
    n_right: int

    @property
    def keep_l0(self) -> bool:
        return self.n_left >= 0

    @property
    def size(self) -> int:
        if not self.keep_l0:
            return self.n_right + 1
        return (self.n_left + 1 if self.n_left else 0) + (self.n_right + 1 if self.n_right else 0)

    def knots(self, z) -> np.ndarray:
        """The interior knots of ``z``; a stack ``(k, size)`` gives ``(k, m - 1)``."""
        return self.breaks(z)[..., 1:-1]

    def breaks(self, z) -> np.ndarray:
        """The spline's breaks of ``z``: 0.25, the interior knots, 1.75 (``(k, m + 1)`` for a
        stack), written into one array (the knot search calls it thousands of times)."""
        z = np.asarray(z, dtype=float)
        out = np.empty((*z.shape[:-1], self.n_left + self.n_right + 3))
        out[..., 0], out[..., -1] = SPLINE_X0, SPLINE_XM
        if not self.keep_l0:
            out[..., 1:-1] = _softmax_points(z, SPLINE_X0, SPLINE_XM)
            return out
        nl = self.n_left
        out[..., nl + 1] = 1.0
        if nl:
            out[..., 1:nl + 1] = _softmax_points(z[..., : nl + 1], SPLINE_X0, 1.0)
        if self.n_right:  # the right half's numbers follow the left's (none when nl = 0)
            out[..., nl + 2:-1] = _softmax_points(z[..., nl + 1 if nl else 0:], 1.0, SPLINE_XM)
        return out

    def z_of(self, knots) -> np.ndarray | None:
        """The z of given knots, or None when they do not fit this layout."""
        k = np.asarray(knots, dtype=float)
        if not self.keep_l0:
            return _inverse_softmax(k, SPLINE_X0, SPLINE_XM) if k.size == self.n_right else None
        left, right = k[k < 1.0], k[k > 1.0]
        if (left.size != self.n_left or right.size != self.n_right
                or not np.any(np.isclose(k, 1.0))):
            return None
        parts = []
        if self.n_left:
            parts.append(_inverse_softmax(left, SPLINE_X0, 1.0))
        if self.n_right:
            parts.append(_inverse_softmax(right, 1.0, SPLINE_XM))
        return np.concatenate(parts)


def clamped_spline_values(xs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Values at ``x`` of the clamped cubic spline through the Gaussian at knots ``xs``.

    A direct second-derivative (moment) solve, the same spline as scipy's
    ``CubicSpline(bc_type="clamped")`` but with far less overhead inside the knot search.
    """
    return clamped_spline_batch(np.asarray(xs, dtype=float)[None, :], x)[0]


def clamped_spline_batch(xs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """:func:`clamped_spline_values` for a stack of knot vectors ``xs`` (shape ``(k, n)``, each
    row strictly increasing) at once: shape ``(k, x.size)``. Row by row the same operations, so
    every row equals the one-vector call bit for bit (the knot search's finite-difference
    Jacobian relies on it)."""
    ys = gaussian_x(xs)
    h = xs[:, 1:] - xs[:, :-1]          # np.diff's numbers without its Python overhead
    k, n = xs.shape
    d = (ys[:, 1:] - ys[:, :-1]) / h
    mom = _clamped_moments(h, d)
    seg = _segment_of_points(xs, x)
    # each segment's cubic as the values the evaluation needs (knot, value, slope, half the
    # left moment, the moment step and 6 h), gathered for every point in ONE take: the same
    # numbers in the same order of operations as gathering each one separately
    coef = np.empty((6, k, n - 1))
    coef[0], coef[1] = xs[:, :-1], ys[:, :-1]
    np.subtract(d, h * (2 * mom[:, :-1] + mom[:, 1:]) / 6, out=coef[2])
    np.multiply(0.5, mom[:, :-1], out=coef[3])
    np.subtract(mom[:, 1:], mom[:, :-1], out=coef[4])
    np.multiply(6, h, out=coef[5])
    x0, y0, b0, c2, dm, h6 = coef.reshape(6, k * (n - 1)).take(seg, axis=1).reshape(6, k, -1)
    # y0 + t (b0 + t (c2 + t dm / h6)), t = x - x0, evaluated in place (the same operations)
    t = x - x0
    v = t * dm
    v /= h6
    v += c2
    v *= t
    v += b0
    v *= t
    v += y0
    return v


@functools.lru_cache(maxsize=16)
def _tridiagonal_places(n: int) -> np.ndarray:
    """Flat places in an ``(n, n)`` matrix of its main, lower and upper diagonal."""
    i = np.arange(n)
    return np.concatenate([i * (n + 1), i[1:] * (n + 1) - 1, i[:-1] * (n + 1) + 1])


def _clamped_moments(h: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The second derivatives at the knots of the clamped spline (zero end slopes), row by row:
    the tridiagonal moment equations (gaps ``h``, divided differences ``d``) solved by LAPACK."""
    k, n = h.shape[0], h.shape[1] + 1
    two_h = 2 * h
    diagonals = np.concatenate([two_h[:, :1], 2 * (h[:, :-1] + h[:, 1:]), two_h[:, -1:], h, h],
                               axis=1)
    a = np.zeros((k, n * n))
    a[:, _tridiagonal_places(n)] = diagonals
    # 6 d_0, 6 (d_i - d_(i-1)), -6 d_(n-2) (6 (-d) is -(6 d) exactly)
    rhs = np.empty((k, n, 1))
    rhs[:, 0, 0], rhs[:, -1, 0] = d[:, 0], -d[:, -1]
    np.subtract(d[:, 1:], d[:, :-1], out=rhs[:, 1:-1, 0])
    rhs *= 6
    return np.linalg.solve(a.reshape(k, n, n), rhs)[:, :, 0]


def _segment_of_points(xs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """For every row of knots ``xs`` (k, n) and point of ``x``, the flat index ``row (n - 1) +
    j`` of the point's segment, j = searchsorted(row, x, side="right") - 1 clipped to
    [0, n - 2] (the end segments extend outwards), as a ``(k * x.size,)`` array."""
    k, n = xs.shape
    if x.size < 2 or (x[1:] >= x[:-1]).all():
        # x sorted: segment j holds the points from s_j = searchsorted(x, knot_j, side="left")
        # (x[p] >= knot_j exactly for p >= s_j) up to s_(j+1); the first segment starts at the
        # first point and the last one ends at the last, so one repeat of the segment numbers
        # by their point counts gives every point's segment
        bounds = np.searchsorted(x, xs, side="left")
        bounds[:, 0], bounds[:, -1] = 0, x.size
        return np.repeat(np.arange(k * (n - 1)), (bounds[:, 1:] - bounds[:, :-1]).ravel())
    j = np.count_nonzero(xs[:, :, None] <= x[None, None, :], axis=1) - 1
    np.clip(j, 0, n - 2, out=j)
    return (j + (n - 1) * np.arange(k)[:, None]).ravel()


#: scipy's relative finite-difference step of the 2-point scheme, √eps
_RSTEP = np.finfo(float).eps ** 0.5


def _forward_difference_jacobian(batch, z: np.ndarray) -> np.ndarray:
    """The 2-point Jacobian ``least_squares`` computes by default (scipy's relative step
    √eps·max(1, |z|) with the sign of z, divided by the step as represented), from ONE call of
    ``batch`` on the stacked points (z and its n perturbations) instead of n + 1 calls; the
    transpose (n, residuals), as leastsq's ``col_deriv`` takes it."""
    step = _RSTEP * ((z >= 0).astype(float) * 2 - 1) * np.maximum(1.0, np.abs(z))
    zs = np.repeat(z[None, :], z.size + 1, axis=0)
    cols = np.arange(z.size)
    zs[cols + 1, cols] = z_step = z + step
    f = batch(zs)
    dz = z_step - z
    # one row per z (MINPACK's col_deriv layout: no transposed copy of the 1000 x n matrix)
    return (f[1:] - f[0]) / dz[:, None]


class _RepeatFirst:
    """``f`` that answers its second call from memory when it asks for the first point again:
    leastsq evaluates the residual and the Jacobian at the start to check their shapes, and
    MINPACK then asks for both there once more."""

    def __init__(self, f):
        self.f, self.first, self.calls = f, None, 0

    def __call__(self, z):
        self.calls += 1
        if self.calls == 2:
            (point, value), self.first = self.first, None
            if np.array_equal(point, z):
                return value
        value = self.f(z)
        if self.calls == 1:
            self.first = (np.copy(z), value)
        return value


def fit_knots(m: int, *, n_points: int = 1000, n_random: int = 8, split_spread: int = 1,
              seed: int = 0, max_nfev: int = 3000, keep_l0: bool = True, hops: int = 4
              ) -> KnotFit:
    """Knots minimising eq. (2.26) for ``m`` subintervals (m even, >= 2).

    ``keep_l0``: L0 (x = 1) is one of the knots, as in every row of Table 2.5; ``split_spread``
    says how far from the symmetric split (m/2 - 1 knots left of L0) the number of knots left of
    L0 may go. ``keep_l0=False`` is eq. (2.26) read literally: all m - 1 knots free in
    (0.25, 1.75).

    Global strategy: every layout (split) is solved by Levenberg-Marquardt from the uniform
    knots, Table 2.5's own knots (when they fit the layout) and ``n_random`` seeded random
    starts; then ``hops`` rounds of monotonic basin hopping (a random jump of the softmax
    variables, a local solve, kept when better) from the best point found.
    The inner problem needs no search: the clamped spline through the Gaussian at given knots is
    one tridiagonal solve (:func:`clamped_spline_values`).
    """
    if m < 2 or m % 2:
        raise WorkbenchError(f"m must be an even number >= 2 (Section 2.3.3), found {m}")
    rng = np.random.default_rng(seed)
    x = np.linspace(SPLINE_X0, SPLINE_XM, n_points)
    y = gaussian_x(x)
    table_knots, printed = TABLE_2_5.get(m, ((), float("nan")))
    half = m // 2 - 1
    if keep_l0:
        layouts = [_Layout(n_left, m - 2 - n_left) for n_left in
                   range(max(0, half - split_spread), min(m - 2, half + split_spread) + 1)]
    else:
        layouts = [_Layout(-1, m - 1)]
    evaluations = starts = 0

    def local(z0, lay):
        """Levenberg-Marquardt from ``z0`` in layout ``lay``: (rms, z)."""
        nonlocal evaluations, starts

        def resid_batch(zs):
            xs = lay.breaks(zs)
            # knots closer than 1e-6 (a degenerate spline): residual 1 at every point
            bad = (xs[:, 1:] - xs[:, :-1] <= 1e-6).any(axis=1)
            if not bad.any():
                s = clamped_spline_batch(xs, x)
                return np.subtract(y, s, out=s)
            out = np.full((len(zs), n_points), 1.0)
            if not bad.all():
                out[~bad] = y - clamped_spline_batch(xs[~bad], x)
            return out

        def resid(z):
            return resid_batch(z[None, :])[0]

        if lay.size == 0:  # m = 2 with L0 kept: nothing to choose
            return float(np.sqrt(np.mean(resid(z0) ** 2))), z0
        starts += 1
        # MINPACK's Levenberg-Marquardt (scipy's leastsq: least_squares(method="lm") without
        # its per-call wrappers, the same lmder with the same arguments; diag=None is the
        # column-norm scaling least_squares also uses since scipy 1.16), with the default 2-point
        # Jacobian computed from its n + 1 residuals in one batch (bit for bit the Jacobian
        # scipy's own finite differences give, so the same iterates and knots).
        # Tolerances: at the optimum the sum of squares is stationary, so a knot error δ
        # moves the RMS by O(δ²) only, and near it the steps shrink about quadratically (small
        # residuals): xtol 1e-6 (relative step) and ftol 1e-8 (relative decrease of the sum of
        # squares) leave the knots within 3e-8 and the RMS within 3e-13 relative of the
        # 1e-12 / 1e-14 answers, far below the reported 4 decimals of the knots and 4-6 digits
        # of the RMS, at 57 % of the evaluations (docs/muscles.md, "Spline knots")
        zs, _cov, info, message, status = leastsq(
            _RepeatFirst(resid), z0, full_output=True, xtol=1e-6, ftol=1e-8, gtol=1e-8,
            maxfev=max_nfev, col_deriv=True,
            Dfun=_RepeatFirst(lambda z: _forward_difference_jacobian(resid_batch, z)))
        if status == 0:  # pragma: no cover - improper input
            raise SolverError(f"knot fit m = {m} failed: {message}")
        evaluations += int(info["nfev"])
        return float(np.sqrt(np.mean(info["fvec"] ** 2))), zs

    best = None
    for lay in layouts:
        z0s = [np.zeros(lay.size)]
        z_table = lay.z_of(table_knots) if table_knots and lay.size else None
        if z_table is not None:
            z0s.append(z_table)
        if lay.size:
            z0s += [rng.normal(scale=0.7, size=lay.size) for _ in range(n_random)]
        for z0 in z0s:
            rms, z = local(z0, lay)
            if best is None or rms < best[0]:
                best = (rms, z, lay)
    # basin hopping from the best point (monotonic: a jump is kept only when it improves)
    for _ in range(hops if best is not None and best[2].size else 0):
        rms, z = local(best[1] + rng.normal(scale=0.5, size=best[2].size), best[2])
        if rms < best[0]:
            best = (rms, z, best[2])
    if best is None:
        raise SolverError(f"knot fit m = {m}: no start succeeded")
    rms, z, lay = best
    knots = lay.knots(z)
    rms_table = (SplineCurve.clamped(table_knots).rms_error(n_points=n_points)
                 if table_knots else float("nan"))
    return KnotFit(m=m, knots=tuple(float(k) for k in knots), rms=rms,
                   rms_table_2_5=float(rms_table), rms_printed_table_2_5=float(printed),
                   knots_table_2_5=tuple(table_knots),
                   n_left=int(np.sum(np.asarray(knots) < 1.0)), starts=starts,
                   evaluations=int(evaluations), keep_l0=bool(keep_l0))


def fit_all(ms=(4, 6, 8, 10), *, n_points: int = 1000, n_random: int = 8, split_spread: int = 1,
            seed: int = 0, keep_l0: bool = True, hops: int = 4) -> tuple[KnotFit, ...]:
    """:func:`fit_knots` for every m of Table 2.5."""
    return tuple(fit_knots(m, n_points=n_points, n_random=n_random, split_spread=split_spread,
                           seed=seed + i, keep_l0=keep_l0, hops=hops)
                 for i, m in enumerate(ms))
