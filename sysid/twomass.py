"""The gray-box two-mass drive simulator (eq. 5.5) and its exact sensitivities (Section 5.2.3).

Holds :class:`TwoMassSimulator`: the two-mass drive with the load free and Coulomb-viscous motor
friction, discretised by the simulator core (:func:`sysid.discrete.zoh`, exact ZOH of
:meth:`sysid.models.DriveModel.linear_plant`, and :func:`sysid.discrete.zoh_derivatives` for the
Fréchet derivatives), stepped with the held torque and friction inputs. It is the twin's
configuration "two-mass, free load, torque actuation, ideal sensors": the held friction follows
the twin's stick-slip rule (:func:`sysid.discrete.held_friction`) for Coulomb friction, here in
vectorised form, so that the results agree with :func:`sysid.simulate.simulate` to 1e-9
(tests/test_graybox.py). It does not run the twin's sample loop because the fit needs one
simulation per Jacobian evaluation on 20 000-sample records: the recursion runs in the
eigenbasis of Φ (:func:`scipy.signal.lfilter`), corrections of the friction pattern by
superposition of the speed impulse response. Also :data:`PARAMS` (λ of the fit),
:func:`drive_with` and :func:`augmented_derivatives` (∂M/∂ln λ). The fit is
:mod:`sysid.graybox`. Imports numpy, scipy and sysid's model and core modules only.

May import: numpy, scipy, :mod:`sysid.discrete`, :mod:`sysid.errors`,
:mod:`sysid.friction_models`, :mod:`sysid.models` and the standard library.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import scipy.signal

from sysid.discrete import augmented, zoh, zoh_derivatives
from sysid.errors import SolverError
from sysid.friction_models import CoulombViscousFriction
from sysid.models import DriveModel

__all__ = ["PARAMS", "TwoMassSimulator", "augmented_derivatives", "drive_with"]

PARAMS = ("J_m", "J_g", "J_l", "F_vd", "F_vs")

#: derivatives are taken with respect to ln λ_j (the solver's variables), j in PARAMS order
_F_VS = PARAMS.index("F_vs")
_J_M, _J_G = PARAMS.index("J_m"), PARAMS.index("J_g")
#: up to this many sticking steps the sensitivities superpose their friction impulses on one
#: filter pass (O(n) each); more take a second pass over the record
_SUPERPOSE_MAX = 32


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
        B = lin.B[:, [0, 2]]  # inputs tau_m and tau_f
        if sensitivities:
            dM = augmented_derivatives(model, augmented(lin.A, B), self.states)
            self.Phi, self.Gam, self.dPhi, self.dGam = zoh_derivatives(lin.A, B, dM, self.dt)
        else:
            self.Phi, self.Gam = zoh(lin.A, B, self.dt)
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
        self._h_rows: list[int] = []
        self._jg_per_jm = model.J_g / model.N ** 2 / model.J_m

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

    def _impulse(self, n: int, row: int | None = None) -> np.ndarray:
        """Response of state ``row`` (default the speed) at sample k + 1 + j to a unit friction
        input over step k, j = 0 … n − 1. The speed and the positions (the rows the fit
        compares) are computed together, on first use."""
        if self._h is None or self._h.shape[1] < n:
            d = np.zeros((len(self.states), n + 1))
            d[:, 1] = self.Gam[:, 1]
            self._h_rows = [self.iw] + [i for i, s in enumerate(self.states)
                                        if s in ("theta_m", "theta_l")]
            self._h = self.run(d, rows=self._h_rows)[:, 1:]
        if row is None:
            row = self.iw
        if row not in self._h_rows:
            raise SolverError(f"TwoMassSimulator: no impulse response of state "
                              f"{self.states[row]!r}")
        return self._h[self._h_rows.index(row), :n]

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
        response (one small dot product per sticking step); their friction impulses are then
        superposed on the requested rows of the same filter pass (up to ``_SUPERPOSE_MAX``
        sticking steps) or added to the drive of one more linear pass.
        Needs the simulator built with ``sensitivities=True``.
        """
        if not hasattr(self, "dPhi"):
            raise SolverError("TwoMassSimulator.sensitivities needs the simulator built with "
                              "sensitivities=True")
        asked = list(params)
        # J_g enters eq. (5.5) only through J_eff = J_m + J_g/N² (augmented_derivatives): its
        # sensitivity is J_m's times J_g/N²/J_m, no pass of its own
        own = list(dict.fromkeys(_J_M if j == _J_G else j for j in asked))
        S = self._sensitivities(tau_m, x, friction, own, list(rows))
        out = S[:, [own.index(_J_M if j == _J_G else j) for j in asked]]
        g = [a for a, j in enumerate(asked) if j == _J_G]
        out[:, g] *= self._jg_per_jm
        return out

    def _sensitivities(self, tau_m: np.ndarray, x: np.ndarray, friction: np.ndarray,
                       params: list[int], rows: list[int]) -> np.ndarray:
        tau_m = np.asarray(tau_m, dtype=float)
        n = tau_m.size
        ns = x.shape[1]
        stick = self.stick_steps(x, friction)
        # the drive ∂Φ x_k + ∂Γ_τ τ_k + ∂Γ_f f_k of every direction in one product
        # [∂Φ ∂Γ] (p·ns × ns+2) @ [x; τ; f] (ns+2 × n−1)
        Z = np.empty((ns + 2, n - 1))
        Z[:ns] = x[:-1].T
        Z[ns], Z[ns + 1] = tau_m[:-1], friction[:-1]
        D = np.concatenate([self.dPhi[params], self.dGam[params]], axis=2)  # (p, ns, ns+2)
        W = np.zeros((ns, len(params), n))
        W[:, :, 1:] = (D.reshape(-1, ns + 2) @ Z).reshape(len(params), ns, n - 1).transpose(
            1, 0, 2)
        if _F_VS in params:
            W[:, params.index(_F_VS), 1:] += np.outer(self.Gam[:, 1],
                                                      np.where(stick, 0.0, friction)[:-1])
        ks = np.flatnonzero(stick)
        if ks.size == 0:
            return self.run(W, rows=rows)
        # the sticking steps' ∂f from the speed row of the uncorrected recursion (solved in
        # time order by superposition of the speed impulse response), then their friction
        # impulses: the recursion is linear in its drive
        H = self._impulse_at(ks[:, None] - ks[None, :])  # h at every pair's lag
        few = ks.size <= _SUPERPOSE_MAX and all(r in self._h_rows or r == self.iw
                                                for r in rows)
        if few:  # one pass for the speed and the requested rows, the impulses superposed
            out = self.run(W, rows=[self.iw] + rows)
            sw, out = out[0], out[1:]
        else:
            sw = self.run(W, rows=[self.iw])[0]
        C = np.zeros((len(params), ks.size))
        for i, k in enumerate(ks):
            val = sw[:, k + 1] + C[:, :i] @ H[i, :i]
            C[:, i] = -val / self.b
        if not few:  # one more pass for the requested rows only
            W[:, :, ks + 1] += self.Gam[:, 1][:, None, None] * C[None]
            return self.run(W, rows=rows)
        for a, r in enumerate(rows):
            h = self._impulse(n, r)
            for i, k in enumerate(ks):
                out[a, :, k + 1:] += C[:, i][:, None] * h[None, :n - k - 1]
        return out
