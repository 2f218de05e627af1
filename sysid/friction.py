"""The friction fit on constant-speed plateaus (Section 5.2.2, eqs. (5.8), (5.9), Table 5.6).

:class:`FrictionFit` fits the friction models of :mod:`sysid.friction_models` to the plateau
points (ω̄, τ̄) of a :class:`sysid.plateaus.PlateauTable` (eq. (5.7)) by weighted least squares
with robust iteratively reweighted least squares (the thesis's "iterative least squares"), and
selects one by an information criterion and the residual structure. The models are evaluated
through their classes' equations (``torque``, ``slope``, ``param_jacobian``/``regressor``): one
set of equations for identification, design, the twin and EMPS. For
``coulomb_viscous_asym`` the direction-independent offset (F_vs_pos − F_vs_neg)/2 and the mean
Coulomb level (F_vs_pos + F_vs_neg)/2 are reported as the fit's ``derived`` values.

Imports :mod:`sysid.plateaus`, :mod:`sysid.friction_models`, :mod:`sysid.results` and
:mod:`sysid.estimator`. See ``docs/identification_friction_stiffness.md`` for the rules,
estimators and results.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, stats

from sysid.data import Log
from sysid.errors import DataError, SolverError
from sysid.estimator import Estimator, check_is_fitted
from sysid.friction_models import FRICTION_MODELS
from sysid.identified import FrictionExperiment, Selection
from sysid.plateaus import PlateauTable, detect_plateaus
from sysid.results import FitResult, Param, covariance_from_jacobian, fit_percent, identifiability
from sysid.serial import plain as _plain

MODELS = ("viscous", "coulomb_viscous", "coulomb_viscous_asym", "stribeck")
CRITERIA = ("bic", "aic", "aicc")
#: Huber tuning constant (95 % efficiency at the normal distribution)
HUBER_C = 1.345
#: p value of the one-sided Wald–Wolfowitz runs test below which residuals count as structured
RUNS_ALPHA = 0.05


# --------------------------------------------------------------------------------------------
# models


def _units(motion: str) -> dict[str, str]:
    if motion == "linear":
        return {"visc": "N*s/m", "force": "N", "speed": "m/s"}
    return {"visc": "N*m*s/rad", "force": "N*m", "speed": "rad/s"}


#: model name -> parameter names, in regressor order (the classes' PARAMS)
PARAM_NAMES = {m: FRICTION_MODELS[m].PARAMS for m in MODELS}
#: sign constraints: every friction level and viscous coefficient opposes the motion
PLAUSIBLE = {"F_vl": ">=0", "F_vd": ">=0", "F_vs": ">=0", "F_vd_pos": ">=0", "F_vs_pos": ">=0",
             "F_vd_neg": ">=0", "F_vs_neg": ">=0", "F_s": ">=0", "omega_s": ">0"}
_UNIT_KIND = {"F_vl": "visc", "F_vd": "visc", "F_vs": "force", "F_vd_pos": "visc",
              "F_vs_pos": "force", "F_vd_neg": "visc", "F_vs_neg": "force", "F_s": "force",
              "omega_s": "speed"}


def _design(model: str, w: np.ndarray) -> np.ndarray:
    """Regressor matrix of the linear-in-parameters models (the class's ``regressor``)."""
    return FRICTION_MODELS[model].regressor(w)


def friction_torque(model: str, params: Mapping[str, float] | Sequence[float],
                    omega: np.ndarray | float) -> np.ndarray:
    """Friction torque τ_DF(ω) of ``model`` at speeds ``omega``, by the model class's equations;
    ``params`` may be unphysical (a fitter's trial values)."""
    if model not in MODELS:
        raise DataError(f"unknown friction model {model!r}; known: {', '.join(MODELS)}")
    p = [params[k] for k in PARAM_NAMES[model]] if isinstance(params, Mapping) else params
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    return FRICTION_MODELS[model].unchecked(p).torque(w)


def _jacobian(model: str, p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """∂τ/∂p of ``model`` at ``p`` (the regressor for the linear models)."""
    return FRICTION_MODELS[model].unchecked(p).param_jacobian(w)


def _slope(model: str, p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """dτ/dω of the model (for the effective variance of errors in ω̄)."""
    return FRICTION_MODELS[model].unchecked(p)._slope(w)


def runs_test(residuals: np.ndarray, order: np.ndarray) -> dict:
    """One-sided Wald–Wolfowitz runs test on the residual signs, ordered by ``order``.

    Systematic misfit (e.g. a viscous line through Coulomb data) gives long runs of one sign,
    i.e. fewer runs than expected; ``p`` is P(R <= observed) under randomness (normal
    approximation); when all residuals have one sign, p = 2·0.5ⁿ exactly. Zero residuals are
    ignored.
    """
    r = np.asarray(residuals, dtype=float)[np.argsort(order, kind="stable")]
    s = np.sign(r[r != 0])
    n_pos, n_neg = int((s > 0).sum()), int((s < 0).sum())
    n = n_pos + n_neg
    runs = int(1 + np.count_nonzero(s[1:] != s[:-1])) if n else 0
    if n == 0:
        return {"runs": 0, "expected": 0.0, "z": None, "p": None, "n_pos": 0, "n_neg": 0}
    if n_pos == 0 or n_neg == 0:
        # every residual has the same sign: exact probability 2·0.5ⁿ under random signs
        return {"runs": runs, "expected": None, "z": None, "p": min(1.0, 2.0 * 0.5 ** n),
                "n_pos": n_pos, "n_neg": n_neg}
    mean = 2.0 * n_pos * n_neg / n + 1.0
    var = 2.0 * n_pos * n_neg * (2.0 * n_pos * n_neg - n) / (n ** 2 * (n - 1))
    z = (runs - mean) / math.sqrt(var) if var > 0 else 0.0
    return {"runs": runs, "expected": mean, "z": z, "p": float(stats.norm.cdf(z)),
            "n_pos": n_pos, "n_neg": n_neg}


def _shrink_se(se: np.ndarray, n: np.ndarray, lam: float) -> np.ndarray:
    """Standard errors shrunk towards the pooled value: √(λ·SE² + (1 − λ)·median(SE²·n)/n).

    A batch-means SE has only n_batches − 1 degrees of freedom (±24 % with ten batches); weights
    taken from such noisy SEs make the weighted estimate noisier than the covariance formula says
    (in simulation the standard errors came out ~30 % too small). The pooled part assumes one
    per-sample noise level and keeps the 1/n dependence exactly. ``n`` of 0 (unknown) → no
    pooling for that plateau.
    """
    if lam >= 1.0 or not np.any(se > 0):
        return se
    ok = n > 0
    if not ok.any():
        return se
    pooled = float(np.median((se[ok] ** 2) * n[ok]))
    out = se.copy()
    out[ok] = np.sqrt(lam * se[ok] ** 2 + (1.0 - lam) * pooled / n[ok])
    return out


def _huber_covariance(jw: np.ndarray, uw: np.ndarray, scale: float, *, c: float = HUBER_C
                      ) -> np.ndarray:
    """Covariance of a Huber M-estimate (Huber 1981, eq. 7.6.5): K²·s²·[Σψ²/(n−p)]/m²·(JᵀJ)⁻¹.

    ``jw``, ``uw``: Jacobian and residuals divided by the plateau SEs; ``scale`` s: the robust
    scale of ``uw``; ψ = clip(uw/s, ±c), m = mean ψ′ (the fraction of plateaus inside ±c·s),
    K = 1 + p/n·(1 − m)/m the small-sample correction. With m = 1 this is the ordinary
    s²(JᵀJ)⁻¹; the plain IRLS formula (JᵀWJ)⁻¹ with the down-weighted residuals is too small.
    """
    n, p = jw.shape
    z = uw / scale
    psi = np.clip(z, -c, c)
    m = max(float(np.mean(np.abs(z) <= c)), 1.0 / n)
    k = 1.0 + p / n * (1.0 - m) / m
    factor = k ** 2 * scale ** 2 * float(np.sum(psi ** 2)) / max(n - p, 1) / m ** 2
    unit = covariance_from_jacobian(jw, np.ones(n) * math.sqrt(max(n - p, 1) / n))
    return factor * unit


def _huber_rho(u: np.ndarray, c: float) -> np.ndarray:
    a = np.abs(u)
    return np.where(a <= c, u ** 2, 2 * c * a - c ** 2)


# --------------------------------------------------------------------------------------------
# the estimator


@dataclass(frozen=True)
class _RawFit:
    model: str
    p: np.ndarray
    cov: np.ndarray
    resid: np.ndarray
    u: np.ndarray            # residuals standardised by the plateau SE (or plain when unweighted)
    robust_w: np.ndarray
    scale: float
    iterations: int
    status: str
    lower: np.ndarray
    upper: np.ndarray
    at_bound: np.ndarray
    time_s: float = 0.0
    notes: tuple[str, ...] = field(default_factory=tuple)


class FrictionFit(Estimator):
    """Friction models fitted to constant-speed plateaus (Section 5.2.2, eqs. (5.8), (5.9)).

    Settings (keyword-only, stored only):

    ``models``
        names from :data:`MODELS` to fit.
    ``robust``
        Huber IRLS on the per-plateau standardised residuals (c = 1.345, scale 1.4826·MAD), and
        plateau means with wild samples rejected when plateaus are detected from a log.
    ``criterion``
        ``"bic"`` (default), ``"aic"`` or ``"aicc"`` for the model choice.
    ``weighted``
        weights 1/(SE_τ² + (dτ/dω·SE_ω)²) from the plateau standard errors (the effective
        variance of both means); False gives ordinary least squares on the plateau means.
    ``weight_shrinkage``
        λ in [0, 1]: the torque/speed SEs used for the weights are √(λ·SE² + (1 − λ)·pooled);
        1 uses each plateau's own SE, 0 the pooled per-sample noise scaled by 1/n only.
    ``settle_fraction``, ``min_samples``
        passed to :func:`detect_plateaus` when ``fit`` gets a log.

    Learned: ``plateaus_`` (the :class:`PlateauTable` used), ``results_`` (model → FitResult),
    ``criteria_`` (model → criterion value), ``selected_`` and ``selection_reason_``.
    """

    def __init__(self, *, models: Sequence[str] = MODELS, robust: bool = True,
                 criterion: str = "bic", weighted: bool = True, weight_shrinkage: float = 0.5,
                 settle_fraction: float = 0.4, min_samples: int = 100):
        self.models = tuple(models)
        self.robust = robust
        self.criterion = criterion
        self.weighted = weighted
        self.settle_fraction = settle_fraction
        self.min_samples = min_samples
        self.weight_shrinkage = weight_shrinkage

    # ---- public --------------------------------------------------------------------------

    def fit(self, data: Log | PlateauTable) -> FrictionFit:
        unknown = [m for m in self.models if m not in MODELS]
        if unknown or not self.models:
            raise DataError(f"unknown friction models {unknown or '(none given)'}; "
                            f"known: {', '.join(MODELS)}")
        if not 0.0 <= self.weight_shrinkage <= 1.0:
            raise DataError(f"weight_shrinkage must be in [0, 1], got {self.weight_shrinkage}")
        if self.criterion not in CRITERIA:
            raise DataError(f"criterion {self.criterion!r} is not one of {', '.join(CRITERIA)}")
        if isinstance(data, Log):
            table = detect_plateaus(data, settle_fraction=self.settle_fraction,
                                    min_samples=self.min_samples, robust=self.robust)
        elif isinstance(data, PlateauTable):
            table = data
        else:
            raise DataError(f"FrictionFit.fit needs a Log or a PlateauTable, got "
                            f"{type(data).__name__}")

        w_all, tau_all = table.omega_array, table.tau_array
        use = w_all != 0.0
        w, tau = w_all[use], tau_all[use]
        if w.size == 0:
            raise DataError(f"{table.source}: every plateau has zero mean speed; friction "
                            "needs plateaus at non-zero speeds")
        if np.ptp(w) == 0.0:
            raise DataError(f"{table.source}: all {w.size} plateaus have the same speed "
                            f"{w[0]:.6g}; friction needs several different constant speeds")
        weighted = self.weighted and table.has_errors
        if weighted:
            se_t = np.array([s for s, u in zip(table.tau_se, use, strict=True) if u], float)
            se_w = np.array([(s if s is not None else 0.0)
                             for s, u in zip(table.omega_se, use, strict=True) if u], float)
            n_k = np.array([k for k, u in zip(table.n_samples, use, strict=True) if u], float)
            se_t = _shrink_se(se_t, n_k, self.weight_shrinkage)
            se_w = _shrink_se(se_w, n_k, self.weight_shrinkage)
        else:
            se_t, se_w = np.ones_like(w), np.zeros_like(w)

        for model in self.models:
            self._check_data(model, w, table.source)

        raw = {m: self._fit_one(m, w, tau, se_t, se_w, weighted, table.motion)
               for m in self.models}

        # information criteria on a common scale (see docs): Huber rho of u/s* with
        # s* = the smallest robust scale among the models (the best model's noise level)
        n = w.size
        s_star = min(r.scale for r in raw.values()) if self.robust else 1.0
        crit, runs, loss = {}, {}, {}
        for m, r in raw.items():
            k = r.p.size
            z = r.u / s_star
            ell = float(np.sum(_huber_rho(z, HUBER_C) if self.robust else z ** 2)) * s_star ** 2
            ell = max(ell, 1e-300)
            loss[m] = ell
            base = n * math.log(ell / n)
            if self.criterion == "bic":
                crit[m] = base + k * math.log(n)
            elif self.criterion == "aic":
                crit[m] = base + 2 * k
            else:
                crit[m] = base + 2 * k + (2 * k * (k + 1) / (n - k - 1) if n - k - 1 > 0
                                          else math.inf)
            runs[m] = runs_test(r.resid, w)

        results = {m: self._result(r, w, tau, table, crit[m], runs[m], weighted, s_star)
                   for m, r in raw.items()}
        selected, reason = self._select(crit, runs, results)

        self.plateaus_ = table
        self.results_ = results
        self.criteria_ = crit
        self.runs_ = runs
        self.selected_ = selected
        self.selection_reason_ = reason
        return self

    @property
    def result_(self) -> FitResult:
        """The FitResult of the selected model."""
        check_is_fitted(self, "results_")
        return self.results_[self.selected_]

    def predict(self, omega, *, model: str | None = None) -> np.ndarray:
        """Friction torque of the selected (or named) fitted model at speeds ``omega``."""
        check_is_fitted(self, "results_")
        model = model or self.selected_
        if model not in self.results_:
            raise DataError(f"model {model!r} was not fitted (fitted: "
                            f"{', '.join(self.results_)})")
        return friction_torque(model, self.results_[model].values, omega)

    def to_result(self) -> FrictionExperiment:
        """The fitted models, the selection and the plateaus (identified.json's entry)."""
        check_is_fitted(self, "results_")
        fit = self.results_[self.selected_]
        return FrictionExperiment(
            models=dict(self.results_), plateaus=self.plateaus_,
            selected=Selection(model=self.selected_, reason=self.selection_reason_,
                               criterion=self.criterion),
            plausible=fit.plausible, plausibility=fit.plausibility)

    # ---- internals -----------------------------------------------------------------------

    @staticmethod
    def _check_data(model: str, w: np.ndarray, source: str) -> None:
        k = len(PARAM_NAMES[model])
        n_pos, n_neg = int((w > 0).sum()), int((w < 0).sum())
        need = k + 1
        if w.size < need:
            raise DataError(f"{source}: model {model!r} has {k} parameters and needs at least "
                            f"{need} plateaus (one more than parameters, for the residual "
                            f"variance); found {w.size}")
        if model in ("coulomb_viscous", "stribeck") and (n_pos == 0 or n_neg == 0):
            raise DataError(f"{source}: model {model!r} needs plateaus at positive and negative "
                            f"speeds (no sign change found: {n_pos} positive, {n_neg} negative); "
                            "without both directions the Coulomb term cannot be told from a "
                            "torque offset")
        if model == "coulomb_viscous_asym":
            for label, side in (("positive", w[w > 0]), ("negative", w[w < 0])):
                if np.unique(side).size < 2:
                    raise DataError(f"{source}: model 'coulomb_viscous_asym' fits each direction "
                                    f"separately and needs at least 2 plateaus at different "
                                    f"{label} speeds; found {side.size}")
        if model == "stribeck" and np.unique(np.abs(w)).size < 4:
            raise DataError(f"{source}: model 'stribeck' needs at least 4 different speed "
                            f"magnitudes; found {np.unique(np.abs(w)).size}")

    def _fit_one(self, model, w, tau, se_t, se_w, weighted, motion) -> _RawFit:
        t0 = time.perf_counter()
        k = len(PARAM_NAMES[model])
        lower, upper = np.full(k, -np.inf), np.full(k, np.inf)
        notes: list[str] = []
        if model == "stribeck":
            aw = np.abs(w)
            lower = np.array([0.0, 0.0, 0.0, 1e-3 * aw.min()])
            upper = np.array([np.inf, np.inf, np.inf, 10.0 * aw.max()])
        h = np.ones_like(w)
        var = se_t ** 2
        p = None
        status = "converged"
        scale = 1.0
        it = 0
        for it in range(1, 101):  # noqa: B007
            # effective variance: torque SE plus the speed SE propagated through the slope
            if p is not None and weighted:
                var = se_t ** 2 + (_slope(model, p, w) * se_w) ** 2
            floor = 1e-12 * float(np.median(var)) if np.median(var) > 0 else 1.0
            var = np.maximum(var, floor) if np.any(var > 0) else np.ones_like(var)
            sw = np.sqrt(h / var)
            p_new = self._solve(model, w, tau, sw, p, lower, upper)
            r = tau - friction_torque(model, p_new, w)
            u = r / np.sqrt(var)
            if self.robust:
                scale = 1.4826 * float(np.median(np.abs(u)))
                scale = scale if scale > 0 else float(np.sqrt(np.mean(u ** 2))) or 1.0
                a = np.abs(u) / scale
                h_new = np.where(a <= HUBER_C, 1.0, HUBER_C / np.maximum(a, 1e-300))
            else:
                scale = float(np.sqrt(np.sum(u ** 2) / max(w.size - k, 1))) or 1.0
                h_new = h
            done = p is not None and np.all(np.abs(p_new - p) <= 1e-10 * (np.abs(p_new) + 1e-300)) \
                and np.max(np.abs(h_new - h)) < 1e-8
            p, h = p_new, h_new
            if done or (not self.robust and not weighted):
                break
        else:
            status = "IRLS iteration limit (100) reached"
        # final weights and covariance s²·(JᵀWJ)⁻¹ at the solution
        sw = np.sqrt(h / var)
        r = tau - friction_torque(model, p, w)
        jac = _jacobian(model, p, w)
        if self.robust:
            cov = _huber_covariance(jac / np.sqrt(var)[:, None], r / np.sqrt(var), scale)
        else:
            cov = covariance_from_jacobian(jac * sw[:, None], r * sw)
        at_bound = (np.isclose(p, lower, rtol=1e-6, atol=0) | np.isclose(p, upper, rtol=1e-6,
                                                                         atol=0))
        if self.robust and np.any(h < 1):
            notes.append(f"{int(np.sum(h < 1))} of {w.size} plateaus down-weighted by the "
                         f"Huber IRLS (min weight {h.min():.3g})")
        return _RawFit(model=model, p=p, cov=cov, resid=r, u=r / np.sqrt(var), robust_w=h,
                       scale=scale, iterations=it, status=status, lower=lower, upper=upper,
                       at_bound=at_bound, time_s=time.perf_counter() - t0, notes=tuple(notes))

    @staticmethod
    def _solve(model, w, tau, sw, p0, lower, upper) -> np.ndarray:
        if model != "stribeck":
            X = _design(model, w)
            p, *_ = np.linalg.lstsq(X * sw[:, None], tau * sw, rcond=None)
            return p

        def fun(p):
            return sw * (friction_torque("stribeck", p, w) - tau)

        def jac(p):
            return sw[:, None] * _jacobian("stribeck", p, w)

        if p0 is None:
            # starting values: Coulomb + viscous fit for F_vd, F_vs; breakaway level from the
            # slowest plateaus; several Stribeck speeds (local optima in omega_s)
            X = _design("coulomb_viscous", w)
            cv, *_ = np.linalg.lstsq(X * sw[:, None], tau * sw, rcond=None)
            aw = np.abs(w)
            f_vd, f_vs = max(cv[0], 0.0), max(cv[1], 0.0)
            slow = aw <= np.quantile(aw, 0.25)
            f_s = max(float(np.max(np.abs(tau[slow]) - f_vd * aw[slow])), f_vs)
            starts = [np.array([f_vd, f_vs, f_s, ws])
                      for ws in np.geomspace(max(aw.min(), lower[3] * 1.01), aw.max(), 6)]
        else:
            starts = [p0]
        best = None
        for x0 in starts:
            x0 = np.clip(x0, lower + 1e-12 * np.abs(lower), np.where(np.isfinite(upper),
                                                                       upper * (1 - 1e-9), x0))
            try:
                sol = optimize.least_squares(fun, x0, jac=jac, bounds=(lower, upper),
                                             x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                                             max_nfev=2000)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise SolverError(f"Stribeck least squares failed: {exc}") from None
            if best is None or sol.cost < best.cost:
                best = sol
        if best.status <= 0:
            raise SolverError(f"Stribeck least squares did not converge: {best.message}")
        return best.x

    def _result(self, r: _RawFit, w, tau, table: PlateauTable, crit: float, runs: dict,
                weighted: bool, s_star: float) -> FitResult:
        units = _units(table.motion)
        names = PARAM_NAMES[r.model]
        sd = np.sqrt(np.clip(np.diag(r.cov), 0, None))
        params = tuple(
            Param(name=nm, value=float(r.p[i]), unit=units[_UNIT_KIND[nm]],
                  stderr=float(sd[i]) if np.isfinite(sd[i]) else None,
                  lower=float(r.lower[i]), upper=float(r.upper[i]), at_bound=bool(r.at_bound[i]))
            for i, nm in enumerate(names))
        cov = tuple(tuple(float(c) for c in row) for row in r.cov)
        tau_hat = friction_torque(r.model, r.p, w)
        derived = {}
        if r.model == "coulomb_viscous_asym":
            derived = {"offset": float((r.p[1] - r.p[3]) / 2),
                       "F_vs_mean": float((r.p[1] + r.p[3]) / 2),
                       "F_vd_mean": float((r.p[0] + r.p[2]) / 2)}
        torque_name = "tau_m"
        extra = {
            "criterion": self.criterion, "criterion_value": crit, "runs_test": runs,
            "weighted": weighted, "robust": self.robust, "robust_scale": r.scale,
            "common_scale": s_star,
            "robust_weights": r.robust_w.tolist(), "plateau_omega": w.tolist(),
            "plateau_tau": tau.tolist(), "tau_hat": tau_hat.tolist(),
            "standardised_residuals": r.u.tolist(), "derived": derived,
        }
        return FitResult(
            model=r.model, params=params, cost=float(0.5 * np.sum(r.robust_w * r.u ** 2)),
            n_samples=int(w.size), covariance=cov,
            fit_percent={torque_name: fit_percent(tau, tau_hat)},
            residual_rms={torque_name: float(np.sqrt(np.mean(r.resid ** 2)))},
            status=r.status, success=r.status == "converged", iterations=r.iterations,
            solve_time_s=r.time_s,
            diagnostics=identifiability(params, r.cov) + r.notes, extra=_plain(extra),
        ).checked(rules=PLAUSIBLE,
                  jac=_jacobian(r.model, r.p, w))

    def _select(self, crit: Mapping[str, float], runs: Mapping[str, dict],
                results: Mapping[str, FitResult]) -> tuple[str, str]:
        """Lowest criterion among the plausible models whose residuals show no structure."""
        def structured(m):
            p = runs[m]["p"]
            return p is not None and p < RUNS_ALPHA

        # a model with friction of the wrong sign or undetermined parameters is chosen only
        # when no model is plausible (and then the entry is marked so: check fails on it)
        candidates = [m for m in crit if results[m].plausible] or list(crit)
        clean = [m for m in candidates if not structured(m)]
        pool = clean or candidates
        best = min(pool, key=lambda m: crit[m])
        label = self.criterion.upper()
        parts = []
        for m in sorted(crit, key=lambda m: crit[m]):
            p = runs[m]["p"]
            ptxt = "n/a" if p is None else f"{p:.3g}"
            parts.append(f"{m} {label} {crit[m]:.2f} (runs test p={ptxt}"
                         f"{', structured' if structured(m) else ''})")
        others = [crit[m] for m in pool if m != best]
        margin = (f"; next-best in that set is {min(others) - crit[best]:.2f} higher"
                  if others else "")
        if clean:
            why = (f"selected {best}: lowest {label} among the models whose residuals, ordered "
                   f"by speed, show no structure (one-sided runs test p >= {RUNS_ALPHA})"
                   f"{margin}")
        else:
            why = (f"selected {best}: lowest {label}; every model's residuals show structure "
                   f"(runs test p < {RUNS_ALPHA}), so none describes the data fully{margin}")
        return best, why + ". " + "; ".join(parts) + "."
