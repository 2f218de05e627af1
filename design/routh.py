"""Routh-Hurwitz tables and two-gain stability regions (thesis Section 5.3.2).

The thesis checks the seventh-order denominator of the torque loop ``W_tau(s)`` with the
Routh-Hurwitz criterion and finds that, for a given ``k_tau``, stability limits the integral gain
``i_tau`` (Section 5.3.2, Fig. 5.13, Table 5.8). :func:`routh_table` builds the table for any
real polynomial; :func:`stability_region` returns, for each proportional gain ``k``, the largest
integral gain ``i`` for which the closed loop is stable, cross-checked against ``np.roots``.

Numerics (see ``docs/stability.md``):

* the polynomial is scaled to ``max|c| = 1`` (positive leading coefficient), and every new row
  is scaled to ``max|row| = 1``: a positive factor per row leaves the signs of the first column
  unchanged and keeps the entries of order one;
* an entry is zero when it is below ``zero_tol`` times the magnitude of the two products it is
  computed from (a relative cancellation test, not an absolute threshold);
* a zero first-column element in a non-zero row is replaced by ``epsilon * max|row|`` (the
  epsilon method, ``epsilon = 1e-6`` by default); the table is rebuilt with ``epsilon * 1e-3``
  and the sign count must agree (``epsilon_consistent``); if it does not, the larger RHP count
  is reported;
* a row of zeros is replaced by the derivative of the auxiliary polynomial formed from the row
  above; the auxiliary polynomial's roots (computed in ``u = s^2``) give the roots symmetric
  about the origin, and those on the imaginary axis are reported.

``stable`` is True only for a table without special cases and without sign changes: a zero in
the first column always means a root on or right of the imaginary axis.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import control as ct
import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from sysid.errors import DataError
from sysid.serial import plain

__all__ = [
    "RouthSpecialCase",
    "RouthTable",
    "StabilityRegion",
    "pi_characteristic_polynomial",
    "routh_stable",
    "routh_table",
    "stability_region",
]


@dataclass(frozen=True)
class RouthSpecialCase:
    """A special case met while building the table.

    ``kind`` is ``"epsilon"`` (zero first element of the row of power ``power``, replaced by
    epsilon) or ``"zero_row"`` (the row of power ``power`` was all zeros and was replaced by the
    derivative of the auxiliary polynomial ``auxiliary`` (coefficients, highest power first) built
    from the row of power ``power + 1``).
    """

    kind: Literal["epsilon", "zero_row"]
    power: int
    auxiliary: tuple[float, ...] | None

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "power": self.power, "auxiliary": plain(self.auxiliary)}


@dataclass(frozen=True)
class RouthTable:
    """The Routh array of a polynomial and its verdict.

    ``coefficients`` are the input coefficients (highest power first, leading zeros removed);
    ``rows[j]`` is the row of power ``powers[j]`` (each row scaled to ``max|entry| = 1``, signs
    and ratios as in the textbook table, with epsilon substituted where it occurred);
    ``first_column`` the first entries; ``sign_changes`` their sign changes, equal to
    ``rhp_roots``, the number of roots with positive real part; ``imaginary_axis_roots`` the
    roots on the imaginary axis found from auxiliary polynomials; ``status`` is ``"stable"``
    (all roots in the open left half-plane), ``"marginal"`` (no RHP root, simple imaginary-axis
    roots) or ``"unstable"``.
    """

    coefficients: tuple[float, ...]
    degree: int
    powers: tuple[int, ...]
    rows: tuple[tuple[float, ...], ...]
    first_column: tuple[float, ...]
    sign_changes: int
    rhp_roots: int
    imaginary_axis_roots: tuple[complex, ...]
    status: Literal["stable", "marginal", "unstable"]
    special_cases: tuple[RouthSpecialCase, ...]
    epsilon: float
    epsilon_consistent: bool
    rhp_roots_from: str = "table"

    @property
    def stable(self) -> bool:
        return self.status == "stable"

    @property
    def marginal(self) -> bool:
        return self.status == "marginal"

    def to_dict(self) -> dict[str, Any]:
        return {
            "coefficients": plain(self.coefficients), "degree": self.degree,
            "powers": list(self.powers), "rows": plain(self.rows),
            "first_column": plain(self.first_column), "sign_changes": self.sign_changes,
            "rhp_roots": self.rhp_roots,
            "imaginary_axis_roots": plain(self.imaginary_axis_roots),
            "status": self.status, "stable": self.stable, "marginal": self.marginal,
            "special_cases": [c.to_dict() for c in self.special_cases],
            "epsilon": self.epsilon, "epsilon_consistent": self.epsilon_consistent,
            "rhp_roots_from": self.rhp_roots_from,
        }


def _clean_coeffs(coeffs: Sequence[float], what: str) -> np.ndarray:
    try:
        c = np.asarray(coeffs, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{what} must be a sequence of real numbers (highest power first), "
                        f"got {coeffs!r}") from None
    if c.ndim != 1 or c.size == 0:
        raise DataError(f"{what} must be a 1-D sequence of coefficients, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise DataError(f"{what} has non-finite coefficients: {c.tolist()}")
    nz = np.flatnonzero(c)
    if nz.size == 0:
        raise DataError(f"{what} is the zero polynomial; it has no defined roots")
    return c[nz[0]:]


def _axis_roots_of_aux(aux: np.ndarray, power: int) -> tuple[list[complex], bool]:
    """Imaginary-axis roots of the even/odd auxiliary polynomial and whether any is repeated."""
    # aux[j] multiplies s^(power - 2j)
    roots: list[complex] = []
    repeated = False
    if power % 2 == 1:
        roots.append(0j)  # A(s) = s * q(s^2), q of degree (power-1)/2
    q = np.trim_zeros(np.asarray(aux, dtype=float), "f")
    if q.size > 1:
        u = np.roots(q)
        # polish each u with Newton steps on q
        dq = np.polyder(q)
        for _ in range(3):
            d = np.polyval(dq, u)
            ok = d != 0
            u = np.where(ok, u - np.polyval(q, u) / np.where(ok, d, 1.0), u)
        scale = max(1.0, float(np.max(np.abs(u))))
        axis = [x for x in u if abs(x.imag) <= 1e-7 * scale and x.real <= 1e-9 * scale]
        reals = sorted(float(x.real) for x in axis)
        for a, b in zip(reals, reals[1:], strict=False):
            if abs(a - b) <= 1e-6 * scale:
                repeated = True
        for x in axis:
            if abs(x.real) <= 1e-9 * scale:       # u = 0 -> s^2 factor: double root at 0
                repeated = True
                roots.append(0j)
            else:
                w = math.sqrt(-x.real)
                roots.extend([complex(0, w), complex(0, -w)])
    if sum(1 for r in roots if r == 0) > 1:
        repeated = True
    return roots, repeated


def _build(c: np.ndarray, epsilon: float, zero_tol: float):
    n = c.size - 1
    width = n // 2 + 1
    r0 = np.zeros(width)
    r1 = np.zeros(width)
    r0[: len(c[0::2])] = c[0::2]
    r1[: len(c[1::2])] = c[1::2]
    rows = [r0, r1]
    specials: list[RouthSpecialCase] = []
    axis_roots: list[complex] = []
    repeated_axis = False
    for i in range(1, n + 1):
        row = rows[i]
        power = n - i
        if not np.any(row):
            prev = rows[i - 1]
            p_prev = power + 1
            aux = prev.copy()
            deriv = np.array([aux[j] * (p_prev - 2 * j) for j in range(width)], dtype=float)
            deriv = np.where(np.arange(width) * 2 <= p_prev, deriv, 0.0)
            aux_coeffs = aux[: p_prev // 2 + 1]
            specials.append(RouthSpecialCase(kind="zero_row", power=power,
                                             auxiliary=tuple(float(a) for a in aux_coeffs)))
            if any(sc.kind == "zero_row" for sc in specials[:-1]):
                # a nested zero row: the first auxiliary polynomial has repeated roots, which
                # are already listed from it
                repeated_axis = True
            else:
                roots, rep = _axis_roots_of_aux(aux_coeffs, p_prev)
                axis_roots.extend(roots)
                repeated_axis = repeated_axis or rep
            m = np.max(np.abs(deriv))
            row = deriv / m if m > 0 else deriv
            rows[i] = row
        if row[0] == 0.0:
            row = row.copy()
            row[0] = epsilon * float(np.max(np.abs(row)))
            rows[i] = row
            specials.append(RouthSpecialCase(kind="epsilon", power=power, auxiliary=None))
        if i == n:
            break
        a, b = rows[i - 1], rows[i]
        new = np.zeros(width)
        for j in range(width - 1):
            p1 = b[0] * a[j + 1]
            p2 = a[0] * b[j + 1]
            val = p1 - p2
            if abs(val) <= zero_tol * (abs(p1) + abs(p2)):
                val = 0.0
            new[j] = val / b[0]
        m = np.max(np.abs(new))
        rows.append(new / m if m > 0 else new)
    first = np.array([r[0] for r in rows[: n + 1]])
    signs = np.sign(first)
    changes = int(np.sum(signs[1:] != signs[:-1]))
    return rows[: n + 1], first, changes, specials, axis_roots, repeated_axis


def _count_without_epsilon(c: np.ndarray, zero_tol: float) -> tuple[int, str] | None:
    """RHP root count of ``c`` from a table without special cases of a polynomial with the
    same RHP roots: the reversed one ``s^n c(1/s)`` (roots ``1/r``, same half-plane; needs
    ``c(0) != 0``) and either of them times ``(s + 1)^m``, ``m = 1, 2, 3`` (adds roots at -1,
    fills the zero coefficients that made the epsilon substitutions). None when every
    candidate needs a special case too."""
    bases: list[tuple[np.ndarray, str]] = [(c, "p(s)")]
    if c[-1] != 0.0:
        bases.append((c[::-1].copy(), "s^n p(1/s)"))
    cands: list[tuple[np.ndarray, str]] = bases[1:]
    for m in (1, 2, 3):
        for base, label in bases:
            cc = base
            for _ in range(m):
                cc = np.polymul(cc, [1.0, 1.0])
            cands.append((cc, f"(s + 1)^{m} {label}"))
    for cc, label in cands:
        cc = cc / np.max(np.abs(cc))
        if cc[0] < 0:
            cc = -cc
        _, _, ch, sp, _, _ = _build(cc, 1e-6, zero_tol)
        if not sp:
            return ch, label
    return None


def routh_table(coeffs: Sequence[float], *, epsilon: float = 1e-6,
                zero_tol: float = 1e-10) -> RouthTable:
    """Routh array of the real polynomial ``coeffs`` (highest power first).

    ``epsilon`` (relative to the row's largest entry) replaces a zero first-column element;
    ``zero_tol`` is the relative cancellation threshold below which an entry counts as zero.
    The number of sign changes in the first column equals the number of roots in the open right
    half-plane; see the module docstring for the special cases.
    """
    if not (0.0 < epsilon < 1e-2):
        raise DataError(f"epsilon must be in (0, 1e-2), got {epsilon!r}")
    if not (0.0 <= zero_tol < 1e-3):
        raise DataError(f"zero_tol must be in [0, 1e-3), got {zero_tol!r}")
    c_in = _clean_coeffs(coeffs, "polynomial")
    n = c_in.size - 1
    if n == 0:
        return RouthTable(coefficients=(float(c_in[0]),), degree=0, powers=(0,),
                          rows=((1.0,),), first_column=(1.0,), sign_changes=0, rhp_roots=0,
                          imaginary_axis_roots=(), status="stable", special_cases=(),
                          epsilon=epsilon, epsilon_consistent=True)
    c = c_in / np.max(np.abs(c_in))
    if c[0] < 0:
        c = -c
    rows, first, changes, specials, axis, repeated = _build(c, epsilon, zero_tol)
    table_changes = changes
    consistent = True
    source = "table"
    if any(sc.kind == "epsilon" for sc in specials):
        _, _, changes2, _, _, _ = _build(c, epsilon * 1e-3, zero_tol)
        if changes2 != changes:
            consistent = False
            changes = max(changes, changes2)
        if not any(sc.kind == "zero_row" for sc in specials):
            # the epsilon method with a fixed epsilon can miscount when epsilon enters several
            # rows (s^7 - s^3 - 2 s^2 - 3: 5 instead of 3); count on an equivalent polynomial
            # whose table has no special case instead
            alt = _count_without_epsilon(c, zero_tol)
            if alt is not None:
                changes, source = alt
    if changes > 0:
        status: Literal["stable", "marginal", "unstable"] = "unstable"
    elif specials:
        # no RHP root; a zero in the first column means roots on the imaginary axis
        has_zero_row = any(sc.kind == "zero_row" for sc in specials)
        status = "marginal" if (has_zero_row and axis and not repeated and consistent) \
            else "unstable"
    else:
        status = "stable"
    return RouthTable(coefficients=tuple(float(x) for x in c_in), degree=n,
                      powers=tuple(range(n, -1, -1)),
                      rows=tuple(tuple(float(x) for x in r) for r in rows),
                      first_column=tuple(float(x) for x in first),
                      sign_changes=table_changes, rhp_roots=changes,
                      imaginary_axis_roots=tuple(axis), status=status,
                      special_cases=tuple(specials), epsilon=epsilon,
                      epsilon_consistent=consistent, rhp_roots_from=source)


# ---------------------------------------------------------------------------------------------
# stability region in (k, i)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StabilityRegion:
    """For each ``k[j]`` the stable integral gains ``i`` in ``(i_min, i_max]``.

    ``intervals[j]`` lists every stable interval ``(lo, hi)`` (open; ``hi = i_max`` when the
    loop is still stable at ``i_max``). ``i_upper[j]`` is the top of the highest one;
    ``status[j]``: ``"bounded"`` (a boundary below ``i_max``), ``"at_i_max"`` (stable up to
    ``i_max``), ``"none"`` (no stable ``i``; ``i_upper`` NaN, ``None`` in JSON).
    ``contiguous[j]`` is False when there are several stable intervals. ``cross_check[j]``:
    every boundary has the right-most closed-loop eigenvalue on the imaginary axis
    (``|max Re| <= 1e-6 max(1, |pole|)``), all eigenvalues in the LHP just inside the interval
    and one in the RHP just outside (relative step 1e-4); True for rows without a boundary.
    ``max_real_part_at_boundary[j]`` is that right-most real part at ``i_upper`` (NaN without a
    boundary). ``routh_agrees[j]``: the Routh verdict equals the eigenvalue verdict in every
    cell of ``i >= 1e-6 i_max`` (None when a plant, not a characteristic polynomial, was given).
    """

    k: np.ndarray
    i_upper: np.ndarray
    status: tuple[str, ...]
    contiguous: np.ndarray
    cross_check: np.ndarray
    max_real_part_at_boundary: np.ndarray
    i_min: float
    i_max: float
    intervals: tuple[tuple[tuple[float, float], ...], ...] = ()
    routh_agrees: np.ndarray | None = None

    @property
    def all_cross_checks_pass(self) -> bool:
        return bool(np.all(self.cross_check))

    def to_dict(self) -> dict[str, Any]:
        return {"k": plain(self.k), "i_upper": plain(self.i_upper),
                "status": list(self.status), "contiguous": plain(self.contiguous),
                "cross_check": plain(self.cross_check),
                "max_real_part_at_boundary": plain(self.max_real_part_at_boundary),
                "i_min": self.i_min, "i_max": self.i_max,
                "intervals": plain(self.intervals),
                "routh_agrees": plain(self.routh_agrees),
                "all_cross_checks_pass": self.all_cross_checks_pass}


def routh_stable(coeffs: Sequence[float], *, zero_tol: float = 1e-10) -> bool:
    """``routh_table(coeffs).stable``, without building the table object.

    The same arithmetic as :func:`routh_table` (coefficients scaled to ``max|c| = 1`` with a
    positive leading one, each row scaled to ``max|row| = 1``, the same relative cancellation
    test), stopping at the first sign change or the first special case: a zero first-column
    element or a zero row always means "not stable" there, so no epsilon table is needed.
    About ten times faster; the stability-region scans call it a few thousand times.
    """
    c = _clean_coeffs(coeffs, "polynomial")
    n = c.size - 1
    if n == 0:
        return True
    c = c / np.max(np.abs(c))
    if c[0] < 0:
        c = -c
    width = n // 2 + 1
    cl = [float(x) for x in c]
    a = cl[0::2] + [0.0] * (width - len(cl[0::2]))
    b = cl[1::2] + [0.0] * (width - len(cl[1::2]))
    for i in range(1, n + 1):
        if not b[0] > 0.0:          # a zero (special case) or a sign change
            return False
        if i == n:
            return True
        a0, b0 = a[0], b[0]
        new = []
        for j in range(width - 1):
            p1 = b0 * a[j + 1]
            p2 = a0 * b[j + 1]
            val = p1 - p2
            if abs(val) <= zero_tol * (abs(p1) + abs(p2)):
                val = 0.0
            new.append(val / b0)
        new.append(0.0)
        m = max(abs(x) for x in new)
        a, b = b, ([x / m for x in new] if m > 0 else new)
    return True   # pragma: no cover - the loop returns at i == n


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


def _affine_from_plant(G: Any, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop of ``C = k + i/s`` on the plant ``G``, state ``[x; integral of e]``:
    ``A(i) = A0 + i A1`` with ``alpha = 1/(1 + k D)``."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in (G.A, G.B, G.C, G.D))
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
    n = A0.shape[0]
    eye = np.eye(n)
    K0 = np.kron(A0, eye) + np.kron(eye, A0)
    K1 = np.kron(A1, eye) + np.kron(eye, A1)
    with np.errstate(all="ignore"):
        try:
            lam = scipy.linalg.eigvals(K0, -K1)
        except (np.linalg.LinAlgError, ValueError):
            return np.zeros(0)
    lam = lam[np.isfinite(lam)]
    lam = lam[np.abs(lam.imag) <= 1e-3 * np.maximum(np.abs(lam), 1e-300)]
    return np.unique(lam.real[lam.real > 0])


def stability_region(system: Any, k_values: Sequence[float], *, i_max: float,
                     i_min: float = 0.0, n_scan: int = 200, rtol: float = 1e-10
                     ) -> StabilityRegion:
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
    lo_scan = max(i_min, i_max * 1e-12)
    scan = np.geomspace(lo_scan, i_max, n_scan)
    i_up = np.full(ks.size, np.nan)
    status: list[str] = []
    contiguous = np.ones(ks.size, dtype=bool)
    check = np.ones(ks.size, dtype=bool)
    max_re = np.full(ks.size, np.nan)
    agrees = np.ones(ks.size, dtype=bool)
    intervals: list[tuple[tuple[float, float], ...]] = []
    for j, k in enumerate(ks):
        A0, A1 = _affine_from_poly(system, float(k)) if poly else _affine_from_plant(G, float(k))

        def re_max(i: float, A0=A0, A1=A1) -> tuple[float, float]:
            e = np.linalg.eigvals(A0 + i * A1)
            m = int(np.argmax(e.real))
            return float(e.real[m]), float(abs(e[m]))

        def stable(i: float, A0=A0, A1=A1) -> bool:
            # strictly left of the axis by more than the round-off of the eigenvalues
            # (64 eps ||A||): a pole ~ -c i for small i is resolved down to i ~ 1e-12 i_max
            M = A0 + i * A1
            e = np.linalg.eigvals(M)
            return bool(np.all(e.real < -64 * np.finfo(float).eps * np.linalg.norm(M, 1)))

        cand = _crossing_candidates(A0, A1)
        pts = np.unique(np.concatenate([[i_min], scan, cand[(cand > i_min) & (cand < i_max)],
                                        [i_max]]))
        pts = pts[np.concatenate([[True], np.diff(pts) > 1e-9 * pts[1:]])]
        mids = np.where(pts[:-1] > 0, np.sqrt(pts[:-1] * pts[1:]), 0.5 * (pts[:-1] + pts[1:]))
        cell = np.array([stable(float(m)) for m in mids])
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
        if poly:   # Routh's relative cancellation test does not resolve i < 1e-6 i_max
            agrees[j] = all(routh_stable(system(float(k), float(m))) == c
                            for m, c in zip(mids, cell, strict=True) if m >= 1e-6 * i_max)
        bounds: list[tuple[float, float]] = []
        start = None
        for c_idx, c in enumerate(cell):
            if c and start is None:
                start = float(pts[c_idx]) if c_idx == 0 else _polish_boundary(
                    re_max, float(mids[c_idx - 1]), float(mids[c_idx]), rtol)
            if c and not cell_top[c_idx]:
                end = float(pts[-1]) if c_idx == len(cell) - 1 else _polish_boundary(
                    re_max, float(mids[c_idx]), float(mids[c_idx + 1]), rtol)
                bounds.append((start, end))
                start = None
        intervals.append(tuple(bounds))
        if not bounds:
            status.append("none")
            continue
        contiguous[j] = len(bounds) == 1
        top = bounds[-1][1]
        i_up[j] = top
        edges = [b for iv in bounds for b in iv if i_min < b < i_max]
        ok = True
        for b in edges:
            re_b, mag_b = re_max(b)
            inside = any(lo < b * (1 - 1e-4) < hi or lo < b * (1 + 1e-4) < hi
                         for lo, hi in bounds)
            below, above = stable(b * (1 - 1e-4)), stable(b * (1 + 1e-4))
            ok &= bool(abs(re_b) <= 1e-6 * max(1.0, mag_b) and inside and below != above)
        check[j] = ok
        if top >= i_max:
            status.append("at_i_max")
        else:
            status.append("bounded")
            max_re[j] = re_max(top)[0]
    return StabilityRegion(k=ks, i_upper=i_up, status=tuple(status), contiguous=contiguous,
                           cross_check=check, max_real_part_at_boundary=max_re,
                           i_min=float(i_min), i_max=float(i_max), intervals=tuple(intervals),
                           routh_agrees=agrees if poly else None)


def _polish_boundary(re_max, a: float, b: float, rtol: float) -> float:
    """The ``i`` in ``[a, b]`` where the right-most eigenvalue crosses the imaginary axis."""
    fa, fb = re_max(a)[0], re_max(b)[0]
    if fa == 0.0:
        return a
    if fb == 0.0 or fa * fb > 0:
        return b if fb == 0.0 else 0.5 * (a + b)
    return float(brentq(lambda x: re_max(x)[0], a, b, xtol=rtol * b, rtol=max(rtol, 1e-15)))


def _tf_as_ss(G: Any) -> ct.StateSpace:
    from design.realisation import tf_realisation

    return tf_realisation(G, what="plant G")[0]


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
                        f"use design.stability.analyse_loop for discrete loops")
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
