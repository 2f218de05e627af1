"""Frequency and step responses of a loop, and the curves the design stores for the report.

Holds :func:`freqresp` (the one batched SISO frequency response of the loop design),
:func:`tf_coefficients`, and the curve records the design stage stores so that the report
draws what the design checked and recomputes nothing: :class:`BodeCurve`, :class:`StepCurve`,
:class:`StepBox` (the spec box of a step response) and their continuous/discrete pairs.
May import numpy, python-control and :mod:`sysid.serial`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from sysid.serial import Record

__all__ = ["BodeCurve", "StepCurve", "StepBox", "BodePair", "StepPair", "bode_curve",
           "step_curve", "freqresp", "ss_freqresp", "tf_coefficients"]


def _floats(x: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(x, float).reshape(-1))


def tf_coefficients(sys: Any) -> tuple[list[float], list[float]]:
    """``(num, den)`` of a SISO system, highest power first, monic denominator; numerator
    coefficients below 1e-12 of the largest one (round-off of the state-space conversion) are
    set to zero and leading zeros removed."""
    tf = ct.tf(sys) if isinstance(sys, ct.StateSpace) else sys
    num = np.asarray(tf.num[0][0], float)
    den = np.asarray(tf.den[0][0], float)
    den = np.trim_zeros(den, "f")
    num = num / den[0]
    den = den / den[0]
    num = np.where(np.abs(num) < 1e-12 * np.max(np.abs(num)), 0.0, num)
    num = np.trim_zeros(num, "f")
    return [float(c) for c in num], [float(c) for c in den]


def freqresp(sys: Any, w: np.ndarray) -> np.ndarray:
    """Complex SISO response at ``x = j w`` (continuous) or ``x = exp(j w dt)`` (discrete).

    A StateSpace is evaluated as ``C (xI - A)^-1 B + D`` with one batched LU solve over all
    frequencies (:func:`ss_freqresp`; the per-frequency loop of ``control.frequency_response``
    costs ~50 ms for 1500 points); a TransferFunction by its polynomials. Same numbers to
    round-off.
    """
    if isinstance(sys, ct.TransferFunction):
        w = np.asarray(w, dtype=float).reshape(-1)
        x = 1j * w if sys.dt in (None, 0) else np.exp(1j * w * float(sys.dt))
        num, den = np.asarray(sys.num[0][0], float), np.asarray(sys.den[0][0], float)
        return np.polyval(num, x) / np.polyval(den, x)
    return ss_freqresp(sys.A, sys.B, sys.C, sys.D, w, dt=sys.dt)


def ss_freqresp(A, B, C, D, w: np.ndarray, *, dt: float | None) -> np.ndarray:
    """:func:`freqresp` of the state space ``(A, B, C, D)`` (first input, first output; ``dt``
    None or 0: continuous) from its matrices, without a StateSpace object."""
    w = np.asarray(w, dtype=float).reshape(-1)
    x = 1j * w if dt in (None, 0) else np.exp(1j * w * float(dt))
    A, B, C, D = (np.asarray(M, dtype=float) for M in (A, B, C, D))
    n = A.shape[0]
    if n == 0:
        return np.full(w.shape, complex(D[0, 0]))
    M = x[:, None, None] * np.eye(n) - A[None, :, :]
    v = np.linalg.solve(M, np.broadcast_to(B[:, :1].astype(complex), (w.size, n, 1)))
    return (v[:, :, 0] @ C[0]) + D[0, 0]


@dataclass(frozen=True)
class BodeCurve(Record):
    """An open loop's Bode curve: ``omega`` [rad/s], ``magnitude_db``, unwrapped ``phase_deg``
    (a discrete loop's up to Nyquist)."""

    omega: tuple[float, ...]
    magnitude_db: tuple[float, ...]
    phase_deg: tuple[float, ...]


@dataclass(frozen=True)
class StepCurve(Record):
    """A closed loop's unit-step response ``y`` at the instants ``t`` [s]."""

    t: tuple[float, ...]
    y: tuple[float, ...]


@dataclass(frozen=True)
class StepBox(Record):
    """The spec box of a step response: largest overshoot (fraction), settling time and its
    band (footnote 6 of Section 5.3.1: 5 %)."""

    overshoot_max: float
    settling_time_max_s: float
    band: float = 0.05


@dataclass(frozen=True)
class BodePair(Record):
    """The Bode curves of the continuous and the discrete open loop."""

    continuous: BodeCurve
    discrete: BodeCurve


@dataclass(frozen=True)
class StepPair(Record):
    """The step responses of the continuous and the discrete closed loop (None: not stable,
    none drawn) and the spec box they are judged against (None: no box)."""

    continuous: StepCurve | None
    discrete: StepCurve | None
    box: StepBox | None = None


def bode_curve(L: Any, w: np.ndarray) -> BodeCurve:
    """:class:`BodeCurve` of ``L`` on ``w`` (a discrete loop's cut at Nyquist)."""
    if L.dt not in (None, 0):
        w = w[w < math.pi / L.dt]
    H = freqresp(L, w)
    return BodeCurve(omega=_floats(w), magnitude_db=_floats(20 * np.log10(np.abs(H))),
                     phase_deg=_floats(np.degrees(np.unwrap(np.angle(H)))))


def step_curve(L: Any, t_end: float, n: int = 300) -> StepCurve:
    """Step response of ``T = L/(1 + L)`` up to ``t_end`` (at most ``n`` points; a discrete
    loop at every ``ceil(N/n)``-th sample instant)."""
    T = ct.feedback(L, 1)
    if T.dt not in (None, 0):
        t = np.arange(0.0, t_end + T.dt / 2, T.dt)
        r = ct.step_response(T, T=t)
        y = np.asarray(r.outputs).reshape(-1)
        step = int(max(1, math.ceil(t.size / n)))
        return StepCurve(t=_floats(t[::step]), y=_floats(y[::step]))
    t = np.linspace(0.0, t_end, n)
    r = ct.step_response(T, T=t)
    return StepCurve(t=_floats(t), y=_floats(np.asarray(r.outputs).reshape(-1)))
