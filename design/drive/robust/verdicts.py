"""Verdict numbers of a batch of loops, vectorised over the draws.

The same definitions as :func:`design.drive.stability.analyse_loop` (tested against it on the same
draws, ``tests/test_robust.py``): stability from the closed-loop eigenvalues; every gain
crossover bracketed on a log grid and refined by bisection, the phase margin the smallest
signed one, the delay margin the smallest ``(PM mod 360°)/ω``; the upper gain margin from the
phase crossovers with ``|L| < 1`` (and ``z = -1`` for discrete loops); the ``-3 dB`` bandwidth
of ``T = L/(1 + L)``; the unit-step overshoot and 5 % settling time of ``T`` from its modal
form (continuous: exact at any instant, crossings refined by bisection; discrete: exact at the
samples). A loop that is not stable gets NaN for every number (a spec on it fails).

May import: numpy, :mod:`design.drive.robust`, :mod:`design.drive.siso` and the standard
library.
"""

from __future__ import annotations

import math

import numpy as np

from design.drive.robust import lti
from design.drive.siso import pole_side

_PPD = 200          # grid points per decade (as analyse_loop)
_BISECT = 40
_STEP_N = 500


def _grid(roots: np.ndarray, dt: float | None) -> np.ndarray:
    mags = np.abs(roots if dt is None else np.log(np.where(roots == 0, 1e-300, roots)) / dt)
    mags = mags[np.isfinite(mags) & (mags > 1e-9)]
    lo = max(float(mags.min()) / 100.0 if mags.size else 1e-2, 1e-4)
    hi = float(mags.max()) * 100.0 if mags.size else 1e4
    if dt is not None:
        hi = math.pi / dt
        lo = min(lo, hi / 1e4)
    w = np.logspace(math.log10(lo), math.log10(hi), int(_PPD * math.log10(hi / lo)) + 2)
    if dt is not None:
        w = np.unique(np.concatenate([w, np.linspace(hi / 10, hi, 400)]))
        w = w[w <= hi]
    return w


def _x(w: np.ndarray, dt: float | None) -> np.ndarray:
    return 1j * w if dt is None else np.exp(1j * w * dt)


class _Loop:
    """Open loop of a batch as a product of factors (controller, delay, plant), each in modal
    form where its state matrix is diagonalisable (else by LU solves: a delay chain is a
    Jordan block), evaluated at any frequencies per row."""

    def __init__(self, factors: list[lti.Batch], dt: float | None):
        self.dt = dt
        self.parts = []
        for F in factors:
            lam, r, ok = lti.modal(F[0], F[1], F[2]) if F[0].shape[1] else (None, None, False)
            self.parts.append((F, lam, r, ok))

    def __call__(self, w: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """w (b, m) → L (b, m); ``rows`` selects the rows of the batch w belongs to."""
        x = _x(w, self.dt)
        out = np.ones(x.shape, complex)
        sel = slice(None) if rows is None else rows
        for F, lam, r, ok in self.parts:
            # a static or modal factor needs only its rows of D (no copy of A, B, C per step)
            if F[0].shape[1] == 0:
                out *= F[3][sel, 0, 0][:, None]
            elif ok:
                out *= lti.response(lam[sel], r[sel], F[3][sel, 0, 0], x)
            else:
                out *= lti.response_solve(tuple(M[sel] for M in F), x)
        return out


def _brackets(g: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every sign change of ``g`` (b, m) along the grid ``w``: (row index, lower, upper)."""
    s = np.sign(g)
    rows, j = np.nonzero(s[:, :-1] * s[:, 1:] < 0)
    return rows, w[j], w[j + 1]


def _bisect_joint(loop: _Loop, searches: list[tuple]) -> list[np.ndarray]:
    """The roots of several bracketed searches on one loop by geometric bisection, each
    ``(g, rows, lo, hi)`` with ``g(rows, L)`` the function of ``L`` at ``rows`` whose sign
    changes in ``[lo, hi]``. One evaluation of ``L`` per step serves them all (the same
    numbers as one bisection per search: every operation is elementwise)."""
    cuts = np.cumsum([len(r) for _, r, _, _ in searches])[:-1]
    rows = np.concatenate([r for _, r, _, _ in searches])
    if rows.size == 0:
        return [np.zeros(0) for _ in searches]
    lo = np.concatenate([a for _, _, a, _ in searches])
    hi = np.concatenate([b for _, _, _, b in searches])

    def f(om: np.ndarray) -> np.ndarray:
        parts = np.split(_at(loop, rows, om), cuts)
        return np.concatenate([g(r, L) for (g, r, _, _), L in zip(searches, parts,
                                                                  strict=True)])

    flo = f(lo)
    for _ in range(_BISECT):
        mid = np.sqrt(lo * hi)
        fm = f(mid)
        left = np.sign(fm) == np.sign(flo)
        lo, flo = np.where(left, mid, lo), np.where(left, fm, flo)
        hi = np.where(left, hi, mid)
    return np.split(np.sqrt(lo * hi), cuts)


def _at(loop: _Loop, rows: np.ndarray, om: np.ndarray) -> np.ndarray:
    """L of row ``rows[q]`` at ``om[q]``."""
    return loop(om[:, None], rows)[:, 0]


def _stable(poles: np.ndarray, dt: float | None) -> np.ndarray:
    # the verdicts' rule, each row at its own frequency scale (no absolute 1 rad/s)
    return np.all(pole_side(poles, dt=dt) < 0, axis=1)


def _reduce(rows: np.ndarray, vals: np.ndarray, b: int, op, empty: float) -> np.ndarray:
    out = np.full(b, empty)
    if rows.size:
        op.at(out, rows, vals)
    return out


def loop_metrics(factors: list[lti.Batch], dt: float | None) -> dict[str, np.ndarray]:
    """Verdict numbers of each row of the open loop ``L`` = the series of ``factors`` (the
    first factor's output drives the second, ...; dt None: continuous).

    Keys: ``stable`` (bool), ``stability_degree`` (``-max Re p`` or ``1 - max|z|``),
    ``phase_margin_deg``, ``delay_margin_s``, ``gain_margin_upper`` (factor),
    ``crossover_first_rad_s`` / ``crossover_last_rad_s`` (lowest / highest gain crossover),
    ``bandwidth_rad_s``, ``overshoot``, ``settling_time_s``; NaN where the loop is not stable
    (inf where analyse_loop reports inf: no crossing)."""
    L = factors[0]
    for F in factors[1:]:
        L = lti.series(L, F)
    b = L[0].shape[0]
    T = lti.feedback(L)
    cl, V = np.linalg.eig(T[0])
    stable = _stable(cl, dt)
    degree = (-np.max(cl.real, axis=1) if dt is None else 1.0 - np.max(np.abs(cl), axis=1))
    loop = _Loop(factors, dt)
    roots = np.concatenate([np.linalg.eigvals(L[0]).ravel(), cl.ravel()])
    w = _grid(roots, dt)
    W = np.broadcast_to(w, (b, w.size))
    H = loop(W)
    out: dict[str, np.ndarray] = {"stable": stable, "stability_degree": degree}

    # the three bracketed searches, bisected together: gain crossovers (log |L| = 0), phase
    # crossovers (Im L = 0, kept with Re L < 0) and the -3 dB bandwidth of T (|T(0)| from the
    # closed loop at x0, the first grid point below it)
    x0 = np.full((b, 1), 0.0 if dt is None else 1.0, dtype=complex)
    with np.errstate(all="ignore"):
        t0 = np.abs(lti.response_solve(T, x0)[:, 0])
        tw = np.abs(H / (1.0 + H))
    target = t0 / math.sqrt(2.0)
    below = tw < target[:, None]
    j = np.argmax(below, axis=1)
    idx = np.flatnonzero(below.any(axis=1) & (j > 0))

    def f_bw(r, h):
        return np.abs(h / (1.0 + h)) - target[r]

    gain = (lambda r, h: np.log(np.abs(h)), *_brackets(np.log(np.abs(H)), w))
    phase = (lambda r, h: h.imag, *_brackets(H.imag, w))
    om_g, om_p, om_bw = _bisect_joint(loop, [gain, phase, (f_bw, idx, w[j[idx] - 1], w[j[idx]])])

    rows = gain[1]
    ph = np.degrees(np.angle(_at(loop, rows, om_g)))
    pm = ph + 180.0 - 360.0 * np.round((ph + 180.0) / 360.0)
    dm = np.radians(np.mod(pm, 360.0)) / om_g
    out["phase_margin_deg"] = _reduce(rows, pm, b, np.minimum, math.inf)
    out["delay_margin_s"] = _reduce(rows, dm, b, np.minimum, math.inf)
    first = _reduce(rows, om_g, b, np.minimum, math.inf)
    out["crossover_first_rad_s"] = np.where(np.isfinite(first), first, math.nan)
    last = _reduce(rows, om_g, b, np.maximum, -math.inf)
    out["crossover_last_rad_s"] = np.where(np.isfinite(last), last, math.nan)

    # the upper gain margin from the phase crossovers with |L| < 1 and, discrete, z = -1
    rows = phase[1]
    v = _at(loop, rows, om_p)
    keep = (v.real < 0) & (np.abs(v) < 1.0)
    gm = _reduce(rows[keep], 1.0 / np.abs(v[keep]), b, np.minimum, math.inf)
    if dt is not None:
        vn = _at(loop, np.arange(b), np.full(b, math.pi / dt))
        gm = np.where((vn.real < 0) & (np.abs(vn) < 1.0), np.minimum(gm, 1.0 / np.abs(vn)), gm)
    out["gain_margin_upper"] = gm
    bw = np.full(b, math.inf)
    bw[idx] = om_bw
    out["bandwidth_rad_s"] = bw

    os_, ts = _step(T, cl, V, dt, stable)
    out["overshoot"], out["settling_time_s"] = os_, ts
    for k in list(out):
        if k not in ("stable", "stability_degree"):
            out[k] = np.where(stable, out[k], math.nan)
    return out


def _step(T: lti.Batch, lam: np.ndarray, V: np.ndarray, dt: float | None, stable: np.ndarray,
          band: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Overshoot and settling time of the unit step of each stable row of ``T``.

    The response comes from the modal form (exact at any instant). It is evaluated on a grid
    that is linear near the start and geometric up to the horizon (``10/sigma`` of the slowest
    pole, tripled until the last 10 % stays within a quarter of the band, as step_metrics),
    then densely inside the grid interval of the last band exit and of the peak; continuous
    instants are refined by bisection, discrete ones are the sample instants."""
    b = lam.shape[0]
    os_, ts = np.full(b, math.nan), np.full(b, math.nan)
    idx = np.flatnonzero(stable)
    if idx.size == 0:
        return os_, ts
    lam = lam[idx]
    _, B, C, D = (M[idx] for M in T)
    w_ = np.linalg.solve(V[idx], B.astype(complex))[:, :, 0]
    r = (C.astype(complex) @ V[idx])[:, 0, :] * w_
    d = D[:, 0, 0]
    cont = dt is None
    if cont:
        yss = d - np.sum(r / lam, axis=1).real
        horizon = 10.0 / np.min(-lam.real, axis=1)
        fast = 1.0 / np.max(np.abs(lam), axis=1)
        coef = r / lam
    else:
        yss = d + np.sum(r / (1.0 - lam), axis=1).real
        rmax = np.max(np.abs(lam), axis=1)
        with np.errstate(divide="ignore"):
            horizon = np.where(rmax > 0, 10.0 / (-np.log(rmax) / dt), 0.0)
        horizon = np.maximum(horizon, (lam.shape[1] + 2) * dt)
        coef = r / (1.0 - lam)
        with np.errstate(divide="ignore"):
            loglam = np.log(lam.astype(complex))     # lam = 0: log = -inf, exp(-inf n) = 0

    # only Re y is read: of each conjugate pair one mode, its coefficient doubled, gives the
    # pair's real part (real modes count once), so half the complex exponentials; the modes a
    # row keeps come first and the ragged tail is padded with zero coefficients
    keep = lam.imag >= 0
    order = np.argsort(~keep, axis=1, kind="stable")
    n_keep = int(np.max(np.sum(keep, axis=1)))
    order = order[:, :n_keep]
    weight = np.where(lam.imag > 0, 2.0, 1.0) * keep
    coef = np.take_along_axis(coef * weight, order, axis=1)
    lam_k = np.take_along_axis(lam if cont else loglam, order, axis=1)

    def y(q, t):          # rows q (m,) at instants t (m, p), normalised by y_ss
        # y = y_ss + sum c_k e^(lam_k t) (discrete: y_ss - sum c_k lam_k^n), by exp rather than
        # expm1 of d + sum c_k (e^(lam_k t) - 1): complex expm1 costs 2.4 exp (five libm
        # calls) and was most of the gate's time; y differs by ~1e-16 of y_ss
        if cont:
            v = np.einsum("qk,qmk->qm", coef[q], np.exp(lam_k[q][:, None, :] * t[:, :, None]))
        else:
            n = np.rint(t / dt)
            v = -np.einsum("qk,qmk->qm", coef[q], np.exp(lam_k[q][:, None, :] * n[:, :, None]))
        return 1.0 + v.real / yss[q][:, None]

    q = np.arange(idx.size)
    for _ in range(6):
        if cont:
            t = np.sort(np.concatenate([
                np.linspace(0.0, 1.0, _STEP_N)[None, :] * horizon[:, None],
                np.geomspace(np.minimum(fast / 20, horizon / 1e6), horizon, _STEP_N).T],
                axis=1), axis=1)
        else:
            n_end = np.ceil(horizon / dt)
            nn = np.concatenate([np.broadcast_to(np.arange(_STEP_N, dtype=float),
                                                 (idx.size, _STEP_N)),
                                 np.rint(np.geomspace(_STEP_N, np.maximum(n_end, _STEP_N),
                                                      _STEP_N)).T], axis=1)
            t = np.sort(nn, axis=1) * dt
        yn = y(q, t)
        m = t.shape[1]
        tail = np.where(t >= 0.9 * t[:, -1:], yn, 1.0)
        settled = np.all(np.abs(tail - 1.0) <= band / 4.0, axis=1)
        if settled.all():
            break
        horizon = np.where(settled, horizon, 3.0 * horizon)
    # the last exit from the band: densely inside its grid interval
    out_band = np.abs(yn - 1.0) > band
    anyout = out_band.any(axis=1)
    i = m - 1 - np.argmax(out_band[:, ::-1], axis=1)
    lo, hi = t[q, i], t[q, np.minimum(i + 1, m - 1)]
    tsv = np.zeros(idx.size)
    e = np.flatnonzero(anyout)
    if e.size:
        tt = _dense(lo[e], hi[e], dt)
        ob = np.abs(y(e, tt) - 1.0) > band
        k = tt.shape[1] - 1 - np.argmax(ob[:, ::-1], axis=1)
        a, c = tt[np.arange(e.size), k], tt[np.arange(e.size), np.minimum(k + 1, tt.shape[1] - 1)]
        if cont:
            for _ in range(_BISECT):
                mid = 0.5 * (a + c)
                outside = np.abs(y(e, mid[:, None])[:, 0] - 1.0) > band
                a, c = np.where(outside, mid, a), np.where(outside, c, mid)
            tsv[e] = 0.5 * (a + c)
        else:
            tsv[e] = a + dt
    # the peak: densely around the largest grid value
    j = np.argmax(yn, axis=1)
    tt = _dense(t[q, np.maximum(j - 1, 0)], t[q, np.minimum(j + 1, m - 1)], dt)
    ytt = y(q, tt)
    peak = np.maximum(np.max(ytt, axis=1), yn[q, j])
    if cont:
        k = np.argmax(ytt, axis=1)
        a = tt[q, np.maximum(k - 1, 0)]
        c = tt[q, np.minimum(k + 1, tt.shape[1] - 1)]
        for _ in range(_BISECT):     # y' = sum r e^(lam t) changes sign at the peak
            mid = 0.5 * (a + c)
            rising = (np.sum(r * np.exp(lam * mid[:, None]), axis=1).real / yss) > 0
            a, c = np.where(rising, mid, a), np.where(rising, c, mid)
        peak = np.maximum(peak, y(q, (0.5 * (a + c))[:, None])[:, 0])
    os_[idx] = np.maximum(0.0, peak - 1.0)
    ts[idx] = tsv
    return os_, ts


def _dense(lo: np.ndarray, hi: np.ndarray, dt: float | None, n: int = 257) -> np.ndarray:
    """Instants between ``lo`` and ``hi`` per row: ``n`` linear ones, or (discrete) every
    sample instant when there are at most 4096 of them."""
    if dt is None:
        return lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, n)[None, :]
    span = int(np.max(np.rint((hi - lo) / dt))) + 1
    if span <= 4096:
        return np.minimum(lo[:, None] + np.arange(span)[None, :] * dt, hi[:, None])
    return np.rint((lo[:, None] + (hi - lo)[:, None] * np.linspace(0, 1, 4096)) / dt) * dt


def frequency_response(factors: list[lti.Batch], dt: float | None, w: np.ndarray) -> np.ndarray:
    """The open loop of every row at the frequencies ``w`` (m,) → (b, m)."""
    b = factors[0][0].shape[0]
    return _Loop(factors, dt)(np.broadcast_to(np.asarray(w, float), (b, len(w))))
