"""IDIM least squares for a rigid axis (Gautier's inverse dynamic identification model).

The rigid-axis inverse dynamic model is linear in its parameters,

    τ = M q̈ + F_vd q̇ + F_vs sign(q̇) + offset                                   (IDM)

(EMPS benchmark description, Janot/Gautier/Brunot 2019, §3; the thesis' rigid friction model
τ_f = F_vd·ω + F_vs·sign(ω) of chapter 5 with an inertia term and a constant offset), so the whole
record stacks into an over-determined system ``y = Φ θ + e`` that ordinary least squares solves.
The regressor needs q̇ and q̈, which are not measured; Gautier's processing, as in the EMPS
scripts (``Script_IDIM_LS.m``), is:

1. q_f = zero-phase 4th-order Butterworth low pass of the measured position, cutoff 100 Hz
   (5× the 20 Hz position-loop bandwidth), MATLAB ``filtfilt`` semantics;
2. q̇_f = diffcent(q_f), q̈_f = diffcent(q̇_f) (central differences, :func:`sysid.signal.diffcent`);
3. drop the first ``n_border − 1`` samples (the scripts keep ``x(n_border:end)``, 1-based);
4. build Φ = [q̈_f, q̇_f, sign(q̇_f), 1] at the full rate, then *parallel decimation*: every column
   of Φ and the force vector are decimated by ``decimation`` with MATLAB ``decimate``
   (:func:`sysid.signal.decimate_matlab`), which removes the high-frequency content that the
   model cannot explain (the force is filtered exactly like the regressors);
5. θ̂ = argmin ‖y − Φθ‖ (QR least squares), error e = y − Φθ̂, relative error 100·‖e‖/‖y‖.

The asymmetric variant (``Script_IDIM_LS_Asym_Fric.m``) splits friction by direction with
O± = (1 ± sign(q̇))/2: Φ = [q̈, q̇·O+, sign(q̇)·O+, q̇·O−, sign(q̇)·O−], with **no offset column**
(the published asymmetric model is M, Fv+, Fc+, Fv−, Fc−). Note sign(0) = 0 gives O± = ½ at rest.

Standard errors: the covariance is the OLS one σ̂²(ΦᵀΦ)⁻¹ with σ̂² = ‖e‖²/(N − p) (Gautier's
estimator). The EMPS scripts print ``std(e)·sqrt(diag((ΦᵀΦ)⁻¹))`` (MATLAB ``std`` removes the mean
and divides by N − 1); both are recorded, the latter as ``extra["stderr_script"]``. With the offset
column the residual has zero mean and the two differ by √((N−1)/(N−p)) ≈ 1.0006 for N = 2480.

Imports :mod:`sysid.data`, :mod:`sysid.signal`, :mod:`sysid.friction_models` (the friction
columns), :mod:`sysid.results`, :mod:`sysid.estimator`, :mod:`sysid.fit_records`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sysid.data import Log
from sysid.errors import DataError
from sysid.estimator import Estimator, check_is_fitted
from sysid.fit_records import CrossTest
from sysid.friction_models import AsymmetricFriction, CoulombViscousFriction
from sysid.identified import IDIMExperiment, Selection
from sysid.results import FitResult, Param, fit_percent, identifiability
from sysid.serial import plain
from sysid.signal import butter_filtfilt, decimate_matlab, diffcent

__all__ = ["IDIMFit", "ProcessedAxis", "MODELS", "process_axis", "regressor"]

#: model name -> parameter names, in regressor column order
MODELS: dict[str, tuple[str, ...]] = {
    "coulomb_viscous": ("inertia", "F_vd", "F_vs", "offset"),
    "coulomb_viscous_asym": ("inertia", "F_vd_pos", "F_vs_pos", "F_vd_neg", "F_vs_neg"),
}

#: sign constraints: a positive inertia, friction that opposes the motion (the offset is free)
PLAUSIBLE = {"inertia": ">0", "F_vd": ">=0", "F_vs": ">=0", "F_vd_pos": ">=0",
             "F_vs_pos": ">=0", "F_vd_neg": ">=0", "F_vs_neg": ">=0"}

# parameter -> (rotary unit, linear unit)
_UNITS: dict[str, tuple[str, str]] = {
    "inertia": ("kg*m^2", "kg"),
    "F_vd": ("N*m*s/rad", "N*s/m"),
    "F_vs": ("N*m", "N"),
    "offset": ("N*m", "N"),
    "F_vd_pos": ("N*m*s/rad", "N*s/m"),
    "F_vs_pos": ("N*m", "N"),
    "F_vd_neg": ("N*m*s/rad", "N*s/m"),
    "F_vs_neg": ("N*m", "N"),
}

#: allowed spread (max − min)/mean of the sampling interval of a log given to the IDIM
SAMPLING_TOLERANCE = 0.05


@dataclass(frozen=True)
class ProcessedAxis:
    """Full-rate processed signals of one log (steps 1–2 above), before border removal.

    ``t``, ``q`` (measured position), ``q_f`` (filtered), ``dq_f``, ``ddq_f`` (central
    differences of the filtered position) and ``force`` (measured τ) all have the log's length;
    ``dt`` is the sample time used for the differences (the mean interval of the log).
    """

    t: np.ndarray
    q: np.ndarray
    q_f: np.ndarray
    dq_f: np.ndarray
    ddq_f: np.ndarray
    force: np.ndarray
    dt: float
    source: str


def _sample_time(log: Log, sample_time: float | None) -> float:
    mean = log.uniform_sample_time(fit="the IDIM", tolerance=SAMPLING_TOLERANCE)
    if sample_time is None:
        return mean
    if not (sample_time > 0 and math.isfinite(sample_time)):
        raise DataError(f"sample_time must be a positive number of seconds, got {sample_time!r}")
    return float(sample_time)


def process_axis(log: Log, *, cutoff_hz: float = 100.0, butter_order: int = 4,
                 sample_time: float | None = None) -> ProcessedAxis:
    """Filter the position (Butterworth, zero phase) and differentiate twice (diffcent).

    ``sample_time`` defaults to the log's mean interval ``(t[-1] − t[0])/(n − 1)`` (the EMPS
    scripts use the nominal 1 ms; the EMPS logs' time stamps jitter by 2·10⁻⁵ relative, which the
    mean absorbs and the median does not).
    """
    for name in ("theta_m", "tau_m"):
        if not log.has(name):
            raise DataError(f"{log.source}: the IDIM needs signal {name!r} (axis position and "
                            f"motor torque/force); the log has {', '.join(log.signals)}")
    dt = _sample_time(log, sample_time)
    q = log["theta_m"]
    q_f = butter_filtfilt(q, cutoff_hz=cutoff_hz, fs_hz=1.0 / dt, order=butter_order,
                          what=f"{log.source}: theta_m")
    dq_f = diffcent(q_f, dt)
    ddq_f = diffcent(dq_f, dt)
    return ProcessedAxis(t=log.t, q=q, q_f=q_f, dq_f=dq_f, ddq_f=ddq_f, force=log["tau_m"],
                         dt=dt, source=log.source)


def regressor(model: str, ddq: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """The full-rate observation matrix Φ of ``model`` (columns in :data:`MODELS` order)."""
    # the friction columns are the friction model's own regressor (sysid.friction_models)
    if model == "coulomb_viscous":
        return np.column_stack([ddq, CoulombViscousFriction.regressor(dq), np.ones_like(dq)])
    if model == "coulomb_viscous_asym":
        return np.column_stack([ddq, AsymmetricFriction.regressor(dq)])
    raise DataError(f"unknown IDIM model {model!r}; known models: {', '.join(MODELS)}")


def _error_stats(y: np.ndarray, y_hat: np.ndarray) -> dict:
    e = y - y_hat
    norm_e = float(np.linalg.norm(e))
    norm_y = float(np.linalg.norm(y))
    return {
        "error_norm": norm_e,
        "relative_error_percent": 100.0 * norm_e / norm_y if norm_y > 0 else float("nan"),
        "std_error": float(np.std(e, ddof=1)),
    }


class IDIMFit(Estimator):
    """IDIM-LS estimator of a rigid axis (EMPS processing; see the module docstring).

    Settings: ``model`` ("coulomb_viscous" or "coulomb_viscous_asym"), the position filter
    (``butter_order``-th order Butterworth at ``cutoff_hz``), the parallel-decimation factor
    ``decimation`` (MATLAB ``decimate``), ``n_border`` (the scripts keep samples
    ``n_border, n_border+1, …`` 1-based, i.e. drop the first ``n_border − 1``) and
    ``sample_time`` (None: the log's mean interval).

    After :meth:`fit`: ``result_`` (a :class:`~sysid.results.FitResult` with parameters named as in
    :data:`MODELS`), ``theta_`` (the estimate as an array, regressor order), ``phi_`` and ``y_``
    (the decimated observation matrix and force), ``processed_`` (:class:`ProcessedAxis`).
    """

    def __init__(self, *, model: str = "coulomb_viscous", cutoff_hz: float = 100.0,
                 butter_order: int = 4, decimation: int = 10, n_border: int = 50,
                 sample_time: float | None = None):
        self.model = model
        self.cutoff_hz = cutoff_hz
        self.butter_order = butter_order
        self.decimation = decimation
        self.n_border = n_border
        self.sample_time = sample_time

    # ------------------------------------------------------------------ helpers

    def _check_settings(self) -> None:
        if self.model not in MODELS:
            raise DataError(f"unknown IDIM model {self.model!r}; known models: "
                            f"{', '.join(MODELS)}")
        for name in ("butter_order", "decimation", "n_border"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise DataError(f"IDIM setting {name} must be a positive integer, got {value!r}")
        if not (self.cutoff_hz > 0):
            raise DataError(f"IDIM setting cutoff_hz must be positive, got {self.cutoff_hz!r}")

    def _observations(self, log: Log) -> tuple[np.ndarray, np.ndarray, ProcessedAxis]:
        """Decimated (Φ, y) of ``log`` with this estimator's processing."""
        self._check_settings()
        p = len(MODELS[self.model])
        n = log.n_samples
        kept = n - (self.n_border - 1)
        n_out = math.ceil(kept / self.decimation) if kept > 0 else 0
        # the Chebyshev decimation filter (order 8) pads 3·8 = 24 samples; the Butterworth pads
        # 3·order; least squares needs more decimated samples than parameters
        need = max(3 * 8 + 1 if self.decimation > 1 else 0, 3 * self.butter_order + 1)
        if kept <= need or n_out <= p:
            raise DataError(f"{log.source}: {n} samples are too few for the IDIM processing: "
                            f"after dropping {self.n_border - 1} border samples and decimating "
                            f"by {self.decimation} it leaves {n_out} samples for {p} parameters "
                            f"(the filters need more than {need} samples); use a longer log "
                            "or lower decimation")
        processed = process_axis(log, cutoff_hz=self.cutoff_hz, butter_order=self.butter_order,
                                 sample_time=self.sample_time)
        keep = slice(self.n_border - 1, None)
        phi_full = regressor(self.model, processed.ddq_f[keep], processed.dq_f[keep])
        what = f"{log.source}: IDIM regressor"
        phi = np.column_stack([decimate_matlab(col, self.decimation, what=what)
                               for col in phi_full.T])
        y = decimate_matlab(processed.force[keep], self.decimation, what=what)
        return phi, y, processed

    # ------------------------------------------------------------------ API

    def fit(self, log: Log) -> IDIMFit:
        """Process ``log`` and solve the IDIM least squares; sets ``result_`` and returns self."""
        phi, y, processed = self._observations(log)
        names = MODELS[self.model]
        n, p = phi.shape
        theta, _, rank, _ = np.linalg.lstsq(phi, y, rcond=None)
        if rank < p:
            raise DataError(f"{log.source}: the IDIM observation matrix has rank {rank} < {p}: "
                            "the log does not excite every parameter (e.g. the axis never "
                            "moves in both directions); use a richer trajectory")
        y_hat = phi @ theta
        e = y - y_hat
        stats = _error_stats(y, y_hat)
        inv_gram = np.linalg.inv(phi.T @ phi)
        sigma2 = float(e @ e) / (n - p)
        cov = sigma2 * inv_gram
        stderr = np.sqrt(np.diag(cov))
        stderr_script = stats["std_error"] * np.sqrt(np.diag(inv_gram))
        _, r_mat = np.linalg.qr(phi)
        linear = log.motion == "linear"
        params = tuple(Param(name=nm, value=float(v), unit=_UNITS[nm][1 if linear else 0],
                             stderr=float(s)) for nm, v, s in zip(names, theta, stderr,
                                                                  strict=True))
        extra = plain({
            "cond": float(np.linalg.cond(phi)),
            **stats,
            "sigma_ols": math.sqrt(sigma2),
            "stderr_script": dict(zip(names, stderr_script, strict=True)),
            "relative_stderr_percent": {nm: 100.0 * s / abs(v) if v != 0 else None
                                        for nm, v, s in zip(names, theta, stderr, strict=True)},
            "abs_diag_R": dict(zip(names, np.abs(np.diag(r_mat)), strict=True)),
            "n_decimated": n,
            "n_full_rate": log.n_samples,
            "sample_time_s": processed.dt,
            "processing": self._settings(),
        })
        self.theta_ = theta
        self.phi_ = phi
        self.y_ = y
        self.processed_ = processed
        self.result_ = FitResult(
            model=self.model, params=params, cost=0.5 * float(e @ e), n_samples=n,
            covariance=tuple(tuple(float(c) for c in row) for row in cov),
            fit_percent={"tau_m": fit_percent(y, y_hat)},
            residual_rms={"tau_m": float(np.sqrt(np.mean(e ** 2)))},
            status="solved (linear least squares)", success=True, iterations=1,
            diagnostics=identifiability(params, cov), extra=extra,
        ).checked(rules=PLAUSIBLE, jac=phi)
        return self

    def to_result(self) -> IDIMExperiment:
        """The fit as identified.json's entry (one model; the pipeline fits both IDIM models
        and selects the one the project asks for)."""
        check_is_fitted(self, "theta_")
        res = self.result_
        return IDIMExperiment(
            models={self.model: res}, selected=Selection(model=self.model,
                                                         reason="the model fitted"),
            plausible=res.plausible, plausibility=res.plausibility,
            sample_time_s=float(self.processed_.dt))

    def cross_test(self, log: Log) -> CrossTest:
        """Cross-test validation (``Script_IDIM_LS_CTV.m``): the fitted θ on another log with
        the same processing (:class:`~sysid.fit_records.CrossTest`)."""
        check_is_fitted(self, "theta_")
        phi, y, _ = self._observations(log)
        y_hat = phi @ self.theta_
        return CrossTest(file=log.source, cond=float(np.linalg.cond(phi)),
                         **_error_stats(y, y_hat), fit_percent=fit_percent(y, y_hat),
                         n_decimated=int(y.size))

    def _settings(self) -> dict:
        return {"model": self.model, "cutoff_hz": self.cutoff_hz,
                "butter_order": self.butter_order, "decimation": self.decimation,
                "n_border": self.n_border, "sample_time": self.sample_time,
                "position_filter": "butter + filtfilt (MATLAB padding 3*(nfilt-1))",
                "derivatives": "diffcent (central differences)",
                "decimation_filter": "MATLAB decimate: cheby1(8, 0.05 dB, 0.8/r), filtfilt, "
                                     "nbeg = r - (r*nout - nd)"}

    def __repr__(self) -> str:
        return (f"IDIMFit(model={self.model!r}, cutoff_hz={self.cutoff_hz!r}, "
                f"butter_order={self.butter_order!r}, decimation={self.decimation!r}, "
                f"n_border={self.n_border!r}, sample_time={self.sample_time!r})")
