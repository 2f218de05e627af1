"""Loop verdicts: closed-loop stability first, then every crossing, margins and step metrics.

A verdict is what a user gates firmware on, so it must never be wrong in the reassuring
direction (docs/architecture.md, "Result objects"). :func:`analyse_loop` therefore starts from the
closed-loop poles of the negative unity feedback loop ``T = L/(1+L)`` (the eigenvalues of the
closed-loop state matrix, or the roots of the characteristic polynomial ``den_L + num_L``) and
only then lists margins. python-control's ``margin``/``stability_margins`` return margins for
unstable loops without saying so: for ``L = 10(s+0.5)/((s-2)(s+5))`` they report a phase margin
of 79.9 deg and a gain margin of 2, yet ``1+L`` has the root ``(-13+sqrt(189))/2 = +0.374``.
See ``docs/stability.md``.

Frequency-domain quantities are computed from the factored loop
``L = g * prod(x - z_i) / prod(x - p_i)`` with ``x = j*omega`` (continuous) or
``x = exp(j*omega*dt)`` (discrete, ``0 < omega <= pi/dt``). Each factor's angle is evaluated on a
branch that is continuous along the contour, so the loop phase is unwrapped analytically
(no ``np.unwrap`` of a sampled curve). Crossings are bracketed on a dense logarithmic grid (with
extra points around lightly damped roots and, for discrete loops, a linear grid up to Nyquist)
and refined with :func:`scipy.optimize.brentq`; crossings at the ends (``omega = 0``,
``omega = pi/dt``, ``omega = inf`` for biproper loops) are evaluated exactly.

Gain margins are labelled by checking the closed loop of ``k*L`` on both sides of each critical
gain ``k* = 1/|L(j omega_pc)|`` (eigenvalues, not heuristics): ``upper`` when raising the gain
through ``k*`` destabilises the loop, ``lower`` when lowering it through ``k*`` does.

The settling time follows footnote 6 of Section 5.3.1 of the thesis: the time after which the
response stays within 5 % of its steady-state value.

JSON encoding (``to_dict``): complex numbers become ``[re, im]`` pairs; infinite floats become the
strings ``"inf"``/``"-inf"`` (``float("inf")`` parses them back); undefined quantities are
``None`` and are documented per field. NaN never appears.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import control as ct
import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from design.crossings import _split_points, level_crossings, magnitude_terms, phase_terms
from design.realisation import (
    COEFF_EPS,
    HessenbergResponse,
    boundary_backward_error,
    tf_realisation,
)
from sysid.errors import DataError, SolverError
from sysid.serial import plain

__all__ = [
    "GainCrossover",
    "LoopVerdict",
    "PhaseCrossover",
    "SpecCheck",
    "StepMetrics",
    "analyse_loop",
    "check_loop_specs",
    "check_spec",
    "classify_poles",
    "closed_loop_poles",
    "step_metrics",
]

#: A pole is "on the boundary" when ``|Re p| <= POLE_TOL * max(|p|, 1)`` (continuous) or
#: ``| |z| - 1 | <= POLE_TOL`` (discrete); such a pole makes the verdict "marginal", never stable.
POLE_TOL = 1e-9
_STEP_BLOCK = 4096
_AXIS_SNAP = 1e-9


def _dataclass_dict(obj: Any) -> dict[str, Any]:
    return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}


# ---------------------------------------------------------------------------------------------
# SISO system in factored form
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Siso:
    """A SISO loop: its state space and its factored form ``L = gain * prod(x - zeros) /
    prod(x - poles)``.

    Every loop is analysed as a state space; a TransferFunction input is first converted to a
    balanced minimal realisation (:func:`design.realisation.tf_realisation`) and its
    coefficients are kept in ``coeffs`` only to decide whether the verdict they imply is
    determined by them (:func:`design.realisation.boundary_backward_error`). The factored form
    comes from the state space itself (eigenvalues, invariant zeros, see :func:`_ss_factored`)
    and gives the structure of the curves (monotone root terms, analytic phase unwrapping);
    the values of ``L`` on the contour come from the Hessenberg form (``resp``).
    """

    dt: float | None         # None: continuous
    ss: tuple[np.ndarray, np.ndarray, np.ndarray, float]
    zeros: np.ndarray
    poles: np.ndarray
    gain: float              # leading coefficient ratio (0 for L = 0)
    biproper: bool           # L(inf) = gain != 0 (as many finite zeros as poles)
    resp: HessenbergResponse
    coeffs: tuple[np.ndarray, np.ndarray] | None = None   # (num, den) of a TF input

    @property
    def discrete(self) -> bool:
        return self.dt is not None

    @property
    def nyquist(self) -> float:
        return math.pi / self.dt if self.dt is not None else math.inf


#: invariant zeros farther than this factor times the largest pole modulus (at least 1) are
#: taken as infinite zeros of the Rosenbrock pencil (their finite value is round-off).
_ZERO_RANGE = 1e8


def _snap(roots: np.ndarray, dt: float | None, scale: float) -> np.ndarray:
    """Round-off roots onto the exact points a structure puts them at: ``|r| <= 1e-12 scale``
    -> 0 (continuous: an integrator computed as 1e-16 would count as a right half-plane root);
    discrete ``|r - 1| <= 1e-12`` -> 1 and ``|r| <= 1e-12`` -> 0."""
    r = roots.copy()
    if dt is None:
        r[np.abs(r) <= 1e-12 * scale] = 0.0
    else:
        r[np.abs(r - 1.0) <= 1e-12] = 1.0
        r[np.abs(r) <= 1e-12] = 0.0
    return r


def _ss_factored(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: float, dt: float | None
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """(zeros, poles, gain) of ``C (xI - A)^-1 B + D`` from the state space.

    Poles are the eigenvalues of ``A``; zeros are the eigenvalues of ``A - B C/D`` when
    ``D != 0`` (biproper, gain ``D``), else the finite generalised eigenvalues of the
    Rosenbrock pencil ``([[A, B], [C, D]], [[I, 0], [0, 0]])`` (QZ), which include the
    decoupling zeros of a non-minimal realisation, so that those cancel against the matching
    eigenvalues. The gain is fixed by one evaluation of the state space at a point of the
    contour far from every root, so the factored form agrees with the state space there.

    Why not ``ss2tf`` + ``np.roots``: a lifted discrete loop with several poles and zeros
    within 1e-2 of ``z = 1`` (the 4 ms torque loop of Section 5.3.2) loses them to round-off
    in the polynomial coefficients (roots move by ~5e-3, one pole leaves the unit circle), and
    ``|L|`` computed from those roots is wrong near ``z = 1``: the closed-loop bandwidth came
    out as 1e-5 rad/s instead of 31 rad/s.
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros(0, complex), np.zeros(0, complex), float(D)
    poles = np.linalg.eigvals(A).astype(complex)
    if D != 0.0:   # biproper: the n zeros are the eigenvalues of A - B C / D, gain D
        scale = max(1.0, float(np.max(np.abs(poles))))
        zeros = np.linalg.eigvals(A - (B @ C) / D).astype(complex)
        return _snap(zeros, dt, scale), _snap(poles, dt, scale), float(D)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:], M[n:, :n], M[n, n] = A, B, C, D
    N = np.zeros((n + 1, n + 1))
    N[:n, :n] = np.eye(n)
    alpha, beta = scipy.linalg.eigvals(M, N, homogeneous_eigvals=True)
    scale = max(1.0, float(np.max(np.abs(poles))))
    finite = np.abs(alpha) < _ZERO_RANGE * scale * np.abs(beta)
    zeros = (alpha[finite] / beta[finite]).astype(complex)
    zeros, poles = _snap(zeros, dt, scale), _snap(poles, dt, scale)
    # gain from one evaluation at the contour point farthest (relatively) from every root
    roots = np.concatenate([poles, zeros])
    if dt is None:
        mags = np.abs(roots[np.abs(roots) > 0])
        lo, hi = (float(mags.min()), float(mags.max())) if mags.size else (1.0, 1.0)
        cand = 1j * np.geomspace(lo / 10.0, hi * 10.0, 41)
        dist = np.min(np.abs(cand[:, None] - roots[None, :]), axis=1) / np.abs(cand)
    else:
        cand = np.exp(1j * np.linspace(0.05, 0.95, 41) * math.pi)
        dist = np.min(np.abs(cand[:, None] - roots[None, :]), axis=1)
    x = complex(cand[int(np.argmax(dist))])
    try:
        h = complex((C @ np.linalg.solve(x * np.eye(n) - A, B))[0, 0])
    except np.linalg.LinAlgError:   # pragma: no cover - x is away from every pole
        h = 0.0
    if h == 0.0 or not np.isfinite(h):
        return np.zeros(0, complex), poles, 0.0
    with np.errstate(divide="ignore"):
        log_ratio = (np.sum(np.log(x - poles)) - np.sum(np.log(x - zeros)))
    g = h * np.exp(log_ratio)
    return zeros, poles, float(g.real)


def _as_siso(sys: Any, *, what: str) -> _Siso:
    """Validate a python-control SISO system and put it into state-space and factored form."""
    if not isinstance(sys, (ct.TransferFunction, ct.StateSpace)):
        raise DataError(f"{what} must be a control.TransferFunction or control.StateSpace, "
                        f"got {type(sys).__name__}; build it with control.tf(num, den[, dt])")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise DataError(f"{what} must be SISO, got {sys.noutputs} outputs x {sys.ninputs} "
                        f"inputs; analyse one loop at a time")
    dt = sys.dt
    if dt is True:
        raise DataError(f"{what} is discrete with an unspecified sample time (dt=True); "
                        f"give the sample time in seconds, e.g. control.tf(num, den, 0.001)")
    dt_f: float | None = None if (dt is None or dt == 0) else float(dt)
    coeffs = None
    if isinstance(sys, ct.TransferFunction):
        sys, num, den = tf_realisation(sys, what=what)
        coeffs = (num, den)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    if not all(np.all(np.isfinite(m)) for m in (A, B, C, D)):
        raise DataError(f"{what} has non-finite state-space matrices")
    d0 = float(D[0, 0])
    zeros, poles, gain = _ss_factored(A, B, C, d0, dt_f)
    return _Siso(dt=dt_f, ss=(A, B, C, d0), zeros=zeros, poles=poles, gain=gain,
                 biproper=d0 != 0.0 and gain != 0.0, resp=HessenbergResponse.of(A, B, C, d0),
                 coeffs=coeffs)


def _contour(w: np.ndarray, dt: float | None) -> np.ndarray:
    return 1j * w if dt is None else np.exp(1j * w * dt)


def _factor_angles(roots: np.ndarray, w: np.ndarray, dt: float | None) -> np.ndarray:
    """Sum over roots r of angle(x - r), each on a branch continuous along the contour.

    Continuous: a root with Re r <= 0 (roots on the axis snapped to it, i.e. the Nyquist
    contour indents to the right of imaginary-axis poles) gives atan2(w - Im r, -Re r); a root
    with Re r > 0 gives pi + atan2(Im r - w, Re r). Discrete: |r| <= 1 gives
    theta + angle(1 - r e^{-j theta}); |r| > 1 gives angle(-r) + angle(1 - e^{j theta}/r).
    """
    total = np.zeros_like(w, dtype=float)
    for r in roots:
        if dt is None:
            re = float(r.real)
            if re <= _AXIS_SNAP * max(abs(r), 1e-300):
                total += np.arctan2(w - r.imag, max(-re, 0.0))
            else:
                total += math.pi + np.arctan2(r.imag - w, re)
        else:
            theta = w * dt
            if abs(r) <= 1.0 + _AXIS_SNAP:
                total += theta + np.angle(1.0 - r * np.exp(-1j * theta))
            else:
                total += np.angle(-r) + np.angle(1.0 - np.exp(1j * theta) / r)
    return total


def _log_abs(sys: _Siso, w: np.ndarray, zeros=None, poles=None, gain=None) -> np.ndarray:
    """ln |L(x(w))| from the factored form (robust for high orders)."""
    zeros = sys.zeros if zeros is None else zeros
    poles = sys.poles if poles is None else poles
    gain = sys.gain if gain is None else gain
    x = _contour(np.asarray(w, dtype=float), sys.dt)
    with np.errstate(divide="ignore"):
        out = np.full(x.shape, math.log(abs(gain)) if gain != 0 else -math.inf)
        for z in zeros:
            out = out + np.log(np.abs(x - z))
        for p in poles:
            out = out - np.log(np.abs(x - p))
    return out


def _phase(sys: _Siso, w: np.ndarray) -> np.ndarray:
    """Unwrapped phase of L in radians (continuous branch, see _factor_angles)."""
    w = np.asarray(w, dtype=float)
    base = -math.pi if sys.gain < 0 else 0.0
    return base + _factor_angles(sys.zeros, w, sys.dt) - _factor_angles(sys.poles, w, sys.dt)


def _on_root(x: complex, roots: np.ndarray) -> bool:
    """True when ``x`` lies on one of ``roots`` (within the axis snap, relative)."""
    if roots.size == 0:
        return False
    return bool(np.any(np.abs(roots - x) <= _AXIS_SNAP * np.maximum(np.abs(roots), 1.0)))


def _value(sys: _Siso, x: complex) -> complex | None:
    """``L(x)`` at a point of the contour; None at a pole.

    Evaluated from the factored form (the one every other frequency-domain quantity uses),
    so that a pole on the contour (an integrator at ``s = 0``/``z = 1``) is recognised as one
    rather than as a huge value of a near-singular solve.
    """
    if _on_root(x, sys.poles):
        return None
    if sys.gain == 0.0 or _on_root(x, sys.zeros):
        return 0j
    return complex(sys.gain * np.exp(np.sum(np.log(x - sys.zeros))
                                     - np.sum(np.log(x - sys.poles))))


# ---------------------------------------------------------------------------------------------
# closed-loop poles and their classification
# ---------------------------------------------------------------------------------------------
def _cl_poles(sys: _Siso, k: float) -> np.ndarray | None:
    """Closed-loop poles of 1 + k L = 0 (eigenvalues of ``A - k B C/(1 + k D)``); None when
    the loop is ill-posed (1 + k D = 0)."""
    A, B, C, D = sys.ss
    denom = 1.0 + k * D
    if abs(denom) <= 1e-12 * max(1.0, abs(k * D)):
        return None
    if A.size == 0:
        return np.zeros(0, dtype=complex)
    return np.linalg.eigvals(A - (k / denom) * (B @ C)).astype(complex)


def _check_determined(sys: _Siso, k: float, poles: np.ndarray, what: str) -> None:
    """For a TransferFunction input: refuse a verdict that its coefficients do not determine.

    The closed-loop poles are the roots of ``den + k num``; when a relative perturbation of
    those coefficients of :data:`design.realisation.COEFF_EPS` puts a root on the stability
    boundary, the side of the boundary is round-off and the verdict would be a guess.
    """
    if sys.coeffs is None:
        return
    num, den = sys.coeffs
    be = boundary_backward_error(den + k * num, poles, sys.dt)
    if be < COEFF_EPS:
        raise SolverError(
            f"{what}: the transfer function is too ill-conditioned to decide stability at "
            f"gain {k:.6g} (a relative change of {be:.2g} in the coefficients of 1 + L puts a "
            f"closed-loop pole on the stability boundary; double precision resolves "
            f"{COEFF_EPS:.2g}); pass the loop as a control.StateSpace instead of a TF")


def classify_poles(poles: Sequence[complex], *, dt: float | None
                   ) -> Literal["stable", "marginal", "unstable"]:
    """'stable' only if every pole is strictly inside the stability region by POLE_TOL.

    Continuous: ``Re p < -POLE_TOL*max(|p|,1)``; discrete: ``|z| < 1 - POLE_TOL``. A pole within
    the tolerance band makes the set 'marginal' (not stable); beyond it 'unstable'.
    """
    p = np.asarray(poles, dtype=complex)
    if p.size == 0:
        return "stable"
    if dt is None:
        tol = POLE_TOL * np.maximum(np.abs(p), 1.0)
        if np.any(p.real > tol):
            return "unstable"
        if np.any(p.real >= -tol):
            return "marginal"
        return "stable"
    mag = np.abs(p)
    if np.any(mag > 1.0 + POLE_TOL):
        return "unstable"
    if np.any(mag >= 1.0 - POLE_TOL):
        return "marginal"
    return "stable"


def _is_stable_at(sys: _Siso, k: float) -> bool:
    p = _cl_poles(sys, k)
    return p is not None and classify_poles(p, dt=sys.dt) == "stable"


def closed_loop_poles(L: Any) -> np.ndarray:
    """Poles of the negative unity feedback loop ``L/(1+L)`` (eigenvalues or roots of 1+L)."""
    sys = _as_siso(L, what="open loop L")
    p = _cl_poles(sys, 1.0)
    if p is None:
        raise DataError("the loop is ill-posed: 1 + L(inf) = 0 (direct feedthrough D = -1)")
    return p


# ---------------------------------------------------------------------------------------------
# frequency grid and crossings
# ---------------------------------------------------------------------------------------------
def _contour_range(sys: _Siso, roots: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Contour parameter range and the fixed starting grid (``t = omega`` continuous,
    ``t = omega dt`` discrete). Built from the open-loop roots only, so it does not depend on
    the loop gain; the crossing search (:mod:`design.crossings`) refines it."""
    if sys.dt is None:
        mags = np.abs(roots[np.abs(roots) > 1e-300])
        lo, hi = (float(mags.min()) / 1e4, float(mags.max()) * 1e4) if mags.size else (1e-4, 1e4)
        grid = np.geomspace(lo, hi, int(10 * math.log10(hi / lo)) + 2)
        return lo, hi, grid
    with np.errstate(divide="ignore"):
        s_mag = np.abs(np.log(roots[np.abs(roots) > 1e-300].astype(complex)))
    s_mag = s_mag[s_mag > 0]
    lo = min(1e-6, float(s_mag.min()) / 1e4) if s_mag.size else 1e-6
    lo = max(lo, 1e-13)
    grid = np.concatenate([np.geomspace(lo, 0.01 * math.pi, int(10 * math.log10(
        0.01 * math.pi / lo)) + 2), np.linspace(0.01 * math.pi, math.pi, 200)])
    return lo, math.pi, grid


def _crossings(sys: _Siso, kind: Literal["magnitude", "phase"], *, zeros=None, poles=None,
               gain=None, target: float = 0.0) -> list[float]:
    """Frequencies (rad/s) where ``log|L| = target`` (``magnitude``) or the unwrapped phase
    meets ``-180 + k 360`` deg (``phase``); every one, by :func:`design.crossings.
    level_crossings` (certified bracketing, Brent polishing)."""
    zeros = sys.zeros if zeros is None else zeros
    poles = sys.poles if poles is None else poles
    gain = sys.gain if gain is None else gain
    if gain == 0:
        return []
    discrete = sys.dt is not None
    roots = np.concatenate([zeros, poles]).astype(complex)
    signs = np.concatenate([np.ones(len(zeros)), -np.ones(len(poles))])
    lo, hi, grid = _contour_range(sys, np.concatenate([sys.zeros, sys.poles]))
    splits = _split_points(roots, discrete)
    if kind == "magnitude":
        const, period, tol = math.log(abs(gain)) - target, None, 1e-8
        terms = lambda t: magnitude_terms(roots, t, discrete)          # noqa: E731
    else:
        const, period, tol = (-math.pi if gain < 0 else 0.0), 2 * math.pi, 1e-7
        terms = lambda t: phase_terms(roots, t, discrete)              # noqa: E731
    ts = level_crossings(terms, signs, const, lo=lo, hi=hi, grid=grid, splits=splits,
                         period=period, tol=tol)
    scale = sys.dt if discrete else 1.0
    return [t / scale for t in ts]


def _polish(sys: _Siso, om: float, kind: Literal["magnitude", "phase"]) -> float:
    """Re-solve a crossing on the values of the state space (Hessenberg form) in a bracket
    of 1e-6 relative around the factored-form root; keep the root where the state space
    shows no sign change there (both agree to that accuracy)."""
    def g(w: float) -> float:
        x = 1j * w if sys.dt is None else complex(np.exp(1j * w * sys.dt))
        v = complex(sys.resp(x)[0])
        return math.log(abs(v)) if kind == "magnitude" else float(np.angle(-v))

    if not (0.0 < om < sys.nyquist):
        return om
    a, b = om * (1 - 1e-6), min(om * (1 + 1e-6), sys.nyquist)
    try:
        ga, gb = g(a), g(b)
    except (ValueError, OverflowError):
        return om
    if not (math.isfinite(ga) and math.isfinite(gb)) or ga * gb > 0:
        return om
    if kind == "phase" and max(abs(ga), abs(gb)) > 1.0:
        return om
    return float(brentq(g, a, b, xtol=1e-15 * b, rtol=1e-15))


def _gain_crossings(sys: _Siso) -> list[float]:
    return _merge([_polish(sys, om, "magnitude") for om in _crossings(sys, "magnitude")])


def _phase_crossings(sys: _Siso) -> list[float]:
    """Frequencies in (0, top] where the unwrapped phase meets -180 + 360 n (deg)."""
    return _merge([_polish(sys, om, "phase") for om in _crossings(sys, "phase")])


def _merge(values: list[float], rtol: float = 1e-9) -> list[float]:
    out: list[float] = []
    for v in sorted(values):
        if out and abs(v - out[-1]) <= rtol * max(abs(v), 1e-300):
            continue
        out.append(v)
    return out


# ---------------------------------------------------------------------------------------------
# result objects
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GainCrossover:
    """One gain crossover |L| = 1.

    ``phase_deg`` is the unwrapped loop phase; ``phase_margin_deg`` is signed and measured from
    the nearest -180 + k*360 deg line (in [-180, 180]); ``delay_margin_s`` is the smallest extra
    delay that puts this crossing on -1: ``((PM mod 360) in rad) / omega`` (= PM_rad/omega for
    PM >= 0); ``delay_margin_samples`` is ``delay_margin_s/dt`` for discrete loops, else None.
    """

    omega_rad_s: float
    phase_deg: float
    phase_margin_deg: float
    delay_margin_s: float
    delay_margin_samples: float | None

    def to_dict(self) -> dict[str, Any]:
        return _dataclass_dict(self)


@dataclass(frozen=True)
class PhaseCrossover:
    """One phase crossover arg L = -180 + k*360 deg (including the exact ends of the contour).

    ``critical_gain`` is ``k* = 1/|L|``: the closed loop of ``k* L`` has a pole on the stability
    boundary. ``stable_below``/``stable_above`` are the closed-loop verdicts (eigenvalues) for
    ``k*(1-delta)`` and ``k*(1+delta)``. ``kind`` is ``"upper"`` when raising the gain through
    ``k*`` destabilises (stable below, unstable above), ``"lower"`` when lowering it through
    ``k*`` destabilises (stable above, unstable below), ``"none"`` when stability does not change.
    ``margin`` is the factor between the nominal gain and ``k*`` (``k*`` if ``k* >= 1``, else
    ``1/k*``), ``margin_db`` its value in dB (>= 0).
    """

    omega_rad_s: float
    magnitude: float
    critical_gain: float
    kind: Literal["upper", "lower", "none"]
    margin: float
    margin_db: float
    stable_below: bool
    stable_above: bool

    def to_dict(self) -> dict[str, Any]:
        return _dataclass_dict(self)


@dataclass(frozen=True)
class StepMetrics:
    """Unit-step metrics of a stable closed loop.

    ``overshoot`` is the fraction ``max(y)/y_ss - 1`` (0 when there is none); ``undershoot`` the
    fraction ``-min(y)/y_ss`` (non-minimum-phase dip, 0 when none); ``settling_time_s`` is the
    time after which ``|y - y_ss| <= settling_band*|y_ss|`` holds for good (thesis Section 5.3.1,
    footnote 6, with the default band 0.05); ``rise_time_s`` is the 10 % -> 90 % rise time;
    ``steady_state`` is the exact DC gain; ``peak``/``peak_time_s`` the extreme value in the
    direction of ``y_ss``. ``horizon_s`` and ``n_samples`` describe the simulation (chosen from
    the slowest pole and extended until the tail has settled); ``dt`` is the sample time of a
    discrete system (None if continuous). Continuous crossing instants are interpolated
    linearly between samples; discrete ones are sample instants.
    """

    steady_state: float
    peak: float
    peak_time_s: float
    overshoot: float
    undershoot: float
    rise_time_s: float
    settling_time_s: float
    settling_band: float
    horizon_s: float
    n_samples: int
    dt: float | None

    def to_dict(self) -> dict[str, Any]:
        return _dataclass_dict(self)


@dataclass(frozen=True)
class LoopVerdict:
    """The verdict on one negative unity feedback loop with open loop L.

    Stability is decided by the closed-loop poles only (``status``: ``"stable"``, ``"marginal"``
    or ``"unstable"``; ``stable`` is ``status == "stable"``; an ill-posed loop is unstable).
    ``critical_pole`` is the closed-loop pole with the largest real part (continuous) or modulus
    (discrete). ``stability_degree`` is ``-max Re p`` in 1/s (continuous) or ``1 - max |z|``
    (discrete, dimensionless); ``decay_rate_1_s`` is ``-max Re p`` resp. ``-ln(max|z|)/dt``.

    Margins are listed for every loop, but only mean something when ``margins_meaningful``
    (the nominal closed loop is stable). ``phase_margin_deg`` is the smallest signed phase
    margin over all gain crossovers (inf if there is none) at ``phase_margin_omega_rad_s``.
    ``gain_margin_upper`` is the factor by which the gain can be raised before the closed loop
    becomes unstable (inf if never), ``gain_margin_lower`` the factor by which it can be lowered
    (inf if never); both come from the labelled phase crossovers. ``delay_margin_s`` is the
    smallest delay margin over the gain crossovers (inf if none); ``delay_margin_samples`` its
    value in samples for discrete loops. ``conditionally_stable``: stable, but unstable for some
    smaller gain (a finite lower gain margin exists). ``crossover_frequency_rad_s`` is the
    highest gain-crossover frequency (None if |L| never crosses 1). ``bandwidth_rad_s`` is the
    lowest frequency at which |T| falls 3 dB below |T(0)| (inf if it never does up to inf or
    Nyquist; None if T(0) is 0 or infinite, or the loop is not stable). ``step`` holds the
    closed-loop step metrics (None unless stable). ``notes`` explains anything unusual.
    """

    name: str
    dt: float | None
    status: Literal["stable", "marginal", "unstable"]
    stable: bool
    closed_loop_poles: tuple[complex, ...]
    critical_pole: complex | None
    stability_degree: float
    decay_rate_1_s: float
    margins_meaningful: bool
    gain_crossovers: tuple[GainCrossover, ...]
    phase_crossovers: tuple[PhaseCrossover, ...]
    phase_margin_deg: float
    phase_margin_omega_rad_s: float | None
    gain_margin_upper: float
    gain_margin_upper_db: float
    gain_margin_upper_omega_rad_s: float | None
    gain_margin_lower: float
    gain_margin_lower_db: float
    gain_margin_lower_omega_rad_s: float | None
    delay_margin_s: float
    delay_margin_samples: float | None
    conditionally_stable: bool
    crossover_frequency_rad_s: float | None
    bandwidth_rad_s: float | None
    step: StepMetrics | None
    notes: tuple[str, ...]

    @property
    def discrete(self) -> bool:
        return self.dt is not None

    def to_dict(self) -> dict[str, Any]:
        d = _dataclass_dict(self)
        d["discrete"] = self.discrete
        return d


@dataclass(frozen=True)
class SpecCheck:
    """One specification check: ``passed`` (``"pass"`` in JSON) and why (``note``)."""

    name: str
    kind: Literal["max", "min", "range", "equal"]
    required: Any
    achieved: Any
    passed: bool
    unit: str
    note: str

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "required": plain(self.required),
                "achieved": plain(self.achieved), "pass": bool(self.passed),
                "unit": self.unit, "note": self.note}


# ---------------------------------------------------------------------------------------------
# step metrics
# ---------------------------------------------------------------------------------------------
def _system_poles(sys: _Siso) -> np.ndarray:
    if sys.ss is not None:
        A = sys.ss[0]
        return np.linalg.eigvals(A).astype(complex) if A.size else np.zeros(0, complex)
    return sys.poles


def _first_crossing(t: np.ndarray, y: np.ndarray, level: float, interpolate: bool) -> float:
    idx = np.flatnonzero(y >= level)
    if idx.size == 0:
        return math.inf
    i = int(idx[0])
    if i == 0 or not interpolate:
        return float(t[i])
    return float(t[i - 1] + (t[i] - t[i - 1]) * (level - y[i - 1]) / (y[i] - y[i - 1]))


def _step_samples(T: ct.StateSpace, n: int, h: float, *, continuous: bool) -> np.ndarray:
    """Unit-step response ``y_0 .. y_{n-1}`` at the instants ``k h`` from ``x_0 = 0``.

    The recursion is the one python-control's ``step_response`` runs (continuous: the exact
    sampling ``x_{k+1} = e^{Ah} x_k + (int_0^h e^{As} ds) B`` from the same augmented matrix
    exponential; discrete: ``x_{k+1} = A x_k + B``), evaluated in blocks of ``m ~ sqrt(n)``
    samples: ``x_{k+m} = A_d^m x_k + x_m`` (exact for a constant input), so a 200 000-sample
    response costs ~900 small matrix products instead of a python loop over every sample.
    """
    A, B, C, D = (np.asarray(M, dtype=float) for M in (T.A, T.B, T.C, T.D))
    ns = A.shape[0]
    d = float(D[0, 0])
    if ns == 0:
        return np.full(n, d)
    if continuous:
        M = np.zeros((ns + 2, ns + 2))
        M[:ns, :ns], M[:ns, ns:ns + 1], M[ns, ns + 1] = A * h, B[:, :1] * h, 1.0
        E = scipy.linalg.expm(M)
        Ad, g = E[:ns, :ns], E[:ns, ns]   # Bd0 + Bd1 of python-control's first-order hold
    else:
        Ad, g = A, B[:, 0]
    c = C[0]
    # doubling: X holds x_0 .. x_{b-1}, xb = x_b, P = A_d^b; then x_{b..2b-1} = P X + x_b
    X = np.zeros((ns, 1))
    xb = g.copy()
    P = Ad.copy()
    b = 1
    while b < _STEP_BLOCK and b < n:
        X = np.hstack([X, P @ X + xb[:, None]])
        xb = P @ xb + xb
        P = P @ P
        b *= 2
    y = np.empty(n)
    k = min(b, n)
    y[:k] = c @ X[:, :k] + d
    while k < n:                     # blocks of b samples: x_{k+j} = A_d^b x_{k-b+j} + x_b
        kk = min(k + b, n)
        X = P @ X[:, :kk - k] + xb[:, None]
        y[k:kk] = c @ X + d
        k = kk
    return y


def step_metrics(T: Any, *, settling_band: float = 0.05) -> StepMetrics:
    """Unit-step metrics of a stable SISO system ``T`` (continuous or discrete).

    The horizon is ``10/sigma`` with ``sigma`` the decay rate of the slowest pole (``-Re p``, or
    ``-ln|z|/dt``), tripled until the last 10 % of the response stays within a quarter of the
    settling band. Raises :class:`DataError` for an unstable or marginal ``T`` (metrics of a
    response that does not converge would be misleading) or a zero steady-state value.
    """
    if not (0.0 < settling_band < 1.0):
        raise DataError(f"settling_band must be in (0, 1), got {settling_band!r}; the thesis "
                        f"uses 0.05 (Section 5.3.1, footnote 6)")
    sys = _as_siso(T, what="closed loop T")
    poles = _system_poles(sys)
    status = classify_poles(poles, dt=sys.dt)
    if status != "stable":
        raise DataError(f"step metrics need a stable system; T is {status} (poles "
                        f"{np.round(poles, 6).tolist()})")
    yss = ct.dcgain(T)
    yss = float(np.real(np.asarray(yss).reshape(-1)[0]))
    ss_T = T if isinstance(T, ct.StateSpace) else ct.ss(T)
    if sys.dt is None:
        if poles.size == 0:
            sigma, fastest = 1.0, 1.0
        else:
            sigma = float(np.min(-poles.real))
            fastest = float(np.max(np.abs(poles)))
        horizon = 10.0 / sigma
    else:
        rmax = float(np.max(np.abs(poles))) if poles.size else 0.0
        n_min = poles.size + 2
        horizon = (10.0 / (-math.log(rmax) / sys.dt)) if rmax > 0 else n_min * sys.dt
        horizon = max(horizon, n_min * sys.dt)
    for _ in range(6):
        if sys.dt is None:
            n = int(np.clip(max(4000, 50.0 * fastest * horizon), 4000, 200_000))
            t = np.linspace(0.0, horizon, n)
        else:
            n = int(math.ceil(horizon / sys.dt)) + 1
            if n > 2_000_000:
                raise SolverError(f"step response of T needs {n} samples (slowest pole "
                                  f"|z| = {rmax:.12g}); the loop is too slow to simulate")
            t = np.arange(n) * sys.dt
        y = _step_samples(ss_T, len(t), float(t[1] - t[0]), continuous=sys.dt is None)
        if not np.all(np.isfinite(y)):
            raise SolverError("step response of T contains non-finite values")
        if abs(yss) <= 1e-12 * max(float(np.max(np.abs(y))), 1e-300):
            raise DataError("T has zero steady-state gain: overshoot and settling are "
                            "undefined for a step")
        yn = y / yss
        tail = yn[int(0.9 * len(yn)):]
        if np.all(np.abs(tail - 1.0) <= settling_band / 4.0):
            break
        horizon *= 3.0
    else:
        raise SolverError(f"step response of T did not settle within {horizon:.6g} s")
    interp = sys.dt is None
    ipk = int(np.argmax(yn))
    outside = np.flatnonzero(np.abs(yn - 1.0) > settling_band)
    if outside.size == 0:
        ts = 0.0
    else:
        i = int(outside[-1])
        if interp:
            e0 = abs(yn[i] - 1.0) - settling_band
            e1 = abs(yn[i + 1] - 1.0) - settling_band
            ts = float(t[i] + (t[i + 1] - t[i]) * e0 / (e0 - e1))
        else:
            ts = float(t[i + 1])
    t10 = _first_crossing(t, yn, 0.1, interp)
    t90 = _first_crossing(t, yn, 0.9, interp)
    return StepMetrics(steady_state=yss, peak=float(y[ipk]), peak_time_s=float(t[ipk]),
                       overshoot=max(0.0, float(yn[ipk]) - 1.0),
                       undershoot=max(0.0, -float(np.min(yn))),
                       rise_time_s=float(t90 - t10), settling_time_s=ts,
                       settling_band=float(settling_band), horizon_s=float(t[-1]),
                       n_samples=int(len(t)), dt=sys.dt)


# ---------------------------------------------------------------------------------------------
# the verdict
# ---------------------------------------------------------------------------------------------
def _critical_gains(sys: _Siso) -> list[tuple[float, float, float]]:
    """(omega, |L|, k*) of every phase crossover, including the exact contour ends; |L| from
    the state space."""
    out: list[tuple[float, float, float]] = []
    for om in _phase_crossings(sys):
        mag = float(abs(sys.resp(_contour(np.array([om]), sys.dt))[0]))
        if 0.0 < mag < math.inf:
            out.append((om, mag, 1.0 / mag))
    # omega = 0: L(0) (z = 1) real; a negative value is a crossing at DC
    x0 = 0.0 if sys.dt is None else 1.0
    v0 = _value(sys, x0)
    if v0 is not None and v0.real < 0 and abs(v0) > 0:
        out.append((0.0, abs(v0.real), 1.0 / abs(v0.real)))
    if sys.dt is not None:
        # Nyquist end z = -1 (omega = pi/dt), evaluated exactly
        vn = _value(sys, -1.0)
        if vn is not None and vn.real < 0 and abs(vn) > 0:
            out.append((sys.nyquist, abs(vn.real), 1.0 / abs(vn.real)))
    elif sys.gain < 0 and sys.biproper:
        # biproper continuous loop: L(inf) = gain < 0 -> poles through infinity at k* = 1/|g|
        out.append((math.inf, abs(sys.gain), 1.0 / abs(sys.gain)))
    out.sort(key=lambda item: item[0])
    merged: list[tuple[float, float, float]] = []
    for item in out:
        if merged and (item[0] == merged[-1][0] or (math.isfinite(item[0]) and abs(
                item[0] - merged[-1][0]) <= 1e-9 * max(item[0], 1e-300))):
            continue
        merged.append(item)
    return merged


def _label_crossings(sys: _Siso, crit: list[tuple[float, float, float]]) -> list[PhaseCrossover]:
    ks = sorted({c[2] for c in crit})
    result = []
    for om, mag, k in crit:
        others = [kk for kk in ks if kk != k]
        gaps = [abs(math.log(kk / k)) for kk in others]
        delta = min([1e-3] + [0.3 * g for g in gaps if g > 0])
        below = _is_stable_at(sys, k * math.exp(-delta))
        above = _is_stable_at(sys, k * math.exp(delta))
        kind: Literal["upper", "lower", "none"]
        if below and not above:
            kind = "upper"
        elif above and not below:
            kind = "lower"
        else:
            kind = "none"
        margin = k if k >= 1.0 else 1.0 / k
        result.append(PhaseCrossover(omega_rad_s=om, magnitude=mag, critical_gain=k, kind=kind,
                                     margin=margin, margin_db=20.0 * math.log10(margin),
                                     stable_below=below, stable_above=above))
    return result


def _db(x: float) -> float:
    return 20.0 * math.log10(x) if math.isfinite(x) else math.inf


def _bandwidth(sys: _Siso, cl: np.ndarray) -> float | None:
    """Lowest frequency where ``|T| = |T(0)|/sqrt(2)``, ``T = L/(1+L)`` (stable loops only).

    ``T`` is taken in factored form: the zeros of ``L``, the closed-loop poles ``cl``
    (eigenvalues) and the leading gain (``g`` for a strictly proper ``L``, ``g/(1+g)`` for a
    biproper one); its crossing of the -3 dB level is found like every other crossing
    (:func:`_crossings`). The old code mixed a polynomial DC value with roots of the
    (ill-conditioned) closed-loop polynomial, which put the 4 ms torque loop's bandwidth at
    1e-5 rad/s.
    """
    if sys.gain == 0:
        return None
    if sys.biproper:
        if 1.0 + sys.gain == 0.0:
            return None
        gain_t = sys.gain / (1.0 + sys.gain)
    else:
        gain_t = sys.gain
    x0 = 0.0 if sys.dt is None else 1.0
    if _on_root(x0, sys.zeros) or _on_root(x0, cl):
        return None        # T(0) = 0, or a closed-loop pole at DC (not a stable loop)
    log_t0 = (math.log(abs(gain_t)) + float(np.sum(np.log(np.abs(x0 - sys.zeros))))
              - float(np.sum(np.log(np.abs(x0 - cl)))))
    target = log_t0 - 0.5 * math.log(2.0)
    roots = _crossings(sys, "magnitude", zeros=sys.zeros, poles=cl, gain=gain_t, target=target)
    return roots[0] if roots else math.inf


def analyse_loop(L: Any, *, name: str = "loop", settling_band: float = 0.05) -> LoopVerdict:
    """Verdict on the negative unity feedback loop with open loop ``L`` (SISO, cont. or discrete).

    Decides stability from the closed-loop poles, then finds every gain and phase crossover,
    labels the gain margins by closed-loop eigenvalue checks, computes phase and delay margins,
    bandwidth, crossover frequency and (for a stable loop) the step metrics of ``T = L/(1+L)``.
    See :class:`LoopVerdict` for the meaning of each field.
    """
    sys = _as_siso(L, what=f"open loop L of {name!r}")
    notes: list[str] = []
    cl = _cl_poles(sys, 1.0)
    if cl is None:
        status: Literal["stable", "marginal", "unstable"] = "unstable"
        cl = np.zeros(0, dtype=complex)
        notes.append("ill-posed loop: 1 + L(inf) = 0; treated as unstable")
    else:
        status = classify_poles(cl, dt=sys.dt)
        if status != "marginal":     # a pole on the boundary is the honest verdict there
            _check_determined(sys, 1.0, cl, f"loop {name!r}")
    stable = status == "stable"
    # critical pole and stability degree
    if cl.size:
        if sys.dt is None:
            crit_pole = complex(cl[int(np.argmax(cl.real))])
            degree = -crit_pole.real
            decay = degree
        else:
            crit_pole = complex(cl[int(np.argmax(np.abs(cl)))])
            degree = 1.0 - abs(crit_pole)
            decay = -math.log(abs(crit_pole)) / sys.dt if abs(crit_pole) > 0 else math.inf
    else:
        crit_pole, degree, decay = None, math.inf, math.inf
    if status != "stable":
        n_bad = int(np.sum(cl.real > -POLE_TOL * np.maximum(np.abs(cl), 1.0))) if sys.dt is None \
            else int(np.sum(np.abs(cl) > 1.0 - POLE_TOL))
        notes.append(f"closed loop {status}: {n_bad} pole(s) on or outside the stability "
                     f"boundary (critical pole {crit_pole}); margins are not meaningful")

    # gain crossovers: phase margin from the state-space value, unwrapped phase from the
    # factored form
    gcs: list[GainCrossover] = []
    for om in _gain_crossings(sys):
        ph_f = math.degrees(float(_phase(sys, np.array([om]))[0]))
        pm_f = ph_f + 180.0 - 360.0 * round((ph_f + 180.0) / 360.0)
        pm = math.degrees(float(np.angle(-sys.resp(_contour(np.array([om]), sys.dt))[0])))
        ph = ph_f + (pm - pm_f) if abs(pm - pm_f) < 90.0 else ph_f
        pm = pm if abs(pm - pm_f) < 90.0 else pm_f
        dm = math.radians(pm % 360.0) / om if om > 0 else math.inf
        gcs.append(GainCrossover(omega_rad_s=om, phase_deg=ph, phase_margin_deg=pm,
                                 delay_margin_s=dm,
                                 delay_margin_samples=(dm / sys.dt if sys.dt else None)))
    if gcs:
        g_min = min(gcs, key=lambda g: g.phase_margin_deg)
        pm_min, pm_om = g_min.phase_margin_deg, g_min.omega_rad_s
        dm_min = min(g.delay_margin_s for g in gcs)
        crossover = max(g.omega_rad_s for g in gcs)
    else:
        pm_min, pm_om, dm_min, crossover = math.inf, None, math.inf, None
        notes.append("|L| never crosses 1: phase margin and delay margin are infinite")

    # phase crossovers, labelled by closed-loop eigenvalue checks on both sides
    pcs = _label_crossings(sys, _critical_gains(sys))
    ups = [p for p in pcs if p.kind == "upper" and p.critical_gain > 1.0]
    lows = [p for p in pcs if p.kind == "lower" and p.critical_gain < 1.0]
    if ups:
        u = min(ups, key=lambda p: p.critical_gain)
        gm_up, gm_up_om = u.critical_gain, u.omega_rad_s
    else:
        gm_up, gm_up_om = math.inf, None
    if lows:
        lo = max(lows, key=lambda p: p.critical_gain)
        gm_lo, gm_lo_om = 1.0 / lo.critical_gain, lo.omega_rad_s
    else:
        gm_lo, gm_lo_om = math.inf, None
    conditionally = stable and math.isfinite(gm_lo)
    if conditionally:
        notes.append(f"conditionally stable: the loop becomes unstable if the gain is lowered "
                     f"by a factor {gm_lo:.6g}")

    bandwidth = _bandwidth(sys, cl) if stable else None
    if stable:
        A, B, C, D = sys.ss
        T = ct.feedback(ct.ss(A, B, C, [[D]], sys.dt or 0), 1)
        step = step_metrics(T, settling_band=settling_band)
    else:
        step = None
    return LoopVerdict(
        name=name, dt=sys.dt, status=status, stable=stable,
        closed_loop_poles=tuple(complex(p) for p in cl), critical_pole=crit_pole,
        stability_degree=float(degree), decay_rate_1_s=float(decay), margins_meaningful=stable,
        gain_crossovers=tuple(gcs), phase_crossovers=tuple(pcs),
        phase_margin_deg=float(pm_min), phase_margin_omega_rad_s=pm_om,
        gain_margin_upper=float(gm_up), gain_margin_upper_db=_db(gm_up),
        gain_margin_upper_omega_rad_s=gm_up_om,
        gain_margin_lower=float(gm_lo), gain_margin_lower_db=_db(gm_lo),
        gain_margin_lower_omega_rad_s=gm_lo_om,
        delay_margin_s=float(dm_min),
        delay_margin_samples=(float(dm_min / sys.dt) if sys.dt else None),
        conditionally_stable=conditionally, crossover_frequency_rad_s=crossover,
        bandwidth_rad_s=bandwidth, step=step, notes=tuple(notes))


# ---------------------------------------------------------------------------------------------
# specs
# ---------------------------------------------------------------------------------------------
def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def check_spec(name: str, *, required: Any, achieved: Any,
               kind: Literal["max", "min", "range", "equal"] = "max", unit: str = "",
               note: str = "") -> SpecCheck:
    """Check one spec: ``max`` (achieved <= required), ``min`` (achieved >= required),
    ``range`` (required = (lo, hi), lo <= achieved <= hi) or ``equal`` (e.g. ``stable``).

    An undefined achieved value (None or NaN) fails: a spec that cannot be evaluated is never
    reported as passed.
    """
    if kind not in ("max", "min", "range", "equal"):
        raise DataError(f"spec {name!r}: kind must be 'max', 'min', 'range' or 'equal', "
                        f"got {kind!r}")
    if kind == "range":
        if (not isinstance(required, (tuple, list)) or len(required) != 2
                or not all(_is_number(r) for r in required) or required[0] > required[1]):
            raise DataError(f"spec {name!r}: a range needs required = (lo, hi) with lo <= hi, "
                            f"got {required!r}")
        required = (float(required[0]), float(required[1]))
    elif kind in ("max", "min") and not _is_number(required):
        raise DataError(f"spec {name!r}: required must be a number for kind {kind!r}, "
                        f"got {required!r}")
    undefined = achieved is None or (_is_number(achieved) and math.isnan(float(achieved)))
    if undefined:
        passed = False
        note = note or "achieved value is undefined"
    elif kind == "equal":
        passed = bool(achieved == required)
    elif not _is_number(achieved):
        raise DataError(f"spec {name!r}: achieved must be a number, got {achieved!r}")
    elif kind == "max":
        passed = float(achieved) <= float(required)
    elif kind == "min":
        passed = float(achieved) >= float(required)
    else:
        passed = required[0] <= float(achieved) <= required[1]
    if _is_number(achieved):
        achieved = float(achieved)
    if _is_number(required):
        required = float(required)
    return SpecCheck(name=name, kind=kind, required=required, achieved=achieved,
                     passed=bool(passed), unit=unit, note=note)


def check_loop_specs(verdict: LoopVerdict, *, phase_margin_min_deg: float | None = None,
                     gain_margin_min_db: float | None = None,
                     overshoot_max: float | None = None,
                     settling_time_max_s: float | None = None,
                     bandwidth_range_rad_s: tuple[float, float] | None = None,
                     delay_margin_min_s: float | None = None) -> tuple[SpecCheck, ...]:
    """The design-stage specs of one loop; ``stable`` is always checked first.

    For a loop that is not stable every spec fails (note "closed loop not stable"), whatever its
    margin numbers say.
    """
    checks = [check_spec("stable", required=True, achieved=verdict.stable, kind="equal",
                         note="" if verdict.stable else f"closed loop {verdict.status}")]
    bad = "" if verdict.stable else "closed loop not stable"

    def add(spec_name, required, achieved, kind, unit):
        c = check_spec(spec_name, required=required, achieved=achieved, kind=kind, unit=unit)
        if bad:
            c = dataclasses.replace(c, passed=False, note=bad)
        checks.append(c)

    step = verdict.step
    if phase_margin_min_deg is not None:
        add("phase_margin", phase_margin_min_deg, verdict.phase_margin_deg, "min", "deg")
    if gain_margin_min_db is not None:
        gm = min(verdict.gain_margin_upper_db, verdict.gain_margin_lower_db)
        add("gain_margin", gain_margin_min_db, gm, "min", "dB")
    if delay_margin_min_s is not None:
        add("delay_margin", delay_margin_min_s, verdict.delay_margin_s, "min", "s")
    if overshoot_max is not None:
        add("overshoot", overshoot_max, step.overshoot if step else None, "max", "1")
    if settling_time_max_s is not None:
        add("settling_time", settling_time_max_s, step.settling_time_s if step else None,
            "max", "s")
    if bandwidth_range_rad_s is not None:
        add("bandwidth", tuple(bandwidth_range_rad_s), verdict.bandwidth_rad_s, "range", "rad/s")
    return tuple(checks)
