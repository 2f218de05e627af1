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
  weighted outputs is computed at the starting values. A parameter below ``sensitivity_limit``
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
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.optimize
import scipy.signal

from sysid.data import Log
from sysid.errors import DataError, SolverError
from sysid.estimator import Estimator, check_is_fitted
from sysid.friction_models import CoulombViscousFriction
from sysid.models import DriveModel
from sysid.results import (
    FitResult,
    Param,
    covariance_from_jacobian,
    fit_percent,
    inverse_normal_matrix,
    plain,
)

__all__ = ["GrayboxFit", "PARAMS", "UNITS", "TwoMassSimulator", "OUTPUTS", "hac_covariance",
           "augmented_derivatives", "drive_with"]

PARAMS = ("J_m", "J_g", "J_l", "F_vd", "F_vs")
#: sign constraints of eq. (5.5): inertias positive, friction levels non-negative
PLAUSIBLE = {"J_m": ">0", "J_g": ">0", "J_l": ">0", "F_vd": ">=0", "F_vs": ">=0"}
UNITS = {"J_m": "kg*m^2", "J_g": "kg*m^2", "J_l": "kg*m^2", "F_vd": "N*m*s/rad",
         "F_vs": "N*m"}
#: outputs the model can be compared on
OUTPUTS = ("theta_m", "omega_m", "theta_l")
MIN_SAMPLES = 100


#: derivatives are taken with respect to ln λ_j (the solver's variables), j in PARAMS order
_F_VS = PARAMS.index("F_vs")


def drive_with(base: DriveModel, lam: Sequence[float]) -> DriveModel:
    """``base`` with ``λ = [J_m, J_g, J_l, F_vd, F_vs]`` and Coulomb-viscous friction."""
    J_m, J_g, J_l, F_vd, F_vs = (float(v) for v in lam)
    return replace(base, J_m=J_m, J_g=J_g, J_l=J_l, model="two_mass",
                   friction=CoulombViscousFriction(F_vd=F_vd, F_vs=F_vs))


def augmented_derivatives(model: DriveModel, M: np.ndarray, states: Sequence[str]
                          ) -> np.ndarray:
    """``∂M/∂ln λ_j`` (5 × 8 × 8) of the augmented matrix ``M = [[A, B], [0, 0]]`` of the
    two-mass plant (inputs ``tau_m``, ``tau_f``), exactly.

    In eq. (5.5) the motor row of ``[A B]`` is a sum of terms divided by
    ``J_eff = J_m + J_g/N²`` (the viscous term ``−F_vd/J_eff`` on ω_m among them), the load row
    one divided by ``J_l``; the ECM rows hold no λ. Hence ``∂/∂ln J_m = −(J_m/J_eff)·row_m``,
    ``∂/∂ln J_g = −(J_g/N²/J_eff)·row_m``, ``∂/∂ln J_l = −row_l``, ``∂/∂ln F_vd`` is the viscous
    entry itself and ``F_vs`` does not enter the linear part (it enters through the friction
    input). ``tests/test_graybox.py`` checks these against finite differences of
    :meth:`DriveModel.linear_plant`.
    """
    im, il = states.index("omega_m"), states.index("omega_l")
    J_eff = model.J_eff
    d = np.zeros((len(PARAMS),) + M.shape)
    d[0, im] = -(model.J_m / J_eff) * M[im]
    d[1, im] = -(model.J_g / model.N ** 2 / J_eff) * M[im]
    d[2, il] = -M[il]
    d[3, im, im] = M[im, im]
    return d


def jackknife_covariance(jac: np.ndarray, resid: np.ndarray,
                         clusters: Sequence[np.ndarray]) -> np.ndarray:
    """Delete-one-cluster jackknife covariance of a least-squares estimate (the CR3
    cluster-robust form), from one Gauss-Newton step per cluster.

    Leaving cluster ``c`` (row indices ``clusters[c]``) out moves the estimate by
    ``Δ_c = (JᵀJ − J_cᵀJ_c)⁻¹ J_cᵀ r_c``; the covariance is ``(C − 1)/C Σ_c (Δ_c − Δ̄)(Δ_c − Δ̄)ᵀ``.
    Unlike the plain cluster sandwich (CR1) it accounts for each cluster's own leverage,
    which matters with the few clusters (20 one-second windows) of a 20 s record.
    """
    jac = np.asarray(jac, float)
    H = jac.T @ jac
    D = []
    for rows in clusters:
        Jc = jac[rows]
        Hc = H - Jc.T @ Jc
        g = Jc.T @ resid[rows]
        try:
            D.append(np.linalg.solve(Hc, g))
        except np.linalg.LinAlgError:
            D.append(np.linalg.pinv(Hc) @ g)
    D = np.array(D)
    C = D.shape[0]
    if C < 2:
        return np.full((jac.shape[1], jac.shape[1]), np.inf)
    dev = D - D.mean(axis=0)
    return (C - 1) / C * (dev.T @ dev)


def hac_covariance(jac: np.ndarray, resid: np.ndarray, layout: Sequence[tuple[int, int]], *,
                   n_params: int, lags: int | None = None) -> tuple[np.ndarray, int]:
    """Sandwich covariance ``(JᵀJ)⁻¹ Ŝ (JᵀJ)⁻¹`` with a Newey-West (Bartlett) estimate ``Ŝ`` of
    the score covariance, and the number of lags used.

    ``layout`` gives per record ``(n_samples, n_outputs)``; the rows of ``jac``/``resid`` are
    ordered per record, per output, per sample. The score of a *time sample* is the sum over
    the outputs ``g_t = Σ_o J_{o,t} r_{o,t}`` (the outputs at one instant share the same
    error: treating them as separate observations drops their cross terms), and ``Ŝ`` is
    ``Σ_{|l| ≤ L} (1 − |l|/(L + 1)) Σ_t g_{t+l} g_tᵀ`` per record, summed over records, with
    the autocovariances for every lag from one FFT. ``lags`` (L) defaults to the record's
    position window (see :class:`GrayboxFit`) or, without windows, ``⌈4 (n/100)^(2/9)⌉``.
    A small-sample factor n/(n − p) is applied.
    """
    jac = np.asarray(jac, float)
    p = jac.shape[1]
    S = np.zeros((p, p))
    start, used, n_tot = 0, 0, 0
    for n, q in layout:
        blk = slice(start, start + n * q)
        start += n * q
        n_tot += n
        g = (jac[blk] * resid[blk, None]).reshape(q, n, p).sum(axis=0)
        L = lags if lags is not None else int(math.ceil(4 * (n / 100.0) ** (2.0 / 9.0)))
        L = int(min(max(L, 0), n - 1))
        used = max(used, L)
        nfft = scipy.fft.next_fast_len(2 * n, real=True)
        F = np.fft.rfft(g, nfft, axis=0)
        cross = np.fft.irfft(F[:, :, None] * np.conj(F[:, None, :]), nfft, axis=0)[:L + 1]
        w = 1.0 - np.arange(1, L + 1) / (L + 1.0)
        G = np.tensordot(w, cross[1:], axes=(0, 0)) if L else np.zeros((p, p))
        S += cross[0] + G + G.T
    S *= n_tot / max(n_tot - n_params, 1)
    bread = inverse_normal_matrix(jac)
    with np.errstate(invalid="ignore"):
        cov = bread @ S @ bread
    return np.where(np.isnan(cov), np.inf, cov), used


class TwoMassSimulator:
    """Exact-ZOH two-mass drive (eq. 5.5) with stick-slip Coulomb friction, vectorised, and its
    exact forward sensitivities to ln λ.

    Discretisation: ``x_{k+1} = Φ x_k + Γ_τ τ_k + Γ_f f_k`` from the matrix exponential of the
    augmented matrix ``M = [[A, B], [0, 0]]``; ``∂Φ/∂ln λ``, ``∂Γ/∂ln λ`` from its Fréchet
    derivative (the exponential of a block-triangular matrix, the construction behind
    :func:`scipy.linalg.expm_frechet`, all directions in one ``expm``) when
    ``sensitivities=True``. The recursion runs in the eigenbasis of Φ
    (:func:`scipy.signal.lfilter`: a real first-order filter per real mode, and a conjugate pair
    as one real second-order filter per requested state row): no Python loop over samples.

    ``simulate(tau_m, x0, friction=None)`` returns ``(states, friction, corrections)``: the 6
    states at every sample (n × 6, order ``states``), the friction held over each step and the
    number of stick-slip corrections made. :meth:`sensitivities` gives ``∂x/∂ln λ`` along a
    simulated trajectory.
    """

    def __init__(self, model: DriveModel, dt: float, *, sensitivities: bool = False):
        lin = model.linear_plant(model="two_mass")
        self.states = lin.states
        self.dt = float(dt)
        ns = len(self.states)
        M = np.zeros((ns + 2, ns + 2))
        M[:ns, :ns] = lin.A
        M[:ns, ns:] = lin.B[:, [0, 2]]  # inputs tau_m and tau_f
        if sensitivities:
            # one matrix exponential gives e^{M dt} and every Fréchet derivative L(M dt, dM dt):
            # expm([[M, D_1, …, D_q], [0, M, 0 …], …, [0 … M]]) has L(M, D_j) in its first
            # block row (the D_j never multiply each other)
            dM = augmented_derivatives(model, M, self.states)
            nz = [j for j in range(len(PARAMS)) if np.any(dM[j])]
            k = M.shape[0]
            big = np.zeros((k * (1 + len(nz)), k * (1 + len(nz))))
            for b in range(1 + len(nz)):
                big[b * k:(b + 1) * k, b * k:(b + 1) * k] = M * self.dt
            for b, j in enumerate(nz, start=1):
                big[:k, b * k:(b + 1) * k] = dM[j] * self.dt
            EB = scipy.linalg.expm(big)
            E = EB[:k, :k]
            dE = np.zeros_like(dM)
            for b, j in enumerate(nz, start=1):
                dE[j] = EB[:k, b * k:(b + 1) * k]
            self.dPhi, self.dGam = dE[:, :ns, :ns], dE[:, :ns, ns:]
        else:
            E = scipy.linalg.expm(M * self.dt)
        self.Phi, self.Gam = E[:ns, :ns], E[:ns, ns:]
        mu, V = np.linalg.eig(self.Phi)
        Vi = np.linalg.inv(V)
        # real modes (real filters) and one representative of each conjugate pair
        im_part = np.imag(mu)
        self._real = np.flatnonzero(im_part == 0.0)
        self._pair = np.flatnonzero(im_part > 0.0)
        self.mu = mu.astype(complex)
        self.V, self.Vi = V.astype(complex), Vi.astype(complex)
        self.iw = self.states.index("omega_m")
        self.b = float(self.Gam[self.iw, 1])
        self.friction = model.friction
        self.F_vs = float(model.friction.F_vs)
        self._h: np.ndarray | None = None

    # ------------------------------------------------------------------ linear recursion
    def run(self, drive: np.ndarray, rows: Sequence[int] | None = None) -> np.ndarray:
        """States of ``x_k = Φ x_{k−1} + drive_k`` with ``x_{−1} = 0``: ``drive_0`` is the
        initial state, ``drive_k = Γ u_{k−1}`` the input of the step that ends at sample k.

        ``drive`` is (6, n) or (6, m, n) (m sequences at once); returns the same shape with the
        state ``rows`` only (all by default)."""
        squeeze = drive.ndim == 2
        F = drive[:, None, :] if squeeze else drive
        ns, m, n = F.shape
        rows = list(range(ns)) if rows is None else list(rows)
        flat = F.reshape(ns, m * n)
        out = np.zeros((len(rows), m * n))
        if self._real.size:
            idx = self._real
            G = (self.Vi[idx].real @ flat).reshape(idx.size, m, n)
            for a, i in enumerate(idx):
                G[a] = scipy.signal.lfilter([1.0], [1.0, -self.mu[i].real], G[a], axis=-1)
            out += self.V[np.ix_(rows, idx)].real @ G.reshape(idx.size, m * n)
        for i in self._pair:
            # the pair (μ, μ̄) as one real second-order filter per output row r:
            # 2 Re(V_ri z) with z = V⁻¹_i d / (1 − μ q⁻¹) is Re(c)·d_k − Re(c μ̄)·d_{k−1}
            # filtered by 1/(1 − 2 Re μ q⁻¹ + |μ|² q⁻²), c = 2 V_ri V⁻¹_i
            mu = self.mu[i]
            den = [1.0, -2.0 * mu.real, abs(mu) ** 2]
            c = 2.0 * self.V[rows, i][:, None] * self.Vi[i][None, :]  # (rows, 6)
            u = (c.real @ flat).reshape(len(rows), m, n)
            u[:, :, 1:] -= (((c * np.conj(mu)).real @ flat).reshape(len(rows), m, n)
                            [:, :, :-1])
            out += scipy.signal.lfilter([1.0], den, u, axis=-1).reshape(len(rows), m * n)
        out = out.reshape(len(rows), m, n)
        return out[:, 0, :] if squeeze else out

    def _drive(self, tau_m: np.ndarray, f: np.ndarray | None, x0: np.ndarray | None
               ) -> np.ndarray:
        """``drive`` of :meth:`run` for the torque ``tau_m``, friction ``f`` and ``x0``."""
        n = tau_m.size
        d = np.empty((len(self.states), n))
        d[:, 0] = 0.0 if x0 is None else x0
        d[:, 1:] = np.outer(self.Gam[:, 0], tau_m[:-1])
        if f is not None:
            d[:, 1:] += np.outer(self.Gam[:, 1], f[:-1])
        return d

    def _impulse(self, n: int) -> np.ndarray:
        """Speed response ω_{k+1+j} to a unit friction input at step k, j = 0 … n − 1."""
        if self._h is None or self._h.size < n:
            d = np.zeros((len(self.states), n + 1))
            d[:, 1] = self.Gam[:, 1]
            self._h = self.run(d, rows=[self.iw])[0, 1:]
        return self._h[:n]

    def _impulse_at(self, lags: np.ndarray) -> np.ndarray:
        """The speed impulse response of :meth:`_impulse` at the given lags (any shape; negative
        lags give 0)."""
        lags = np.asarray(lags)
        if lags.size == 0:
            return np.zeros(lags.shape)
        h = self._impulse(int(max(lags.max(), 0)) + 1)
        return np.where(lags >= 0, h[np.clip(lags, 0, None)], 0.0)

    # ------------------------------------------------------------------ stick-slip friction
    def _rule(self, omega: np.ndarray, f: np.ndarray) -> np.ndarray:
        """The twin's stick-slip rule on steps 0..m-1 of ``omega`` (m + 1 samples) given the
        friction ``f`` (m values) the trajectory was computed with."""
        return self._rule_stick(omega, f)[0]

    def _rule_stick(self, omega: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b = self.b
        w0 = omega[:-1]
        a = omega[1:] - b * f  # speed at the end of each step without its friction
        sl = self.F_vs * np.sign(w0)
        slide = (w0 != 0.0) & ((a + b * sl) * w0 > 0.0)
        f_stick = -a / b
        stick = ~slide & (np.abs(f_stick) <= self.F_vs)
        return (np.where(slide, sl, np.where(stick, f_stick, self.F_vs * np.sign(f_stick))),
                stick)

    def simulate(self, tau_m: np.ndarray, x0: np.ndarray, friction: np.ndarray | None = None,
                 *, chunk: int = 4096, jacobi_passes: int = 0
                 ) -> tuple[np.ndarray, np.ndarray, int]:
        """States (n × 6), the friction held over each step, and the number of corrections.

        The response to the torque, the initial state and a friction guess (``friction``, else
        ``F_vs·sign`` of the frictionless response) is computed in one pass; the friction
        sequence is then made consistent with the stick-slip rule step by step in time order: at
        the first step whose friction disagrees with the rule, it is corrected and the speed of
        every later sample is updated by superposition of the speed impulse response to a
        friction input. Steps before a correction never change, so this is the sequential
        twin's result (whatever the guess), with vector operations only; a warm start from the
        friction of a nearby λ typically needs no correction at all.
        """
        tau_m = np.asarray(tau_m, dtype=float)
        n = tau_m.size
        x0 = np.asarray(x0, dtype=float)
        if friction is None:
            w_base = self.run(self._drive(tau_m, None, x0), rows=[self.iw])[0]
            f = self.F_vs * np.sign(w_base)
        else:
            f = np.array(friction, dtype=float)
        X = self.run(self._drive(tau_m, f, x0))
        for _ in range(jacobi_passes):
            # vectorised fixed-point passes bring a rough guess close (few corrections left)
            f = np.append(self._rule(X[self.iw], f[:-1]), f[-1])
            X = self.run(self._drive(tau_m, f, x0))
        f_run = f.copy()
        omega = X[self.iw].copy()
        tol = 1e-9 * max(self.F_vs, 1e-300)
        pos, corrections, span = 0, 0, 64
        while pos < n - 1:
            # check the rule on a span of steps that doubles while clean (corrections come in
            # bursts at stick phases, the long sliding stretches are checked in big spans)
            stop = min(pos + span, n - 1)
            seg = slice(pos, stop)
            f_rule = self._rule(omega[pos:stop + 1], f[seg])
            bad = np.flatnonzero(np.abs(f_rule - f[seg]) > tol)
            if bad.size == 0:
                pos = stop
                span = min(2 * span, chunk)
                continue
            j = pos + int(bad[0])
            delta = f_rule[bad[0]] - f[j]
            f[j] += delta
            omega[j + 1:] += self._impulse(n)[:n - j - 1] * delta
            corrections += 1
            pos, span = j + 1, 64
        if corrections:
            d = np.zeros_like(X)
            d[:, 1:] = np.outer(self.Gam[:, 1], (f - f_run)[:-1])
            X = X + self.run(d)
        return X.T, f, corrections

    def stick_steps(self, x: np.ndarray, friction: np.ndarray) -> np.ndarray:
        """Boolean mask (n) of the steps k → k+1 on which the motor sticks (ω_{k+1} = 0)."""
        stick = np.zeros(friction.size, dtype=bool)
        stick[:-1] = self._rule_stick(x[:, self.iw], friction[:-1])[1]
        return stick

    # ------------------------------------------------------------------ sensitivities
    def sensitivities(self, tau_m: np.ndarray, x: np.ndarray, friction: np.ndarray,
                      params: Sequence[int], rows: Sequence[int]) -> np.ndarray:
        """``∂x/∂ln λ_j`` along a trajectory of :meth:`simulate`: (len(rows), len(params), n).

        Differentiating the recursion with the stick/slide pattern held:
        ``S_{k+1} = Φ S_k + ∂Φ x_k + ∂Γ_τ τ_k + ∂Γ_f f_k + Γ_f ∂f_k``, ``S_0 = 0`` (the initial
        state is measured). On a sliding or break-away step ``f_k = F_vs·(±1)``, so
        ``∂f_k/∂ln F_vs = f_k`` and 0 for the others; on a sticking step the friction is what
        stops the motor, ``ω_{k+1} = 0`` for every λ, so ``∂f_k`` is fixed by
        ``∂ω_{k+1} = 0``: these are solved in time order by superposition of the speed impulse
        response (one small dot product per sticking step), then one more linear pass.
        Needs the simulator built with ``sensitivities=True``.
        """
        if not hasattr(self, "dPhi"):
            raise SolverError("TwoMassSimulator.sensitivities needs the simulator built with "
                              "sensitivities=True")
        X = np.ascontiguousarray(x.T)
        tau_m = np.asarray(tau_m, dtype=float)
        n = tau_m.size
        stick = self.stick_steps(x, friction)
        params = list(params)
        rows = list(rows)
        W = np.zeros((X.shape[0], len(params), n))
        for a, j in enumerate(params):
            W[:, a, 1:] = (self.dPhi[j] @ X[:, :-1] + np.outer(self.dGam[j][:, 0], tau_m[:-1])
                           + np.outer(self.dGam[j][:, 1], friction[:-1]))
            if j == _F_VS:
                W[:, a, 1:] += np.outer(self.Gam[:, 1], np.where(stick, 0.0, friction)[:-1])
        ks = np.flatnonzero(stick)
        if ks.size:
            # the sticking steps' ∂f from the speed row of the uncorrected recursion, then their
            # friction impulses added to the drive: one more pass for the requested rows only
            # (the recursion is linear in its drive)
            H = self._impulse_at(ks[:, None] - ks[None, :])  # h at every pair's lag
            sw = self.run(W, rows=[self.iw])[0]
            C = np.zeros((len(params), ks.size))
            for i, k in enumerate(ks):
                val = sw[:, k + 1] + C[:, :i] @ H[i, :i]
                C[:, i] = -val / self.b
            W[:, :, ks + 1] += self.Gam[:, 1][:, None, None] * C[None]
        return self.run(W, rows=rows)


@dataclass(frozen=True)
class _Record:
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


def _record(log: Log, outputs: Sequence[str], window_s: float | None, N: float) -> _Record:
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
    return _Record(tau=tau, y={o: np.array(log[o]) for o in outputs}, dt=dt,
                   source=log.source, x0=x0, windows=windows, omega=np.array(om))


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
    def _evaluate(self, lam: np.ndarray, records: Sequence[_Record], base: DriveModel,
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

    def _outputs_of(self, sim: TwoMassSimulator, x: np.ndarray, rec: _Record) -> dict:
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

    def _residuals(self, sims: Sequence[_Sim], records: Sequence[_Record], outs, weights
                   ) -> np.ndarray:
        """Weighted output errors: per record, per output, every sample (the cost's order)."""
        parts = []
        for s, rec in zip(sims, records, strict=True):
            for o in outs:
                if self._windowed_output(o):
                    e = (self._windowed(rec.y[o], rec.windows)
                         - self._windowed(s.y[o], rec.windows))
                else:
                    e = rec.y[o] - s.y[o]
                parts.append(weights[o] * e)
        return np.concatenate(parts)

    def _jacobian(self, sims: Sequence[_Sim], records: Sequence[_Record], outs, weights,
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

        # identifiability at the start values
        sims0 = self._evaluate(lam0, records, base)
        J0 = self._jacobian(sims0, records, outs, weights, range(5))
        sens0 = {n: float(np.linalg.norm(J0[:, i]) / y_norm(weights))
                 for i, n in enumerate(PARAMS)}
        free = [i for i, n in enumerate(PARAMS) if sens0[n] >= self.sensitivity_limit]
        held = [PARAMS[i] for i in range(5) if i not in free]
        if not free:
            raise DataError(f"{sources}: no gray-box parameter is visible in the outputs "
                            f"{outs} (sensitivities {sens0})")
        guesses = [s.f / lam0[_F_VS] for s in sims0]

        lam = lam0.copy()
        status, success = "converged", True
        # what the next pass's first evaluation needs, computed already: the start's simulation
        # and Jacobian (identifiability), then the end of pass 1 (its Jacobian re-weighted)
        carry = {"z": np.log(lam0[free]), "sims": sims0, "jac": J0[:, free],
                 "weights": dict(weights)}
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
            extra=extra).checked(rules=PLAUSIBLE, jac=J[:, free] if free else None)
        return self

    @staticmethod
    def _reweight(J: np.ndarray, records: Sequence[_Record], outs: Sequence[str], old: Mapping,
                  new: Mapping) -> np.ndarray:
        """A Jacobian of :meth:`_jacobian` computed with the weights ``old``, for ``new`` (its
        rows of output o scale with the weight of o)."""
        scale = np.concatenate([np.full(rec.tau.size, new[o] / old[o])
                                for rec in records for o in outs])
        return J * scale[:, None]

    def _clusters(self, records: Sequence[_Record], outs: Sequence[str]) -> list[np.ndarray]:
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

    def _lags(self, records: Sequence[_Record]) -> int | None:
        if self.hac_lags is not None:
            return int(self.hac_lags)
        if self.position_window_s is None:
            return None
        return max(int(round(self.position_window_s / rec.dt)) for rec in records)

    def cost(self, lam: Sequence[float], records: Sequence[_Record] | None = None) -> float:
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

    def validate(self, logs: Sequence[Log], *, n_plot: int = 2000) -> list[dict]:
        """``[{file, fit_percent: {output: %}, t, signals}]``: free-run fit on each validation
        record, with measured and simulated outputs decimated to at most ``n_plot`` samples
        (every k-th sample; for the Fig. 5.7 overlays)."""
        check_is_fitted(self, "result_")
        out = []
        for log in logs:
            y_hat = self.simulate(log)
            fp = {o: fit_percent(log[o], y_hat[o]) for o in self.outputs_}
            step = max(1, -(-log.n_samples // n_plot))
            signals = {o: {"measured": log[o][::step], "simulated": np.asarray(y_hat[o])[::step]}
                       for o in self.outputs_}
            out.append(plain({"file": log.source.replace("\\", "/").rsplit("/", 1)[-1],
                              "fit_percent": fp,
                              "fit_percent_mean": float(np.mean(list(fp.values()))),
                              "t": log.t[::step], "signals": signals}))
        return out
