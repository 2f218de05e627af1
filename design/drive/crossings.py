"""Every crossing of a level by the loop's magnitude or phase: certified bracketing + Brent.

A loop ``L = g prod(x - z_i) / prod(x - p_i)`` on the contour ``x = j omega`` (continuous) or
``x = exp(j theta)``, ``theta = omega dt`` (discrete) is a signed sum of one term per root:
``log|x - r|`` for the magnitude and the continuous-branch ``arg(x - r)`` for the phase.
Each term is *monotone* between a few known points:

* continuous: ``arg(j omega - r)`` is monotone in ``omega`` for every ``r`` (the point moves
  on a straight line); ``log|j omega - r|`` is monotone on each side of ``omega = Im r``;
* discrete: ``arg(e^{j theta} - r)`` increases for ``|r| < 1`` and, for ``|r| > 1``, is
  monotone between the tangent points ``arg r +- arccos(1/|r|)``; ``log|e^{j theta} - r|`` is
  monotone between ``arg r`` and ``arg r + pi``.

On an interval ``[a, b]`` between those points the sum ``f`` therefore satisfies
``f(a) - V_down <= f <= f(a) + V_up`` where ``V_up``/``V_down`` add the increments of the
terms that rise/fall: exact bounds from two evaluations. :func:`level_crossings` splits the
contour at the monotonicity points and on a fixed grid (which does not depend on the loop's gain),
discards every interval whose bounds exclude all levels, bisects the rest until every term
varies by at most :data:`RESOLUTION` rad (or nepers) on it, and polishes each sign change with
:func:`scipy.optimize.brentq`. A resolved interval that can reach a level without a sign change
at its ends is sampled at 10 points (every term is nearly linear on it) and, where the samples
come within 1e-4 of the level, searched for an interior extremum beyond the level by a bounded
Brent minimisation. This finds the double crossings of a phase that dips just below -180 deg
between grid points. No crossing can hide between grid points.

May import: numpy, scipy and the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq, minimize_scalar

__all__ = ["RESOLUTION", "level_crossings", "magnitude_terms", "phase_terms"]

#: an interval is resolved when no single root term varies by more than this on it
RESOLUTION = 0.05
_AXIS_SNAP = 1e-9
_MAX_DEPTH = 60


def phase_terms(roots: np.ndarray, t: np.ndarray, discrete: bool) -> np.ndarray:
    """``arg(x(t) - r)`` for every root (rows) and contour parameter (columns), each on the
    branch that is continuous along the contour (roots on the contour: the Nyquist contour
    indents around them, giving a jump of pi there)."""
    r = np.asarray(roots, complex)[:, None]
    t = np.asarray(t, float)[None, :]
    if not discrete:
        re, im = r.real, r.imag
        left = re <= _AXIS_SNAP * np.maximum(np.abs(r), 1e-300)
        return np.where(left, np.arctan2(t - im, np.maximum(-re, 0.0)),
                        math.pi + np.arctan2(im - t, np.where(left, 1.0, re)))
    inside = np.abs(r) <= 1.0 + _AXIS_SNAP
    e = np.exp(1j * t)
    with np.errstate(divide="ignore", invalid="ignore"):
        a_in = t + np.angle(1.0 - r / e)
        a_out = np.angle(-r) + np.angle(1.0 - e / np.where(inside, 2.0, r))
    return np.where(inside, a_in, a_out)


def magnitude_terms(roots: np.ndarray, t: np.ndarray, discrete: bool) -> np.ndarray:
    """``log|x(t) - r|`` for every root (rows) and contour parameter (columns)."""
    r = np.asarray(roots, complex)[:, None]
    t = np.asarray(t, float)[None, :]
    x = np.exp(1j * t) if discrete else 1j * t
    with np.errstate(divide="ignore"):
        return np.log(np.abs(x - r))


def _split_points(roots: np.ndarray, discrete: bool) -> list[float]:
    """Contour parameters between which every term of every root is monotone."""
    out: list[float] = []
    for r in np.asarray(roots, complex):
        if not discrete:
            out.append(abs(r.imag))
            continue
        phi, m = float(np.angle(r)), abs(r)
        cands = [phi, phi + math.pi]
        if m > 1.0:
            a = math.acos(min(1.0, 1.0 / m))
            cands += [phi + a, phi - a]
        for c in cands:
            c = math.remainder(c, 2 * math.pi)
            out.append(abs(c))
    return out


def _bisect_point(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    geo = (a > 0) & (b > 2.0 * a)
    return np.where(geo, np.sqrt(np.maximum(a, 1e-300) * b), 0.5 * (a + b))


def _root(fun, a: float, b: float, level: float) -> float:
    """Brent's root of ``fun(x, level)`` on [a, b], bracketed by the vectorised evaluation.

    The scalar evaluation can disagree with the vectorised one in sign at an end: a phase of
    exactly ±π at the Nyquist edge reads as +π in one and −π in the other. The end nearer the
    level is then the candidate; every candidate is verified afterwards (and dropped if it is
    not a crossing), so this never invents one.
    """
    fa, fb = fun(a, level), fun(b, level)
    if fa == 0.0 or (fa < 0) == (fb < 0):
        return a if abs(fa) <= abs(fb) else b
    if fb == 0.0:
        return b
    return float(brentq(fun, a, b, args=(level,), xtol=1e-15 * max(abs(a), abs(b)),
                        rtol=1e-15, maxiter=200))


def level_crossings(terms: Callable[[np.ndarray], np.ndarray], signs: np.ndarray, const: float,
                    *, lo: float, hi: float, grid: np.ndarray, splits: list[float],
                    period: float | None, tol: float) -> list[float]:
    """Contour parameters in ``[lo, hi]`` where ``f = const + signs @ terms(t)`` meets a level.

    The levels are ``0`` (``period`` None) or ``-pi + n*period``. ``terms(t)`` returns one row
    per root; ``grid`` and ``splits`` are the initial subdivision. Roots are returned sorted,
    merged within 1e-12 relative, and only where ``|f - level| <= tol`` (a jump of the branch
    at a root on the contour is not a crossing).
    """
    pts = np.unique(np.clip(np.concatenate([grid, [s for s in splits if lo < s < hi]]), lo, hi))
    if pts.size < 2:
        return []

    def fval(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T = terms(tt)
        return T, const + signs @ T if T.size else np.full(tt.shape, const)

    def shift(v):          # distance to the nearest level below, and the level index
        if period is None:
            return v, np.zeros_like(v)
        n = np.floor((v + math.pi) / period)
        return v - (-math.pi + n * period), n

    def lvl(n):
        return 0.0 if period is None else -math.pi + n * period

    a, b = pts[:-1], pts[1:]
    Ta, fa = fval(a)
    Tb, fb = fval(b)
    roots: list[float] = []
    suspicious: list[tuple[float, float, float]] = []   # (a, b, level) without a sign change

    def fun_scalar(x: float, level: float) -> float:
        return float(fval(np.array([x]))[1][0] - level)

    for _depth in range(_MAX_DEPTH):
        if a.size == 0:
            break
        inc = signs[:, None] * (Tb - Ta) if Ta.size else np.zeros((0, a.size))
        with np.errstate(invalid="ignore"):
            up = np.nansum(np.where(inc > 0, inc, 0.0), axis=0)
            down = -np.nansum(np.where(inc < 0, inc, 0.0), axis=0)
        fmin, fmax = np.minimum(fa, fb), np.maximum(fa, fb)
        lo_b = np.minimum(fa - down, fmin)
        hi_b = np.maximum(fa + up, fmax)
        if period is None:
            reach = (lo_b <= 0.0) & (hi_b >= 0.0)
        else:
            reach = np.ceil((lo_b + math.pi) / period) <= np.floor((hi_b + math.pi) / period)
        finite = np.isfinite(fa) & np.isfinite(fb)
        keep = reach | ~finite
        var = np.max(np.abs(Tb - Ta), axis=0) if Ta.size else np.zeros(a.size)
        with np.errstate(invalid="ignore"):
            resolved = (var <= RESOLUTION) & finite
        tiny = (b - a) <= 1e-13 * np.maximum(np.abs(b), 1e-300)
        final = keep & (resolved | tiny)
        for j in np.flatnonzero(final):
            if period is None:
                levels = [0.0]
            else:
                n_lo = math.ceil((lo_b[j] + math.pi) / period)
                n_hi = math.floor((hi_b[j] + math.pi) / period)
                levels = [lvl(n) for n in range(n_lo, n_hi + 1)]
            for L in levels:
                ga, gb = fa[j] - L, fb[j] - L
                if (ga < 0) != (gb < 0):
                    if ga == 0.0:
                        roots.append(float(a[j]))
                        continue
                    roots.append(_root(fun_scalar, float(a[j]), float(b[j]), L))
                else:
                    suspicious.append((float(a[j]), float(b[j]), L))
        go = keep & ~final
        if not np.any(go):
            a = a[:0]
            break
        a, b, fa, fb, Ta, Tb = a[go], b[go], fa[go], fb[go], Ta[:, go], Tb[:, go]
        m = _bisect_point(a, b)
        Tm, fm = fval(m)
        a = np.concatenate([a, m])
        b2 = np.concatenate([m, b])
        fa, fb = np.concatenate([fa, fm]), np.concatenate([fm, fb])
        Ta, Tb = np.concatenate([Ta, Tm], axis=1), np.concatenate([Tm, Tb], axis=1)
        b = b2
    # resolved intervals that reach a level without a sign change at their ends: sample them
    # inside (every root term is nearly linear there, so a crossing-and-return shows between
    # 9 samples); one whose samples come within 1e-4 of the level (the curve touches it) is
    # searched for an interior extremum beyond the level by a bounded Brent minimisation
    if suspicious:
        sa = np.array([x[0] for x in suspicious])
        sb = np.array([x[1] for x in suspicious])
        sl = np.array([x[2] for x in suspicious])
        frac = np.linspace(0.0, 1.0, 10)
        X = sa[:, None] + (sb - sa)[:, None] * frac[None, :]
        G = fval(X.ravel())[1].reshape(X.shape) - sl[:, None]
        for q in range(len(suspicious)):
            g, x, L = G[q], X[q], float(sl[q])
            flips = np.flatnonzero((g[:-1] < 0) != (g[1:] < 0))
            for f in flips:
                roots.append(_root(fun_scalar, float(x[f]), float(x[f + 1]), L))
            if flips.size or np.min(np.abs(g)) > 1e-4:
                continue
            sgn = 1.0 if g[0] > 0 else -1.0
            res = minimize_scalar(lambda t, sgn=sgn, L=L: sgn * fun_scalar(t, L),
                                  bounds=(float(x[0]), float(x[-1])), method="bounded",
                                  options={"xatol": 1e-14 * float(x[-1])})
            xm = float(res.x)
            if sgn * fun_scalar(xm, L) < 0:
                for lo_, hi_ in ((float(x[0]), xm), (xm, float(x[-1]))):
                    roots.append(_root(fun_scalar, lo_, hi_, L))
    out: list[float] = []
    for x in sorted(roots):
        v = fval(np.array([x]))[1][0]
        d = float(shift(np.array([v]))[0][0]) if period is not None else float(v)
        if period is not None:
            d = min(abs(d), abs(period - d))
        if not abs(d) <= tol:
            continue
        if out and abs(x - out[-1]) <= 1e-12 * max(abs(x), 1e-300):
            continue
        out.append(x)
    return out
