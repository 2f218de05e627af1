"""Hill-type muscles on a pulley hinge joint (thesis Sections 2.1-2.2, 3.2.1).

Conventions (Section 2.1.3, fig. 2.5(b); "positive direction of movement is counterclockwise"):

* ``side = +1``: the muscle lengthens when α grows, ``ΔL_eff = r α + L_off`` and its shortening
  velocity is ``V = -r ω`` (muscle 1, the extensor, and muscle 3 of Section 3.2.1);
* ``side = -1``: ``ΔL_eff = -r α + L_off``, ``V = r ω`` (muscle 2, the flexor, and muscle 4)
  (eqs. 2.6, 2.7);
* a muscle's torque is ``-side * r * F_M``, so ``τ_net = τ_2 - τ_1`` for the elbow (eqs. 2.12,
  2.13, 3.4);
* stiffness ``K = -∂τ_net/∂α`` and viscosity ``B = -∂τ_net/∂ω`` (Sections 2.2.2, 2.2.3); per
  muscle ``K_i = r^2 F_max (a F_V F_La' + F_Lp')`` and ``B_i = r^2 F_max a F_La (-F_V')``,
  whatever the side (side^2 = 1).

All methods are numpy-vectorised: ``alpha``, ``alpha_dot`` and every activation broadcast
together. :meth:`MuscleSet.symbolic` builds casadi functions from the *same* code (the curves are
written against :mod:`design.muscle.ops`) and gives stiffness and viscosity by automatic
differentiation.

May import: casadi, numpy, :mod:`design.muscle.curves`, :mod:`design.muscle.ops`,
:mod:`sysid.errors`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from design.muscle.curves import (
    GaussianCurve,
    QuadraticCurve,
    SplineCurve,
    force_velocity,
    force_velocity_slope,
    passive_force,
    passive_slope,
)
from design.muscle.ops import CA, NP
from sysid.errors import WorkbenchError
from sysid.serial import Record

Curve = QuadraticCurve | GaussianCurve | SplineCurve

#: Standard gravity used in τ_G = M g d sin(α) (eq. 2.11).
G_ACC = 9.81


@dataclass(frozen=True)
class Muscle(Record):
    """One Hill-type muscle (eq. 2.1) and the side of the joint it pulls on.

    Units follow the setup: metres and newtons for the elbow (Table 2.3), arbitrary units for the
    normalised studies (Tables 2.4, 3.2, 3.4).
    """

    side: int
    L_off: float
    w_L0: float
    F_max: float = 1.0
    K_p: float = 0.0
    V_max: float = 150.0
    N_n: float = 1.8
    K_v: float = 5.0
    curve: Curve = field(default_factory=QuadraticCurve)
    name: str = ""

    def __post_init__(self):
        if self.side not in (1, -1):
            raise WorkbenchError(f"muscle {self.name!r}: side must be +1 or -1, found "
                                 f"{self.side!r}")
        if not self.w_L0 > 0:
            raise WorkbenchError(f"muscle {self.name!r}: w_L0 must be > 0, found {self.w_L0}")
        if not self.V_max > 0:
            raise WorkbenchError(f"muscle {self.name!r}: V_max must be > 0, found {self.V_max}")

    def with_curve(self, curve: Curve) -> Muscle:
        return replace(self, curve=curve)

    # eq. (2.1) -----------------------------------------------------------------------------
    def active(self, dl, ops=NP):
        return self.curve.value(dl, self.w_L0, ops)

    def force(self, length_offset, velocity, activation, ops=NP):
        """F_M = [F_La(ΔL) F_V(V) a + F_Lp(ΔL)] F_max, eq. (2.1); ``length_offset`` = ΔL_eff."""
        fla = self.curve.value(length_offset, self.w_L0, ops)
        fv = force_velocity(velocity, self.V_max, self.N_n, self.K_v, ops)
        return (fla * fv * activation + passive_force(length_offset, self.K_p, ops)) * self.F_max

    def force_length_slope(self, length_offset, velocity, activation, ops=NP):
        """∂F_M/∂ΔL (closed form)."""
        dfla = self.curve.slope(length_offset, self.w_L0, ops)
        fv = force_velocity(velocity, self.V_max, self.N_n, self.K_v, ops)
        return (dfla * fv * activation + passive_slope(length_offset, self.K_p, ops)) * self.F_max

    def force_velocity_slope(self, length_offset, velocity, activation, ops=NP):
        """∂F_M/∂V (closed form)."""
        fla = self.curve.value(length_offset, self.w_L0, ops)
        dfv = force_velocity_slope(velocity, self.V_max, self.N_n, self.K_v, ops)
        return fla * dfv * activation * self.F_max

    def active_range(self, r: float) -> tuple[float, float]:
        """Joint angles where the quadratic active curve is non-zero, ``|ΔL_eff| < w_L0``
        (the region borders of fig. 2.10 and 3.4(b))."""
        a, b = (-self.w_L0 - self.L_off) / (self.side * r), (self.w_L0 - self.L_off) / (
            self.side * r)
        return (min(a, b), max(a, b))


@dataclass(frozen=True)
class SymbolicJoint:
    """casadi functions of ``(alpha, omega, a)`` (``a`` a column of n activations):
    ``tau``, ``stiffness`` = -jacobian(tau, alpha), ``viscosity`` = -jacobian(tau, omega)."""

    tau: ca.Function
    stiffness: ca.Function
    viscosity: ca.Function


@dataclass(frozen=True)
class MuscleSet(Record):
    """Muscles on a pulley of radius ``r`` and the lever of Table 2.2 (eqs. 2.6-2.13).

    ``J``, ``M`` and ``l`` only enter :meth:`dynamics` (eq. 2.11).
    """

    muscles: tuple[Muscle, ...]
    r: float = 1.0
    J: float = 0.06125
    M: float = 1.5
    l: float = 0.35
    g: float = G_ACC

    def __post_init__(self):
        if len(self.muscles) < 1:
            raise WorkbenchError("a MuscleSet needs at least one muscle")
        if not self.r > 0:
            raise WorkbenchError(f"pulley radius r must be > 0, found {self.r}")

    @property
    def n(self) -> int:
        return len(self.muscles)

    def with_curve(self, curve: Curve) -> MuscleSet:
        return replace(self, muscles=tuple(m.with_curve(curve) for m in self.muscles))

    # geometry, eqs. (2.6), (2.7) ---------------------------------------------------------
    def length_offsets(self, alpha) -> list:
        return [m.side * self.r * alpha + m.L_off for m in self.muscles]

    def velocities(self, alpha_dot) -> list:
        return [-m.side * self.r * alpha_dot for m in self.muscles]

    def _check(self, activations):
        if len(activations) != self.n:
            raise WorkbenchError(f"expected {self.n} activations (one per muscle), found "
                                 f"{len(activations)}")

    # eqs. (2.12), (2.13), (3.4) --------------------------------------------------------------
    def net_torque(self, alpha, alpha_dot, activations: Sequence, ops=NP):
        """τ_net = Σ -side_i r F_M,i (eq. 2.13; for two muscles τ_2 - τ_1, eq. 2.12)."""
        self._check(activations)
        total = 0.0
        for m, a in zip(self.muscles, activations, strict=True):
            dl = m.side * self.r * alpha + m.L_off
            v = -m.side * self.r * alpha_dot
            total = total - m.side * self.r * m.force(dl, v, a, ops)
        return total

    def muscle_forces(self, alpha, alpha_dot, activations: Sequence) -> list[np.ndarray]:
        """F_M of every muscle (fig. 2.6 data)."""
        self._check(activations)
        return [np.asarray(m.force(m.side * self.r * alpha + m.L_off,
                                   -m.side * self.r * alpha_dot, a), dtype=float)
                for m, a in zip(self.muscles, activations, strict=True)]

    def stiffness(self, alpha, alpha_dot, activations: Sequence, ops=NP):
        """K = -∂τ_net/∂α in closed form: Σ r^2 F_max (a F_V F_La' + F_Lp').

        With the quadratic curve this is eq. (2.14) (two muscles), eq. (2.16) at ω = 0 and
        eq. (3.5) for four muscles without passive force; with the Gaussian or the spline it uses
        their closed-form slopes.
        """
        self._check(activations)
        total = 0.0
        for m, a in zip(self.muscles, activations, strict=True):
            dl = m.side * self.r * alpha + m.L_off
            v = -m.side * self.r * alpha_dot
            total = total + self.r * self.r * m.force_length_slope(dl, v, a, ops)
        return total

    def viscosity(self, alpha, alpha_dot, activations: Sequence, ops=NP):
        """B = -∂τ_net/∂ω in closed form: Σ -r^2 F_max a F_La F_V'(V) (cf. eq. 2.15).

        Note: eq. (2.15) as printed equals this B divided by r (its brackets are dF_V/d(rω),
        not dF_V/dω); see :func:`viscosity_eq_2_15_as_printed` and docs/muscles.md.
        """
        self._check(activations)
        total = 0.0
        for m, a in zip(self.muscles, activations, strict=True):
            dl = m.side * self.r * alpha + m.L_off
            v = -m.side * self.r * alpha_dot
            total = total - self.r * self.r * m.force_velocity_slope(dl, v, a, ops)
        return total

    def stiffness_gradient(self, alpha, alpha_dot=0.0) -> np.ndarray:
        """∂K/∂a_i for every muscle (rows), the activation sensitivities of eq. (2.17)."""
        alpha = np.asarray(alpha, dtype=float)
        rows = []
        for m in self.muscles:
            dl = m.side * self.r * alpha + m.L_off
            v = -m.side * self.r * alpha_dot
            fv = force_velocity(v, m.V_max, m.N_n, m.K_v)
            rows.append(self.r * self.r * m.F_max * m.curve.slope(dl, m.w_L0) * fv)
        return np.array(rows)

    # eq. (2.11) ------------------------------------------------------------------------
    def gravity_torque(self, alpha, ops=NP):
        """τ_G = M g d sin(α), d = l / 2 (Section 2.1.3)."""
        return self.M * self.g * 0.5 * self.l * ops.sin(alpha)

    def dynamics(self, state, activations: Sequence, load_torque=0.0, ops=NP):
        """Right-hand side of eq. (2.11): d/dt [α, ω] = [ω, (τ_net - τ_G - τ_L) / J]."""
        alpha, omega = state[0], state[1]
        tau = self.net_torque(alpha, omega, activations, ops)
        acc = (tau - self.gravity_torque(alpha, ops) - load_torque) / self.J
        if ops is NP:
            return np.array([omega, acc])
        return ca.vertcat(omega, acc)

    # regions (fig. 2.10, 3.4(b)) -------------------------------------------------------------
    def active_ranges(self) -> list[tuple[float, float]]:
        return [m.active_range(self.r) for m in self.muscles]

    def region_1(self) -> tuple[float, float] | None:
        """The angles where all muscles are active (quadratic borders); None if empty."""
        ranges = self.active_ranges()
        lo, hi = max(a for a, _ in ranges), min(b for _, b in ranges)
        return (lo, hi) if lo < hi else None

    # casadi ------------------------------------------------------------------------------------
    def symbolic(self) -> SymbolicJoint:
        """casadi functions built from the same curve code; K and B by automatic
        differentiation of τ_net."""
        alpha = ca.SX.sym("alpha")
        omega = ca.SX.sym("omega")
        a = ca.SX.sym("a", self.n)
        tau = self.net_torque(alpha, omega, [a[i] for i in range(self.n)], CA)
        k = -ca.jacobian(tau, alpha)
        b = -ca.jacobian(tau, omega)
        return SymbolicJoint(
            tau=ca.Function("tau_net", [alpha, omega, a], [tau]),
            stiffness=ca.Function("stiffness", [alpha, omega, a], [k]),
            viscosity=ca.Function("viscosity", [alpha, omega, a], [b]),
        )


def evaluate_symbolic(fun: ca.Function, alpha, omega, activations) -> np.ndarray:
    """Evaluate a :class:`SymbolicJoint` function over broadcast numpy inputs."""
    arrays = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(omega, float),
                                 *[np.asarray(a, float) for a in activations])
    shape = arrays[0].shape
    flat = [x.ravel() for x in arrays]
    mapped = fun.map(flat[0].size)
    out = mapped(flat[0][None, :], flat[1][None, :], np.vstack(flat[2:]))
    return np.asarray(out, dtype=float).reshape(shape)


# --- reference setups ------------------------------------------------------------------------

#: Table 2.2: joint parameters of the elbow.
TABLE_2_2 = {"r": 0.03, "J": 0.06125, "M": 1.5, "l": 0.35, "K_max": 35.0, "B_max": 4.0}
#: Table 2.3: muscle parameters of the elbow (M1 extensor, M2 flexor).
TABLE_2_3 = (
    {"L_off": 0.0, "w_L0": 0.08, "F_max": 800.0, "K_p": 2.0, "V_max": 150.0, "N_n": 1.8,
     "K_v": 5.0},
    {"L_off": -0.035, "w_L0": 0.06, "F_max": 1200.0, "K_p": 2.0, "V_max": 150.0, "N_n": 1.8,
     "K_v": 5.0},
)
#: Range of motion of the elbow (Section 2.1.3).
ELBOW_ALPHA_MIN = -math.pi / 3
ELBOW_ALPHA_MAX = math.pi / 4


def elbow(curve: Curve | None = None) -> MuscleSet:
    """The elbow of Tables 2.2 and 2.3: M1 extensor (side +1), M2 flexor (side -1)."""
    curve = curve or QuadraticCurve()
    m1 = Muscle(side=1, curve=curve, name="M1 extensor", **TABLE_2_3[0])
    m2 = Muscle(side=-1, curve=curve, name="M2 flexor", **TABLE_2_3[1])
    return MuscleSet(muscles=(m1, m2), r=TABLE_2_2["r"], J=TABLE_2_2["J"], M=TABLE_2_2["M"],
                     l=TABLE_2_2["l"])


def two_muscle_setup(*, L_off=(0.0, -0.025), w_L0=(0.5, 0.5), F_max=(1.0, 1.0), K_p=(2.0, 2.0),
                     r: float = 1.0, curve: Curve | None = None) -> MuscleSet:
    """Normalised two-muscle pulley joint of Table 2.4 (defaults: "Node occurrence" column)."""
    curve = curve or QuadraticCurve()
    ms = tuple(Muscle(side=s, L_off=L_off[i], w_L0=w_L0[i], F_max=F_max[i], K_p=K_p[i],
                      curve=curve, name=f"M{i + 1}") for i, s in enumerate((1, -1)))
    return MuscleSet(muscles=ms, r=r)


#: Sides of the four-muscle setup of Section 3.2.1 (eqs. 3.1, 3.2, 3.4).
FOUR_MUSCLE_SIDES = (1, -1, 1, -1)


def four_muscle_setup(*, L_off, w_L0, K_p=(0.0, 0.0, 0.0, 0.0), F_max=(1.0, 1.0, 1.0, 1.0),
                      r: float = 1.0, curve: Curve | None = None) -> MuscleSet:
    """Four muscles on the pulley (Section 3.2.1), sides +1, -1, +1, -1."""
    curve = curve or QuadraticCurve()
    ms = tuple(Muscle(side=s, L_off=float(L_off[i]), w_L0=float(w_L0[i]), F_max=float(F_max[i]),
                      K_p=float(K_p[i]), curve=curve, name=f"M{i + 1}")
               for i, s in enumerate(FOUR_MUSCLE_SIDES))
    return MuscleSet(muscles=ms, r=r)


# --- literal transcriptions of the thesis closed forms ----------------------------------------

def stiffness_eq_2_14(setup: MuscleSet, alpha, omega, a1, a2):
    """Eq. (2.14) transcribed term by term (two muscles, quadratic curve).

    The F_V factors are the printed ones: muscle 1 uses ``(rω + V_max)/(-K_v rω + V_max)`` for
    ω <= 0 and the lengthening form otherwise; muscle 2 the mirror image.
    """
    m1, m2 = setup.muscles
    r = setup.r
    alpha, omega = np.asarray(alpha, float), np.asarray(omega, float)
    rw = r * omega
    with np.errstate(divide="ignore", invalid="ignore"):
        fv1 = np.where(omega <= 0, (rw + m1.V_max) / (-m1.K_v * rw + m1.V_max),
                       m1.N_n + (m1.N_n - 1) * (m1.V_max - rw) / (-7.56 * m1.K_v * rw - m1.V_max))
        fv2 = np.where(omega >= 0, (-rw + m2.V_max) / (m2.K_v * rw + m2.V_max),
                       m2.N_n + (m2.N_n - 1) * (m2.V_max + rw) / (7.56 * m2.K_v * rw - m2.V_max))
    d1, d2 = m1.L_off + r * alpha, m2.L_off - r * alpha
    t1 = np.where(m1.w_L0 > np.abs(d1), -m1.F_max * a1 * d1 / m1.w_L0**2, 0.0) * fv1
    t2 = np.where(alpha > -m1.L_off / r, m1.F_max * m1.K_p * d1, 0.0)
    t3 = np.where(m2.w_L0 > np.abs(d2), -m2.F_max * a2 * d2 / m2.w_L0**2, 0.0) * fv2
    t4 = np.where(alpha < m2.L_off / r, m2.F_max * m2.K_p * d2, 0.0)
    return 2 * r**2 * (t1 + t2 + t3 + t4)


def stiffness_eq_2_16(setup: MuscleSet, alpha, a1, a2):
    """Eq. (2.16): eq. (2.14) for ω = 0 (two muscles, quadratic curve)."""
    m1, m2 = setup.muscles
    r = setup.r
    alpha = np.asarray(alpha, float)
    d1, d2 = m1.L_off + r * alpha, m2.L_off - r * alpha
    return 2 * r**2 * (
        np.where(m1.w_L0 > np.abs(d1), -m1.F_max * a1 * d1 / m1.w_L0**2, 0.0)
        - np.where(m2.w_L0 > np.abs(d2), m2.F_max * a2 * d2 / m2.w_L0**2, 0.0)
        + np.where(alpha > -m1.L_off / r, m1.F_max * m1.K_p * d1, 0.0)
        + np.where(alpha < m2.L_off / r, m2.F_max * m2.K_p * d2, 0.0))


def stiffness_eq_3_5(setup: MuscleSet, alpha, activations):
    """Eq. (3.5): four muscles, quadratic curve, no passive force, common F_max.

    ``K = -2 r^2 F_max Σ a_i k_a,i`` with ``k_a,i = (L_off,i ± r α)/w_i^2`` inside the active
    range (sides +, -, +, -).
    """
    r = setup.r
    alpha = np.asarray(alpha, float)
    total = 0.0
    for m, a in zip(setup.muscles, activations, strict=True):
        d = m.L_off + m.side * r * alpha
        total = total + a * m.F_max * np.where(m.w_L0 - np.abs(d) > 0, d / m.w_L0**2, 0.0)
    return -2 * r**2 * total


def viscosity_eq_2_15_as_printed(setup: MuscleSet, alpha, omega, a1, a2):
    """Eq. (2.15) transcribed as printed (two muscles, quadratic curve).

    Its brackets are dF_V/d(rω), so the printed expression equals ``B / r`` with
    ``B = -∂τ_net/∂ω`` (verified against casadi in tests/test_muscle_model.py). Branches as
    printed: muscle 1 uses the shortening derivative for ω < 0, muscle 2 the lengthening one.
    """
    m1, m2 = setup.muscles
    r = setup.r
    alpha, omega = np.asarray(alpha, float), np.asarray(omega, float)
    rw = r * omega
    d1, d2 = m1.L_off + r * alpha, m2.L_off - r * alpha
    fl1 = np.where(m1.w_L0 > np.abs(d1), 1 - d1**2 / m1.w_L0**2, 0.0)
    fl2 = np.where(m2.w_L0 > np.abs(d2), 1 - d2**2 / m2.w_L0**2, 0.0)
    kv1, vm1, n1 = m1.K_v, m1.V_max, m1.N_n
    kv2, vm2, n2 = m2.K_v, m2.V_max, m2.N_n
    with np.errstate(divide="ignore", invalid="ignore"):
        b1 = np.where(
            omega < 0,
            kv1 * (rw + vm1) / (-kv1 * rw + vm1) ** 2 + 1 / (-kv1 * rw + vm1),
            (1 - n1 - 7.56 * kv1 * n1) / (-7.56 * kv1 * rw - vm1)
            + 7.56 * kv1 * (rw - n1 * rw - 7.56 * kv1 * n1 * rw - vm1)
            / (-7.56 * kv1 * rw - vm1) ** 2)
        b2 = np.where(
            omega < 0,
            (-1 + n2 + 7.56 * kv2 * n2) / (7.56 * kv2 * rw - vm2)
            - 7.56 * kv2 * (-rw + n2 * rw + 7.56 * kv2 * n2 * rw - vm2)
            / (7.56 * kv2 * rw - vm2) ** 2,
            -kv2 * (-rw + vm2) / (kv2 * rw + vm2) ** 2 - 1 / (kv2 * rw + vm2))
    return a1 * m1.F_max * r * fl1 * b1 - a2 * m2.F_max * r * fl2 * b2
