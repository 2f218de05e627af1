"""The parametric cross-check of a measured FRF: a model's parameters fitted to Ĝ by weighted
frequency-domain least squares, and a plain statement of where the residual has structure.

:func:`fit_frf` minimises ``Σ_k |Ĝ_k − G(θ, ω_k)|²/σ_k²`` over ``ln θ`` (positive physical
parameters; scipy's trust-region reflective least squares), with ``σ_k`` the FRF's ``std``
(weights ``1/σ²``: the weighted least-squares estimator of Pintelon & Schoukens 2012); the
covariance of ``θ`` is the Gauss–Newton ``s²(JᵀJ)⁻¹`` mapped from ``ln θ``
(:func:`sysid.results.covariance_from_jacobian`). A parameter the FRF does not determine (its
Cramér–Rao relative standard error at the start above :data:`UNDETERMINED_RELATIVE_SIGMA`) is
held at its start value, not fitted: left free, it and its partner wander along the cost's flat
valley until the evaluation limit (the default sweep's load inertia and ECM scale, relative σ
≈ 2·10³, stopped at 200 evaluations without converging). ``|Ĝ − G|²/σ²`` is exponential with
mean 1 at every line where the model explains the FRF; stretches of lines whose sliding mean over
:data:`WINDOW` lines exceeds :data:`STRUCTURE` are the residual's structure, and each is named:
"the model lacks a resonance near 300 Hz" when the measured FRF has a resonance there
(:func:`sysid.frequency.resonances.find_resonances`) that the model's does not, else "the
residual has structure near … Hz".

Imports numpy, scipy and :mod:`sysid`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from sysid.errors import DataError, SolverError
from sysid.frequency.resonances import find_resonances
from sysid.frequency.response import MeasuredFRF
from sysid.results import FitResult, Param, covariance_from_jacobian
from sysid.serial import Record

__all__ = ["ParametricFit", "fit_frf", "residual_findings", "undetermined_at_start", "WINDOW",
           "STRUCTURE", "UNDETERMINED_RELATIVE_SIGMA"]

#: lines of the sliding window, and the mean of |Ĝ − G|²/σ² over it that counts as structure
#: (a mean of 5 unit exponentials exceeds 4 with probability 2e-5)
WINDOW = 5
STRUCTURE = 4.0

#: each parameter may move a factor e^_SPAN = 100 from its start (a parameter the FRF does not
#: determine stops at a bound, flagged, instead of running off to inf)
_SPAN = math.log(100.0)

Response = Callable[[Mapping[str, float], np.ndarray], np.ndarray]


@dataclass(frozen=True)
class ParametricFit(Record):
    """The cross-check: the fit (a :class:`FitResult`, ``cost`` the weighted sum of squares),
    ``chi2_per_line`` (mean ``|Ĝ − G|²/σ²``; 1 when the model explains the FRF to its noise),
    the model's response at the FRF's lines and the ``findings`` in plain words."""

    fit: FitResult
    chi2_per_line: float
    model_re: tuple[float, ...]
    model_im: tuple[float, ...]
    findings: tuple[str, ...]


def _hz(w: float) -> str:
    f = w / (2 * math.pi)
    return f"{f:.3g} Hz" if f < 1000 else f"{f:.0f} Hz"


def residual_findings(frf: MeasuredFRF, model: np.ndarray, *, response: Callable[
        [np.ndarray], np.ndarray] | None = None) -> tuple[str, ...]:
    """Plain statements of the residual's structure (module docstring). ``response(ω)`` is the
    fitted model's response, used to look for its own resonances on a dense grid."""
    w = frf.omega
    order = np.argsort(w)
    w, G, model = w[order], frf.G[order], np.asarray(model)[order]
    std = np.asarray(frf.std, float)[order]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.abs(G - model) ** 2 / std ** 2
    z = np.where(np.isfinite(z), z, 0.0)
    if w.size < WINDOW:
        return ()
    mean = np.convolve(z, np.ones(WINDOW) / WINDOW, mode="valid")
    hot = np.zeros(w.size, bool)
    for i in np.flatnonzero(mean > STRUCTURE):
        hot[i:i + WINDOW] = True
    if not hot.any():
        return (f"the residual is at the noise level (mean |Ĝ − G|²/σ² = {float(np.mean(z)):.2f}"
                f" per line)",)
    measured = find_resonances(frf)
    out: list[str] = []
    edges = np.flatnonzero(np.diff(np.r_[0, hot.astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        lo, hi = w[a], w[b - 1]
        peak = a + int(np.argmax(z[a:b]))
        inside = [r for r in measured if lo * 0.97 <= r.omega_rad_s <= hi * 1.03]
        named = False
        for r in inside:
            if response is not None:
                grid = np.geomspace(r.omega_rad_s * 0.9, r.omega_rad_s * 1.1, 200)
                mag = np.abs(response(grid))
                sign = 1.0 if r.kind == "resonance" else -1.0
                interior = sign * np.log(mag[1:-1])
                has = np.any((interior > sign * np.log(mag[:-2]))
                             & (interior > sign * np.log(mag[2:])))
                if has:
                    continue
            what = "a resonance" if r.kind == "resonance" else "an antiresonance"
            out.append(f"the model lacks {what} near {_hz(r.omega_rad_s)}")
            named = True
        if not named:
            out.append(f"the residual has structure near {_hz(w[peak])} ({b - a} lines from "
                       f"{_hz(lo)} to {_hz(hi)}, up to {math.sqrt(z[peak]):.1f} σ)")
    return tuple(out)


#: a parameter whose standard error exceeds this fraction of its value is not determined by the
#: FRF (a log-parametrised fit: one σ spans more than a factor e^0.5 either way)
UNDETERMINED_RELATIVE_SIGMA = 0.5


def _unidentifiable(names: list[str], theta: np.ndarray, sd: np.ndarray, *,
                    held: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Plain words for the parameters the FRF does not determine (their value is then the
    fit's accident, or the start value it was held at, not a measurement: e.g. the load side
    seen through the speed loop)."""
    rel = sd / np.abs(theta)
    bad = [f"{n} ({100 * r:.3g} %)" for n, r in zip(names, rel, strict=True)
           if not math.isfinite(r) or r > UNDETERMINED_RELATIVE_SIGMA]
    kept = (f"{', '.join(held)} held at {'its' if len(held) == 1 else 'their'} start "
            f"value{'s' if len(held) > 1 else ''} (the model the design uses)")
    if not bad:
        return (f"{kept}: not determined by this FRF where the fit started",) if held else ()
    return (f"not determined by this FRF (relative standard error above "
            f"{100 * UNDETERMINED_RELATIVE_SIGMA:.0f} %): {', '.join(bad)}"
            f"{'; ' + kept if held else ''}; read their values as unidentified, not as "
            "measured",)


def _forward_jacobian(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, f: np.ndarray,
                      cols: list[int]) -> np.ndarray:
    """Forward differences of ``fun`` at ``x`` (``f = fun(x)``) in the columns ``cols``, the
    step scipy's ``least_squares`` takes for its own ("2-point")."""
    J = np.empty((f.size, len(cols)))
    for j, i in enumerate(cols):
        h = math.sqrt(np.finfo(float).eps) * max(1.0, abs(float(x[i])))
        xh = x.copy()
        xh[i] += h
        J[:, j] = (fun(xh) - f) / (xh[i] - x[i])
    return J


def _relative_sigma(jac: np.ndarray) -> np.ndarray:
    """The Cramér–Rao standard error of each ``ln θ_j`` at unit noise, ``√((JᵀJ)⁻¹)_jj``, as
    ``1/‖r_j‖`` with ``r_j`` the part of column j the other columns do not explain: exact for a
    full-rank J, and infinite only for the columns of a rank deficiency (a pseudo-inverse would
    spread one null direction's infinity over every parameter by round-off)."""
    out = np.empty(jac.shape[1])
    for j in range(jac.shape[1]):
        col, others = jac[:, j], np.delete(jac, j, axis=1)
        if others.shape[1]:
            col = col - others @ np.linalg.lstsq(others, col, rcond=None)[0]
        norm = float(np.linalg.norm(col))
        out[j] = 1.0 / norm if norm > 0 else math.inf
    return out


def _held_line(name: str, value: float, sd: float, unit: str) -> str:
    """The diagnostic line of a held parameter, worded as the gray-box fit's
    (:mod:`sysid.graybox`): why it is held, the relative standard error it would have if it
    were fitted, and the value it keeps."""
    rel = sd / abs(value) if value else math.inf
    rel_text = f"{100 * rel:.3g} %" if math.isfinite(rel) else "infinite"
    return (f"{name}: not determined by this FRF, relative standard error if it were fitted "
            f"{rel_text}; held at its starting value {value:.4g}"
            f"{'' if unit in ('', '1') else ' ' + unit}")


def undetermined_at_start(jac: np.ndarray) -> list[int]:
    """The columns of ``jac`` (weighted residuals by ``ln θ`` at the start) the FRF does not
    determine: the Cramér–Rao bound of the FRF's own noise (the weights are ``1/σ``) gives the
    relative standard error of each ``θ`` (:func:`_relative_sigma`); while the worst exceeds
    :data:`UNDETERMINED_RELATIVE_SIGMA` it is held and the bound recomputed without it (two
    parameters of which only a combination is determined: the worse one is held, the other
    fitted)."""
    free = list(range(jac.shape[1]))
    held: list[int] = []
    while free:
        rel = _relative_sigma(jac[:, free])
        worst = int(np.argmax(np.where(np.isnan(rel), np.inf, rel)))
        if rel[worst] <= UNDETERMINED_RELATIVE_SIGMA:
            break
        held.append(free.pop(worst))
    return sorted(held)


def fit_frf(frf: MeasuredFRF, response: Response, *, model: str, start: Mapping[str, float],
            units: Mapping[str, str], max_nfev: int = 200) -> ParametricFit:
    """Fit the positive parameters ``start`` of ``response(params, ω) -> G(e^{jωT})`` to
    ``frf`` (module docstring); the parameters the FRF does not determine at the start
    (:func:`undetermined_at_start`) are held at their start values (``extra["held"]``)."""
    names = list(start)
    theta0 = np.array([float(start[n]) for n in names])
    x0 = np.log(theta0)
    if not np.all(np.isfinite(x0)):
        raise DataError(f"parametric FRF fit: every start value must be positive, got "
                        f"{dict(start)}")
    w, G = frf.omega, frf.G
    std = np.asarray(frf.std, float)
    good = np.isfinite(std) & (std > 0) & np.isfinite(G)
    if good.sum() <= len(names):
        raise DataError(f"parametric FRF fit: {int(good.sum())} lines with a finite standard "
                        f"deviation for {len(names)} parameters; measure more lines")
    w, G, std = w[good], G[good], std[good]
    scale = std / math.sqrt(2.0)  # each of Re, Im has variance σ²/2

    def params(theta):
        return dict(zip(names, theta, strict=True))

    def resid_theta(theta):
        e = (G - response(params(theta), w)) / scale
        return np.concatenate([e.real, e.imag])

    def resid(x):
        return resid_theta(np.exp(x))

    t0 = time.perf_counter()
    everything = list(range(len(names)))
    try:
        f0 = resid(x0)
        held = undetermined_at_start(_forward_jacobian(resid, x0, f0, everything))
        free = [i for i in everything if i not in held]
        theta = theta0.copy()  # the held ones exactly at the start, not exp(ln θ₀)

        def resid_free(z):
            th = theta0.copy()
            th[free] = np.exp(z)
            return resid_theta(th)

        if free:
            sol = scipy.optimize.least_squares(
                resid_free, x0[free], method="trf", x_scale="jac",
                bounds=(x0[free] - _SPAN, x0[free] + _SPAN), max_nfev=max_nfev)
            theta[free] = np.exp(sol.x)
            fun, success, nfev = sol.fun, bool(sol.success), int(sol.nfev)
            status = "converged" if success else sol.message
        else:  # nothing the FRF determines: the start model, compared as it is
            fun, success, nfev, status = f0, True, 1, "nothing to fit: every parameter held"
        # the Jacobian at the solution: the solver's for the free columns, the held ones added
        # for the standard errors they would have if they were freed as well
        J = np.empty((fun.size, len(names)))
        if free:
            J[:, free] = sol.jac
        if held:
            J[:, held] = _forward_jacobian(resid, np.log(theta), fun, held)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"parametric FRF fit of {model}: {exc}") from None
    elapsed = time.perf_counter() - t0
    cov = np.zeros((len(names), len(names)))
    if free:
        cov_x = covariance_from_jacobian(J[:, free], fun, n_params=len(free))
        cov[np.ix_(free, free)] = cov_x * np.outer(theta[free], theta[free])
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    if held:
        cov_all = covariance_from_jacobian(J, fun, n_params=len(names)) * np.outer(theta, theta)
        sd[held] = np.sqrt(np.clip(np.diag(cov_all)[held], 0.0, None))
    lo, hi = np.exp(x0 - _SPAN), np.exp(x0 + _SPAN)
    at = (np.abs(np.log(theta) - x0) >= _SPAN * (1 - 1e-6)) & ~np.isin(everything, held)
    # a held parameter keeps the standard error it would have if freed, as in the gray-box fit
    # (sysid.graybox), and its diagnostic line says that it was held
    plist = tuple(Param(name=n, value=float(np.clip(v, a, b)), unit=units.get(n, "1"),
                        stderr=float(s) if math.isfinite(s) and not bound else None,
                        lower=float(a), upper=float(b), at_bound=bool(bound))
                  for n, v, s, a, b, bound in zip(names, theta, sd, lo, hi, at, strict=True))
    Gm = response(params(theta), frf.omega)
    chi2 = float(np.mean(np.abs(G - Gm[good]) ** 2 / std ** 2))
    held_names = tuple(names[i] for i in held)
    fit = FitResult(model=model, params=plist, cost=float(np.sum(fun ** 2)),
                    n_samples=int(w.size),
                    covariance=tuple(tuple(map(float, row)) for row in cov),
                    status=status, success=success, iterations=nfev,
                    solve_time_s=float(elapsed), extra={"held": list(held_names)},
                    diagnostics=tuple(_held_line(names[i], theta[i], sd[i], units.get(
                        names[i], "1")) for i in held))
    findings = residual_findings(frf, Gm, response=lambda om: response(params(theta), om))
    findings += _unidentifiable(names, theta, sd, held=held_names)
    return ParametricFit(fit=fit, chi2_per_line=chi2, model_re=tuple(map(float, Gm.real)),
                         model_im=tuple(map(float, Gm.imag)), findings=findings)
