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
  discretised exactly with a zero-order hold of the logged torque (matrix exponential); the
  recursion runs as six complex first-order filters in the eigenbasis of the discrete state
  matrix (:func:`scipy.signal.lfilter`): no Python loop over samples. The Coulomb term is an input
  held over each step, computed by the drive twin's stick-slip rule (:mod:`sysid.simulate`:
  slide with ``F_vs sign(ω_k)`` while the speed keeps its sign over the step, otherwise the
  friction that stops the motor exactly if static friction can supply it, else break away). The
  rule needs the speed, so the friction sequence is the fixed point of "simulate the linear part
  with this friction, apply the rule to every step": started from the sign of the measured speed,
  iterated until no step's friction changes by more than 1e-9·F_vs (a few passes).
* **Drifting integrator.** Motor position is the integral of the speed: a small speed error
  becomes a drift that grows without bound over a long record and would dominate a plain
  output-error cost. Position enters the cost as *position increments over windows* of
  ``position_window_s`` (1 s, about 8 mechanical time constants J/F_vd of the thesis drive): in
  each window the measured and simulated positions are compared relative to their values at
  the window start. Speed is compared along the whole record (the speed dynamics forget their
  initial state within J/F_vd ≈ 0.13 s). The initial state is the measured one (first sample;
  the ECM deflections at rest).
* **Weights.** Outputs have different units and noise; each is divided by its noise scale: pass
  1 uses the signal standard deviations, pass 2 (the reported fit) the residual RMS of pass 1
  per output (iteratively re-weighted least squares).
* **Solver.** ``scipy.optimize.least_squares`` (trust region reflective) on ``ln λ`` within the
  bounds, Jacobian by forward finite differences on the fast simulator (relative step 1e-6, the
  friction fixed point warm-started from the nominal one).
* **Identifiability.** Before fitting, the normalised sensitivity ``‖∂ŷ/∂ln λ_i‖/‖ŷ‖`` of the
  weighted outputs is computed at the starting values. A parameter below ``sensitivity_limit``
  (1e-3) is held at its starting value: seen from the motor side through N = 100, ``J_g`` and
  ``J_l`` change the effective inertia by ``(J_g + J_l)/N²/J_m ≈ 5·10⁻⁵`` and the logs cannot
  determine them. They keep a :class:`~sysid.results.Param` with the standard error from the full
  covariance (huge) and a diagnostic with the numbers (sensitivity, relative standard error,
  correlation) instead of a confident value.
* **Covariance.** From the Jacobian of all five ln-parameters at the solution, Newey-West
  (Bartlett, per record) sandwich form by default because the output errors are correlated in
  time (see :func:`sysid.elastomer.newey_west_covariance`), ``covariance="white"`` for the
  plain ``s²(JᵀJ)⁻¹``.
* **Validation.** Free-run simulation (no windows) of each validation record from its measured
  initial state; fit percent per output, ``100·(1 − ‖y − ŷ‖/‖y − ȳ‖)``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from sysid.data import Log
from sysid.elastomer import newey_west_covariance
from sysid.errors import DataError, NotFittedError, SolverError
from sysid.models import CoulombViscousFriction, DriveModel
from sysid.results import FitResult, Param, covariance_from_jacobian, fit_percent, plain

__all__ = ["GrayboxFit", "PARAMS", "UNITS", "TwoMassSimulator", "OUTPUTS"]

PARAMS = ("J_m", "J_g", "J_l", "F_vd", "F_vs")
UNITS = {"J_m": "kg*m^2", "J_g": "kg*m^2", "J_l": "kg*m^2", "F_vd": "N*m*s/rad",
         "F_vs": "N*m"}
#: outputs the model can be compared on
OUTPUTS = ("theta_m", "omega_m", "theta_l")
MIN_SAMPLES = 100


def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * dt)
    return E[:n, :n], E[:n, n:]


def drive_with(base: DriveModel, lam: Sequence[float]) -> DriveModel:
    """``base`` with ``λ = [J_m, J_g, J_l, F_vd, F_vs]`` and Coulomb-viscous friction."""
    J_m, J_g, J_l, F_vd, F_vs = (float(v) for v in lam)
    return replace(base, J_m=J_m, J_g=J_g, J_l=J_l, model="two_mass",
                   friction=CoulombViscousFriction(F_vd=F_vd, F_vs=F_vs))


class TwoMassSimulator:
    """Exact-ZOH two-mass drive (eq. 5.5) with stick-slip Coulomb friction, vectorised.

    ``simulate(tau_m, x0, friction=None)`` returns ``(states, friction)``: the 6 states at every
    sample (rows, order ``states``) and the friction sequence held over each step.
    """

    def __init__(self, model: DriveModel, dt: float):
        lin = model.linear_plant(model="two_mass")
        self.states = lin.states
        self.dt = float(dt)
        Phi, Gam = _zoh(lin.A, lin.B, self.dt)
        mu, V = np.linalg.eig(Phi)
        self.mu, self.V = mu.astype(complex), V.astype(complex)
        self.Vi = np.linalg.inv(self.V)
        self.g_tau = self.Vi @ Gam[:, 0]
        self.g_f = self.Vi @ Gam[:, 2]
        self.iw = self.states.index("omega_m")
        self.b = float(Gam[self.iw, 2])
        self.friction = model.friction
        self.F_vs = float(model.friction.F_vs)

    def _modal(self, g: np.ndarray, w: np.ndarray, z0: np.ndarray | None = None
               ) -> np.ndarray:
        """Modal states (n × 6) driven by input ``w`` through input vector ``g`` from ``z0``
        (zero by default): ``z_{k+1} = μ z_k + g w_k``."""
        n = w.size
        z = np.empty((n, self.mu.size), dtype=complex)
        drive = np.empty(n, dtype=complex)
        for i, m in enumerate(self.mu):
            drive[0] = 0.0 if z0 is None else z0[i]
            drive[1:] = g[i] * w[:-1]
            z[:, i] = scipy.signal.lfilter([1.0], [1.0, -m], drive)
        return z

    def simulate(self, tau_m: np.ndarray, x0: np.ndarray, friction: np.ndarray | None = None,
                 *, chunk: int = 256, jacobi_passes: int = 0
                 ) -> tuple[np.ndarray, np.ndarray, int]:
        """States (n × 6), the friction held over each step, and the number of corrections.

        The linear response to the torque and the initial state is computed once; the friction
        sequence (guess: ``friction``, else ``F_vs·sign`` of that response) is then made
        consistent with the stick-slip rule step by step in time order: at the first step whose
        friction disagrees with the rule, it is corrected and the speed of every later sample is
        updated by superposition of the (decaying, truncated at 1e-13 of its peak) speed impulse
        response to a friction input. Steps before a correction never change, so this is the
        sequential twin's result, with vector operations only.
        """
        n = tau_m.size
        z_base = self._modal(self.g_tau, tau_m, self.Vi @ x0)
        w_base = (z_base @ self.V[self.iw]).real
        h = self._impulse(n)
        if friction is None:
            f = self.F_vs * np.sign(w_base)
        else:
            f = friction.astype(float).copy()
        zf = self._modal(self.g_f, f)
        omega = w_base + (zf @ self.V[self.iw]).real
        for _ in range(jacobi_passes):
            # vectorised fixed-point passes bring a rough guess close (few corrections left)
            f = np.append(self._rule(omega, f[:-1]), f[-1])
            zf = self._modal(self.g_f, f)
            omega = w_base + (zf @ self.V[self.iw]).real
        tol = 1e-9 * max(self.F_vs, 1e-300)
        pos, corrections = 0, 0
        nh = h.size
        while pos < n - 1:
            stop = min(pos + chunk, n - 1)
            seg = slice(pos, stop)
            f_rule = self._rule(omega[pos:stop + 1], f[seg])
            bad = np.flatnonzero(np.abs(f_rule - f[seg]) > tol)
            if bad.size == 0:
                pos = stop
                continue
            j = pos + int(bad[0])
            delta = f_rule[bad[0]] - f[j]
            f[j] += delta
            end = min(n, j + 1 + nh)
            omega[j + 1:end] += h[:end - j - 1] * delta
            corrections += 1
            pos = j + 1
        zf = self._modal(self.g_f, f)
        x = ((z_base + zf) @ self.V.T).real
        return x, f, corrections

    def _impulse(self, n: int) -> np.ndarray:
        """Speed response ω_{k+1+j} to a unit friction input at step k, j = 0, 1, ..."""
        if getattr(self, "_h", None) is not None and self._h_n >= min(n, self._h.size):
            return self._h
        imp = np.zeros(n + 1)
        imp[0] = 1.0
        h = self._modal(self.g_f, imp)[1:] @ self.V[self.iw]
        h = h.real
        peak = np.max(np.abs(h))
        big = np.flatnonzero(np.abs(h) > 1e-13 * peak)
        h = h[: (big[-1] + 1) if big.size else 1]
        self._h, self._h_n = h, n
        return h

    def _rule(self, omega: np.ndarray, f: np.ndarray) -> np.ndarray:
        """The twin's stick-slip rule on steps 0..m-1 of ``omega`` (m + 1 samples) given the
        friction ``f`` (m values) the trajectory was computed with."""
        b = self.b
        w0 = omega[:-1]
        a = omega[1:] - b * f  # speed at the end of each step without its friction
        sl = self.F_vs * np.sign(w0)
        slide = (w0 != 0.0) & ((a + b * sl) * w0 > 0.0)
        f_stick = -a / b
        stick = ~slide & (np.abs(f_stick) <= self.F_vs)
        return np.where(slide, sl, np.where(stick, f_stick, self.F_vs * np.sign(f_stick)))


@dataclass(frozen=True)
class _Record:
    tau: np.ndarray
    y: dict
    dt: float
    source: str
    x0: np.ndarray
    windows: np.ndarray  # window start index of every sample
    omega: np.ndarray  # measured (or differentiated) motor speed, for the friction guess


def _record(log: Log, outputs: Sequence[str], window_s: float | None, N: float) -> _Record:
    if not isinstance(log, Log):
        raise DataError(f"GrayboxFit needs Log objects, got {type(log).__name__}")
    for name in ("tau_m",) + tuple(outputs):
        if not log.has(name):
            raise DataError(f"{log.source}: the gray-box fit needs signal {name!r} (input "
                            f"tau_m, outputs {', '.join(outputs)}); the log has "
                            f"{', '.join(log.signals)}")
    t = log.t
    if t.size < MIN_SAMPLES:
        raise DataError(f"{log.source}: the gray-box fit needs at least {MIN_SAMPLES} samples, "
                        f"found {t.size}")
    d = np.diff(t)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    if float((d.max() - d.min()) / dt) > 0.05:
        raise DataError(f"{log.source}: non-uniform sampling (interval {d.min():.6g} s to "
                        f"{d.max():.6g} s); the exact discretisation needs a uniform grid: load "
                        "the log with resample = true")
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
    return _Record(tau=tau, y={o: np.array(log[o]) for o in outputs}, dt=dt,
                   source=log.source, x0=x0, windows=windows, omega=np.array(om))


class GrayboxFit:
    """Output-error fit of λ = [J_m, J_g, J_l, F_vd, F_vs] (see the module docstring).

    Settings (keyword-only, stored only): ``start`` (all five λ values), ``drive`` (the held
    parts: N, ECM, d_l; default :meth:`DriveModel.thesis`), ``relative_bounds`` (0.2),
    ``outputs`` (None: theta_m, omega_m and theta_l when every log has it),
    ``position_window_s`` (1.0; None compares absolute positions), ``sensitivity_limit``
    (1e-3), ``covariance`` ("newey_west" or "white"), ``max_nfev``.

    Learned: ``result_`` (FitResult, model ``"two_mass"``), ``model_`` (the identified
    DriveModel), ``outputs_``, ``weights_`` (1/noise scale per output), ``held_`` (names held at
    their start), ``sensitivity_`` (at the start values).
    """

    def __init__(self, *, start: Mapping[str, float], drive: DriveModel | None = None,
                 relative_bounds: float = 0.2, outputs: Sequence[str] | None = None,
                 position_window_s: float | None = 1.0, sensitivity_limit: float = 1e-3,
                 covariance: str = "newey_west", max_nfev: int = 60,
                 speed_output: str = "backward_difference"):
        self.start = start
        self.speed_output = speed_output
        self.drive = drive
        self.relative_bounds = relative_bounds
        self.outputs = outputs
        self.position_window_s = position_window_s
        self.sensitivity_limit = sensitivity_limit
        self.covariance = covariance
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
        if self.covariance not in ("newey_west", "white"):
            raise DataError(f"GrayboxFit covariance must be 'newey_west' or 'white', got "
                            f"{self.covariance!r}")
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
    def _simulate(self, lam: np.ndarray, rec: _Record, base: DriveModel,
                  friction: np.ndarray | None = None) -> tuple[dict, np.ndarray]:
        sim = TwoMassSimulator(drive_with(base, lam), rec.dt)
        guess = lam[4] * np.sign(rec.omega) if friction is None else friction
        x, f, _ = sim.simulate(rec.tau, rec.x0, guess, jacobi_passes=1)
        st = sim.states
        th = x[:, st.index("theta_m")]
        if self.speed_output == "backward_difference":
            om = np.empty_like(th)
            om[1:] = np.diff(th) / rec.dt
            om[0] = rec.x0[1]
        else:
            om = x[:, st.index("omega_m")]
        out = {"theta_m": th, "omega_m": om, "theta_l": x[:, st.index("theta_l")]}
        return out, f

    @staticmethod
    def _windowed(y: np.ndarray, windows: np.ndarray) -> np.ndarray:
        return y - y[windows]

    def _residuals(self, lam, records, base, outs, weights, frictions=None, store=None):
        parts = []
        for i, rec in enumerate(records):
            y_hat, f = self._simulate(lam, rec, base, None if frictions is None
                                      else frictions[i])
            if store is not None:
                store.append(f)
            for o in outs:
                if o in ("theta_m", "theta_l") and self.position_window_s is not None:
                    e = (self._windowed(rec.y[o], rec.windows)
                         - self._windowed(y_hat[o], rec.windows))
                else:
                    e = rec.y[o] - y_hat[o]
                parts.append(weights[o] * e)
        return np.concatenate(parts)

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
        nfev = 0

        def jac_at(lam, idx, weights, frictions):
            r0 = self._residuals(lam, records, base, outs, weights, frictions)
            J = np.empty((r0.size, len(idx)))
            for j, i in enumerate(idx):
                h = 1e-6
                lam_h = lam.copy()
                lam_h[i] *= math.exp(h)
                J[:, j] = (self._residuals(lam_h, records, base, outs, weights, frictions)
                           - r0) / h
            return r0, J

        # identifiability at the start values
        fr0: list = []
        self._residuals(lam0, records, base, outs, weights, store=fr0)
        y_norm = math.sqrt(sum(float(np.sum((weights[o] * rec.y[o]) ** 2))
                               for rec in records for o in outs))
        _, J0 = jac_at(lam0, range(5), weights, fr0)
        sens0 = {n: float(np.linalg.norm(J0[:, i]) / y_norm) for i, n in enumerate(PARAMS)}
        free = [i for i, n in enumerate(PARAMS) if sens0[n] >= self.sensitivity_limit]
        held = [PARAMS[i] for i in range(5) if i not in free]
        if not free:
            raise DataError(f"{[rec.source for rec in records]}: no gray-box parameter is "
                            f"visible in the outputs {outs} (sensitivities {sens0})")

        lam = lam0.copy()
        status, success = "converged", True
        for _pass in range(2):
            frictions: list = []
            self._residuals(lam, records, base, outs, weights, store=frictions)

            def full(zf, lam_ref=lam):
                v = lam_ref.copy()
                v[free] = np.exp(zf)
                return v

            def fun(zf, frictions=frictions, weights=weights, full=full):
                latest: list = []
                out = self._residuals(full(zf), records, base, outs, weights, frictions,
                                      store=latest)
                frictions[:] = latest  # warm start of the next evaluation and the Jacobian
                return out

            def jac(zf, frictions=frictions, weights=weights, full=full):
                return jac_at(full(zf), free, weights, frictions)[1]

            z0 = np.log(lam[free])
            lb = np.log(lo_b[free])
            ub = np.log(hi_b[free])
            z0 = np.clip(z0, lb + 1e-12, ub - 1e-12)
            try:
                sol = scipy.optimize.least_squares(fun, z0, jac=jac, bounds=(lb, ub),
                                                   method="trf", x_scale="jac",
                                                   max_nfev=self.max_nfev, xtol=1e-8,
                                                   ftol=1e-8 if _pass else 1e-4,
                                                   gtol=1e-10)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise SolverError(f"gray-box least squares failed on "
                                  f"{[rec.source for rec in records]}: {exc}") from exc
            if not np.all(np.isfinite(sol.x)):
                raise SolverError(f"gray-box least squares diverged: {sol.message}")
            nfev += int(sol.nfev)
            lam = full(sol.x)
            success = bool(sol.status > 0)
            status = "converged" if success else f"stopped: {sol.message}"
            # re-weight by the residual RMS of each output (noise scale)
            res = self._residuals(lam, records, base, outs, weights)
            n_per = [rec.tau.size for rec in records]
            new_w = {}
            pos = 0
            acc = {o: [] for o in outs}
            for n in n_per:
                for o in outs:
                    acc[o].append(res[pos:pos + n] / weights[o])
                    pos += n
            for o in outs:
                rms = float(np.sqrt(np.mean(np.concatenate(acc[o]) ** 2)))
                new_w[o] = 1.0 / max(rms, 1e-300)
            if _pass == 0:
                weights = new_w
        solve_time = time.perf_counter() - t0

        # covariance over all five ln-parameters
        frictions = []
        self._residuals(lam, records, base, outs, weights, store=frictions)
        resid, J = jac_at(lam, range(5), weights, frictions)
        segments = [rec.tau.size for rec in records for _ in outs]
        if self.covariance == "newey_west":
            cov_log = newey_west_covariance(J, resid, segments, n_params=len(free))
        else:
            cov_log = covariance_from_jacobian(J, resid, n_params=len(free))
        cov_white = covariance_from_jacobian(J, resid, n_params=len(free))
        cov = cov_log * np.outer(lam, lam)
        sd = np.sqrt(np.clip(np.diag(cov), 0, None))
        y_norm = math.sqrt(sum(float(np.sum((weights[o] * rec.y[o]) ** 2))
                               for rec in records for o in outs))
        sens = {n: float(np.linalg.norm(J[:, i]) / y_norm) for i, n in enumerate(PARAMS)}
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(sd, sd)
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
            others = [(PARAMS[j], corr[i, j]) for j in range(5) if j != i
                      and np.isfinite(corr[i, j])]
            top = max(others, key=lambda kv: abs(kv[1])) if others else None
            if n in held:
                diagnostics.append(
                    f"{n}: not identifiable from the outputs {', '.join(outs)}: normalised "
                    f"sensitivity {sens[n]:.3g} (limit {self.sensitivity_limit:g}), relative "
                    f"standard error {'unknown' if rel is None else f'{100 * rel:.3g} %'}"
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
        # fit percent on the estimation data (free run and windowed)
        fits, rms = {}, {}
        for o in outs:
            ys, yh, ysw, yhw = [], [], [], []
            for rec in records:
                y_hat, _ = self._simulate(lam, rec, base)
                ys.append(rec.y[o])
                yh.append(y_hat[o])
                if o != "omega_m":
                    ysw.append(self._windowed(rec.y[o], rec.windows))
                    yhw.append(self._windowed(y_hat[o], rec.windows))
            fits[o] = fit_percent(np.concatenate(ys), np.concatenate(yh))
            rms[o] = float(np.sqrt(np.mean((np.concatenate(ys) - np.concatenate(yh)) ** 2)))
            if ysw and self.position_window_s is not None:
                fits[f"{o} (windowed)"] = fit_percent(np.concatenate(ysw), np.concatenate(yhw))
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
            "sensitivity": sens,
            "correlation": corr,
            "stderr_white": dict(zip(PARAMS, (np.sqrt(np.clip(np.diag(cov_white), 0, None))
                                              * lam).tolist(), strict=True)),
            "covariance_method": self.covariance,
            "position_window_s": self.position_window_s,
            "J_eff": model.J_eff,
            "held_parts": {"N": base.N, "ecm": base.ecm.to_dict(), "d_l": base.d_l},
            "criterion": "V = mean squared noise-weighted output error (Section 5.2.3)",
        })
        self.result_ = FitResult(
            model="two_mass", params=tuple(params), cost=float(np.mean(resid ** 2)),
            n_samples=int(sum(rec.tau.size for rec in records)),
            covariance=tuple(tuple(float(c) for c in row) for row in cov),
            fit_percent=fits, residual_rms=rms, status=status, success=success,
            iterations=nfev, solve_time_s=solve_time, diagnostics=tuple(diagnostics),
            extra=extra)
        return self

    # ------------------------------------------------------------------ use
    def simulate(self, log: Log) -> dict[str, np.ndarray]:
        """Free-run outputs of the fitted model on ``log`` (input tau_m, measured start)."""
        self._check_fitted()
        rec = _record(log, self.outputs_, self.position_window_s, self.base_.N)
        y_hat, _ = self._simulate(self.lam_, rec, self.base_)
        return {o: y_hat[o] for o in self.outputs_}

    def validate(self, logs: Sequence[Log]) -> list[dict]:
        """``[{file, fit_percent: {output: %}}]``: free-run fit on each validation record."""
        self._check_fitted()
        out = []
        for log in logs:
            y_hat = self.simulate(log)
            fp = {o: fit_percent(log[o], y_hat[o]) for o in self.outputs_}
            out.append(plain({"file": log.source.replace("\\", "/").rsplit("/", 1)[-1],
                              "fit_percent": fp,
                              "fit_percent_mean": float(np.mean(list(fp.values())))}))
        return out

    def _check_fitted(self) -> None:
        if "result_" not in self.__dict__:
            raise NotFittedError("GrayboxFit is not fitted yet; call fit(logs) first")

    def __getattr__(self, name: str):
        if name.endswith("_") and not name.startswith("__"):
            raise NotFittedError(f"GrayboxFit.{name} is set by fit(logs); call fit first")
        raise AttributeError(name)
