"""Elastomer coupling model (ECM) fitted in the time domain (thesis Section 5.1.2, eq. 5.1).

The ECM of eq. (5.1), Table 5.2, is two Kelvin-Voigt elements (spring ``k_i`` parallel to damper
``d_i``) in series with a spring ``k3`` (:class:`sysid.models.ECM`). It is a *dynamic* system
driven by the torsion ``theta_s``: the torque depends on the history of the torsion (the
hysteresis loops of Fig. 5.3), so the fit simulates it and never fits a static curve.

Method (:class:`ElastomerFit`):

* **Simulation.** The 2-state model (states: the Kelvin-Voigt deflections ``x1, x2``) is
  discretised *exactly* for a torsion that is linear between samples (first-order hold: the
  torsion is a sampled continuous signal): ``expm`` of the augmented matrix
  ``[[A, B, 0], [0, 0, 1], [0, 0, 0]]·T`` gives ``x_{k+1} = Φ x_k + Γ1 u_k + Γ2 (u_{k+1} − u_k)``
  and ``tau_k = C x_k + D u_k``. ``A = −D⁻¹K`` with a diagonal positive ``D`` and a symmetric
  positive definite ``K``, so the eigenvalues are real and negative and the recursion runs as two
  real first-order filters in modal coordinates (:func:`scipy.signal.lfilter`, no Python loop).
* **Initial state.** Unknown and estimated: two extra parameters per record (the deflections at
  the first sample). ``initial_state="rest"`` instead starts at the steady state of the first
  torsion sample (right only for a record that starts at rest).
* **Least squares.** ``scipy.optimize.least_squares`` (trust region reflective) on the torque
  residuals of all records jointly, parameters ``ln k1, ln k2, ln k3, ln d1, ln d2`` (positivity
  by construction) with the initial states. The Jacobian is exact: forward sensitivities of the
  discretised model, whose matrices' derivatives come from the Fréchet derivative of the matrix
  exponential (:func:`scipy.linalg.expm_frechet`), filtered through the same modal recursion.
* **Ordering.** The two Kelvin-Voigt elements can be swapped without changing ``ECM(s)``; the fit
  reports element 1 as the faster one, ``k1/d1 > k2/d2`` (as in Table 5.2: 1.75 vs 0.042 1/s).
  With that ordering the 5 parameters are identifiable from the 5 coefficients of the monic
  second-order transfer function as long as the two zeros ``−k_i/d_i`` are distinct.
* **Uncertainty.** Covariance ``s²(JᵀJ)⁻¹`` from the exact Jacobian (log parameters, mapped to the
  parameters by the delta method); a ±2σ band of ``|ECM(jω)|`` and its phase by the delta method
  with the analytic gradient ``∂ECM/∂k_i = ECM²/(k_i + d_i s)²``, ``∂ECM/∂d_i = s·ECM²/(k_i +
  d_i s)²``, ``∂ECM/∂k3 = ECM²/k3²``.
* **Excited band.** From the records: the frequencies where the torsion's periodogram (Hann
  window, mean removed) is above ``band_threshold`` (1 %) of its peak, the lowest two bins
  excluded; the band is the span over all records (:func:`excited_band`).
* **Firmware.** :func:`ecm_discretisation_check`: the firmware's estimator
  :class:`sysid.firmware.DiscreteECM` (``ECM(s)`` by Tustin at the torque-loop period, 4 ms,
  Table 5.8, or ``design.torque.sample_time_s``), its coefficients highest power first, its
  largest relative frequency-response error against the continuous model over the excited band
  and up to a tenth of the Nyquist frequency, and the agreement of its state-space recursion
  with its transfer function.

``FitResult.cost`` is the mean squared torque error ``(1/n) Σ ε²`` (N²·m²) over all records.

Imports :mod:`sysid.discrete` (FOH), :mod:`sysid.firmware` (the discrete ECM it checks),
:mod:`sysid.models`, :mod:`sysid.results`, :mod:`sysid.estimator`, :mod:`sysid.fit_records`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from sysid.data import Log
from sysid.discrete import foh, foh_block
from sysid.errors import DataError, SolverError
from sysid.estimator import Estimator, check_is_fitted
from sysid.firmware import DiscreteECM
from sysid.fit_records import (
    ECMDiscretisationCheck,
    FrequencyResponseBand,
    HysteresisLoop,
    ValidationFit,
)
from sysid.identified import ElastomerExperiment, Selection
from sysid.models import ECM
from sysid.results import (
    FitResult,
    Param,
    covariance_from_jacobian,
    fit_percent,
    identifiability,
    newey_west_covariance,
)
from sysid.serial import plain

__all__ = ["ElastomerFit", "PARAMS", "UNITS", "simulate_ecm",
           "excited_band", "ecm_discretisation_check", "frequency_response_band", "torsion_of"]

PARAMS = ("k1", "k2", "k3", "d1", "d2")
#: sign constraints of the ECM (eq. 5.1): springs and dampers are positive
PLAUSIBLE = {name: ">0" for name in PARAMS}
UNITS = {"k1": "N*m/rad", "k2": "N*m/rad", "k3": "N*m/rad", "d1": "N*m*s/rad",
         "d2": "N*m*s/rad"}
#: lowest number of samples per record (two initial states + a meaningful residual)
MIN_SAMPLES = 50


# ---------------------------------------------------------------------------------------------
# signals
# ---------------------------------------------------------------------------------------------

def torsion_of(log: Log) -> np.ndarray:
    """``theta_s`` of a log, or ``theta_g − theta_l`` when the torsion is not logged
    (docs/interface.md, elastomer row)."""
    if log.has("theta_s"):
        return log["theta_s"]
    if log.has("theta_g") and log.has("theta_l"):
        return log["theta_g"] - log["theta_l"]
    raise DataError(f"{log.source}: the elastomer fit needs the torsion 'theta_s' (or both "
                    f"'theta_g' and 'theta_l'); the log has {', '.join(log.signals)}")


def _sample_time(log: Log) -> float:
    # the exact discretisation needs a uniform grid
    return log.uniform_sample_time(fit="the elastomer fit", min_samples=MIN_SAMPLES)


# ---------------------------------------------------------------------------------------------
# exact first-order-hold simulation with sensitivities
# ---------------------------------------------------------------------------------------------

def _abcd(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    k1, k2, k3, d1, d2 = p
    A = np.array([[-(k1 + k3) / d1, -k3 / d1], [-k3 / d2, -(k2 + k3) / d2]])
    B = np.array([k3 / d1, k3 / d2])
    C = np.array([-k3, -k3])
    return A, B, C, float(k3)


def _abcd_derivatives(p: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """``p_i ∂(A, B, C, D)/∂p_i`` for each parameter (derivatives w.r.t. ``ln p_i``)."""
    k1, k2, k3, d1, d2 = p
    z = np.zeros((2, 2))
    out = []
    # k1
    dA = z.copy()
    dA[0, 0] = -1.0 / d1
    out.append((k1 * dA, np.zeros(2), np.zeros(2), 0.0))
    # k2
    dA = z.copy()
    dA[1, 1] = -1.0 / d2
    out.append((k2 * dA, np.zeros(2), np.zeros(2), 0.0))
    # k3
    dA = np.array([[-1.0 / d1, -1.0 / d1], [-1.0 / d2, -1.0 / d2]])
    out.append((k3 * dA, k3 * np.array([1.0 / d1, 1.0 / d2]), k3 * np.array([-1.0, -1.0]),
                k3))
    # d1: row 0 of A and B scale with 1/d1
    dA = z.copy()
    dA[0] = [(k1 + k3) / d1 ** 2, k3 / d1 ** 2]
    out.append((d1 * dA, d1 * np.array([-k3 / d1 ** 2, 0.0]), np.zeros(2), 0.0))
    dA = z.copy()
    dA[1] = [k3 / d2 ** 2, (k2 + k3) / d2 ** 2]
    out.append((d2 * dA, d2 * np.array([0.0, -k3 / d2 ** 2]), np.zeros(2), 0.0))
    return out


class _Modal:
    """Runs ``x_{k+1} = Φ x_k + w_k`` for a diagonalisable Φ as first-order filters."""

    def __init__(self, Phi: np.ndarray):
        mu, V = np.linalg.eig(Phi)
        if np.iscomplexobj(mu) and np.max(np.abs(mu.imag)) > 1e-12:
            raise SolverError("ECM discretisation has complex modes; the parameters are not a "
                              "positive spring-damper network")
        self.mu = mu.real
        self.V = V.real
        self.Vi = np.linalg.inv(self.V)

    def run(self, w: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """States x_0..x_{n-1} (rows) for inputs w_0..w_{n-2} (rows) and start x0."""
        n = w.shape[0] + 1
        zw = w @ self.Vi.T
        z = np.zeros((n, self.mu.size))
        for i, m in enumerate(self.mu):
            z[1:, i] = scipy.signal.lfilter([1.0], [1.0, -m], zw[:, i])
        if x0 is not None:
            z0 = self.Vi @ x0
            k = np.arange(n)
            z += np.power.outer(self.mu, k).T * z0
        return z @ self.V.T

    def free(self, n: int) -> np.ndarray:
        """Φ^k for k = 0..n-1 as an (n, 2, 2) array."""
        k = np.arange(n)
        pw = np.power.outer(self.mu, k).T  # (n, 2)
        return np.einsum("ij,kj,jl->kil", self.V, pw, self.Vi)


def simulate_ecm(ecm: ECM, theta_s: np.ndarray, dt: float, *,
                 x0: np.ndarray | None = None) -> np.ndarray:
    """Torque ``tau_s`` (N·m) of ``ecm`` driven by the sampled torsion ``theta_s`` (rad).

    Exact for a torsion linear between samples (first-order hold). ``x0`` is the Kelvin-Voigt
    deflection ``[x1, x2]`` at the first sample; None starts at rest under ``theta_s[0]``.
    """
    u = np.asarray(theta_s, dtype=float)
    p = np.array([ecm.k1, ecm.k2, ecm.k3, ecm.d1, ecm.d2])
    return _simulate(p, u, dt, ecm.steady_state(float(u[0])) if x0 is None else
                     np.asarray(x0, float))


def _simulate(p: np.ndarray, u: np.ndarray, dt: float, x0: np.ndarray) -> np.ndarray:
    A, B, C, D = _abcd(p)
    Phi, G1, G2 = foh(A, B, dt)
    w = np.outer(u[:-1], G1 - G2) + np.outer(u[1:], G2)
    x = _Modal(Phi).run(w, x0)
    return x @ C + D * u


def _sim_and_sens(p: np.ndarray, u: np.ndarray, dt: float, x0: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(y, ∂y/∂ln p (n×5), ∂y/∂x0 (n×2)) of the FOH model (exact derivatives)."""
    A, B, C, D = _abcd(p)
    M = foh_block(A, B, dt)
    E = scipy.linalg.expm(M)
    Phi, G1, G2 = E[:2, :2], E[:2, 2], E[:2, 3] / dt
    modal = _Modal(Phi)
    w = np.outer(u[:-1], G1 - G2) + np.outer(u[1:], G2)
    x = modal.run(w, x0)
    y = x @ C + D * u
    jac = np.empty((u.size, 5))
    for i, (dA, dB, dC, dD) in enumerate(_abcd_derivatives(p)):
        dM = foh_block(dA, dB, dt, hold=0.0)
        dE = scipy.linalg.expm_frechet(M, dM, compute_expm=False)
        dPhi, dG1, dG2 = dE[:2, :2], dE[:2, 2], dE[:2, 3] / dt
        ws = x[:-1] @ dPhi.T + np.outer(u[:-1], dG1 - dG2) + np.outer(u[1:], dG2)
        s = modal.run(ws)
        jac[:, i] = x @ dC + s @ C + dD * u
    pw = modal.free(u.size)
    jx0 = np.einsum("j,kjl->kl", C, pw)
    return y, jac, jx0


# ---------------------------------------------------------------------------------------------
# frequency response, excited band, firmware discretisation
# ---------------------------------------------------------------------------------------------

def _fr_and_gradient(p: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ECM(jω) and its gradient w.r.t. ln p (shape (5, len(omega)))."""
    k1, k2, k3, d1, d2 = p
    s = 1j * np.asarray(omega, float)
    z1, z2 = k1 + d1 * s, k2 + d2 * s
    G = 1.0 / (1.0 / z1 + 1.0 / z2 + 1.0 / k3)
    G2 = G * G
    grad = np.array([k1 * G2 / z1 ** 2, k2 * G2 / z2 ** 2, k3 * G2 / k3 ** 2,
                     d1 * s * G2 / z1 ** 2, d2 * s * G2 / z2 ** 2])
    return G, grad


def frequency_response_band(ecm: ECM, covariance_log: np.ndarray | None, omega: np.ndarray,
                            *, n_sigma: float = 2.0) -> FrequencyResponseBand:
    """``|ECM(jω)|`` and phase with a ±``n_sigma``·σ band (delta method on the covariance of
    ``ln p``, order k1, k2, k3, d1, d2)."""
    p = np.array([ecm.k1, ecm.k2, ecm.k3, ecm.d1, ecm.d2])
    omega = np.asarray(omega, float)
    G, grad = _fr_and_gradient(p, omega)
    mag = np.abs(G)
    phase = np.angle(G)
    def tup(x):
        return tuple(np.asarray(x, float).tolist())

    out = {"omega_rad_s": tup(omega), "magnitude": tup(mag), "phase_deg": tup(np.degrees(phase)),
           "n_sigma": float(n_sigma)}
    if covariance_log is not None:
        cov = np.asarray(covariance_log, float)
        # d ln|G| = Re(dG/G), d phase = Im(dG/G)
        rel = grad / G
        g_mag, g_ph = rel.real, rel.imag
        sd_lnmag = np.sqrt(np.einsum("iw,ij,jw->w", g_mag, cov, g_mag).clip(0))
        sd_ph = np.sqrt(np.einsum("iw,ij,jw->w", g_ph, cov, g_ph).clip(0))
        out.update(magnitude_lower=tup(mag * np.exp(-n_sigma * sd_lnmag)),
                   magnitude_upper=tup(mag * np.exp(n_sigma * sd_lnmag)),
                   phase_lower_deg=tup(np.degrees(phase - n_sigma * sd_ph)),
                   phase_upper_deg=tup(np.degrees(phase + n_sigma * sd_ph)),
                   relative_sigma_magnitude=tup(sd_lnmag), sigma_phase_deg=tup(np.degrees(sd_ph)))
    return FrequencyResponseBand(**out)


def excited_band(logs: Sequence[Log], *, threshold: float = 0.01) -> tuple[float, float]:
    """(lowest, highest) angular frequency (rad/s) where the torsion of some record has a
    periodogram (Hann window, mean removed) above ``threshold`` times that record's peak; the
    two lowest frequency bins (record length effects) are excluded."""
    lo, hi = math.inf, 0.0
    for log in logs:
        u = torsion_of(log)
        dt = _sample_time(log)
        f, pxx = scipy.signal.periodogram(u - u.mean(), fs=1.0 / dt, window="hann",
                                          detrend="linear")
        f, pxx = f[2:], pxx[2:]
        if pxx.size == 0 or pxx.max() <= 0:
            continue
        sel = f[pxx >= threshold * pxx.max()]
        lo, hi = min(lo, float(sel.min())), max(hi, float(sel.max()))
    if not hi > 0:
        raise DataError("the elastomer records have no torsion variation; the band they excite "
                        "is empty")
    return 2 * math.pi * lo, 2 * math.pi * hi


def _rel_error(ecm: ECM, num: np.ndarray, den: np.ndarray, dt: float, omega: np.ndarray
               ) -> float:
    z = np.exp(1j * omega * dt)
    Gd = np.polyval(num, z) / np.polyval(den, z)
    G = ecm.frequency_response(omega)
    return float(np.max(np.abs(Gd - G) / np.abs(G)))


def _coefficients(sys: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    num = np.atleast_1d(np.squeeze(sys.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(sys.den[0][0])).astype(float)
    return num / den[0], den / den[0]


def ecm_discretisation_check(ecm: ECM, *, dt: float, band_rad_s: tuple[float, float]
                             ) -> ECMDiscretisationCheck:
    """The discretisation error of the firmware's :class:`~sysid.firmware.DiscreteECM` for
    ``ecm`` at ``dt`` (see :class:`ECMDiscretisationCheck`)."""
    if not (dt > 0 and math.isfinite(dt)):
        raise DataError(f"the torque-loop sample time must be positive, got {dt!r}")
    estimator = DiscreteECM(ecm, dt=dt)
    num, den = _coefficients(estimator.tf())
    sn, sd = _coefficients(control.ss2tf(estimator.state_space()))
    diff = float(max(np.max(np.abs(sn - num)), np.max(np.abs(sd - den))))
    nyq = math.pi / dt
    lo, hi = band_rad_s
    band_grid = np.geomspace(lo, min(hi, 0.999 * nyq), 400)
    w_check = 0.1 * nyq
    check_grid = np.linspace(w_check / 2000, w_check, 2000)
    return ECMDiscretisationCheck(
        num=tuple(num.tolist()), den=tuple(den.tolist()), dt=float(dt), method="tustin",
        band_rad_s=(float(lo), float(hi)),
        max_relative_error=_rel_error(ecm, num, den, dt, band_grid), omega_check_rad_s=w_check,
        max_relative_error_to_omega=_rel_error(ecm, num, den, dt, check_grid),
        estimator_coefficient_difference=diff)


# ---------------------------------------------------------------------------------------------
# the estimator
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _PreparedLog:
    u: np.ndarray
    y: np.ndarray
    dt: float
    source: str


def _record(log: Log) -> _PreparedLog:
    if not isinstance(log, Log):
        raise DataError(f"ElastomerFit needs Log objects, got {type(log).__name__}")
    if not log.has("tau_l"):
        raise DataError(f"{log.source}: the elastomer fit needs the output torque 'tau_l'; "
                        f"the log has {', '.join(log.signals)}")
    u = torsion_of(log)
    y = log["tau_l"]
    dt = _sample_time(log)
    if np.ptp(u) == 0.0:
        raise DataError(f"{log.source}: the torsion never changes; the ECM needs a record that "
                        "twists the coupling")
    return _PreparedLog(u=np.array(u), y=np.array(y), dt=dt, source=log.source)


class ElastomerFit(Estimator):
    """Time-domain ECM fit jointly over several records (see the module docstring).

    Settings (keyword-only, stored only): ``start`` (k1..d2, default Table 5.2; missing names
    fall back to Table 5.2), ``initial_state`` (``"estimate"`` or ``"rest"``), ``band_rad_s``
    (None: derived from the records by :func:`excited_band` with ``band_threshold``),
    ``torque_sample_time`` (firmware discretisation period, s), ``n_loop_points`` (decimated
    hysteresis samples per record), ``n_frequencies`` (grid of the frequency response),
    ``max_nfev``.

    Learned: ``result_`` (FitResult, model ``"ecm"``), ``ecm_`` (:class:`ECM`), ``band_rad_s_``,
    ``discrete_`` (:class:`~sysid.fit_records.ECMDiscretisationCheck`), ``loops_`` (the Fig. 5.3
    :class:`~sysid.fit_records.HysteresisLoop` per record), ``frequency_response_``
    (:class:`~sysid.fit_records.FrequencyResponseBand`), ``covariance_log_`` (5×5,
    ln-parameters), ``x0_`` (estimated initial deflections per record).
    """

    def __init__(self, *, start: Mapping[str, float] | None = None,
                 initial_state: str = "estimate", band_rad_s: Sequence[float] | None = None,
                 band_threshold: float = 0.01, torque_sample_time: float = 4e-3,
                 n_loop_points: int = 500, n_frequencies: int = 200, max_nfev: int = 200,
                 covariance: str = "newey_west"):
        self.start = start
        self.covariance = covariance
        self.initial_state = initial_state
        self.band_rad_s = band_rad_s
        self.band_threshold = band_threshold
        self.torque_sample_time = torque_sample_time
        self.n_loop_points = n_loop_points
        self.n_frequencies = n_frequencies
        self.max_nfev = max_nfev

    # ---------------------------------------------------------------- helpers
    def _start(self) -> np.ndarray:
        base = ECM().to_dict()
        start = dict(self.start or {})
        unknown = sorted(set(start) - set(PARAMS))
        if unknown:
            raise DataError(f"ElastomerFit start: unknown parameter(s) {unknown}; the ECM has "
                            f"{', '.join(PARAMS)}")
        p = np.array([float(start.get(n, base[n])) for n in PARAMS])
        if not np.all(np.isfinite(p)) or np.any(p <= 0):
            raise DataError(f"ElastomerFit start values must be positive, got "
                            f"{dict(zip(PARAMS, p.tolist(), strict=True))}")
        return p

    def _band(self, logs: Sequence[Log]) -> tuple[float, float]:
        if self.band_rad_s is None:
            return excited_band(logs, threshold=self.band_threshold)
        band = [float(b) for b in self.band_rad_s]
        if len(band) != 2 or not 0 < band[0] < band[1]:
            raise DataError(f"ElastomerFit band_rad_s must be [low, high] with 0 < low < high, "
                            f"got {self.band_rad_s!r}")
        return band[0], band[1]

    @staticmethod
    def _x0_rest(p: np.ndarray, u0: float) -> np.ndarray:
        k1, k2, k3 = p[:3]
        tau = u0 / (1.0 / k1 + 1.0 / k2 + 1.0 / k3)
        return np.array([tau / k1, tau / k2])

    # ---------------------------------------------------------------- API
    def fit(self, logs: Log | Sequence[Log]) -> ElastomerFit:
        """Fit the ECM to one record or jointly to several; sets the learned attributes."""
        logs = [logs] if isinstance(logs, Log) else list(logs)
        if not logs:
            raise DataError("ElastomerFit.fit needs at least one log")
        if self.initial_state not in ("estimate", "rest"):
            raise DataError(f"ElastomerFit initial_state must be 'estimate' or 'rest', got "
                            f"{self.initial_state!r}")
        if self.covariance not in ("newey_west", "white"):
            raise DataError(f"ElastomerFit covariance must be 'newey_west' or 'white', got "
                            f"{self.covariance!r}")
        records = [_record(log) for log in logs]
        band = self._band(logs)
        p0 = self._start()
        estimate_x0 = self.initial_state == "estimate"
        nrec = len(records)
        nx = 2 * nrec if estimate_x0 else 0

        def unpack(z):
            p = np.exp(z[:5])
            if estimate_x0:
                x0s = [z[5 + 2 * i: 7 + 2 * i] for i in range(nrec)]
            else:
                x0s = [self._x0_rest(p, r.u[0]) for r in records]
            return p, x0s

        cache: dict = {}

        def evaluate(z):
            key = z.tobytes()
            if key not in cache:
                cache.clear()
                p, x0s = unpack(z)
                res, jacs = [], []
                for i, (r, x0) in enumerate(zip(records, x0s, strict=True)):
                    y, jp, jx = _sim_and_sens(p, r.u, r.dt, x0)
                    res.append(y - r.y)
                    block = np.zeros((r.u.size, 5 + nx))
                    block[:, :5] = jp
                    if estimate_x0:
                        block[:, 5 + 2 * i: 7 + 2 * i] = jx
                    else:
                        # rest start: x0 depends on p (k1, k2, k3); finite-size effect only
                        # through the static deflection, differentiated numerically
                        h = 1e-7
                        for j in range(3):
                            pj = p.copy()
                            pj[j] *= math.exp(h)
                            dx = (self._x0_rest(pj, r.u[0]) - x0) / h
                            block[:, j] += jx @ dx
                    jacs.append(block)
                cache[key] = (np.concatenate(res), np.vstack(jacs))
            return cache[key]

        z0 = np.concatenate([np.log(p0)] + ([self._x0_rest(p0, r.u[0]) for r in records]
                                             if estimate_x0 else []))
        lb = np.concatenate([np.log(p0) - math.log(1e3), np.full(nx, -np.inf)])
        ub = np.concatenate([np.log(p0) + math.log(1e3), np.full(nx, np.inf)])
        t0 = time.perf_counter()
        try:
            sol = scipy.optimize.least_squares(lambda z: evaluate(z)[0], z0,
                                               jac=lambda z: evaluate(z)[1], bounds=(lb, ub),
                                               method="trf", x_scale="jac",
                                               max_nfev=self.max_nfev, xtol=1e-12,
                                               ftol=1e-12, gtol=1e-10)
        except (ValueError, np.linalg.LinAlgError, SolverError) as exc:
            raise SolverError(f"ECM least squares failed on {[r.source for r in records]}: "
                              f"{exc}") from exc
        solve_time = time.perf_counter() - t0
        if not np.all(np.isfinite(sol.x)):
            raise SolverError(f"ECM least squares diverged (status {sol.status}: "
                              f"{sol.message})")
        z = sol.x.copy()
        # ordering: element 1 is the faster Kelvin-Voigt element (k1/d1 > k2/d2)
        p = np.exp(z[:5])
        perm = np.arange(5 + nx)
        if p[0] / p[3] < p[1] / p[4]:
            perm[:5] = [1, 0, 2, 4, 3]
            if estimate_x0:
                for i in range(nrec):
                    perm[5 + 2 * i], perm[6 + 2 * i] = 6 + 2 * i, 5 + 2 * i
            z = z[perm]
        resid, jac = evaluate(z)
        segments = [r.u.size for r in records]
        cov_white = covariance_from_jacobian(jac, resid, n_params=5 + nx)
        if self.covariance == "newey_west":
            cov_full = newey_west_covariance(jac, resid, segments=segments, n_params=5 + nx)
        else:
            cov_full = cov_white
        cov_log = cov_full[:5, :5]
        p, x0s = unpack(z)
        ecm = ECM(**dict(zip(PARAMS, p.tolist(), strict=True)))
        cov = cov_log * np.outer(p, p)
        stderr = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        params = tuple(Param(name=n, value=float(v), unit=UNITS[n],
                             stderr=float(s) if np.isfinite(s) else None)
                       for n, v, s in zip(PARAMS, p, stderr, strict=True))
        # per-record fit, loops
        per_record, loops, offsets = {}, [], 0
        res_rms = {}
        for r in records:
            n = r.u.size
            y_hat = r.y + resid[offsets:offsets + n]
            offsets += n
            name = _short(r.source)
            per_record[name] = fit_percent(r.y, y_hat)
            res_rms[name] = float(np.sqrt(np.mean((r.y - y_hat) ** 2)))
            step = max(1, n // self.n_loop_points)
            t_loop = tuple((np.arange(0, n, step) * r.dt).tolist())
            loops.append(HysteresisLoop(file=name, t=t_loop,
                                        theta_s=tuple(r.u[::step].tolist()),
                                        tau_measured=tuple(r.y[::step].tolist()),
                                        tau_model=tuple(y_hat[::step].tolist())))
        all_y = np.concatenate([r.y for r in records])
        total_fit = fit_percent(all_y, all_y + resid)
        # normalised sensitivities ‖∂ŷ/∂ln p‖/‖ŷ‖
        yhat_norm = float(np.linalg.norm(all_y + resid))
        sens = {n: float(np.linalg.norm(jac[:, i]) / yhat_norm) for i, n in enumerate(PARAMS)}
        lo, hi = band
        omega = np.geomspace(lo / 10.0, hi * 10.0, self.n_frequencies)
        fr = frequency_response_band(ecm, cov_log, omega)
        band_grid = np.geomspace(lo, hi, 100)
        fr_band = frequency_response_band(ecm, cov_log, band_grid)
        disc = ecm_discretisation_check(ecm, dt=self.torque_sample_time, band_rad_s=band)
        status = "converged" if sol.status > 0 else f"stopped: {sol.message}"
        extra = plain({
            "fit_percent_per_record": per_record,
            "band_rad_s": list(band),
            "band_rule": ("given" if self.band_rad_s is not None else
                          f"torsion periodogram above {self.band_threshold:g} of its peak"),
            "band_max_relative_sigma_magnitude": max(fr_band.relative_sigma_magnitude),
            "initial_state": self.initial_state,
            "x0": [x.tolist() for x in x0s],
            "sensitivity": sens,
            "static_stiffness": ecm.static_stiffness,
            "ordering": "k1/d1 > k2/d2 (element 1 is the faster Kelvin-Voigt element)",
            "covariance_log": cov_log,
            "covariance_method": self.covariance,
            "stderr_white": dict(zip(PARAMS, (np.sqrt(np.clip(np.diag(cov_white[:5, :5]), 0,
                                                                None)) * p).tolist(),
                                     strict=True)),
            "simulation": "exact first-order-hold discretisation, modal filters",
        })
        diagnostics = identifiability(params, cov, sensitivity=sens)
        self.records_ = records
        self.ecm_ = ecm
        self.band_rad_s_ = band
        self.discrete_ = disc
        self.loops_ = tuple(loops)
        self.frequency_response_ = fr
        self.covariance_log_ = cov_log
        self.x0_ = x0s
        self.result_ = FitResult(
            model="ecm", params=params, cost=float(np.mean(resid ** 2)),
            n_samples=int(all_y.size), covariance=tuple(tuple(float(c) for c in row)
                                                        for row in cov),
            fit_percent={"tau_l": total_fit}, residual_rms={"tau_l": float(
                np.sqrt(np.mean(resid ** 2))), **{f"tau_l:{k}": v for k, v in res_rms.items()}},
            status=status, success=bool(sol.status > 0), iterations=int(sol.nfev),
            solve_time_s=solve_time, diagnostics=diagnostics, extra=extra,
        ).checked(rules=PLAUSIBLE, jac=jac)
        return self

    def predict(self, log: Log) -> np.ndarray:
        """Model torque on ``log``; the initial state is estimated by linear least squares
        (the parameters stay fixed) when ``initial_state="estimate"``."""
        check_is_fitted(self, "result_")
        r = _record(log)
        p = np.array([getattr(self.ecm_, n) for n in PARAMS])
        x_rest = self._x0_rest(p, r.u[0])
        y, _, jx = _sim_and_sens(p, r.u, r.dt, x_rest)
        if self.initial_state == "estimate":
            dx, *_ = np.linalg.lstsq(jx, r.y - y, rcond=None)
            y = y + jx @ dx
        return y

    def to_result(self) -> ElastomerExperiment:
        """The ECM fit with its loops, frequency response, excited band and the firmware
        discretisation check (identified.json's entry, without validation records)."""
        check_is_fitted(self, "result_")
        res = self.result_
        lo, hi = self.band_rad_s_
        reason = (f"the ECM of eq. (5.1) is the only elastomer model; fit "
                  f"{res.fit_percent['tau_l']:.2f} % over {len(self.records_)} record(s), band "
                  f"{lo:.3g}–{hi:.3g} rad/s")
        return ElastomerExperiment(
            models={"ecm": res}, selected=Selection(model="ecm", reason=reason),
            plausible=res.plausible, plausibility=res.plausibility,
            band_rad_s=(float(lo), float(hi)), loops=self.loops_,
            frequency_response=self.frequency_response_, discrete=self.discrete_)

    def validate(self, logs: Sequence[Log]) -> tuple[ValidationFit, ...]:
        """The fit percent of the fitted ECM (``tau_l``) on each validation record."""
        return tuple(ValidationFit(file=_short(log.source),
                                   fit_percent={"tau_l": fit_percent(log["tau_l"],
                                                                     self.predict(log))})
                     for log in logs)


def _short(source: str) -> str:
    return source.replace("\\", "/").rsplit("/", 1)[-1]
