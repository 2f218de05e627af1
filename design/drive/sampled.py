"""Sampled-data building blocks of the cascade (thesis Sections 5.3.1-5.3.3): exact at the
sample instants for the linear plant.

* **ZOH**: the control signal is held over one period; the plant is discretised by the matrix
  exponential of the augmented matrix (``scipy.linalg.expm``), as the drive twin does.
* **Speed measurement**: the firmware (and the twin) estimates the motor speed by the backward
  difference of the motor encoder, ``omega_hat_k = (theta_k - theta_{k-1})/T``: the *average*
  speed over the previous period, modelled exactly by augmenting the plant with the integral of
  ``omega_m`` over one period (:func:`zoh_with_speed_estimate`).
* **Computation delay**: ``delay_samples`` periods between a measurement and the instant the new
  command is applied (``z^-d``, :func:`delay`).
* **Discrete PI**: backward Euler ``C(z) = k + i T z/(z - 1)``, as
  :class:`sysid.firmware.DiscretePI` itself (:func:`discrete_pi` is its ``state_space()``).
* **Multirate**: the inner closed loop with its reference held for ``n`` inner periods, sampled
  every ``n``-th instant, is ``(Phi^n, sum_j Phi^j Gamma, C, D)`` (:func:`lift`).
* **Torque estimate**: the firmware's ECM is ``ECM(s)`` by Tustin at ``T_tau`` on the sampled
  torsion (:class:`sysid.firmware.DiscreteECM` itself, :func:`discrete_ecm`).

May import numpy, python-control, :mod:`design.drive.plant`, :mod:`design.drive.filters` and
:mod:`sysid`; the loop modules
(:mod:`design.drive.loops`, :mod:`design.drive.multirate`, :mod:`design.drive.rigid`) build on it.
"""

from __future__ import annotations

import control as ct
import numpy as np

from design.drive.filters import FirmwareFilter, firmware_controller
from design.drive.plant import PIGains
from sysid.discrete import zoh
from sysid.errors import DataError
from sysid.firmware import DiscreteECM, DiscretePI
from sysid.models import ECM

__all__ = ["discrete_pi", "delay", "zoh_with_speed_estimate",
           "zoh_with_speed_estimate_matrices", "close_discrete_speed_loop",
           "lift", "discrete_ecm"]


def discrete_pi(gains: PIGains, dt: float) -> ct.StateSpace:
    """Backward-Euler PI ``C(z) = ((k + i T) z - k)/(z - 1)`` (one state)."""
    return DiscretePI(kp=gains.k, ki=gains.i, dt=dt).state_space()


def delay(n: int, dt: float) -> ct.StateSpace:
    """``z^-n`` as a StateSpace (identity for ``n = 0``)."""
    if n < 0:
        raise DataError(f"delay_samples must be >= 0, got {n}")
    if n == 0:
        return ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]], dt)
    A = np.eye(n, k=-1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, n))
    C[0, -1] = 1.0
    return ct.ss(A, B, C, [[0.0]], dt)


def zoh_with_speed_estimate(sys: ct.StateSpace, dt: float, *, omega_row: int = 0,
                            sampled_rows: tuple[int, ...] = ()) -> ct.StateSpace:
    """ZOH discretisation of a continuous plant (first input the held control) whose output
    ``omega_row`` is replaced by its average over the previous period (the backward difference
    of the integrated signal); ``sampled_rows`` are further outputs sampled at the instants.

    Outputs: ``[omega_hat, *sampled]``. Exact at the samples.
    """
    return ct.ss(*zoh_with_speed_estimate_matrices(
        sys.A, sys.B, sys.C, sys.D, dt, omega_row=omega_row, sampled_rows=sampled_rows), dt)


def zoh_with_speed_estimate_matrices(A, B, C, D, dt: float, *, omega_row: int = 0,
                                     sampled_rows: tuple[int, ...] = ()
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(Ad, Bd, Cd, Dd)`` of :func:`zoh_with_speed_estimate` from the continuous plant's
    matrices, without building StateSpace objects (the FRF cross-check evaluates it hundreds
    of times, :mod:`jointlab.identify_steps`)."""
    A, B, C, D = (np.asarray(A), np.asarray(B)[:, :1], np.asarray(C), np.asarray(D)[:, :1])
    n = A.shape[0]
    if np.any(D[omega_row] != 0):
        raise DataError("the averaged output must have no direct feed-through")
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, :n] = C[omega_row]
    Ba = np.vstack([B, np.zeros((1, 1))])
    Phi_a, Gam_a = zoh(Aa, Ba, dt)
    Phi, Gam = Phi_a[:n, :n], Gam_a[:n]
    r, g = Phi_a[n, :n], Gam_a[n]
    # state [x_k; w_k], w_k = (r x_{k-1} + g u_{k-1})/T = omega_hat_k
    Ad = np.zeros((n + 1, n + 1))
    Ad[:n, :n] = Phi
    Ad[n, :n] = r / dt
    Bd = np.vstack([Gam, g.reshape(1, 1) / dt])
    rows = [np.r_[np.zeros(n), 1.0]]
    drows = [np.zeros(1)]
    for j in sampled_rows:
        rows.append(np.r_[C[j], 0.0])
        drows.append(D[j])
    return Ad, Bd, np.array(rows), np.array(drows).reshape(len(rows), 1)


def close_discrete_speed_loop(plant_d: ct.StateSpace, gains: PIGains, *, delay_samples: int,
                              filters: tuple[FirmwareFilter, ...] = ()) -> ct.StateSpace:
    """Inner loop closed: input ``omega_ref``, outputs those of ``plant_d`` (first: omega_hat).

    ``plant_d`` from :func:`zoh_with_speed_estimate`; PI (and the speed loop's firmware
    ``filters``) then ``z^-d`` then the plant."""
    dt = plant_d.dt
    Cd = firmware_controller(gains, filters, dt=dt)
    fwd = ct.series(Cd, delay(delay_samples, dt))  # e -> u
    # closed loop with feedback on output 0 of plant_d; all outputs kept
    A_p, B_p, C_p, D_p = plant_d.A, plant_d.B, plant_d.C, plant_d.D
    A_c, B_c, C_c, D_c = fwd.A, fwd.B, fwd.C, fwd.D
    if np.any(D_p[0] != 0) or np.any(D_c != 0) and np.any(D_p[0] != 0):
        raise DataError("algebraic loop in the discrete speed loop")
    n_p, n_c = A_p.shape[0], A_c.shape[0]
    # u = C_c xc + D_c (r - C_p0 xp)
    c0 = C_p[:1]
    A = np.block([[A_p - B_p @ D_c @ c0, B_p @ C_c], [-B_c @ c0, A_c]])
    B = np.vstack([B_p @ D_c, B_c])
    C = np.hstack([C_p - D_p @ D_c @ c0, D_p @ C_c])
    D = D_p @ D_c
    del n_p, n_c
    return ct.ss(A, B, C, D, dt)


def lift(sys: ct.StateSpace, n: int) -> ct.StateSpace:
    """Outer-rate model of ``sys`` (period ``T``) with its input held for ``n`` periods:
    ``(Phi^n, sum_{j<n} Phi^j Gamma, C, D)`` at period ``n T``."""
    if n < 1:
        raise DataError(f"rate ratio must be >= 1, got {n}")
    Phi, Gam = np.asarray(sys.A), np.asarray(sys.B)
    P = np.eye(Phi.shape[0])
    G = np.zeros_like(Gam)
    for _ in range(n):
        G = G + P @ Gam
        P = Phi @ P
    return ct.ss(P, G, sys.C, sys.D, sys.dt * n)


def discrete_ecm(ecm: ECM, dt: float) -> ct.StateSpace:
    """The firmware's torque estimate: ``ECM(s)`` by Tustin at ``dt`` (as DiscreteECM)."""
    return DiscreteECM(ecm, dt=dt).state_space()
