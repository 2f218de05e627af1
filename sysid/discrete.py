"""THE simulator core: the exact discrete map of a linear plant with held inputs.

Every simulator of jointlab steps ``x_{k+1} = Φ x_k + Γ w_k`` of a continuous linear plant
``x' = A x + B w`` whose inputs are held over a step (docs/architecture.md, "Simulators"):

* :func:`zoh`: zero-order hold, ``expm([[A, B], [0, 0]]·dt) = [[Φ, Γ], [0, I]]`` (the drive twin
  :mod:`sysid.simulate`, the gray-box two-mass model :mod:`sysid.twomass`, the design's
  discrete plants);
* :func:`zoh_derivatives`: the same map and its exact derivatives ``∂Φ``, ``∂Γ`` along given
  directions of the augmented matrix, all from one ``expm`` of a block-triangular matrix
  (the Fréchet derivative; the gray-box fit's forward sensitivities);
* :func:`foh_block` / :func:`foh`: first-order hold, for an input linear between samples (a
  sampled continuous torsion driving the ECM, :mod:`sysid.elastomer`);
* :func:`held_friction`: the stick-slip rule that picks the non-viscous friction to hold over
  the next step (the twin; :class:`sysid.twomass.TwoMassSimulator` runs its vectorised form).

Imports only numpy, scipy and :mod:`sysid.friction_models`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg

from sysid.friction_models import FrictionModel

__all__ = ["augmented", "zoh", "zoh_derivatives", "foh_block", "foh", "held_friction"]


def augmented(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The augmented matrix ``[[A, B], [0, 0]]`` whose exponential is the ZOH map (per row of
    a leading batch axis, if ``A`` and ``B`` have one)."""
    *batch, n, m = B.shape
    M = np.zeros((*batch, n + m, n + m))
    M[..., :n, :n], M[..., :n, n:] = A, B
    return M


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation: expm([[A, B], [0, 0]] dt) = [[Φ, Γ], [0, I]]; ``A`` (…, n, n)
    and ``B`` (…, n, m) may carry a leading batch axis (one drive per row, the robust
    verdicts), which ``scipy.linalg.expm`` maps over."""
    n = A.shape[-1]
    E = scipy.linalg.expm(augmented(A, B) * dt)
    return E[..., :n, :n], E[..., :n, n:]


def zoh_derivatives(A: np.ndarray, B: np.ndarray, dM: Sequence[np.ndarray], dt: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(Φ, Γ, ∂Φ, ∂Γ)`` of :func:`zoh` with the derivatives along the directions ``dM[j]`` of
    the augmented matrix ``M = [[A, B], [0, 0]]`` (zero directions give zero derivatives).

    One matrix exponential gives e^{M dt} and every Fréchet derivative L(M dt, dM dt):
    expm([[M, D_1, …, D_q], [0, M, 0 …], …, [0 … M]]) has L(M, D_j) in its first block row
    (the D_j never multiply each other).
    """
    n = A.shape[0]
    M = augmented(A, B)
    dM = np.asarray(dM, dtype=float)
    nz = [j for j in range(dM.shape[0]) if np.any(dM[j])]
    k = M.shape[0]
    big = np.zeros((k * (1 + len(nz)), k * (1 + len(nz))))
    for b in range(1 + len(nz)):
        big[b * k:(b + 1) * k, b * k:(b + 1) * k] = M * dt
    for b, j in enumerate(nz, start=1):
        big[:k, b * k:(b + 1) * k] = dM[j] * dt
    EB = scipy.linalg.expm(big)
    E = EB[:k, :k]
    dE = np.zeros_like(dM)
    for b, j in enumerate(nz, start=1):
        dE[j] = EB[:k, b * k:(b + 1) * k]
    return E[:n, :n], E[:n, n:], dE[:, :n, :n], dE[:, :n, n:]


def foh_block(A: np.ndarray, B: np.ndarray, dt: float, *, hold: float = 1.0) -> np.ndarray:
    """``[[A, B, 0], [0, 0, hold], [0, 0, 0]]·dt`` for one input (``hold = 0`` for a derivative
    block)."""
    n = A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = A
    M[:n, n] = B
    M[n, n + 1] = hold
    return M * dt


def foh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ, Γ1, Γ2): ``x_{k+1} = Φ x_k + Γ1 u_k + Γ2 (u_{k+1} − u_k)`` for an input linear
    between samples (exact)."""
    n = A.shape[0]
    E = scipy.linalg.expm(foh_block(A, B, dt))
    return E[:n, :n], E[:n, n], E[:n, n + 1] / dt


def held_friction(friction: FrictionModel, omega: float, a: float, b: float
                  ) -> tuple[float, bool]:
    """Non-viscous motor friction to hold over the next step (stick-slip without chatter).

    ``a`` is the motor speed at the end of the step with zero friction input and ``b < 0`` its
    sensitivity to the friction input. If the motor slides and keeps its direction with kinetic
    friction, that friction is used; otherwise the friction that stops the motor exactly at the
    end of the step is used if static friction can supply it (stick), else the motor breaks away
    in the direction it is pushed, with the kinetic friction of that direction. Returns the
    friction and whether the motor sticks (ends the step at rest).
    """
    if omega != 0.0:
        f = float(friction.sliding(omega))
        if (a + b * f) * omega > 0.0:
            return f, False
    f_stick = -a / b
    lo, hi = friction.stick_band()
    if lo <= f_stick <= hi and hi > lo:
        return f_stick, True
    direction = 1.0 if f_stick > hi else -1.0
    return float(friction.sliding(direction * 1e-300)), False
