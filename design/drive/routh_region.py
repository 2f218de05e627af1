"""The two-gain stability region of a PI loop in (k, i) (thesis Section 5.3.2, Fig. 5.13).

For each proportional gain ``k``, :func:`stability_region` returns the stable integral gains
``i`` (:class:`StabilityRegion`) from the closed-loop state space (exact crossing candidates
along ``i``, Brent-polished boundaries, eigenvalue cross-checks, the Routh verdict of
:func:`design.drive.routh.routh_stable` in every cell for a characteristic polynomial);
:func:`pi_characteristic_polynomial` gives that polynomial of a plant with ``C = k + i/s``.
May import numpy, scipy, python-control, :mod:`design.drive.routh`, :mod:`design.drive.realisation`
and :mod:`sysid`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import control as ct
import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from design.drive.routh import routh_stable
from design.drive.siso import classify_poles, pole_side
from sysid.errors import DataError
from sysid.serial import Record

__all__ = ["StabilityRegion", "stability_region", "pi_characteristic_polynomial"]

try:   # numpy's own LAPACK gufunc behind np.linalg.eigvals
    from numpy.linalg import _umath_linalg
    _GEEV = _umath_linalg.eigvals
except (ImportError, AttributeError):   # pragma: no cover - another numpy layout
    _GEEV = None


def _eigvals(M: np.ndarray) -> np.ndarray:
    """``np.linalg.eigvals`` of real matrices (a stack too), complex-typed: the same gufunc on
    the same matrices, so the same numbers, without its per-call type and finiteness checks
    (as much as the 8x8 QR itself; the region's rows make ~10^4 such calls). A NaN (a
    non-finite matrix, QR not converged) goes to numpy's own call, which raises."""
    if _GEEV is not None:
        with np.errstate(all="ignore"):
            w = _GEEV(M, signature="d->D")
        if not np.isnan(w).any():
            return w
    return np.asarray(np.linalg.eigvals(M), dtype=complex)


def _kron_sum(A: np.ndarray) -> np.ndarray:
    """``kron(A, I) + kron(I, A)`` by the same products as ``np.kron`` (its broadcast outer
    product), without its axis bookkeeping."""
    n = A.shape[0]
    eye = np.eye(n)
    return ((A[:, None, :, None] * eye[None, :, None, :]).reshape(n * n, n * n)
            + (eye[:, None, :, None] * A[None, :, None, :]).reshape(n * n, n * n))


@dataclass(frozen=True)
class StabilityRegion(Record):
    """For each ``k[j]`` the stable integral gains ``i`` in ``(i_min, i_max]``.

    ``intervals[j]`` lists every stable interval ``(lo, hi)`` (open; ``hi = i_max`` when the
    loop is still stable at ``i_max``). ``i_upper[j]`` is the top of the highest one;
    ``status[j]``: ``"bounded"`` (a boundary below ``i_max``), ``"at_i_max"`` (stable up to
    ``i_max``), ``"none"`` (no stable ``i``; ``i_upper`` None).
    ``contiguous[j]`` is False when there are several stable intervals. ``cross_check[j]``:
    every boundary has the right-most closed-loop eigenvalue on the imaginary axis
    (``|max Re| <= 1e-6 max(1, |pole|)``), all eigenvalues in the LHP just inside the interval
    and one in the RHP just outside (relative step 1e-4); True for rows without a boundary.
    ``max_real_part_at_boundary[j]`` is that right-most real part at ``i_upper`` (None without a
    boundary). ``routh_agrees[j]``: the Routh verdict equals the eigenvalue verdict in every
    cell of ``i >= 1e-6 i_max`` (None when a plant, not a characteristic polynomial, was given).
    """

    k: tuple[float, ...]
    i_upper: tuple[float | None, ...]
    status: tuple[str, ...]
    contiguous: tuple[bool, ...]
    cross_check: tuple[bool, ...]
    max_real_part_at_boundary: tuple[float | None, ...]
    i_min: float
    i_max: float
    intervals: tuple[tuple[tuple[float, float], ...], ...] = ()
    routh_agrees: tuple[bool, ...] | None = None

    _derived_keys: ClassVar[frozenset[str]] = frozenset({"all_cross_checks_pass"})

    @property
    def all_cross_checks_pass(self) -> bool:
        return bool(np.all(self.cross_check))

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "all_cross_checks_pass": self.all_cross_checks_pass}


def _affine_from_poly(fn: Callable[[float, float], Sequence[float]], k: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``A(i) = A0 + i A1``: the companion matrix of ``fn(k, i)`` (affine in ``i`` with a
    leading coefficient that does not depend on ``i``, as for a PI on a proper plant)."""
    c0 = np.asarray(fn(k, 0.0), dtype=float)
    c1 = np.asarray(fn(k, 1.0), dtype=float) - c0
    c2 = np.asarray(fn(k, 2.0), dtype=float) - c0
    if c0.shape != c1.shape or not np.allclose(c2, 2 * c1, rtol=1e-9, atol=1e-12 * np.max(
            np.abs(c2), initial=1.0)):
        raise DataError("char_poly_fn(k, i) must be affine in i (a PI controller's "
                        "characteristic polynomial)")
    if c0[0] == 0 or c1[0] != 0:
        raise DataError("the leading coefficient of char_poly_fn(k, i) must be non-zero and "
                        "independent of i")
    n = c0.size - 1
    A0, A1 = np.zeros((n, n)), np.zeros((n, n))
    A0[0, :], A1[0, :] = -c0[1:] / c0[0], -c1[1:] / c0[0]
    A0[1:, :-1] = np.eye(n - 1)
    return A0, A1


def _affine_from_plant(G: tuple[np.ndarray, ...], k: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop of ``C = k + i/s`` on the plant ``G = (A, B, C, D)``, state
    ``[x; integral of e]``: ``A(i) = A0 + i A1`` with ``alpha = 1/(1 + k D)``."""
    A, B, C, D = G
    d = float(D[0, 0])
    if abs(1.0 + k * d) <= 1e-12:
        raise DataError(f"the PI loop is ill-posed at k = {k:g} (1 + k D = 0)")
    al = 1.0 / (1.0 + k * d)
    n = A.shape[0]
    A0, A1 = np.zeros((n + 1, n + 1)), np.zeros((n + 1, n + 1))
    A0[:n, :n] = A - al * k * (B @ C)
    A0[n, :n] = -al * C[0]
    A1[:n, n] = al * B[:, 0]
    A1[n, n] = -al * d
    return A0, A1


def _crossing_candidates(A0: np.ndarray, A1: np.ndarray) -> np.ndarray:
    """Gains ``i`` at which two eigenvalues of ``A0 + i A1`` sum to zero (a real eigenvalue
    through 0 or a pair through the imaginary axis): the real finite eigenvalues of the pencil
    ``(A0 (+) A0, -(A1 (+) A1))`` of the Kronecker sums. Near-real ones are kept too (a spare
    candidate only splits a cell)."""
    K0, K1 = _kron_sum(A0), _kron_sum(A1)
    with np.errstate(all="ignore"):
        try:
            lam = scipy.linalg.eigvals(K0, -K1)
        except (np.linalg.LinAlgError, ValueError):
            return np.zeros(0)
    lam = lam[np.isfinite(lam)]
    lam = lam[np.abs(lam.imag) <= 1e-3 * np.maximum(np.abs(lam), 1e-300)]
    return np.unique(lam.real[lam.real > 0])


def stability_region(system: Any, k_values: Sequence[float], *, i_max: float,
                     i_min: float = 0.0, n_scan: int = 200, rtol: float = 1e-10,
                     check_routh: bool = True) -> StabilityRegion:
    """Stable integral gains ``i`` in ``(i_min, i_max]`` of a PI loop for each ``k``.

    ``system`` is the plant ``G`` (a continuous ``control.StateSpace`` or TF, the PI
    ``k + i/s`` in negative unity feedback; the working form) or a characteristic polynomial
    ``char_poly_fn(k, i)`` (see :func:`pi_characteristic_polynomial`), which is then realised
    by its companion matrix and also checked with :func:`routh_stable` in every cell.

    Exact along ``i``: the closed-loop matrix is affine, ``A(i) = A0 + i A1``, so every ``i``
    where an eigenvalue can cross the imaginary axis is a real eigenvalue of the Kronecker-sum
    pencil (:func:`_crossing_candidates`, the guardian map of the Hurwitz matrices). Those
    candidates, plus ``n_scan`` logarithmic points from ``1e-12 i_max`` (``i = 0`` itself puts
    the controller's integrator on the axis), split ``(i_min, i_max]`` into cells of constant
    verdict; each cell is classified by its closed-loop eigenvalues and each boundary polished
    by Brent's method on the right-most real part to ``rtol``.

    ``check_routh`` False leaves out the Routh cross-check of every cell (``routh_agrees``
    None): for callers that read only the region itself (the robust gate's band over the draws,
    where it was 40 % of the time).
    """
    if not (math.isfinite(i_max) and math.isfinite(i_min) and i_max > i_min >= 0.0):
        raise DataError(f"need finite 0 <= i_min < i_max, got i_min={i_min!r}, "
                        f"i_max={i_max!r}")
    if n_scan < 2:
        raise DataError(f"n_scan must be at least 2, got {n_scan!r}")
    ks = np.asarray(k_values, dtype=float).reshape(-1)
    if ks.size == 0 or not np.all(np.isfinite(ks)):
        raise DataError(f"k_values must be finite numbers, got {k_values!r}")
    poly = callable(system) and not isinstance(system, (ct.TransferFunction, ct.StateSpace))
    if not poly:
        if not isinstance(system, (ct.TransferFunction, ct.StateSpace)):
            raise DataError(f"system must be a plant (control.StateSpace or TransferFunction)"
                            f" or char_poly_fn(k, i), got {type(system).__name__}")
        if system.ninputs != 1 or system.noutputs != 1 or system.dt not in (None, 0):
            raise DataError("stability_region needs a continuous SISO plant")
        G = system if isinstance(system, ct.StateSpace) else _tf_as_ss(system)
    i_up = np.full(ks.size, np.nan)
    status: list[str] = []
    contiguous = np.ones(ks.size, dtype=bool)
    check = np.ones(ks.size, dtype=bool)
    max_re = np.full(ks.size, np.nan)
    agrees = np.ones(ks.size, dtype=bool)
    intervals: list[tuple[tuple[float, float], ...]] = []
    # a plant's rows are cached on its matrices (design evaluates the designed and the firmware
    # torque gains on one plant: the rows of every k but the gains' own are shared)
    key = None if poly else tuple((M.shape, M.tobytes()) for M in (
        np.asarray(X, dtype=float) for X in (G.A, G.B, G.C, G.D)))
    for j, k in enumerate(ks):
        args = (float(k), float(i_min), float(i_max), int(n_scan), float(rtol))
        row = (_region_row(system, True, check_routh, *args) if key is None else
               _plant_row(key, *args))
        intervals.append(row.bounds)
        agrees[j] = row.agrees
        if not row.bounds:
            status.append("none")
            continue
        contiguous[j], i_up[j], check[j], max_re[j] = (row.contiguous, row.i_upper, row.check,
                                                       row.max_re)
        status.append(row.status)
    return StabilityRegion(k=_floats(ks), i_upper=_floats(i_up), status=tuple(status),
                           contiguous=tuple(bool(x) for x in contiguous),
                           cross_check=tuple(bool(x) for x in check),
                           max_real_part_at_boundary=_floats(max_re),
                           i_min=float(i_min), i_max=float(i_max), intervals=tuple(intervals),
                           routh_agrees=(tuple(bool(x) for x in agrees)
                                         if poly and check_routh else None))


@dataclass(frozen=True)
class _Row:
    """One ``k`` of :func:`stability_region`: its stable intervals and their verdicts."""

    bounds: tuple[tuple[float, float], ...]
    agrees: bool
    contiguous: bool = True
    i_upper: float = math.nan
    check: bool = True
    max_re: float = math.nan
    status: str = "none"


@functools.lru_cache(maxsize=256)
def _plant_row(key: tuple, k: float, i_min: float, i_max: float, n_scan: int,
               rtol: float) -> _Row:
    """:func:`_region_row` of the plant whose ``(A, B, C, D)`` are ``key`` (shape and bytes
    of each: the same floats, so the same row)."""
    G = tuple(np.frombuffer(data, dtype=float).reshape(shape) for shape, data in key)
    return _region_row(G, False, False, k, i_min, i_max, n_scan, rtol)


@functools.lru_cache(maxsize=16)
def _scan(i_min: float, i_max: float, n_scan: int) -> np.ndarray:
    """The scan points of a row (the same for every row of a region; read-only)."""
    scan = np.geomspace(max(i_min, i_max * 1e-12), i_max, n_scan)
    scan.flags.writeable = False
    return scan


def _region_row(system: Any, poly: bool, check_routh: bool, k: float, i_min: float,
                i_max: float, n_scan: int, rtol: float) -> _Row:
    """The stable intervals of ``i`` at ``k`` (:func:`stability_region`): ``system`` is the
    characteristic polynomial ``char(k, i)`` (``poly``) or the plant's ``(A, B, C, D)``."""
    scan = _scan(i_min, i_max, n_scan)
    A0, A1 = _affine_from_poly(system, k) if poly else _affine_from_plant(system, k)

    def re_max(i: float) -> tuple[float, float]:
        e = _eigvals(A0 + i * A1)
        m = int(np.argmax(e.real))
        return float(e.real[m]), float(abs(e[m]))

    def stable(i: float) -> bool:
        # every eigenvalue left of the axis relative to itself (a pole at -1e-8 beside one
        # at -1e8 is stable; an absolute -64 eps ||A|| would call it marginal), the small
        # ones recomputed from the inverse, where they are the large ones
        e = _eigvals_small_refined(A0 + i * A1)
        return e is not None and classify_poles(e, dt=None, scale=0.0) == "stable"

    cand = _crossing_candidates(A0, A1)
    pts = np.unique(np.concatenate([[i_min], scan, cand[(cand > i_min) & (cand < i_max)],
                                    [i_max]]))
    pts = pts[np.concatenate([[True], np.diff(pts) > 1e-9 * pts[1:]])]
    mids = np.where(pts[:-1] > 0, np.sqrt(pts[:-1] * pts[1:]), 0.5 * (pts[:-1] + pts[1:]))
    cell = _stable_cells(A0, A1, mids)
    if i_min == 0.0:
        # the controller's integrator pole -> 0 as i -> 0+: leading cells whose right-most
        # eigenvalue is that vanishing pole take the verdict of the first resolved cell
        lead = 0
        while lead < cell.size and not cell[lead] and abs(re_max(float(mids[lead]))[0]) \
                <= 1e-6 and mids[lead] <= 1e-6 * i_max:
            lead += 1
        if 0 < lead < cell.size and cell[lead]:
            cell[:lead] = True
    cell_top = np.append(cell[1:], False)
    agrees = True
    if poly and check_routh:   # Routh's test does not resolve i < 1e-6 i_max
        agrees = all(routh_stable(system(k, float(m))) == c
                     for m, c in zip(mids, cell, strict=True) if m >= 1e-6 * i_max)
    bounds: list[tuple[float, float]] = []
    start = None
    for c_idx, c in enumerate(cell):
        if c and start is None:
            start = float(pts[c_idx]) if c_idx == 0 else _polish_boundary(
                re_max, float(mids[c_idx - 1]), float(mids[c_idx]), rtol,
                edge=float(pts[c_idx]))
        if c and not cell_top[c_idx]:
            end = float(pts[-1]) if c_idx == len(cell) - 1 else _polish_boundary(
                re_max, float(mids[c_idx]), float(mids[c_idx + 1]), rtol,
                edge=float(pts[c_idx + 1]))
            bounds.append((start, end))
            start = None
    if not bounds:
        return _Row(bounds=(), agrees=agrees)
    top = bounds[-1][1]
    edges = [b for iv in bounds for b in iv if i_min < b < i_max]
    ok = True
    for b in edges:
        re_b, mag_b = re_max(b)
        inside = any(lo < b * (1 - 1e-4) < hi or lo < b * (1 + 1e-4) < hi
                     for lo, hi in bounds)
        below, above = stable(b * (1 - 1e-4)), stable(b * (1 + 1e-4))
        ok &= bool(abs(re_b) <= 1e-6 * max(1.0, mag_b) and inside and below != above)
    at_max = top >= i_max
    return _Row(bounds=tuple(bounds), agrees=agrees, contiguous=len(bounds) == 1, i_upper=top,
                check=ok, max_re=math.nan if at_max else re_max(top)[0],
                status="at_i_max" if at_max else "bounded")


def _stable_cells(A0: np.ndarray, A1: np.ndarray, ivals: np.ndarray) -> np.ndarray:
    """``stable(i)`` of :func:`stability_region` for every ``i`` of ``ivals``: the steps of
    :func:`_eigvals_small_refined` and :func:`classify_poles` on the stack of matrices, with
    batched LAPACK calls (the same routine on the same matrices, so the same verdicts; the
    per-cell loop was most of the robust gate's time)."""
    ivals = np.asarray(ivals, dtype=float)
    if ivals.size == 0:
        return np.zeros(0, dtype=bool)
    M = A0 + ivals[:, None, None] * A1
    e = _eigvals(M)
    mag = np.abs(e)
    small = mag < 1e-6 * np.max(mag, axis=1, initial=0.0)[:, None]
    out = np.all((pole_side(e, dt=None, scale=0.0) < 0) | small, axis=1)
    rows = np.flatnonzero(np.any(small, axis=1) & out)
    if rows.size == 0:
        return out
    try:
        with np.errstate(all="ignore"):
            inv = np.linalg.solve(M[rows], np.broadcast_to(np.eye(M.shape[1]), M[rows].shape))
    except np.linalg.LinAlgError:   # one of them singular: one by one, as the scalar path
        for r in rows:
            er = _eigvals_small_refined(M[r])
            out[r] = er is not None and classify_poles(er, dt=None, scale=0.0) == "stable"
        return out
    finite = np.all(np.isfinite(inv), axis=(1, 2))
    out[rows[~finite]] = False
    rows, inv = rows[finite], inv[finite]
    if rows.size == 0:
        return out
    mu = _eigvals(inv)
    mu = np.take_along_axis(mu, np.argsort(-np.abs(mu), axis=1), axis=1)
    top = np.arange(mu.shape[1]) < np.sum(small[rows], axis=1)[:, None]   # the largest ones
    with np.errstate(divide="ignore", invalid="ignore"):   # 1/0: those rows fail on mu != 0
        ok = np.all(~top | ((mu != 0) & (pole_side(1.0 / mu, dt=None, scale=0.0) < 0)), axis=1)
    out[rows] = ok
    return out


def _eigvals_small_refined(M: np.ndarray) -> np.ndarray | None:
    """Eigenvalues of ``M`` with those below 1e-6 of the largest recomputed as the reciprocals
    of the largest eigenvalues of ``M^-1`` (QR resolves an eigenvalue to ``eps ||M||``
    absolutely; the inverse puts the small ones on top). None when ``M`` is singular."""
    e = _eigvals(M)
    big = float(np.max(np.abs(e), initial=0.0))
    small = np.abs(e) < 1e-6 * big
    if not np.any(small):
        return e
    try:
        with np.errstate(all="ignore"):
            inv = np.linalg.solve(M, np.eye(M.shape[0]))
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(inv)):
        return None
    mu = _eigvals(inv)
    top = mu[np.argsort(-np.abs(mu))[: int(np.sum(small))]]
    if np.any(top == 0):
        return None
    return np.concatenate([e[~small], 1.0 / top])


def _floats(x: np.ndarray) -> tuple[float | None, ...]:
    """Floats of an array, NaN (no value) as None."""
    return tuple(None if math.isnan(v) else float(v) for v in np.asarray(x, float))


def _polish_boundary(re_max, a: float, b: float, rtol: float, *, edge: float) -> float:
    """The ``i`` in ``[a, b]`` where the right-most eigenvalue crosses the imaginary axis;
    ``edge``, the cell edge between the two cells (a crossing candidate), when the right-most
    real part shows no sign change on ``[a, b]`` (a pair crossing inside a narrow cell of
    candidates: the old midpoint of ``a`` and ``b`` put the thesis torque loop's bound at 937
    instead of 952.8)."""
    fa, fb = re_max(a)[0], re_max(b)[0]
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if fa * fb > 0:
        return edge
    return float(brentq(lambda x: re_max(x)[0], a, b, xtol=rtol * b, rtol=max(rtol, 1e-15)))


def _tf_as_ss(G: Any) -> ct.StateSpace:
    from design.drive.realisation import tf_realisation

    return tf_realisation(G, what="plant G").ss


def pi_characteristic_polynomial(G: Any) -> Callable[[float, float], np.ndarray]:
    """``char(k, i)`` of the unity feedback loop of a continuous plant ``G = num/den`` with the
    PI controller ``C = k + i/s`` (thesis (5.10)/(5.11)): ``den*s + (k*s + i)*num``.
    """
    if not isinstance(G, (ct.TransferFunction, ct.StateSpace)):
        raise DataError(f"G must be a control.TransferFunction, got {type(G).__name__}")
    if G.ninputs != 1 or G.noutputs != 1:
        raise DataError("G must be SISO")
    if G.dt not in (None, 0):
        raise DataError(f"G must be continuous for the s-domain PI polynomial, got dt={G.dt}; "
                        f"use design.drive.stability.analyse_loop for discrete loops")
    tf = ct.tf(G) if isinstance(G, ct.StateSpace) else G
    num = np.trim_zeros(np.asarray(tf.num[0][0], dtype=float), "f")
    den = np.trim_zeros(np.asarray(tf.den[0][0], dtype=float), "f")
    if num.size == 0:
        num = np.zeros(1)
    # den*s + (k s + i)*num with the vectors laid out once: the region scans call this a few
    # thousand times (np.polymul/np.polyadd cost ~0.2 ms a call in their poly1d wrappers)
    size = max(den.size, num.size) + 1
    den_s = np.zeros(size)
    den_s[size - den.size - 1:size - 1] = den
    n_k = np.zeros(size)
    n_k[size - num.size - 1:size - 1] = num       # num * s
    n_i = np.zeros(size)
    n_i[size - num.size:] = num                   # num * 1

    def char(k: float, i: float) -> np.ndarray:
        return den_s + (float(k) * n_k + float(i) * n_i)

    return char
