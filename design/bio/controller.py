"""The bio-inspired position/stiffness controller (thesis Sections 4.2-4.3, Figs. 4.5-4.7).

Per sample (period ``dt``), with the joint angle α, speed ω and the GTO load signal τ_L:

* adaptive stiffness (eq. 4.8): ``K_S = c_S ∫_{t-T}^{t} |e_α| dt`` while ``|τ_L| > τ_L,min``, else 0
  (a moving window of length T over the past samples); ``K_des = K_CNS + K_S`` (eq. 4.7);
* compliant set point (eq. 4.3): ``Δα = τ_L / K_des``;
* position error (eq. 4.4): ``e_α = α_des + Δα - α``;
* muscle spindle PD (eq. 4.5): ``a_ms = c_p e_α + c_d de_α/dt`` (backward difference);
* α-motor neurons (eq. 4.6): ``a_α,1 = |c_ff α_des| + |c_p,α a_ms| I``,
  ``a_α,2 = |c_ff α_des| + |c_p,α a_ms| (1 - I)``, the I_a-interneuron's inhibition ``I``;
* Renshaw cell: ``a_i = sat_[0,1](a_α,i + a_k)``;
* stiffness PI (eqs. 4.9, 4.10): ``a_k = c_p,K e_k + c_i,K ∫ e_k``, ``e_k = K_des - K_comp`` with
  K_comp the stiffness of eq. (2.14) at (α, ω) for the activations being sent;
* output: the net torque of eq. (2.13)/(5.13) for those activations.

Choices where the thesis is open (docs/bio_control.md, "Section 4.2"):

1. ``I`` follows the sign of the spindle output ``a_ms`` (``I = 1`` when ``a_ms < 0``). Printed,
   it follows the sign of e_α; with |a_ms| that makes the derivative term push the lever *towards*
   the target when it approaches fast (anti-damping). ``inhibition="error"`` keeps the printed
   rule.
2. τ_L is the torque the environment applies to the lever in the positive direction, so that
   Δα = τ_L / K_des moves the set point along the load (the spring-like yielding of Fig. 4.5).
3. "τ_L ≠ 0" is read as ``|τ_L| > tau_load_min`` (default 1e-6 N·m in simulation with exact
   loads; the drive uses a threshold above its torque-estimate noise).
4. The stiffness loop is an algebraic loop (K_comp depends on the a_k it feeds). It is solved
   exactly: K_comp is piecewise linear in a_k through the Renshaw saturation, so the loop
   equation is solved segment by segment, as Simulink's algebraic-loop solver would.
5. The window integral of eq. (4.8) is taken with time in milliseconds (Table 4.2 gives
   T = 500 ms): with c_S = 0.25 and time in seconds K_S stays below 0.1 N·m/rad in every phase
   of Fig. 4.9 and the adaptation would be invisible. ``window_time_unit_s`` sets the unit.
6. The stiffness integrator is clamped so that ``c_i,K ∫ e_k`` stays in [-1, 1] (activations
   live in [0, 1]; without it the integrator winds up when K_des is unreachable).

May import: :mod:`design.bio.fastmuscle`, :mod:`design.muscle.model`, :mod:`sysid.errors`,
:mod:`sysid.serial`.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, NamedTuple

from design.bio.fastmuscle import LinearisedJoint
from design.muscle.model import MuscleSet, elbow
from sysid.errors import WorkbenchError
from sysid.serial import Record

Profile = float | Callable[[float], float]


@dataclass(frozen=True)
class BioGains(Record):
    """Table 4.2 (and K_CNS = 3 N·m/rad of Section 4.3)."""

    c_p: float = 0.05
    c_d: float = 0.001
    c_p_alpha: float = 50.0
    c_ff_alpha: float = 0.005
    c_p_k: float = 0.05
    c_i_k: float = 6.0
    c_s: float = 0.25
    window_s: float = 0.5
    tau_load_min: float = 1e-6
    #: "spindle" (I from the sign of a_ms) or "error" (the sign of e_alpha, as printed)
    inhibition: Literal["spindle", "error"] = "spindle"
    integrator_limit: float = 1.0
    window_time_unit_s: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("c_p", "c_d", "c_p_alpha", "c_ff_alpha", "c_p_k", "c_i_k", "c_s",
                     "window_s", "tau_load_min", "integrator_limit", "window_time_unit_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise WorkbenchError(f"BioGains: {name!r} must be a finite number >= 0, got "
                                     f"{v!r}")
        if self.inhibition not in ("spindle", "error"):
            raise WorkbenchError(f"BioGains: inhibition must be 'spindle' or 'error', got "
                                 f"{self.inhibition!r}")


class BioOutput(NamedTuple):
    """One controller sample (a named tuple: its construction at every sample costs a fifth
    of a frozen dataclass's)."""

    t: float
    a1: float
    a2: float
    a_k: float
    tau_net: float
    k_comp: float
    k_des: float
    k_s: float
    e_alpha: float
    delta_alpha: float
    alpha_des: float


def _profile_fn(p: Profile) -> Callable[[float], float]:
    """The profile as ``t -> float``: ``float(p(t))`` for a function, ``float(p)`` else."""
    if callable(p):
        return lambda t: float(p(t))
    v = float(p)
    return lambda t: v


def _clip01(x: float) -> float:
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


def solve_coactivation(p1: float, p2: float, k1: float, k2: float, k0: float, *, c_p: float,
                       rhs: float, k_des: float) -> float:
    """Solve ``x = c_p (K_des - K(x)) + rhs`` with ``K(x) = k0 + k1 sat(p1 + x) + k2 sat(p2 + x)``
    (the stiffness PI closed on the stiffness it produces). ``K`` is piecewise linear in x with
    breakpoints at ``-p_i`` and ``1 - p_i``; ``h(x) = x - c_p (K_des - K(x)) - rhs`` is solved on
    the segment where it changes sign (h has slope 1 outside the breakpoints)."""

    # h at the breakpoints from the left, up to the first segment where it changes sign (this
    # runs at every controller sample: sat_[0,1] written out, no h beyond the answer's segment)
    x0 = h0 = None
    for x in sorted({-p1, 1.0 - p1, -p2, 1.0 - p2}):
        y1, y2 = p1 + x, p2 + x
        s1 = 0.0 if y1 < 0.0 else (1.0 if y1 > 1.0 else y1)
        s2 = 0.0 if y2 < 0.0 else (1.0 if y2 > 1.0 else y2)
        hx = x - c_p * (k_des - (k0 + k1 * s1 + k2 * s2)) - rhs
        if x0 is None:
            if hx >= 0.0:   # root left of every breakpoint: both muscles at 0 there, slope 1
                return x - hx
        elif h0 < 0.0 <= hx:
            return x0 if hx == h0 else x0 - h0 * (x - x0) / (hx - h0)
        x0, h0 = x, hx
    return x0 - h0  # right of every breakpoint: both saturated, slope 1


class BioController:
    """Stateful discrete bio-inspired controller (call :meth:`step` every ``dt`` seconds).

    ``alpha_ref`` (rad) and ``k_ref`` (K_CNS,des, N·m/rad) are constants or functions of t.
    """

    def __init__(self, setup: MuscleSet | None = None, *, dt: float, alpha_ref: Profile,
                 k_ref: Profile = 3.0, gains: BioGains | None = None) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise WorkbenchError(f"BioController: dt must be > 0, got {dt!r}")
        self.setup = setup or elbow()
        if self.setup.n != 2:
            raise WorkbenchError("BioController drives an antagonistic pair (two muscles)")
        self.lin = LinearisedJoint(self.setup)
        self._torque_stiffness = self.lin.pair_torque_stiffness()
        self.dt = float(dt)
        self.alpha_ref = alpha_ref
        self.k_ref = k_ref
        # the profiles as functions of t, decided once (float(p(t)) or float(p))
        self._alpha_of = _profile_fn(alpha_ref)
        self._k_of = _profile_fn(k_ref)
        self.g = gains or BioGains()
        self.reset()

    def reset(self) -> None:
        n = max(1, int(round(self.g.window_s / self.dt)))
        self._win: deque[float] = deque(maxlen=n)
        self._win_sum = 0.0
        self._e_prev: float | None = None
        self._z = 0.0
        self.last: BioOutput | None = None

    def branch(self, gains: BioGains) -> BioController:
        """A copy in this controller's state (the window of eq. 4.8, the last error, the
        stiffness integrator) that goes on with ``gains`` (the same window length)."""
        if max(1, int(round(gains.window_s / self.dt))) != self._win.maxlen:
            raise WorkbenchError("BioController.branch: the gains need the same window_s")
        other = copy.copy(self)
        other.g = gains
        other._win = deque(self._win, maxlen=self._win.maxlen)
        return other

    def step(self, t: float, alpha: float, omega: float, tau_load: float) -> BioOutput:
        g = self.g
        a_des = self._alpha_of(t)
        k_cns = self._k_of(t)
        if k_cns <= 0:
            raise WorkbenchError(f"BioController: K_CNS,des must be > 0, got {k_cns} at t={t}")
        # eq. (4.8): adaptive stiffness from the window of past |e_alpha|
        k_s = (g.c_s * self._win_sum * self.dt / g.window_time_unit_s
               if abs(tau_load) > g.tau_load_min else 0.0)
        k_des = k_cns + k_s                                    # eq. (4.7)
        d_alpha = tau_load / k_des                             # eq. (4.3)
        e = a_des + d_alpha - alpha                            # eq. (4.4)
        de = 0.0 if self._e_prev is None else (e - self._e_prev) / self.dt
        self._e_prev = e
        a_ms = g.c_p * e + g.c_d * de                          # eq. (4.5)
        sign_src = a_ms if g.inhibition == "spindle" else e
        inhibit = 1.0 if sign_src < 0.0 else 0.0               # I_a-IN
        ff = abs(g.c_ff_alpha * a_des)
        drive = abs(g.c_p_alpha * a_ms)
        p1 = ff + drive * inhibit                              # eq. (4.6)
        p2 = ff + drive * (1.0 - inhibit)
        (t1, t2), (k1, k2), t_p, k_p = self._torque_stiffness(alpha, omega)
        # Renshaw sum + saturation, stiffness PI (eqs. 4.9, 4.10) solved with its own output
        a_k = solve_coactivation(p1, p2, k1, k2, k_p, c_p=g.c_p_k, rhs=g.c_i_k * self._z,
                                 k_des=k_des)
        a1, a2 = _clip01(p1 + a_k), _clip01(p2 + a_k)
        k_comp = k1 * a1 + k2 * a2 + k_p
        if g.c_i_k > 0:
            lim = g.integrator_limit / g.c_i_k
            self._z = min(max(self._z + (k_des - k_comp) * self.dt, -lim), lim)
        tau = t1 * a1 + t2 * a2 + t_p                          # eq. (2.13) / (5.13)
        # window update after use: K_S at t integrates |e| up to the previous sample
        if len(self._win) == self._win.maxlen:
            self._win_sum -= self._win[0]
        self._win.append(abs(e))
        self._win_sum += abs(e)
        out = BioOutput(float(t), a1, a2, a_k, tau, k_comp, k_des, k_s, e, d_alpha, a_des)
        self.last = out
        return out


__all__ = ["BioGains", "BioOutput", "BioController", "solve_coactivation"]
