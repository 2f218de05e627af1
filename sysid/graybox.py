"""Gray-box output-error fit of the two-mass drive (thesis Section 5.2.3, eq. 5.5, Table 5.7).

The model is the two-mass drive of eq. (5.5) with the load free: motor side
``(J_m + J_g/N²) θ̈_m = τ_m − τ_s/N − τ_DF(θ̇_m)``, load side ``J_l θ̈_l = τ_s − d_l θ̇_l``, the
elastomer torque ``τ_s = ECM(s)·(θ_m/N − θ_l)`` (eq. 5.1, two states) and the Coulomb plus
viscous motor friction ``τ_DF = F_vd ω + F_vs sign(ω)`` (eq. 5.9). The unknowns are
``λ = [J_m, J_g, J_l, F_vd, F_vs]`` (Section 5.2.3), bounded to ``±relative_bounds`` (20 %) around
the starting values; the ECM and ``d_l`` are held (the ECM from the elastomer fit, Table 5.2 by
default). Input: the logged motor torque; outputs: motor position and speed, and the load
position when the log has it. The criterion is the thesis' ``V(λ) = (1/n) Σ ε(t, λ)²`` of the
simulation (output) error, on outputs scaled by their noise (see *weights*).

Method (:class:`GrayboxFit`):

* **Simulation.** The linear part (:meth:`sysid.models.DriveModel.linear_plant`, 6 states) is
  discretised exactly with a zero-order hold of the logged torque (matrix exponential of the
  augmented matrix); the recursion runs in the eigenbasis of the discrete state matrix
  (:func:`scipy.signal.lfilter`; real modes as real first-order filters, the elastomer
  resonance pair as one real second-order filter per output row): no Python loop over
  samples. The Coulomb term is an input held over each step, computed by the drive twin's
  stick-slip rule (:mod:`sysid.simulate`: slide with ``F_vs sign(ω_k)`` while the speed keeps
  its sign over the step, otherwise the friction that stops the motor exactly if static
  friction can supply it, else break away). The rule
  needs the speed: the first step whose friction disagrees with the rule is corrected and the
  later speeds updated by superposition of the speed impulse response, in time order, so the
  result is the sequential twin's (to 1e-9). Each evaluation is warm-started from the
  previous one's friction pattern (scaled by F_vs), which typically needs no correction.
* **Drifting integrator.** Motor position is the integral of the speed: a small speed error
  becomes a drift that grows without bound over a long record and would dominate a plain
  output-error cost. Position enters the cost as *position increments over windows* of
  ``position_window_s`` (1 s, about 8 mechanical time constants J/F_vd of the thesis drive): in
  each window the measured and simulated positions are compared relative to their values at
  the window start. Speed is compared along the whole record (the speed dynamics forget their
  initial state within J/F_vd ≈ 0.13 s). The initial state is the measured one (first sample;
  the ECM deflections at rest).
* **Start.** The iteration starts from the given start or, when its cost is lower, from an
  equation-error estimate of J_m, F_vd, F_vs (:func:`_equation_error_start`: the motor and load
  rows of eq. (5.5) summed cancel the elastomer torque; integrated over 50 ms windows in which
  the measured speed keeps its sign they are linear in the three, solved by least squares in
  O(n), no simulation), clipped into the bounds; J_g and J_l stay at the given start. On the
  benchmark record (``bench/identify.py``) it starts within 2 % of the optimum instead of 15 %
  (13 → 8 simulations per fit); the bounds stay around the given start.
* **Weights.** Outputs have different units and noise; each is divided by its noise scale: pass
  1 uses the signal standard deviations, pass 2 (the reported fit) the residual RMS of pass 1
  per output (iteratively re-weighted least squares).
* **Solver.** ``scipy.optimize.least_squares`` (trust region reflective, ``x_scale="jac"``) on
  ``ln λ`` within the bounds, with the **exact Jacobian from forward sensitivities**:
  differentiating ``x_{k+1} = Φ x_k + Γ_τ τ_k + Γ_f f_k`` gives the same recursion for
  ``∂x/∂ln λ_j`` driven by ``∂Φ x_k + ∂Γ_τ τ_k + ∂Γ_f f_k + Γ_f ∂f_k``; ``∂Φ``, ``∂Γ`` are the
  Fréchet derivatives of the matrix exponential (all directions from one ``expm`` of a
  block-triangular matrix), ``∂f_k/∂ln F_vs = f_k`` on sliding steps and, on sticking steps,
  whatever keeps ``ω_{k+1} = 0``. One simulation and one sensitivity pass per iteration.
* **Identifiability.** Before fitting, the normalised sensitivity ``‖∂ŷ/∂ln λ_i‖/‖ŷ‖`` of the
  weighted outputs is computed where the iteration starts (its Jacobian is the first
  iteration's). A parameter below ``sensitivity_limit``
  (1e-3) is held at its starting value: seen from the motor side through N = 100, ``J_g`` and
  ``J_l`` change the effective inertia by ``(J_g + J_l)/N²/J_m ≈ 5·10⁻⁵`` and the logs cannot
  determine them. They keep a :class:`~sysid.results.Param` with the standard error they
  would have if fitted (huge or infinite) and a diagnostic with the numbers (sensitivity,
  relative standard error, correlation) instead of a confident value.
* **Covariance.** Of the free parameters only (the held ones are fixed: zero variance in this
  fit), from the Jacobian at the solution. The output errors of an output-error fit are
  correlated over a whole position window (a position error is an integrated speed error), so
  ``s²(JᵀJ)⁻¹`` is 5–35 times too optimistic. Default ``covariance="jackknife"``: delete-one-
  window jackknife over the 1 s position windows (CR3 cluster-robust form,
  :func:`jackknife_covariance`); ``"newey_west"``: Bartlett HAC on the per-sample scores with a
  bandwidth of one window (:func:`hac_covariance`); ``"white"``: ``s²(JᵀJ)⁻¹``. On 40 Monte
  Carlo records like the bundled one the jackknife σ̂ is 0.86/1.00/1.01 of the empirical spread
  of J_m/F_vd/F_vs (Newey-West with one-window bandwidth 0.71/0.79/0.77, with the usual
  ``⌈4(n/100)^(2/9)⌉`` = 13 lags ≈ 0.2; ``docs/identification_dynamic.md``). The held
  parameters' standard errors in the result are what they would be if freed as well
  (Newey-West over all five; infinite for J_g, which enters eq. 5.5 only through
  ``J_eff = J_m + J_g/N²``, so its Jacobian column is J_m's times a constant).
* **Validation.** Free-run simulation (no windows) of each validation record from its measured
  initial state; fit percent per output, ``100·(1 − ‖y − ŷ‖/‖y − ȳ‖)``.

Imports :mod:`sysid.twomass` (the simulator), :mod:`sysid.cluster_covariance`,
:mod:`sysid.models`, :mod:`sysid.results`, :mod:`sysid.estimator`, :mod:`sysid.fit_records`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.optimize
import scipy.signal

from sysid.cluster_covariance import hac_covariance, jackknife_covariance
from sysid.data import Log
from sysid.errors import DataError, SolverError
from sysid.estimator import Estimator, check_is_fitted
from sysid.fit_records import GrayboxStart, SignalPair, ValidationRun
from sysid.identified import GrayboxExperiment, Selection
from sysid.models import DriveModel
from sysid.results import (
    FitResult,
    Param,
    covariance_from_jacobian,
    fit_percent,
    plain,
)
from sysid.twomass import _F_VS, PARAMS, TwoMassSimulator, drive_with

__all__ = ["GrayboxFit", "UNITS", "OUTPUTS"]

#: sign constraints of eq. (5.5): inertias positive, friction levels non-negative
PLAUSIBLE = {"J_m": ">0", "J_g": ">0", "J_l": ">0", "F_vd": ">=0", "F_vs": ">=0"}
UNITS = {"J_m": "kg*m^2", "J_g": "kg*m^2", "J_l": "kg*m^2", "F_vd": "N*m*s/rad",
         "F_vs": "N*m"}
#: outputs the model can be compared on
OUTPUTS = ("theta_m", "omega_m", "theta_l")
MIN_SAMPLES = 100


@dataclass(frozen=True)
class _PreparedLog:
    tau: np.ndarray
    y: dict
    dt: float
    source: str
    x0: np.ndarray
    windows: np.ndarray  # window start index of every sample
    omega: np.ndarray  # measured (or differentiated) motor speed, for the friction guess


@dataclass(frozen=True)
class _Sim:
    sim: TwoMassSimulator
    x: np.ndarray  # states (n × 6)
    f: np.ndarray  # friction held over each step
    y: dict  # simulated outputs


def _record(log: Log, outputs: Sequence[str], window_s: float | None, N: float) -> _PreparedLog:
    if not isinstance(log, Log):
        raise DataError(f"GrayboxFit needs Log objects, got {type(log).__name__}")
    for name in ("tau_m",) + tuple(outputs):
        if not log.has(name):
            raise DataError(f"{log.source}: the gray-box fit needs signal {name!r} (input "
                            f"tau_m, outputs {', '.join(outputs)}); the log has "
                            f"{', '.join(log.signals)}")
    t = log.t
    # the exact discretisation needs a uniform grid
    dt = log.uniform_sample_time(fit="the gray-box fit", min_samples=MIN_SAMPLES)
    tau = np.array(log["tau_m"])
    if np.ptp(tau) == 0.0:
        raise DataError(f"{log.source}: the motor torque never changes; the gray-box fit needs "
                        "an exciting record")
    th = log["theta_m"]
    om = log["omega_m"] if log.has("omega_m") else np.gradient(th, dt)
    # measured initial state: positions, speed (median of the first samples), ECM at rest
    th_l0 = float(log["theta_l"][0]) if log.has("theta_l") else float(th[0]) / N
    x0 = np.array([float(th[0]), float(np.median(om[:3])), 0.0, 0.0, th_l0,
                   float(np.median(om[:3])) / N])
    if window_s is None:
        windows = np.zeros(t.size, dtype=int)
    else:
        m = max(2, int(round(window_s / dt)))
        windows = (np.arange(t.size) // m) * m
    return _PreparedLog(tau=tau, y={o: np.array(log[o]) for o in outputs}, dt=dt,
                   source=log.source, x0=x0, windows=windows, omega=np.array(om))


#: windows of the equation-error start (s): the motor equation is integrated over windows of
#: EQUATION_ERROR_WINDOW_S (long against the elastomer resonance, ≈ 0.2 kHz, short against the
#: mechanical time constant J/F_vd ≈ 0.13 s of the thesis drive, so that most windows keep one
#: sign of the speed) and averaged over EQUATION_ERROR_SMOOTH_S (the window-end speeds become
#: position differences over that span: an encoder's speed is too noisy sample by sample)
EQUATION_ERROR_WINDOW_S = 0.05
EQUATION_ERROR_SMOOTH_S = 0.01
_MOTOR = [PARAMS.index(n) for n in ("J_m", "F_vd", "F_vs")]


def _box(x: np.ndarray, h: int) -> np.ndarray:
    """Mean of the last ``h`` samples at every sample from ``h − 1`` on (NaN before)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    out = np.full(x.size, np.nan)
    out[h - 1:] = (c[h:] - c[:-h]) / h
    return out


def _equation_error_start(records: Sequence[_PreparedLog], lam0: np.ndarray, base: DriveModel,
                          lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """J_m, F_vd, F_vs from the motor equation integrated over windows (an equation-error
    estimate: linear least squares, no simulation), J_g and J_l at their start, clipped into
    the bounds; None when the windows do not determine them.

    Adding the load row of eq. (5.5) divided by N to the motor row cancels the elastomer
    torque: ``J_eff θ̈_m + (J_l/N) θ̈_l = τ_m − F_vd ω_m − (d_l/N) ω_l − F_vs sign ω_m``. With
    the elastomer rigid for the slow motion (``θ_l ≈ θ_m/N``) and integrated over a window
    ``[a, b]`` in which the measured speed keeps one sign (the motor slides, ``F_vs sign ω_m``
    throughout): ``(J_eff + J_l/N²)(ω_b − ω_a) + (F_vd + d_l/N²)(θ_b − θ_a) ± F_vs (t_b − t_a)
    = ∫τ_m``, one linear equation per window. Each is averaged over a shift of the window by
    0 … h − 1 samples (h: EQUATION_ERROR_SMOOTH_S), so the speeds are position differences
    over h samples; the positions and the torque integral are averaged alike."""
    rows, rhs = [], []
    for rec in records:
        m = max(2, int(round(EQUATION_ERROR_WINDOW_S / rec.dt)))
        h = max(1, int(round(EQUATION_ERROR_SMOOTH_S / rec.dt)))
        n = rec.tau.size
        th = rec.y["theta_m"]
        a = np.arange(h, n - m, m)
        if a.size == 0:
            continue
        b = a + m
        speed = np.full(n, np.nan)
        speed[h:] = (th[h:] - th[:-h]) / (h * rec.dt)  # mean speed over the last h samples
        c_tau = np.concatenate([[0.0], np.cumsum(rec.tau[:-1])]) * rec.dt  # ∫τ to sample k
        th_s, c_s = _box(th, h), _box(c_tau, h)
        sgn = np.sign(rec.omega)
        flips = np.concatenate([[0], np.cumsum(sgn[1:] != sgn[:-1])])
        keep = (flips[b] == flips[a - h]) & (sgn[a] != 0)  # one sign over every shift
        rows.append(np.column_stack([speed[b] - speed[a], th_s[b] - th_s[a],
                                     sgn[a] * m * rec.dt])[keep])
        rhs.append((c_s[b] - c_s[a])[keep])
    if not rows:
        return None
    X, y = np.concatenate(rows), np.concatenate(rhs)
    scale = np.linalg.norm(X, axis=0)
    if X.shape[0] < 4 * X.shape[1] or not np.all(scale > 0):
        return None
    sol = np.linalg.lstsq(X / scale, y, rcond=None)[0] / scale
    N2 = base.N ** 2
    est = np.array([sol[0] - (lam0[1] + lam0[2]) / N2, sol[1] - base.d_l / N2, sol[2]])
    if not np.all(np.isfinite(est)):
        return None
    lam = lam0.copy()
    lam[_MOTOR] = np.clip(est, lo[_MOTOR] * (1 + 1e-9), hi[_MOTOR] * (1 - 1e-9))
    return lam


class GrayboxFit(Estimator):
    """Output-error fit of λ = [J_m, J_g, J_l, F_vd, F_vs] (see the module docstring).

    Settings (keyword-only, stored only): ``start`` (all five λ values), ``drive`` (the held
    parts: N, ECM, d_l; default :meth:`DriveModel.thesis`), ``relative_bounds`` (0.2),
    ``outputs`` (None: theta_m, omega_m and theta_l when every log has it),
    ``position_window_s`` (1.0; None compares absolute positions), ``sensitivity_limit``
    (1e-3), ``covariance`` ("jackknife", "newey_west" or "white"), ``hac_lags`` (Newey-West
    bandwidth in samples; None: one position window), ``max_nfev`` (per pass),
    ``speed_output`` ("backward_difference" of the simulated position, the encoder speed, or
    "state" for a tachometer).

    Learned: ``result_`` (FitResult, model ``"two_mass"``), ``model_`` (the identified
    DriveModel), ``lam_`` (λ), ``outputs_``, ``weights_`` (1/noise scale per output), ``held_``
    (names held at their start), ``sensitivity_`` (at the start values), ``records_`` and
    ``base_`` (the prepared records and held drive parts, for :meth:`cost`).
    """

    def __init__(self, *, start: Mapping[str, float], drive: DriveModel | None = None,
                 relative_bounds: float = 0.2, outputs: Sequence[str] | None = None,
                 position_window_s: float | None = 1.0, sensitivity_limit: float = 1e-3,
                 covariance: str = "jackknife", hac_lags: int | None = None,
                 max_nfev: int = 60, speed_output: str = "backward_difference"):
        self.start = start
        self.speed_output = speed_output
        self.drive = drive
        self.relative_bounds = relative_bounds
        self.outputs = outputs
        self.position_window_s = position_window_s
        self.sensitivity_limit = sensitivity_limit
        self.covariance = covariance
        self.hac_lags = hac_lags
        self.max_nfev = max_nfev

    # ------------------------------------------------------------------ settings
    def _settings(self, logs: Sequence[Log]) -> tuple[np.ndarray, tuple[str, ...], DriveModel]:
        start = dict(self.start or {})
        missing = [n for n in PARAMS if n not in start]
        unknown = sorted(set(start) - set(PARAMS))
        if missing or unknown:
            raise DataError(f"GrayboxFit start needs exactly {', '.join(PARAMS)}; missing "
                            f"{missing or 'none'}, unknown {unknown or 'none'}")
        lam0 = np.array([float(start[n]) for n in PARAMS])
        if not np.all(np.isfinite(lam0)) or np.any(lam0 <= 0):
            raise DataError(f"GrayboxFit start values must be positive, got "
                            f"{dict(zip(PARAMS, lam0.tolist(), strict=True))}")
        r = self.relative_bounds
        if not (isinstance(r, int | float) and 0 < r < 1):
            raise DataError(f"relative_bounds must be a number in (0, 1), got {r!r}")
        if self.speed_output not in ("backward_difference", "state"):
            raise DataError(f"GrayboxFit speed_output must be 'backward_difference' or 'state', "
                            f"got {self.speed_output!r}")
        if self.covariance not in ("jackknife", "newey_west", "white"):
            raise DataError(f"GrayboxFit covariance must be 'jackknife', 'newey_west' or "
                            f"'white', got {self.covariance!r}")
        if self.outputs is None:
            outs = ["theta_m", "omega_m"]
            if all(log.has("theta_l") for log in logs):
                outs.append("theta_l")
        else:
            outs = list(self.outputs)
            bad = [o for o in outs if o not in OUTPUTS]
            if bad or not outs:
                raise DataError(f"GrayboxFit outputs {bad or outs} not supported; choose from "
                                f"{', '.join(OUTPUTS)}")
        if "theta_m" not in outs:
            raise DataError("GrayboxFit outputs must include theta_m (the model's initial state "
                            "is read from it)")
        return lam0, tuple(outs), self.drive or DriveModel.thesis()

    # ------------------------------------------------------------------ simulation
    def _evaluate(self, lam: np.ndarray, records: Sequence[_PreparedLog], base: DriveModel,
                  guesses: Sequence[np.ndarray | None] | None = None) -> list[_Sim]:
        """Simulate every record at λ. ``guesses``: friction per record divided by F_vs (the
        stick-slip pattern of a nearby λ; None: start from the sign of the measured speed)."""
        out = []
        for i, rec in enumerate(records):
            sim = TwoMassSimulator(drive_with(base, lam), rec.dt, sensitivities=True)
            g = None if guesses is None else guesses[i]
            if g is None:
                x, f, _ = sim.simulate(rec.tau, rec.x0, lam[_F_VS] * np.sign(rec.omega),
                                       jacobi_passes=1)
            else:
                x, f, _ = sim.simulate(rec.tau, rec.x0, lam[_F_VS] * g)
            out.append(_Sim(sim=sim, x=x, f=f, y=self._outputs_of(sim, x, rec)))
        return out

    def _outputs_of(self, sim: TwoMassSimulator, x: np.ndarray, rec: _PreparedLog) -> dict:
        st = sim.states
        th = x[:, st.index("theta_m")]
        if self.speed_output == "backward_difference":
            om = np.empty_like(th)
            om[1:] = np.diff(th) / rec.dt
            om[0] = rec.x0[1]
        else:
            om = x[:, st.index("omega_m")]
        return {"theta_m": th, "omega_m": om, "theta_l": x[:, st.index("theta_l")]}

    def _windowed_output(self, o: str) -> bool:
        return o in ("theta_m", "theta_l") and self.position_window_s is not None

    @staticmethod
    def _windowed(y: np.ndarray, windows: np.ndarray) -> np.ndarray:
        return y - y[..., windows]

    def _residuals(self, sims: Sequence[_Sim], records: Sequence[_PreparedLog], outs, weights
                   ) -> np.ndarray:
        """Weighted output errors: per record, per output, every sample (the cost's order)."""
        parts = []
        for s, rec in zip(sims, records, strict=True):
            for o in outs:
                e = rec.y[o] - s.y[o]
                if self._windowed_output(o):  # windowing is linear: window the difference
                    e = self._windowed(e, rec.windows)
                parts.append(weights[o] * e)
        return np.concatenate(parts)

    def _jacobian(self, sims: Sequence[_Sim], records: Sequence[_PreparedLog], outs, weights,
                  params: Sequence[int]) -> np.ndarray:
        """∂residuals/∂ln λ_params from the exact forward sensitivities (one linear pass per
        record, :meth:`TwoMassSimulator.sensitivities`)."""
        blocks = []
        for s, rec in zip(sims, records, strict=True):
            st = s.sim.states
            need = ["theta_m"]
            if "omega_m" in outs and self.speed_output == "state":
                need.append("omega_m")
            if "theta_l" in outs:
                need.append("theta_l")
            S = s.sim.sensitivities(rec.tau, s.x, s.f, params, [st.index(r) for r in need])
            dS = dict(zip(need, S, strict=True))  # each (p, n)
            for o in outs:
                if o == "omega_m":
                    if self.speed_output == "state":
                        d = dS["omega_m"]
                    else:
                        d = np.zeros_like(dS["theta_m"])
                        d[:, 1:] = np.diff(dS["theta_m"], axis=1) / rec.dt
                elif self._windowed_output(o):
                    d = self._windowed(dS[o], rec.windows)
                else:
                    d = dS[o]
                blocks.append(-weights[o] * d.T)
        return np.concatenate(blocks, axis=0)

    # ------------------------------------------------------------------ fit
    def fit(self, logs: Log | Sequence[Log]) -> GrayboxFit:
        logs = [logs] if isinstance(logs, Log) else list(logs)
        if not logs:
            raise DataError("GrayboxFit.fit needs at least one log")
        lam0, outs, base = self._settings(logs)
        records = [_record(log, outs, self.position_window_s, base.N) for log in logs]
        r = self.relative_bounds
        lo_b, hi_b = lam0 * (1 - r), lam0 * (1 + r)
        weights = {o: 1.0 / max(float(np.std(np.concatenate([rec.y[o] for rec in records]))),
                                1e-300) for o in outs}
        t0 = time.perf_counter()
        nfev = njev = 0
        sources = [rec.source for rec in records]

        def y_norm(weights):
            return math.sqrt(sum(float(np.sum((weights[o] * rec.y[o]) ** 2))
                                 for rec in records for o in outs))

        # the iteration starts from the given start or, when its cost is lower, from the
        # equation-error estimate of the motor parameters (fewer iterations to the optimum)
        sims0 = self._evaluate(lam0, records, base)
        guesses = [s.f / lam0[_F_VS] for s in sims0]
        lam_it, sims_it, start_from = lam0, sims0, "given start"
        lam_ee = _equation_error_start(records, lam0, base, lo_b, hi_b)
        if lam_ee is not None:
            sims_ee = self._evaluate(lam_ee, records, base, guesses)
            if (np.mean(self._residuals(sims_ee, records, outs, weights) ** 2)
                    < np.mean(self._residuals(sims0, records, outs, weights) ** 2)):
                lam_it, sims_it, start_from = lam_ee, sims_ee, "equation-error estimate"
                guesses = [s.f / lam_ee[_F_VS] for s in sims_ee]
        # identifiability where the iteration starts
        J0 = self._jacobian(sims_it, records, outs, weights, range(5))
        sens0 = {n: float(np.linalg.norm(J0[:, i]) / y_norm(weights))
                 for i, n in enumerate(PARAMS)}
        free = [i for i, n in enumerate(PARAMS) if sens0[n] >= self.sensitivity_limit]
        held = [PARAMS[i] for i in range(5) if i not in free]
        if not free:
            raise DataError(f"{sources}: no gray-box parameter is visible in the outputs "
                            f"{outs} (sensitivities {sens0})")

        lam = lam0.copy()
        lam[free] = lam_it[free]  # a held parameter stays at its given start
        status, success = "converged", True
        # what the next pass's first evaluation needs, computed already: the start's simulation
        # and Jacobian (identifiability), then the end of pass 1 (its Jacobian re-weighted)
        carry = ({"z": np.log(lam[free]), "sims": sims_it, "jac": J0[:, free],
                  "weights": dict(weights)} if np.array_equal(lam, lam_it) else None)
        for _pass in range(2):
            cache: dict = {}

            def full(zf, lam_ref=lam):
                v = lam_ref.copy()
                v[free] = np.exp(zf)
                return v

            def evaluate(zf, cache=cache, weights=weights, full=full):
                nonlocal nfev
                if cache.get("z") is not None and np.array_equal(cache["z"], zf):
                    return cache["sims"]
                v = full(zf)
                sims = self._evaluate(v, records, base, guesses)
                guesses[:] = [s.f / v[_F_VS] for s in sims]  # warm start of the next one
                cache.update(z=np.array(zf), sims=sims)
                nfev += 1
                return sims

            def fun(zf, weights=weights, evaluate=evaluate):
                return self._residuals(evaluate(zf), records, outs, weights)

            def jac(zf, weights=weights, evaluate=evaluate, cache=cache):
                nonlocal njev
                zj, Jc = cache.get("jac", (None, None))
                if zj is not None and np.array_equal(zj, zf):
                    return Jc
                njev += 1
                J = self._jacobian(evaluate(zf), records, outs, weights, free)
                cache["jac"] = (np.array(zf), J)
                return J

            z0 = np.log(lam[free])
            lb = np.log(lo_b[free])
            ub = np.log(hi_b[free])
            z0 = np.clip(z0, lb + 1e-12, ub - 1e-12)
            if carry is not None and np.allclose(carry["z"], z0, rtol=0.0, atol=1e-12):
                cache.update(z=np.array(z0), sims=carry["sims"], jac=(np.array(z0), self._reweight(
                    carry["jac"], records, outs, carry["weights"], weights)))
            try:
                sol = scipy.optimize.least_squares(fun, z0, jac=jac, bounds=(lb, ub),
                                                   method="trf", x_scale="jac",
                                                   max_nfev=self.max_nfev,
                                                   xtol=1e-8 if _pass else 1e-6,
                                                   ftol=1e-7 if _pass else 1e-4,
                                                   gtol=1e-10)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise SolverError(f"gray-box least squares failed on {sources}: {exc}") from exc
            if not np.all(np.isfinite(sol.x)):
                raise SolverError(f"gray-box least squares diverged on {sources}: "
                                  f"{sol.message}")
            lam = full(sol.x)
            z_final = np.array(sol.x)
            success = bool(sol.status > 0)
            status = "converged" if success else f"stopped: {sol.message}"
            # re-weight by the residual RMS of each output (its noise scale)
            sims = evaluate(sol.x)
            zj, Jc = cache.get("jac", (None, None))
            carry = (None if zj is None or not np.array_equal(zj, sol.x) else
                     {"z": np.log(full(sol.x)[free]), "sims": sims, "jac": Jc,
                      "weights": dict(weights)})
            res = self._residuals(sims, records, outs, weights)
            acc = {o: [] for o in outs}
            pos = 0
            for rec in records:
                for o in outs:
                    acc[o].append(res[pos:pos + rec.tau.size] / weights[o])
                    pos += rec.tau.size
            new_w = {o: 1.0 / max(float(np.sqrt(np.mean(np.concatenate(acc[o]) ** 2))),
                                  1e-300) for o in outs}
            if _pass == 0:
                weights = new_w
        solve_time = time.perf_counter() - t0

        # covariance at the solution: the last pass's simulation and (when the solver asked for
        # it there) its Jacobian; the held columns are added for the diagnostics
        resid = self._residuals(sims, records, outs, weights)
        J = np.empty((resid.size, 5))
        zj, Jf = cache.get("jac", (None, None))
        if zj is not None and np.array_equal(zj, z_final):
            J[:, free] = Jf
            rest = [i for i in range(5) if i not in free]
        else:
            rest = list(range(5))
        if rest:
            J[:, rest] = self._jacobian(sims, records, outs, weights, rest)
        layout = [(rec.tau.size, len(outs)) for rec in records]
        nf = len(free)

        def covariances(cols, method):
            Jc = J[:, cols]
            white = covariance_from_jacobian(Jc, resid, n_params=nf)
            if method == "jackknife":
                c, used = jackknife_covariance(Jc, resid, self._clusters(records, outs)), 0
            elif method == "newey_west":
                c, used = hac_covariance(Jc, resid, layout, n_params=nf, lags=self._lags(records))
            else:
                c, used = white, 0
            return c, white, used

        # the estimate: the free parameters (the held ones are fixed, zero variance here)
        c_free, w_free, lags = covariances(free, self.covariance)
        cov = np.zeros((5, 5))
        cov_white = np.zeros((5, 5))
        cov[np.ix_(free, free)] = c_free * np.outer(lam[free], lam[free])
        cov_white[np.ix_(free, free)] = w_free * np.outer(lam[free], lam[free])
        # what the held ones would have if they were freed as well (all five columns): their
        # standard errors and correlations in the diagnostics (infinite for J_g, which enters
        # eq. 5.5 only through J_eff = J_m + J_g/N²: its column is J_m's times a constant)
        c_all, _, _ = covariances(list(range(5)), "white" if self.covariance == "white"
                                  else "newey_west")
        cov_all = c_all * np.outer(lam, lam)
        sd_all = np.sqrt(np.clip(np.diag(cov_all), 0, None))
        sd = np.sqrt(np.clip(np.diag(cov), 0, None))
        sd[[PARAMS.index(h) for h in held]] = sd_all[[PARAMS.index(h) for h in held]]
        sens = {n: float(np.linalg.norm(J[:, i]) / y_norm(weights))
                for i, n in enumerate(PARAMS)}
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(sd, sd)
            corr_all = cov_all / np.outer(sd_all, sd_all)
        corr[np.ix_(free, free)] = np.clip(corr[np.ix_(free, free)], -1.0, 1.0)
        params = []
        diagnostics = []
        for i, n in enumerate(PARAMS):
            s = float(sd[i]) if np.isfinite(sd[i]) else None
            at_bound = n not in held and (lam[i] <= lo_b[i] * (1 + 1e-6)
                                          or lam[i] >= hi_b[i] * (1 - 1e-6))
            params.append(Param(name=n, value=float(lam[i]), unit=UNITS[n], stderr=s,
                                lower=float(lo_b[i]), upper=float(hi_b[i]),
                                at_bound=bool(at_bound)))
            rel = None if s is None else s / lam[i]
            cc = corr_all if n in held else corr
            others = [(PARAMS[j], cc[i, j]) for j in range(5) if j != i
                      and np.isfinite(cc[i, j]) and (n in held or PARAMS[j] not in held)]
            top = max(others, key=lambda kv: abs(kv[1])) if others else None
            if n in held:
                diagnostics.append(
                    f"{n}: not identifiable from the outputs {', '.join(outs)}: normalised "
                    f"sensitivity {sens[n]:.3g} (limit {self.sensitivity_limit:g}), relative "
                    f"standard error if it were fitted "
                    f"{'infinite' if rel is None else f'{100 * rel:.3g} %'}"
                    + (f", correlation with {top[0]} {top[1]:+.4f}" if top else "")
                    + f"; held at its starting value {lam0[i]:.6g} {UNITS[n]}")
            else:
                if rel is not None and rel > 0.5:
                    diagnostics.append(f"{n}: relative standard error {100 * rel:.3g} % — "
                                       "poorly determined")
                if at_bound:
                    diagnostics.append(f"{n}: at its bound — the estimate is limited by the "
                                       f"±{100 * r:.0f} % bounds")
        for a in range(5):
            for b in range(a + 1, 5):
                if PARAMS[a] in held or PARAMS[b] in held:
                    continue
                if np.isfinite(corr[a, b]) and abs(corr[a, b]) > 0.95:
                    diagnostics.append(f"{PARAMS[a]} and {PARAMS[b]}: correlation "
                                       f"{corr[a, b]:+.3f} — only a combination is determined")
        model = drive_with(base, lam)
        # fit percent on the estimation data (free run, and windowed for positions)
        fits, rms = {}, {}
        for o in outs:
            ys = np.concatenate([rec.y[o] for rec in records])
            yh = np.concatenate([s.y[o] for s in sims])
            fits[o] = fit_percent(ys, yh)
            rms[o] = float(np.sqrt(np.mean((ys - yh) ** 2)))
            if o != "omega_m" and self.position_window_s is not None:
                fits[f"{o} (windowed)"] = fit_percent(
                    np.concatenate([self._windowed(rec.y[o], rec.windows) for rec in records]),
                    np.concatenate([self._windowed(s.y[o], rec.windows)
                                    for s, rec in zip(sims, records, strict=True)]))
        self.records_ = records
        self.base_ = base
        self.outputs_ = outs
        self.weights_ = weights
        self.held_ = tuple(held)
        self.sensitivity_ = sens0
        self.model_ = model
        self.lam_ = lam
        extra = plain({
            "start": dict(zip(PARAMS, lam0.tolist(), strict=True)),
            "relative_bounds": r,
            "outputs": list(outs),
            "weights": weights,
            "held": list(held),
            "sensitivity_start": sens0,
            "iteration_start": dict(zip(PARAMS, lam_it.tolist(), strict=True)),
            "iteration_start_from": start_from,
            "sensitivity": sens,
            "correlation": corr,
            "correlation_all_free": corr_all,
            "stderr_if_free": dict(zip(PARAMS, sd_all.tolist(), strict=True)),
            "stderr_white": dict(zip(PARAMS, np.sqrt(np.clip(np.diag(cov_white), 0, None)
                                                         ).tolist(), strict=True)),
            "covariance_method": self.covariance,
            "hac_lags": lags,
            "position_window_s": self.position_window_s,
            "J_eff": model.J_eff,
            "held_parts": {"N": base.N, "ecm": base.ecm.to_dict(), "d_l": base.d_l},
            "jacobian": "exact forward sensitivities (Fréchet derivative of the ZOH)",
            "jacobian_evaluations": njev,
            "criterion": "V = mean squared noise-weighted output error (Section 5.2.3)",
        })
        self.result_ = FitResult(
            model="two_mass", params=tuple(params), cost=float(np.mean(resid ** 2)),
            n_samples=int(sum(rec.tau.size for rec in records)),
            covariance=tuple(tuple(float(c) for c in row) for row in cov),
            fit_percent=fits, residual_rms=rms, status=status, success=success,
            iterations=nfev, solve_time_s=solve_time, diagnostics=tuple(diagnostics),
            extra=extra).checked(rules=PLAUSIBLE, jac=J[:, free] if free else None,
                                 held=tuple(held))
        return self

    @staticmethod
    def _reweight(J: np.ndarray, records: Sequence[_PreparedLog], outs: Sequence[str], old: Mapping,
                  new: Mapping) -> np.ndarray:
        """A Jacobian of :meth:`_jacobian` computed with the weights ``old``, for ``new`` (its
        rows of output o scale with the weight of o)."""
        scale = np.concatenate([np.full(rec.tau.size, new[o] / old[o])
                                for rec in records for o in outs])
        return J * scale[:, None]

    def _clusters(self, records: Sequence[_PreparedLog], outs: Sequence[str]) -> list[np.ndarray]:
        """Row indices (all outputs) of each block of ``position_window_s`` (1 s when the
        positions are not windowed) of every record, in the residual order."""
        out, offset = [], 0
        for rec in records:
            n = rec.tau.size
            m = max(2, int(round((self.position_window_s or 1.0) / rec.dt)))
            for a in range(0, n, m):
                idx = np.arange(a, min(n, a + m))
                out.append(np.concatenate([offset + k * n + idx for k in range(len(outs))]))
            offset += n * len(outs)
        return out

    def _lags(self, records: Sequence[_PreparedLog]) -> int | None:
        if self.hac_lags is not None:
            return int(self.hac_lags)
        if self.position_window_s is None:
            return None
        return max(int(round(self.position_window_s / rec.dt)) for rec in records)

    def cost(self, lam: Sequence[float], records: Sequence[_PreparedLog] | None = None) -> float:
        """The fitted criterion ``V(λ)`` (mean squared weighted, windowed output error with the
        final weights ``weights_``) at any λ: the common yardstick of :mod:`bench.identify`."""
        check_is_fitted(self, "result_")
        records = self.records_ if records is None else records
        sims = self._evaluate(np.asarray(lam, dtype=float), records, self.base_)
        return float(np.mean(self._residuals(sims, records, self.outputs_, self.weights_)
                             ** 2))

    # ------------------------------------------------------------------ use
    def simulate(self, log: Log) -> dict[str, np.ndarray]:
        """Free-run outputs of the fitted model on ``log`` (input tau_m, measured start)."""
        check_is_fitted(self, "result_")
        rec = _record(log, self.outputs_, self.position_window_s, self.base_.N)
        s = self._evaluate(self.lam_, [rec], self.base_)[0]
        return {o: s.y[o] for o in self.outputs_}

    def to_result(self) -> GrayboxExperiment:
        """The two-mass fit with its start values and sample time (identified.json's entry,
        without validation runs; the pipeline adds those and the sources of the start)."""
        check_is_fitted(self, "result_")
        res = self.result_
        reason = ("the two-mass model of eq. (5.5) is the model of Section 5.2.3; not "
                  f"identifiable and held: {', '.join(self.held_) or 'none'}")
        start = GrayboxStart(values=dict(res.extra["start"]), friction_from="GrayboxFit start",
                             ecm_from="GrayboxFit drive")
        return GrayboxExperiment(
            models={"two_mass": res}, selected=Selection(model="two_mass", reason=reason),
            plausible=res.plausible, plausibility=res.plausibility, start=start,
            sample_time_s=float(self.records_[0].dt))

    def validate(self, logs: Sequence[Log], *, n_plot: int = 2000) -> tuple[ValidationRun, ...]:
        """Free-run fit on each validation record, with measured and simulated outputs
        decimated to at most ``n_plot`` samples (every k-th sample; the Fig. 5.7 overlays)."""
        check_is_fitted(self, "result_")
        out = []
        for log in logs:
            y_hat = self.simulate(log)
            fp = {o: fit_percent(log[o], y_hat[o]) for o in self.outputs_}
            step = max(1, -(-log.n_samples // n_plot))
            signals = {o: SignalPair(measured=tuple(log[o][::step].tolist()),
                                     simulated=tuple(np.asarray(y_hat[o])[::step].tolist()))
                       for o in self.outputs_}
            out.append(ValidationRun(file=log.source.replace("\\", "/").rsplit("/", 1)[-1],
                                     fit_percent=fp,
                                     fit_percent_mean=float(np.mean(list(fp.values()))),
                                     t=tuple(log.t[::step].tolist()), signals=signals))
        return tuple(out)
