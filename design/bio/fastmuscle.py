"""Activation-linear form of a pulley joint with quadratic-curve muscles, for simulation loops.

At a fixed joint state ``(α, ω)`` the net torque, the stiffness and the viscosity of
:class:`design.muscle.model.MuscleSet` are *affine in the activations* (eqs. 2.1, 2.12-2.16, 3.4,
3.5):

    τ_net = Σ t_i a_i + t_p,   K = Σ k_i a_i + k_p,   B = Σ b_i a_i

with per-muscle coefficients ``t_i = -side_i r F_max F_La F_V``, ``k_i = r² F_max F_V F_La'``,
``b_i = -r² F_max F_La F_V'`` and the passive parts ``t_p``, ``k_p``. The controllers of
Chapters 3 and 4 close their proportional parts on the torque and stiffness *computed from the
activations they are about to send* (an algebraic loop in the thesis's Simulink models); the
affine form lets every study solve that loop exactly instead of inserting a one-sample delay.

:class:`LinearisedJoint` evaluates the coefficients with plain ``math`` for scalars (per-step
loops) and with numpy for arrays (batches of clamped-lever runs). It is checked against
:class:`~design.muscle.model.MuscleSet` in ``tests/test_bio_fastmuscle.py``.

May import: numpy, :mod:`design.muscle.curves`, :mod:`design.muscle.model`, :mod:`sysid.errors`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from design.muscle.curves import QuadraticCurve
from design.muscle.model import MuscleSet
from sysid.errors import WorkbenchError


@dataclass(frozen=True, slots=True)
class Coefficients:
    """Affine coefficients at one joint state (lists per muscle, or arrays for a batch)."""

    t: list
    k: list
    b: list
    t_p: float
    k_p: float

    def torque(self, a) -> float:
        return sum(ti * ai for ti, ai in zip(self.t, a, strict=True)) + self.t_p

    def stiffness(self, a) -> float:
        return sum(ki * ai for ki, ai in zip(self.k, a, strict=True)) + self.k_p

    def viscosity(self, a) -> float:
        return sum(bi * ai for bi, ai in zip(self.b, a, strict=True))


class LinearisedJoint:
    """Coefficients of τ_net, K, B in the activations for a quadratic-curve :class:`MuscleSet`."""

    def __init__(self, setup: MuscleSet) -> None:
        for m in setup.muscles:
            if not isinstance(m.curve, QuadraticCurve):
                raise WorkbenchError(
                    f"LinearisedJoint needs the quadratic force-length curve (eq. 2.3); muscle "
                    f"{m.name!r} uses {m.curve.name!r}")
        self.setup = setup
        self.r = float(setup.r)
        self.n = setup.n
        self._p = [(float(m.side), float(m.L_off), float(m.w_L0), float(m.F_max), float(m.K_p),
                    float(m.V_max), float(m.N_n), float(m.K_v)) for m in setup.muscles]
        self._scalar_constants()

    # scalar --------------------------------------------------------------------------------
    # The per-step loops call these tens of thousands of times: every constant leading factor
    # of a product is multiplied out once here. Python evaluates ``a * b * c * x`` as
    # ``((a * b) * c) * x``, so a precomputed ``(a * b) * c`` gives the same number bit for bit.
    def _scalar_constants(self) -> None:
        r = self.r
        self._s = [(side * r, -side * r, loff, w, -side * r * fmax, r * r * fmax, -r * r * fmax,
                    -side * r * fmax * kp, r * r * fmax * 2.0 * kp, vm, nn, nn - 1.0, kv,
                    7.56 * kv)
                   for side, loff, w, fmax, kp, vm, nn, kv in self._p]

    def coefficients(self, alpha: float, omega: float) -> Coefficients:
        return Coefficients(*self._affine(alpha, omega, True))

    def torque_stiffness(self, alpha: float, omega: float
                         ) -> tuple[list[float], list[float], float, float]:
        """``(t, k, t_p, k_p)`` of :meth:`coefficients` without the viscosity part: the same
        operations, so the same numbers bit for bit (the controller's call at every sample)."""
        t, k, _, t_p, k_p = self._affine(alpha, omega, False)
        return t, k, t_p, k_p

    def _affine(self, alpha: float, omega: float, viscosity: bool
                ) -> tuple[list, list, list, float, float]:
        """``t, k, b`` (empty without ``viscosity``), ``t_p``, ``k_p`` at ``(alpha, omega)``."""
        t, k, b = [], [], []
        t_p = k_p = 0.0
        for sr, nsr, loff, w, c_t, c_k, c_b, c_tp, c_kp, vm, nn, nn1, kv, kv7 in self._s:
            dl = sr * alpha + loff
            v = nsr * omega
            u = dl / w
            if abs(u) < 1.0:
                fla, dfla = 1.0 - u * u, -2.0 * u / w
            else:
                fla = dfla = 0.0
            if v > 0.0:
                fv = (vm - v) / (vm + kv * v)
                if viscosity:
                    dfv = -(vm + kv * v + kv * (vm - v)) / (vm + kv * v) ** 2
            else:
                d = kv7 * v - vm
                fv = nn + nn1 * (vm + v) / d
                if viscosity:
                    dfv = nn1 * (d - kv7 * (vm + v)) / (d * d)
            t.append(c_t * fla * fv)
            k.append(c_k * fv * dfla)
            if viscosity:
                b.append(c_b * fla * dfv)
            if dl >= 0.0:
                t_p += c_tp * dl * dl
                k_p += c_kp * dl
        return t, k, b, t_p, k_p

    def torque(self, alpha: float, omega: float, a) -> float:
        """``coefficients(alpha, omega).torque(a)`` without the stiffness and viscosity parts:
        the same operations in the same order, so the same number bit for bit (the inner
        call of every RK4 stage of the elbow runs)."""
        tau = 0
        t_p = 0.0
        for (sr, nsr, loff, w, c_t, _, _, c_tp, _, vm, nn, nn1, kv, kv7), ai in zip(
                self._s, a, strict=True):
            dl = sr * alpha + loff
            v = nsr * omega
            u = dl / w
            fla = 1.0 - u * u if abs(u) < 1.0 else 0.0
            if v > 0.0:
                fv = (vm - v) / (vm + kv * v)
            else:
                fv = nn + nn1 * (vm + v) / (kv7 * v - vm)
            tau = tau + (c_t * fla * fv) * ai
            if dl >= 0.0:
                t_p += c_tp * dl * dl
        return tau + t_p

    def pair_torque(self) -> Callable[[float, float, Sequence[float]], float]:
        """:meth:`torque` of a two-muscle setup as a function with the constants bound and the
        muscle loop written out: the same operations in the same order, so the same number bit
        for bit, at about half the cost of the loop (the three later RK4 stages of every step
        of Fig. 4.9 call it)."""
        if self.n != 2:
            raise WorkbenchError(f"pair_torque needs two muscles, the setup has {self.n}")
        (sr1, nsr1, loff1, w1, ct1, _, _, ctp1, _, vm1, nn1, nm1, kv1, kw1), \
            (sr2, nsr2, loff2, w2, ct2, _, _, ctp2, _, vm2, nn2, nm2, kv2, kw2) = self._s

        def torque(alpha: float, omega: float, a: Sequence[float]) -> float:
            a1, a2 = a
            dl = sr1 * alpha + loff1
            v = nsr1 * omega
            u = dl / w1
            fla = 1.0 - u * u if abs(u) < 1.0 else 0.0
            fv = ((vm1 - v) / (vm1 + kv1 * v) if v > 0.0
                  else nn1 + nm1 * (vm1 + v) / (kw1 * v - vm1))
            tau = 0 + (ct1 * fla * fv) * a1           # as the loop's ``tau = tau + ...`` from 0
            t_p = 0.0 + ctp1 * dl * dl if dl >= 0.0 else 0.0   # the loop's 0.0 += ...
            dl = sr2 * alpha + loff2
            v = nsr2 * omega
            u = dl / w2
            fla = 1.0 - u * u if abs(u) < 1.0 else 0.0
            fv = ((vm2 - v) / (vm2 + kv2 * v) if v > 0.0
                  else nn2 + nm2 * (vm2 + v) / (kw2 * v - vm2))
            tau = tau + (ct2 * fla * fv) * a2
            if dl >= 0.0:
                t_p += ctp2 * dl * dl
            return tau + t_p

        return torque

    def pair_torque_stiffness(self) -> Callable[[float, float], tuple]:
        """:meth:`torque_stiffness` of a two-muscle setup, ``((t1, t2), (k1, k2), t_p, k_p)``,
        as a function with the constants bound and the muscle loop written out: the same
        operations, the same numbers bit for bit (the bio controller's call at every
        sample)."""
        if self.n != 2:
            raise WorkbenchError(f"pair_torque_stiffness needs two muscles, the setup has "
                                 f"{self.n}")
        (sr1, nsr1, loff1, w1, ct1, ck1, _, ctp1, ckp1, vm1, nn1, nm1, kv1, kw1), \
            (sr2, nsr2, loff2, w2, ct2, ck2, _, ctp2, ckp2, vm2, nn2, nm2, kv2, kw2) = self._s

        def torque_stiffness(alpha: float, omega: float) -> tuple:
            dl1 = sr1 * alpha + loff1
            v = nsr1 * omega
            u = dl1 / w1
            fla, dfla = (1.0 - u * u, -2.0 * u / w1) if abs(u) < 1.0 else (0.0, 0.0)
            fv = ((vm1 - v) / (vm1 + kv1 * v) if v > 0.0
                  else nn1 + nm1 * (vm1 + v) / (kw1 * v - vm1))
            t1, k1 = ct1 * fla * fv, ck1 * fv * dfla
            dl2 = sr2 * alpha + loff2
            v = nsr2 * omega
            u = dl2 / w2
            fla, dfla = (1.0 - u * u, -2.0 * u / w2) if abs(u) < 1.0 else (0.0, 0.0)
            fv = ((vm2 - v) / (vm2 + kv2 * v) if v > 0.0
                  else nn2 + nm2 * (vm2 + v) / (kw2 * v - vm2))
            t_p = k_p = 0.0   # the loop's sums from 0.0, muscle 1 first
            if dl1 >= 0.0:
                t_p += ctp1 * dl1 * dl1
                k_p += ckp1 * dl1
            if dl2 >= 0.0:
                t_p += ctp2 * dl2 * dl2
                k_p += ckp2 * dl2
            return (t1, ct2 * fla * fv), (k1, ck2 * fv * dfla), t_p, k_p

        return torque_stiffness

    # batch (numpy, ω = 0: the clamped lever of Chapter 3) ------------------------------------
    def static_coefficients(self, alpha) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """At ω = 0 (F_V = 1): arrays ``t`` and ``k`` of shape ``alpha.shape + (n,)`` and the
        passive ``t_p``, ``k_p`` of shape ``alpha.shape``."""
        alpha = np.asarray(alpha, float)
        r = self.r
        ts, ks = [], []
        t_p = np.zeros_like(alpha)
        k_p = np.zeros_like(alpha)
        for side, loff, w, fmax, kp, *_ in self._p:
            dl = side * r * alpha + loff
            u = dl / w
            inside = np.abs(u) < 1.0
            ts.append(-side * r * fmax * np.where(inside, 1.0 - u * u, 0.0))
            ks.append(r * r * fmax * np.where(inside, -2.0 * u / w, 0.0))
            pos = dl >= 0.0
            t_p = t_p + np.where(pos, -side * r * fmax * kp * dl * dl, 0.0)
            k_p = k_p + np.where(pos, r * r * fmax * 2.0 * kp * dl, 0.0)
        return np.stack(ts, axis=-1), np.stack(ks, axis=-1), t_p, k_p


def quadratic_setup_check(setup: MuscleSet) -> None:
    """Raise unless every muscle uses the quadratic curve (the closed forms of eqs. 2.14/3.5)."""
    LinearisedJoint(setup)


__all__ = ["Coefficients", "LinearisedJoint", "quadratic_setup_check"]
