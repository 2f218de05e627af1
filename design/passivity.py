"""Passivity (positive-realness) of a one-port impedance Z(s).

The thesis analyses the joint's mechanical impedance ``Z_L(s) = J s + d_L + ECM(s)/s``
((5.16), Section 5.3.4); a passive (positive-real) impedance is the condition under which the
joint is stable in contact with any passive environment. :func:`passivity_test` checks the three
conditions of a positive-real rational function ``Z = N/D`` (continuous, real coefficients):

(a) no poles in the open right half-plane;
(b) poles on the imaginary axis (including ``s = 0``) are simple with real non-negative
    residues; a pole at infinity (relative degree -1) has a positive leading ratio
    ``lim Z(s)/s``; relative degree below -1 is not passive;
(c) ``Re Z(j omega) >= 0`` for all ``omega``. With ``Z = N/D``,
    ``Re Z(j omega) = Re[N(j omega) D(-j omega)] / |D(j omega)|^2``; the numerator is the even
    part of ``N(s) D(-s)`` at ``s = j omega``, a polynomial ``q(u)`` in ``u = omega^2``. Its
    real positive roots (``np.roots`` polished by Newton steps) split ``omega > 0`` into
    intervals of constant sign, and the sign is evaluated inside each. The minimum of
    ``Re Z`` is found among the stationary points of ``q(u)/d(u)`` (roots of ``q'd - qd'``,
    ``d(u) = |D(j omega)|^2``) and the limits ``omega -> 0`` and ``omega -> inf``. A frequency
    grid is used only as a cross-check (``grid_min_real_part``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from design.stability import json_plain
from sysid.errors import DataError

__all__ = [
    "AxisPole",
    "ImpedanceResponse",
    "PassivityResult",
    "impedance_frequency_response",
    "passivity_test",
]

_POLE_TOL = 1e-9


def _num_den(Z: Any, what: str = "impedance Z") -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(Z, (ct.TransferFunction, ct.StateSpace)):
        raise DataError(f"{what} must be a control.TransferFunction, got {type(Z).__name__}")
    if Z.ninputs != 1 or Z.noutputs != 1:
        raise DataError(f"{what} must be a one-port (SISO), got {Z.noutputs}x{Z.ninputs}")
    if Z.dt not in (None, 0):
        raise DataError(f"{what} must be continuous (dt=0), got dt={Z.dt}; passivity of "
                        f"sampled impedances is not covered")
    tf = ct.tf(Z) if isinstance(Z, ct.StateSpace) else Z
    num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
    den = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise DataError(f"{what} has non-finite coefficients")
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    if den.size == 0:
        raise DataError(f"{what} has a zero denominator")
    if num.size == 0:
        num = np.zeros(1)
    return num, den


@dataclass(frozen=True)
class AxisPole:
    """A pole on the imaginary axis: its location, multiplicity, residue and verdict."""

    pole: complex
    multiplicity: int
    residue: complex | None
    ok: bool

    def to_dict(self) -> dict[str, Any]:
        return {"pole": json_plain(self.pole), "multiplicity": self.multiplicity,
                "residue": json_plain(self.residue), "ok": self.ok}


@dataclass(frozen=True)
class PassivityResult:
    """Result of :func:`passivity_test`.

    ``passive`` is True only if (a), (b) and (c) all hold. ``failed_condition`` is the first
    failed one (``"rhp_poles"``, ``"imaginary_axis_poles"``, ``"pole_at_infinity"``,
    ``"real_part"``) or None; ``failed_conditions`` lists all; ``reasons`` says why, in words.
    ``min_real_part`` is the minimum of ``Re Z(j omega)`` over ``omega >= 0`` (limits included;
    ``-inf`` if unbounded below) at ``omega_at_min_rad_s`` (``inf`` for the high-frequency
    limit). ``real_part_roots_rad_s`` are the ``omega > 0`` where the real part changes sign or
    touches zero, ``negative_bands_rad_s`` the ``(lo, hi)`` intervals where it is negative
    (``hi`` may be inf). ``lossless`` is True when ``Re Z(j omega)`` is identically zero.
    ``grid_min_real_part`` is the minimum on the cross-check grid; ``grid_agrees`` is True when
    it is not below ``min_real_part`` (a grid cannot find a lower value than the true minimum).
    """

    passive: bool
    failed_condition: str | None
    failed_conditions: tuple[str, ...]
    reasons: tuple[str, ...]
    rhp_poles: tuple[complex, ...]
    imaginary_axis_poles: tuple[AxisPole, ...]
    relative_degree: int
    min_real_part: float
    omega_at_min_rad_s: float
    real_part_roots_rad_s: tuple[float, ...]
    negative_bands_rad_s: tuple[tuple[float, float], ...]
    lossless: bool
    grid_min_real_part: float
    grid_agrees: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            "passive": self.passive, "failed_condition": self.failed_condition,
            "failed_conditions": list(self.failed_conditions), "reasons": list(self.reasons),
            "rhp_poles": json_plain(self.rhp_poles),
            "imaginary_axis_poles": [p.to_dict() for p in self.imaginary_axis_poles],
            "relative_degree": self.relative_degree,
            "min_real_part": json_plain(self.min_real_part),
            "omega_at_min_rad_s": json_plain(self.omega_at_min_rad_s),
            "real_part_roots_rad_s": json_plain(self.real_part_roots_rad_s),
            "negative_bands_rad_s": json_plain(self.negative_bands_rad_s),
            "lossless": self.lossless,
            "grid_min_real_part": json_plain(self.grid_min_real_part),
            "grid_agrees": self.grid_agrees,
        }


@dataclass(frozen=True)
class ImpedanceResponse:
    """Frequency response of an impedance: ``omega`` (rad/s), ``magnitude`` (|Z|),
    ``phase_deg`` (principal value, deg), ``real`` and ``imag`` parts."""

    omega: np.ndarray
    magnitude: np.ndarray
    phase_deg: np.ndarray
    real: np.ndarray
    imag: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"omega": json_plain(self.omega), "magnitude": json_plain(self.magnitude),
                "phase_deg": json_plain(self.phase_deg), "real": json_plain(self.real),
                "imag": json_plain(self.imag)}


def impedance_frequency_response(Z: Any, omega: Any) -> ImpedanceResponse:
    """``Z(j omega)`` on the given frequencies (rad/s, >= 0); Z may be improper (``J s + d``)."""
    num, den = _num_den(Z)
    w = np.asarray(omega, dtype=float).reshape(-1)
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise DataError("omega must be a non-empty array of finite frequencies >= 0 (rad/s)")
    s = 1j * w
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.polyval(num, s) / np.polyval(den, s)
    return ImpedanceResponse(omega=w, magnitude=np.abs(z), phase_deg=np.degrees(np.angle(z)),
                             real=z.real, imag=z.imag)


def _even_part_in_u(p: np.ndarray) -> np.ndarray:
    """Coefficients (highest first) of q(u) = Re p(j omega) with u = omega^2."""
    deg = p.size - 1
    terms = {}
    for idx, c in enumerate(p):
        power = deg - idx
        if power % 2 == 0:
            m = power // 2
            terms[m] = c * (-1.0) ** m
    if not terms:
        return np.zeros(1)
    top = max(terms)
    return np.array([terms.get(m, 0.0) for m in range(top, -1, -1)], dtype=float)


def _neg_s(c: np.ndarray) -> np.ndarray:
    """Coefficients of c(-s)."""
    deg = c.size - 1
    return np.array([c[i] * (-1.0) ** (deg - i) for i in range(c.size)], dtype=float)


def _positive_real_roots(q: np.ndarray) -> list[float]:
    q = np.trim_zeros(q, "f")
    if q.size <= 1:
        return []
    u = np.roots(q)
    dq = np.polyder(q)
    out = []
    for r in u:
        if abs(r.imag) > 1e-6 * max(abs(r), 1e-300):
            continue
        x = float(r.real)
        if x <= 0:
            continue
        for _ in range(4):   # Newton polishing on the real polynomial
            d = np.polyval(dq, x)
            if d == 0:
                break
            step = np.polyval(q, x) / d
            if not math.isfinite(step):
                break
            x_new = x - step
            if x_new <= 0:
                break
            x = x_new
        out.append(x)
    out.sort()
    merged: list[float] = []
    for x in out:
        if merged and abs(x - merged[-1]) <= 1e-9 * x:
            continue
        merged.append(x)
    return merged


def _limit_ratio(q: np.ndarray, d: np.ndarray, at_zero: bool) -> float:
    """lim q(u)/d(u) for u -> 0+ (at_zero) or u -> inf."""
    q = np.trim_zeros(q, "f")
    d = np.trim_zeros(d, "f")
    if q.size == 0 or not np.any(q):
        return 0.0
    if at_zero:
        qa = np.flatnonzero(q[::-1])[0]          # lowest power with non-zero coefficient
        db = np.flatnonzero(d[::-1])[0]
        qc, dc = q[::-1][qa], d[::-1][db]
        if qa > db:
            return 0.0
        if qa == db:
            return float(qc / dc)
        return math.copysign(math.inf, qc / dc)
    dq, dd = q.size - 1, d.size - 1
    if dq < dd:
        return 0.0
    if dq == dd:
        return float(q[0] / d[0])
    return math.copysign(math.inf, q[0] / d[0])


def passivity_test(Z: Any, *, grid_points_per_decade: int = 50) -> PassivityResult:
    """Test whether the continuous one-port impedance ``Z(s)`` is passive (positive real).

    See the module docstring for the three conditions. ``grid_points_per_decade`` only sets the
    density of the cross-check grid, never the verdict.
    """
    if grid_points_per_decade < 1:
        raise DataError("grid_points_per_decade must be >= 1")
    num, den = _num_den(Z)
    failed: list[str] = []
    reasons: list[str] = []
    poles = np.roots(den) if den.size > 1 else np.zeros(0, complex)
    scale_p = np.maximum(np.abs(poles), 1.0)
    on_axis = np.abs(poles.real) <= _POLE_TOL * scale_p
    rhp = poles[(poles.real > 0) & ~on_axis]
    # (a)
    if rhp.size:
        failed.append("rhp_poles")
        reasons.append(f"(a) {rhp.size} pole(s) in the right half-plane: "
                       f"{[complex(round(p.real, 9), round(p.imag, 9)) for p in rhp]}")
    # (b) imaginary-axis poles: group, multiplicity, residue N(p)/D'(p)
    axis_poles: list[AxisPole] = []
    ax = list(poles[on_axis])
    dden = np.polyder(den) if den.size > 1 else np.zeros(1)
    b_ok = True
    while ax:
        p0 = ax.pop(0)
        p0 = complex(0.0, p0.imag)
        same = [p for p in ax if abs(p.imag - p0.imag) <= 1e-6 * max(1.0, abs(p0))]
        for p in same:
            ax.remove(p)
        mult = 1 + len(same)
        if p0.imag < -1e-12:
            continue  # the conjugate of a listed pole (same verdict)
        if mult > 1:
            axis_poles.append(AxisPole(pole=p0, multiplicity=mult, residue=None, ok=False))
            b_ok = False
            reasons.append(f"(b) pole at {p0} on the imaginary axis has multiplicity {mult}; "
                           f"a passive impedance has only simple imaginary-axis poles")
            continue
        res = complex(np.polyval(num, p0) / np.polyval(dden, p0))
        ok = abs(res.imag) <= 1e-6 * max(abs(res), 1e-300) and res.real >= -1e-12 * abs(res)
        if abs(res) == 0:
            ok = True
        axis_poles.append(AxisPole(pole=p0, multiplicity=1, residue=res, ok=ok))
        if not ok:
            b_ok = False
            reasons.append(f"(b) residue {res:.6g} at the imaginary-axis pole {p0} is not real "
                           f"and non-negative")
    if not b_ok:
        failed.append("imaginary_axis_poles")
    rel_deg = int((den.size - 1) - (num.size - 1))
    if rel_deg < -1:
        failed.append("pole_at_infinity")
        reasons.append(f"(b) relative degree {rel_deg}: a multiple pole at infinity is not "
                       f"passive")
    elif rel_deg == -1 and num[0] / den[0] <= 0:
        failed.append("pole_at_infinity")
        reasons.append(f"(b) pole at infinity with residue lim Z(s)/s = {num[0] / den[0]:.6g} "
                       f"<= 0")

    # (c) real part: q(u) / d(u)
    P = np.polymul(num, _neg_s(den))
    q = _even_part_in_u(P)
    d = _even_part_in_u(np.polymul(den, _neg_s(den)))
    q_scale = float(np.max(np.abs(P))) if P.size else 0.0
    q = np.where(np.abs(q) <= 1e-13 * q_scale, 0.0, q)
    lossless = not np.any(q)
    roots_u = [] if lossless else _positive_real_roots(q)
    bands: list[tuple[float, float]] = []
    sign_roots: list[float] = []
    if not lossless:
        edges = [0.0] + roots_u + [math.inf]
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            if lo == 0.0 and hi == math.inf:
                u_mid = 1.0
            elif lo == 0.0:
                u_mid = hi / 2.0
            elif hi == math.inf:
                u_mid = 2.0 * lo
            else:
                u_mid = math.sqrt(lo * hi)
            val = float(np.polyval(q, u_mid))
            mag = float(np.polyval(np.abs(q), u_mid))
            if val < -1e-12 * mag:
                bands.append((math.sqrt(lo), math.sqrt(hi)))
        # merge adjacent negative bands (an even-multiplicity root inside a negative band)
        merged: list[tuple[float, float]] = []
        for b in bands:
            if merged and merged[-1][1] == b[0]:
                merged[-1] = (merged[-1][0], b[1])
            else:
                merged.append(b)
        bands = merged
        sign_roots = [math.sqrt(u) for u in roots_u]
    # minimum of Re Z: stationary points of q/d and the two limits
    if lossless:
        min_re, om_min = 0.0, 0.0
    else:
        cands: list[tuple[float, float]] = []
        cands.append((_limit_ratio(q, d, True), 0.0))
        cands.append((_limit_ratio(q, d, False), math.inf))
        stat = np.polysub(np.polymul(np.polyder(q), d), np.polymul(q, np.polyder(d)))
        axis_u = [abs(p.pole) ** 2 for p in axis_poles]
        for u in _positive_real_roots(stat) if np.any(stat) else []:
            dv = float(np.polyval(d, u))
            if dv <= 0 or any(abs(u - ua) <= 1e-9 * max(u, 1e-300) for ua in axis_u):
                continue
            cands.append((float(np.polyval(q, u)) / dv, math.sqrt(u)))
        for u in roots_u:
            cands.append((0.0, math.sqrt(u)))
        min_re, om_min = min(cands, key=lambda c: c[0])
    c_failed = bool(bands) or min_re < -1e-12 * max(abs(num).max() / abs(den).max(), 1e-300)
    if c_failed:
        failed.append("real_part")
        where = ", ".join(f"{lo:.6g}..{hi:.6g}" for lo, hi in bands) or f"{om_min:.6g}"
        reasons.append(f"(c) Re Z(j omega) < 0 for omega in {where} rad/s (minimum "
                       f"{min_re:.6g} at omega = {om_min:.6g} rad/s)")

    # cross-check on a grid
    roots_all = np.concatenate([poles, np.roots(num) if num.size > 1 else np.zeros(0)])
    mags = [abs(r) for r in roots_all if abs(r) > 1e-300]
    w_lo = (min(mags) if mags else 1.0) / 1e3
    w_hi = (max(mags) if mags else 1.0) * 1e3
    n = int(math.log10(w_hi / w_lo) * grid_points_per_decade) + 2
    resp = impedance_frequency_response(Z, np.logspace(math.log10(w_lo), math.log10(w_hi), n))
    re = resp.real[np.isfinite(resp.real)]
    grid_min = float(np.min(re)) if re.size else math.nan
    tol = 1e-9 * max(float(np.max(np.abs(re))) if re.size else 1.0, 1e-300)
    grid_agrees = bool(math.isnan(grid_min) or grid_min >= min_re - tol)
    order = ["rhp_poles", "imaginary_axis_poles", "pole_at_infinity", "real_part"]
    failed.sort(key=order.index)
    return PassivityResult(
        passive=not failed, failed_condition=failed[0] if failed else None,
        failed_conditions=tuple(failed), reasons=tuple(reasons),
        rhp_poles=tuple(complex(p) for p in rhp), imaginary_axis_poles=tuple(axis_poles),
        relative_degree=rel_deg, min_real_part=float(min_re), omega_at_min_rad_s=float(om_min),
        real_part_roots_rad_s=tuple(sign_roots), negative_bands_rad_s=tuple(bands),
        lossless=lossless, grid_min_real_part=grid_min, grid_agrees=grid_agrees)
