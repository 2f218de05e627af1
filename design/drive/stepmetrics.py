"""Unit-step metrics of a stable closed loop (overshoot, settling time per the thesis's footnote 6
of Section 5.3.1, rise time, peak) from an exact sampled step response.

Holds :class:`StepMetrics`, :func:`step_metrics` and :func:`step_iae` (the tuner's IAE objective,
on the same response). May import numpy, scipy, python-control,
:mod:`design.drive.siso` and :mod:`sysid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np
import scipy.linalg

from design.drive.siso import _as_siso, _Siso, classify_poles
from sysid.errors import DataError, SolverError
from sysid.serial import Record

_STEP_BLOCK = 4096


@dataclass(frozen=True)
class StepMetrics(Record):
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


def _settled_step(T: Any, settling_band: float):
    """The exact sampled unit-step response of a stable SISO ``T`` over a horizon that has
    settled (see :func:`step_metrics`): ``(t, y, y_ss, dt)``."""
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
    return t, y, yss, sys.dt


def step_iae(T: Any) -> float:
    """The integrated absolute error ``∫|1 - y(t)/y_ss| dt`` of the unit step of a stable SISO
    ``T`` (continuous or discrete), on the same exact sampled response as
    :func:`step_metrics`: a discrete ``T`` holds each sample over its period (``dt Σ|e_k|``),
    a continuous one is integrated by the trapezoidal rule. The error is taken against the
    steady state (1 for a loop with an integrator), so it is finite for any stable ``T``; the
    horizon (10 time constants of the slowest pole) leaves out a tail of about e^-10 of it."""
    t, y, yss, dt = _settled_step(T, 0.05)
    e = np.abs(1.0 - y / yss)
    if dt is not None:
        return float(dt * np.sum(e))
    return float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(t)))


def step_metrics(T: Any, *, settling_band: float = 0.05) -> StepMetrics:
    """Unit-step metrics of a stable SISO system ``T`` (continuous or discrete).

    The horizon is ``10/sigma`` with ``sigma`` the decay rate of the slowest pole (``-Re p``, or
    ``-ln|z|/dt``), tripled until the last 10 % of the response stays within a quarter of the
    settling band. Raises :class:`DataError` for an unstable or marginal ``T`` (metrics of a
    response that does not converge would be misleading) or a zero steady-state value.
    """
    t, y, yss, dt = _settled_step(T, settling_band)
    yn = y / yss
    interp = dt is None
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
                       n_samples=int(len(t)), dt=dt)
