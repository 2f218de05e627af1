"""Concurrent torque/stiffness control on a clamped pulley joint (thesis Sections 3.2 and 3.4).

Every study here holds the joint angle (the thesis's "high inertia" lever of J = 1000, which
moved 0.001-0.002 rad in 6 s, is taken as exactly clamped) at ω = 0, where torque and stiffness
are affine in the activations (:mod:`design.bio.fastmuscle`). Controllers are continuous PI/P
laws integrated by forward Euler at a fixed step; their proportional parts act on the torque and
stiffness produced by the activations they send (Simulink's algebraic loop), which is solved at
every step by a batched Newton iteration on the controller outputs (finite-difference Jacobian;
the maps are piecewise linear so it converges in a few iterations; the largest residual is
reported).

Controllers (choices in docs/bio_control.md, "Chapter 3"):

* torque PI: ``u_τ = c_p,τ e_τ + c_i,τ ∫ e_τ`` (signed); the positive part activates the muscle
  that pulls in the positive direction (M2 of a pair, M4 of four), the negative part the other
  (M1, M3): the reciprocal activation of Fig. 3.1 / 3.6 (``φ``). The printed law applies the
  PI to |e_τ|, whose integral can only grow; we take |·| of the PI output instead;
* stiffness PI: ``u_k = c_p,k e_k + c_i,k ∫ e_k`` (signed, as printed), the same on both
  stiffness muscles (co-activation); K_comp by the closed forms (eqs. 2.16, 3.5);
* node controller (Section 3.2.3): ``a_n = (c_p,n |e_k| + c_i,n ∫|e_k|) ε_node,j`` added to the
  muscle j with the largest ``|∂α_node,1/∂a_j|`` (eq. 3.3 of eq. 3.1), the second best when j is
  saturated in the desired direction; the selection is latched when the node controller starts
  and changed only on saturation; at α = α_node (the tie of the ε rule) ε = +1;
* activation overflow (Fig. 3.14): stiffness overflow above 1 (or below 0) is passed to both
  torque muscles as far as they have room (so the pair's torque is kept: Fig. 3.17's torque
  responses are "identical"), torque overflow above 1 to the stiffness muscle on the same side;
* inverse model (eqs. 3.4-3.13): ``[a_k, a_τ] = Q^{-1} [K_des/(-2 r² F_max), τ_des/(r F_max)]``
  with Q1 for τ_des >= 0 (M4) and Q2 otherwise (M3); open loop (Fig. 3.15) or added to the PI
  outputs (closed loop, Fig. 3.16), then the overflow.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from design.bio.common import Claim, Integrator, Series, plain
from design.bio.fastmuscle import LinearisedJoint
from design.muscle.model import MuscleSet, four_muscle_setup, two_muscle_setup
from design.muscle.optimal import TABLE_3_5, exact_surfaces, torque_edges
from sysid.errors import SolverError

#: Table 3.1 (two muscles, P control).
TABLE_3_1 = {"r": 1.0, "J": 1000.0, "c_tau": 30.0, "c_k": 5.0}
#: Table 3.3 (four muscles, PI control and node controller).
TABLE_3_3 = {"r": 1.0, "J": 1000.0, "c_p_tau": 0.8, "c_i_tau": 20.0, "c_p_k": 1.0,
             "c_i_k": 5.0, "c_p_n": 0.2, "c_i_n": 5.0}
#: Table 3.6 per strategy: (c_p_tau, c_i_tau, c_p_k, c_i_k).
TABLE_3_6 = {"basic": (0.5, 0.2, 0.9, 1.0), "overflow": (0.5, 2.0, 1.0, 3.0),
             "inverse": (0.5, 2.0, 1.0, 3.0)}
#: Table 3.2 muscle parameters.
TABLE_3_2 = {"no_node": {"L_off": (0.0, -0.025, 0.0, 0.0), "w_L0": (0.5, 0.5, 0.8, 1.0)},
             "node": {"L_off": (0.0, 0.0, -0.025, 0.0), "w_L0": (0.5, 0.8, 0.5, 1.0)}}
#: Table 2.4 "No node occurrence" pre-stretch of M2 (the defaults of two_muscle_setup are the
#: "Node occurrence" column).
L_OFF_2_NO_NODE = -0.3


def two_muscle_no_node() -> MuscleSet:
    """Table 2.4, column "No node occurrence"."""
    return two_muscle_setup(L_off=(0.0, L_OFF_2_NO_NODE))


def two_muscle_node() -> MuscleSet:
    """Table 2.4, column "Node occurrence"."""
    return two_muscle_setup()


def four_muscle_node() -> MuscleSet:
    """Table 3.2, column "Node occurrence" (K_p = 2, F_max = 1)."""
    p = TABLE_3_2["node"]
    return four_muscle_setup(L_off=p["L_off"], w_L0=p["w_L0"], K_p=(2.0,) * 4)


def optimal_setup() -> MuscleSet:
    """Table 3.5: the optimal four-muscle setup (K_p = 0)."""
    x = TABLE_3_5
    return four_muscle_setup(L_off=x[0:4], w_L0=x[4:8], K_p=x[8:12])


# --- algebraic loop ------------------------------------------------------------------------------

def newton_solve(fun: Callable[[np.ndarray], np.ndarray], u0: np.ndarray, *,
                 tol: float = 1e-10, max_iter: int = 40, h: float = 1e-7
                 ) -> tuple[np.ndarray, float]:
    """Solve ``u = fun(u)`` for a batch (rows) of m unknowns by Newton's method on
    ``G(u) = u - fun(u)`` with a forward-difference Jacobian; returns (u, max |G|)."""
    u = np.array(u0, dtype=float)
    nb, m = u.shape
    eye = np.eye(m)
    res = np.inf
    for it in range(max_iter):
        g = u - fun(u)
        res = float(np.max(np.abs(g)))
        if res < tol:
            return u, res
        jac = np.empty((nb, m, m))
        for j in range(m):
            du = u + h * eye[j]
            jac[:, :, j] = ((du - fun(du)) - g) / h
        try:
            step = np.linalg.solve(jac, g[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            step = g
        u = u - (step if it < max_iter // 2 else 0.5 * step)
    g = u - fun(u)
    return u, float(np.max(np.abs(g)))


# --- activation distributions ------------------------------------------------------------------

def _clip(a):
    return np.clip(a, 0.0, 1.0)


def distribute_pair(u_tau, u_k):
    """Two muscles (Fig. 3.1): a_i = sat(a_k + reciprocal part), M2 for u_τ > 0."""
    a1 = _clip(u_k + np.maximum(-u_tau, 0.0))
    a2 = _clip(u_k + np.maximum(u_tau, 0.0))
    return np.stack([a1, a2], axis=-1)


def distribute_dedicated(u_tau, u_k):
    """Four muscles, dedicated pairs (Fig. 3.6 without node control): M1 = M2 = sat(u_k),
    M3 = sat(-u_τ)_+, M4 = sat(u_τ)_+."""
    ak = _clip(u_k)
    return np.stack([ak, ak, _clip(np.maximum(-u_tau, 0.0)), _clip(np.maximum(u_tau, 0.0))],
                    axis=-1)


def distribute_overflow(u_tau, u_k):
    """Activation overflow (Fig. 3.14) on the dedicated pairs.

    Stiffness overflow (u_k > 1) is added to both torque muscles, as far as the more activated
    one has room (so the pair's torque is kept); a negative stiffness command (u_k < 0) is taken
    from both torque muscles as far as the less activated one allows. Torque overflow (a torque
    muscle above 1) goes to the stiffness muscle on the same side (M3 → M1, M4 → M2)."""
    a3 = np.maximum(-u_tau, 0.0)
    a4 = np.maximum(u_tau, 0.0)
    hi = np.maximum(a3, a4)
    lo = np.minimum(a3, a4)
    spill = np.where(u_k > 1.0, np.minimum(u_k - 1.0, np.maximum(1.0 - hi, 0.0)),
                     np.where(u_k < 0.0, np.maximum(u_k, -lo), 0.0))
    ak = _clip(u_k)
    a3 = a3 + spill
    a4 = a4 + spill
    a1 = ak + np.maximum(a3 - 1.0, 0.0)
    a2 = ak + np.maximum(a4 - 1.0, 0.0)
    return np.stack([_clip(a1), _clip(a2), _clip(a3), _clip(a4)], axis=-1)


def inverse_model(setup: MuscleSet, alpha, tau_des, k_des):
    """Eqs. (3.4)-(3.13): feed-forward ``(a_k, signed a_τ)`` for the optimal-type setup
    (four muscles, common F_max, quadratic curve). Returns arrays broadcast over the inputs;
    zero where Q1/Q2 is singular (at α = ±π/2 a muscle of the optimal setup reaches the end of
    its active range)."""
    alpha, tau_des, k_des = np.broadcast_arrays(np.asarray(alpha, float),
                                                np.asarray(tau_des, float),
                                                np.asarray(k_des, float))
    r = setup.r
    fmax = setup.muscles[0].F_max
    ka, fl = [], []
    for m in setup.muscles:
        d = m.L_off + m.side * r * alpha
        inside = m.w_L0 - np.abs(d) > 0
        ka.append(np.where(inside, d / m.w_L0**2, 0.0))                  # k_a,i (eq. 3.5)
        fl.append(np.where(inside, 1.0 - (d / m.w_L0) ** 2, 0.0))        # F_Laq,i (eq. 2.3)
    b1 = k_des / (-2.0 * r * r * fmax)
    b2 = tau_des / (r * fmax)
    pos = tau_des >= 0
    q11 = ka[0] + ka[1]
    q21 = fl[1] - fl[0]
    q12 = np.where(pos, ka[3], ka[2])                                     # eqs. (3.10), (3.13)
    q22 = np.where(pos, fl[3], -fl[2])
    det = q11 * q22 - q12 * q21
    singular = np.abs(det) < 1e-12
    safe = np.where(singular, 1.0, det)
    # where Q is singular (a muscle leaves its active range at the ends of region 1) the
    # inverse model gives no feed-forward
    a_k = np.where(singular, 0.0, (q22 * b1 - q12 * b2) / safe)
    a_t = np.where(singular, 0.0, (-q21 * b1 + q11 * b2) / safe)
    return a_k, np.where(pos, a_t, -a_t)


#: Anti-windup: every PI integrator is clamped so that ``c_i ∫e`` stays within ± this value
#: (an activation command beyond [-2, 2] changes nothing even with overflow).
INTEGRATOR_LIMIT = 2.0


# --- batched clamped-lever simulation --------------------------------------------------------

@dataclass(frozen=True)
class PIGainsTS:
    """Torque and stiffness controller gains (P-only when the integral gains are 0)."""

    c_p_tau: float
    c_i_tau: float
    c_p_k: float
    c_i_k: float


def simulate_clamped(setup: MuscleSet, alpha, tau_des, k_des, *, gains: PIGainsTS,
                     distribution: str, duration: float, dt: float,
                     t_torque_on: float = 0.0, t_stiffness_on: float = 0.0,
                     feedforward: str = "none", record: bool = False,
                     integrator_limit: float = INTEGRATOR_LIMIT) -> dict[str, Any]:
    """Batch of clamped runs (one per element of the broadcast ``alpha``, ``tau_des``,
    ``k_des``). ``distribution``: "pair", "dedicated" or "overflow"; ``feedforward``: "none",
    "open_loop" (inverse model only, no feedback) or "closed_loop" (inverse model + PI).
    Returns final torque/stiffness/activations and, with ``record``, the time series."""
    alpha, tau_des, k_des = (np.atleast_1d(v).astype(float) for v in
                             np.broadcast_arrays(alpha, tau_des, k_des))
    lin = LinearisedJoint(setup)
    T, K, tp, kp = lin.static_coefficients(alpha)
    dist = {"pair": distribute_pair, "dedicated": distribute_dedicated,
            "overflow": distribute_overflow}[distribution]
    if feedforward != "none":
        ak_ff, at_ff = inverse_model(setup, alpha, tau_des, k_des)
    else:
        ak_ff = at_ff = np.zeros_like(alpha)
    fb = 0.0 if feedforward == "open_loop" else 1.0
    g = gains
    n = int(round(duration / dt))
    z_t = np.zeros_like(alpha)
    z_k = np.zeros_like(alpha)
    u = np.zeros((alpha.size, 2))
    worst = 0.0
    rec = {"t": [], "tau": [], "k": [], "a": []} if record else None
    a = dist(u[:, 0], u[:, 1])
    for i in range(n + 1):
        t = i * dt
        on_t = 1.0 if t >= t_torque_on else 0.0
        on_k = 1.0 if t >= t_stiffness_on else 0.0

        def controller(uu, on_t=on_t, on_k=on_k, z_t=z_t, z_k=z_k):
            a_ = dist(uu[:, 0], uu[:, 1])
            e_t = tau_des - (np.einsum("bi,bi->b", T, a_) + tp)
            e_k = k_des - (np.einsum("bi,bi->b", K, a_) + kp)
            ut = on_t * (at_ff + fb * (g.c_p_tau * e_t + g.c_i_tau * z_t))
            uk = on_k * (ak_ff + fb * (g.c_p_k * e_k + g.c_i_k * z_k))
            return np.stack([ut, uk], axis=-1)

        u, res = newton_solve(controller, u)
        worst = max(worst, res)
        a = dist(u[:, 0], u[:, 1])
        tau = np.einsum("bi,bi->b", T, a) + tp
        kk = np.einsum("bi,bi->b", K, a) + kp
        if record:
            rec["t"].append(t)
            rec["tau"].append(tau.copy())
            rec["k"].append(kk.copy())
            rec["a"].append(a.copy())
        z_t = z_t + on_t * (tau_des - tau) * dt
        z_k = z_k + on_k * (k_des - kk) * dt
        if g.c_i_tau > 0:
            z_t = np.clip(z_t, -integrator_limit / g.c_i_tau, integrator_limit / g.c_i_tau)
        if g.c_i_k > 0:
            z_k = np.clip(z_k, -integrator_limit / g.c_i_k, integrator_limit / g.c_i_k)
    if worst > 1e-6:
        raise SolverError(f"algebraic loop not solved (max residual {worst:.3g}); reduce dt or "
                          "check the gains")
    out = {"tau": tau, "k": kk, "a": a, "residual": worst}
    if record:
        out["series"] = {k: np.array(v) for k, v in rec.items()}
    return out


# --- results -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class ControlRun:
    """One clamped-joint figure: series, final values and claims."""

    figure: str
    description: str
    targets: dict
    final: dict
    series: tuple[Series, ...]
    claims: tuple[Claim, ...]
    integrator: Integrator

    def to_dict(self) -> dict[str, Any]:
        return {"figure": self.figure, "description": self.description,
                "targets": plain(self.targets), "final": plain(self.final),
                "series": [s.to_dict() for s in self.series],
                "claims": [c.to_dict() for c in self.claims],
                "integrator": self.integrator.to_dict()}


def _series(t, tau, k, a, names=None):
    out = [Series.of("torque", "1", t, tau), Series.of("stiffness", "1", t, k)]
    for i in range(a.shape[1]):
        out.append(Series.of(names[i] if names else f"a{i + 1}", "1", t, a[:, i]))
    return tuple(out)


#: Targets of Figs. 3.2 / 3.3 (not printed in the thesis; docs/bio_control.md).
FIG_3_2_TARGETS = {"alpha": 0.05, "tau_des": 0.2, "k_des": 1.5}


def two_muscle_runs(*, dt: float = 5e-3, duration: float = 6.0) -> tuple[ControlRun, ControlRun]:
    """Figs. 3.2 (no node) and 3.3 (node at α = 0.05): P torque control (c_τ = 30) from t = 1,
    P stiffness control (c_k = 5) from t = 3 (Table 3.1)."""
    g = PIGainsTS(TABLE_3_1["c_tau"], 0.0, TABLE_3_1["c_k"], 0.0)
    tg = FIG_3_2_TARGETS
    runs = []
    for fig, setup, label in (("Fig. 3.2", two_muscle_no_node(), "no node"),
                              ("Fig. 3.3", two_muscle_node(), "node at alpha = 0.05")):
        out = simulate_clamped(setup, tg["alpha"], tg["tau_des"], tg["k_des"], gains=g,
                               distribution="pair", duration=duration, dt=dt, t_torque_on=1.0,
                               t_stiffness_on=3.0, record=True)
        s = out["series"]
        t, tau, k, a = s["t"], s["tau"][:, 0], s["k"][:, 0], s["a"][:, 0, :]
        err_k = abs(k[-1] - tg["k_des"]) / tg["k_des"]
        err_t = abs(tau[-1] - tg["tau_des"]) / tg["tau_des"]
        # torque just before the stiffness controller starts, and at the end
        i3 = int(round(3.0 / dt)) - 1
        final = {"torque": float(tau[-1]), "stiffness": float(k[-1]),
                 "a1": float(a[-1, 0]), "a2": float(a[-1, 1]),
                 "stiffness_error_rel": float(err_k), "torque_error_rel": float(err_t),
                 "torque_before_stiffness_control": float(tau[i3])}
        if label == "no node":
            claims = (
                Claim("Fig. 3.2: without a node the stiffness target is reached up to the P "
                      "offset (relative error)", err_k, 0.10, "<"),
                Claim("Fig. 3.2: the torque target is reached up to the P offset (relative "
                      "error; 1/(1 + c_τ ∂τ/∂a2) = 6 % for c_τ = 30)", err_t, 0.10, "<"),
                Claim("Fig. 3.2: the stiffness controller barely moves the torque (|Δτ| after "
                      "3 s / τ_des)", abs(tau[-1] - tau[i3]) / tg["tau_des"], 0.05, "<"),
            )
        else:
            claims = (
                Claim("Fig. 3.3: near the node the stiffness target is missed (relative error)",
                      err_k, 0.50, ">"),
                Claim("Fig. 3.3: both activations saturate (min(a1, a2))",
                      float(min(a[-1, 0], a[-1, 1])), 0.999, ">"),
                Claim("Fig. 3.3: the torque deviates considerably (relative error)", err_t, 0.5,
                      ">"),
            )
        runs.append(ControlRun(figure=fig, description=f"two muscles, {label}",
                               targets=dict(tg), final=final, series=_series(t, tau, k, a),
                               claims=claims,
                               integrator=Integrator("forward Euler on the controller "
                                                     "integrators, algebraic loop by Newton",
                                                     dt)))
    return tuple(runs)


# --- node controller ---------------------------------------------------------------------------

def node_position(setup: MuscleSet, a) -> float:
    """Eq. (3.1) (any muscle count, sides as in the setup); NaN when the denominator is 0."""
    r = setup.r
    num = sum(ai * m.F_max * m.L_off * r * r / m.w_L0**2 for ai, m in zip(a, setup.muscles,
                                                                          strict=True))
    den = sum(-m.side * ai * m.F_max * r**3 / m.w_L0**2 for ai, m in zip(a, setup.muscles,
                                                                        strict=True))
    return num / den if den != 0 else math.nan


def node_gradient(setup: MuscleSet, a) -> np.ndarray:
    """Eq. (3.3): ∂α_node,1/∂a_j of eq. (3.1), analytic (quotient rule)."""
    r = setup.r
    N = np.array([m.F_max * m.L_off * r * r / m.w_L0**2 for m in setup.muscles])
    D = np.array([-m.side * m.F_max * r**3 / m.w_L0**2 for m in setup.muscles])
    a = np.asarray(a, float)
    num, den = float(N @ a), float(D @ a)
    if den == 0:
        return np.full(a.size, np.nan)
    return (N * den - num * D) / den**2


def node_sign(slope: float, alpha: float, alpha_node: float) -> int:
    """ε_node,j of Section 3.2.3 (ties α = α_node and slope = 0 give +1)."""
    if alpha - alpha_node < 0:
        return 1 if slope > 0 else (-1 if slope < 0 else 1)
    if alpha - alpha_node > 0:
        return 1 if slope < 0 else (-1 if slope > 0 else 1)
    return 1


def select_node_muscle(grad: np.ndarray, a: np.ndarray, alpha: float, alpha_node: float,
                       *, exclude: tuple[int, ...] = ()) -> tuple[int, int] | None:
    """The muscle with the largest |∂α_node/∂a_j| whose activation can move in the direction
    ε (not at 1 for an increase, not at 0 for a decrease); the next best otherwise (Section
    3.2.3). Returns (index, ε) or None."""
    order = np.argsort(-np.abs(np.nan_to_num(grad)))
    for j in order:
        j = int(j)
        if j in exclude or not np.isfinite(grad[j]) or grad[j] == 0:
            continue
        eps = node_sign(float(grad[j]), alpha, alpha_node)
        if (eps > 0 and a[j] >= 1.0) or (eps < 0 and a[j] <= 0.0):
            continue
        return j, eps
    return None


#: Targets of Figs. 3.8 / 3.9 (not printed in the thesis; docs/bio_control.md).
FIG_3_8_TARGETS = {"alpha": 0.0, "tau_des": 0.2, "k_des": 0.1}


def node_control_runs(*, dt: float = 5e-3, duration: float = 6.0
                      ) -> tuple[ControlRun, ControlRun]:
    """Figs. 3.8 (node controller off) and 3.9 (on): Table 3.2 "Node occurrence", Table 3.3
    gains, α = 0 (the node), torque PI from t = 1, stiffness PI (and node control) from t = 2."""
    setup = four_muscle_node()
    tg = FIG_3_8_TARGETS
    gp = TABLE_3_3
    lin = LinearisedJoint(setup)
    T, K, tp, kp = lin.static_coefficients(np.array([tg["alpha"]]))
    T, K, tp, kp = T[0], K[0], float(tp[0]), float(kp[0])
    runs = []
    for fig, with_node in (("Fig. 3.8", False), ("Fig. 3.9", True)):
        n = int(round(duration / dt))
        z = np.zeros(3)   # ∫e_τ, ∫e_k, ∫|e_k|
        u = np.zeros((1, 3))
        sel: tuple[int, int] | None = None
        rec_t, rec_tau, rec_k, rec_a, rec_node, rec_an = [], [], [], [], [], []
        a = np.zeros(4)
        worst = 0.0
        for i in range(n + 1):
            t = i * dt
            on_t = t >= 1.0
            on_k = t >= 2.0
            node_on = with_node and on_k
            if node_on:
                alpha_node = node_position(setup, a)
                if sel is None or not np.isfinite(alpha_node):
                    sel = select_node_muscle(node_gradient(setup, np.maximum(a, 1e-12)), a,
                                             tg["alpha"], alpha_node)
                else:
                    j, _ = sel
                    eps = node_sign(float(node_gradient(setup, a)[j]), tg["alpha"], alpha_node)
                    if (eps > 0 and a[j] >= 1.0) or (eps < 0 and a[j] <= 0.0):
                        sel = select_node_muscle(node_gradient(setup, a), a, tg["alpha"],
                                                 alpha_node, exclude=(j,))
                    else:
                        sel = (j, eps)

            def dist(uu, sel=sel, node_on=node_on):
                if not (node_on and sel is not None):
                    return distribute_dedicated(uu[:, 0], uu[:, 1])
                j, eps = sel
                ak = np.clip(uu[:, 1], 0.0, 1.0)
                raw = [ak, ak, np.maximum(-uu[:, 0], 0.0), np.maximum(uu[:, 0], 0.0)]
                raw[j] = raw[j] + eps * uu[:, 2]
                return np.clip(np.stack(raw, axis=-1), 0.0, 1.0)

            def controller(uu, dist=dist, on_t=on_t, on_k=on_k, node_on=node_on, z=z):
                a_ = dist(uu)
                e_t = tg["tau_des"] - (a_ @ T + tp)
                e_k = tg["k_des"] - (a_ @ K + kp)
                ut = on_t * (gp["c_p_tau"] * e_t + gp["c_i_tau"] * z[0])
                uk = on_k * (gp["c_p_k"] * e_k + gp["c_i_k"] * z[1])
                un = node_on * (gp["c_p_n"] * np.abs(e_k) + gp["c_i_n"] * z[2])
                return np.stack([ut, uk, un], axis=-1)

            u, res = newton_solve(controller, u)
            worst = max(worst, res)
            a = dist(u)[0]
            tau = float(a @ T + tp)
            kk = float(a @ K + kp)
            z = z + dt * np.array([on_t * (tg["tau_des"] - tau), on_k * (tg["k_des"] - kk),
                                   node_on * abs(tg["k_des"] - kk)])
            rec_t.append(t)
            rec_tau.append(tau)
            rec_k.append(kk)
            rec_a.append(a.copy())
            rec_node.append(node_position(setup, a) if np.any(a > 0) else math.nan)
            rec_an.append(float(u[0, 2]) * (sel[1] if (node_on and sel) else 0.0))
        if worst > 1e-6:
            raise SolverError(f"{fig}: algebraic loop not solved (residual {worst:.3g})")
        t = np.array(rec_t)
        A = np.array(rec_a)
        k_arr, tau_arr = np.array(rec_k), np.array(rec_tau)
        err_k = abs(k_arr[-1] - tg["k_des"]) / tg["k_des"]
        err_t = abs(tau_arr[-1] - tg["tau_des"]) / tg["tau_des"]
        node_final = float(rec_node[-1])
        final = {"torque": tau_arr[-1], "stiffness": k_arr[-1], "activations": A[-1].tolist(),
                 "stiffness_error_rel": err_k, "torque_error_rel": err_t,
                 "node_position": node_final,
                 "node_muscle": None if sel is None else int(sel[0]) + 1}
        if with_node:
            claims = (
                Claim("Fig. 3.9: with the node controller the stiffness target is reached "
                      "(relative error)", err_k, 0.05, "<"),
                Claim("Fig. 3.9: the torque target is reached (relative error)", err_t, 0.05,
                      "<"),
                Claim("Fig. 3.9: the node is shifted away from the joint (|α_node - α|, rad)",
                      abs(node_final - tg["alpha"]), 0.01, ">"),
                Claim("Fig. 3.9: the torque controller compensates the node offset on a3 by "
                      "increasing a4 (a4 at 6 s - a4 before 2 s)",
                      float(A[-1, 3] - A[int(round(2.0 / dt)) - 1, 3]), 0.1, ">"),
            )
        else:
            claims = (
                Claim("Fig. 3.8: without node control the stiffness target is missed "
                      "(relative error)", err_k, 0.5, ">"),
                Claim("Fig. 3.8: a1 and a2 are driven to saturation (min(a1, a2))",
                      float(min(A[-1, 0], A[-1, 1])), 0.999, ">"),
                Claim("Fig. 3.8: the torque target is reached (relative error)", err_t, 0.05,
                      "<"),
            )
        series = _series(t, tau_arr, k_arr, A) + (
            Series.of("node_position", "rad", t, np.array(rec_node)),
            Series.of("a_node", "1", t, np.array(rec_an)))
        runs.append(ControlRun(figure=fig, description="four muscles, node at alpha = 0, node "
                               f"controller {'on' if with_node else 'off'}", targets=dict(tg),
                               final=final, series=series, claims=claims,
                               integrator=Integrator("forward Euler on the controller "
                                                     "integrators, algebraic loop by Newton",
                                                     dt)))
    return tuple(runs)


# --- strategies on the optimal setup --------------------------------------------------------------

STRATEGIES = {
    "basic": ("dedicated", "none", TABLE_3_6["basic"]),
    "overflow": ("overflow", "none", TABLE_3_6["overflow"]),
    "inverse_open_loop": ("overflow", "open_loop", TABLE_3_6["inverse"]),
    "inverse_closed_loop": ("overflow", "closed_loop", TABLE_3_6["inverse"]),
}
FIG_3_13_PANELS = {"optimal": "a1-d1", "basic": "a2-d2", "overflow": "a3-d3",
                   "inverse_open_loop": "a4-d4", "inverse_closed_loop": "a5-d5"}


@dataclass(frozen=True)
class StrategySurfaces:
    """Fig. 3.13: achieved max/min stiffness per (angle, torque bin) for each strategy, NaN
    where the torque target was missed by more than half a bin."""

    angles: np.ndarray
    torque_centres: np.ndarray
    optimal_max: np.ndarray
    optimal_min: np.ndarray
    surfaces: dict
    peaks: dict
    coverage: dict
    claims: tuple[Claim, ...]
    integrator: Integrator
    figure: str = "Fig. 3.13"

    def to_dict(self) -> dict[str, Any]:
        def grid(v):
            return [[None if not np.isfinite(x) else float(x) for x in row] for row in v]
        return {"figure": self.figure, "panels": FIG_3_13_PANELS,
                "angles": self.angles.tolist(), "torque_centres": self.torque_centres.tolist(),
                "optimal": {"s_max": grid(self.optimal_max), "s_min": grid(self.optimal_min)},
                "strategies": {k: {"s_max": grid(v[0]), "s_min": grid(v[1])}
                               for k, v in self.surfaces.items()},
                "peak_max_stiffness": plain(self.peaks),
                "thesis_peak_max_stiffness": {"optimal": 0.8, "basic": 0.68},
                "coverage_of_optimal_bins": plain(self.coverage),
                "claims": [c.to_dict() for c in self.claims],
                "integrator": self.integrator.to_dict()}


def strategy_surfaces(*, n_angles: int = 13, torque_limit: float = 1.0, duration: float = 10.0,
                      dt: float = 0.01) -> StrategySurfaces:
    """Fig. 3.13 over region 1 (``n_angles`` angles in [-π/2, π/2]) and the torque bins of
    width 0.1 within ±``torque_limit`` (the dash-dotted working range): every reachable optimal
    (S_max, S_min) with the bin centre as τ_des is a step target, run for ``duration``."""
    setup = optimal_setup()
    angles = np.linspace(-math.pi / 2, math.pi / 2, n_angles)
    edges_all = torque_edges()
    opt = exact_surfaces(TABLE_3_5, angles, edges_all)
    centres_all = 0.5 * (edges_all[1:] + edges_all[:-1])
    keep = np.abs(centres_all) < torque_limit
    centres = centres_all[keep]
    smax = np.where(opt.reachable, opt.s_max, np.nan)[:, keep]
    smin = np.where(opt.reachable, opt.s_min, np.nan)[:, keep]
    A, C = np.meshgrid(angles, centres, indexing="ij")
    surfaces, peaks, coverage = {}, {"optimal": float(np.nanmax(smax))}, {}
    ok_opt = np.isfinite(smax)
    for name, (dist, ff, gains) in STRATEGIES.items():
        g = PIGainsTS(*gains)
        res = []
        for target in (smax, smin):
            m = np.isfinite(target)
            out = simulate_clamped(setup, A[m], C[m], target[m], gains=g, distribution=dist,
                                   duration=duration, dt=dt, feedforward=ff)
            ach = np.full(target.shape, np.nan)
            good = np.abs(out["tau"] - C[m]) <= 0.05
            ach[m] = np.where(good, out["k"], np.nan)
            res.append(ach)
        surfaces[name] = tuple(res)
        peaks[name] = float(np.nanmax(res[0])) if np.any(np.isfinite(res[0])) else math.nan
        coverage[name] = float(np.isfinite(res[0])[ok_opt].mean())
    claims = (
        Claim("Fig. 3.13(a1): the optimal max stiffness peaks near 0.8 (|peak - 0.8|)",
              abs(peaks["optimal"] - 0.8), 0.02, "<"),
        Claim("Fig. 3.13(a2): the basic controller's max stiffness peaks below the optimal "
              "(peak basic / optimal; thesis 0.68/0.8 = 0.85)",
              peaks["basic"] / peaks["optimal"], 1.0, "<"),
        Claim("Fig. 3.13(a2): the basic controller's peak is near the thesis's 0.68 "
              "(|peak - 0.68|)", abs(peaks["basic"] - 0.68), 0.05, "<"),
        Claim("Fig. 3.13(a2): the basic controller misses torque bins that the optimal setup "
              "reaches (coverage of the optimal bins)", coverage["basic"], 1.0, "<"),
        Claim("Fig. 3.13(a3): overflow covers more of the working range than basic (coverage "
              "overflow - basic)", coverage["overflow"] - coverage["basic"], 0.0, ">"),
        Claim("Fig. 3.13(a5): closed loop with inverse model and overflow is close to optimal "
              "(peak / optimal)", peaks["inverse_closed_loop"] / peaks["optimal"], 0.95, ">"),
    )
    return StrategySurfaces(angles=angles, torque_centres=centres, optimal_max=smax,
                            optimal_min=smin, surfaces=surfaces, peaks=peaks, coverage=coverage,
                            claims=claims,
                            integrator=Integrator("forward Euler on the controller integrators, "
                                                  "algebraic loop by Newton", dt))


def response_time_comparison(*, dt: float = 5e-3, duration: float = 6.0) -> ControlRun:
    """Fig. 3.17: τ_des = 0.5, K_des = 0.8 at α = 0, overflow against inverse model + overflow
    (closed loop), Table 3.6 gains. Rise time = first time within 10 % of the final value."""
    setup = optimal_setup()
    out = {}
    for name in ("overflow", "inverse_closed_loop"):
        dist, ff, gains = STRATEGIES[name]
        out[name] = simulate_clamped(setup, 0.0, 0.5, 0.8, gains=PIGainsTS(*gains),
                                     distribution=dist, duration=duration, dt=dt,
                                     feedforward=ff, record=True)["series"]

    def rise(t, y):
        yf = y[-1]
        idx = np.flatnonzero(np.abs(y - yf) <= 0.1 * abs(yf))
        return float(t[idx[0]])

    t = out["overflow"]["t"]
    k_o, k_i = out["overflow"]["k"][:, 0], out["inverse_closed_loop"]["k"][:, 0]
    tau_o, tau_i = out["overflow"]["tau"][:, 0], out["inverse_closed_loop"]["tau"][:, 0]
    r_o, r_i = rise(t, k_o), rise(t, k_i)
    final = {"stiffness_rise_time_overflow_s": r_o, "stiffness_rise_time_inverse_s": r_i,
             "torque_rise_time_overflow_s": rise(t, tau_o),
             "torque_rise_time_inverse_s": rise(t, tau_i),
             "final_stiffness_overflow": float(k_o[-1]),
             "final_stiffness_inverse": float(k_i[-1]),
             "final_torque_overflow": float(tau_o[-1]), "final_torque_inverse": float(tau_i[-1])}
    claims = (
        Claim("Fig. 3.17: the inverse model makes the stiffness response faster (rise-time "
              "ratio inverse/overflow)", r_i / r_o, 1.0, "<"),
        Claim("Fig. 3.17: K_des = 0.8 is not reached by either strategy (max final K)",
              max(k_o[-1], k_i[-1]), 0.8, "<"),
        Claim("Fig. 3.17: the torque target 0.5 is reached by both (max relative error)",
              max(abs(tau_o[-1] - 0.5), abs(tau_i[-1] - 0.5)) / 0.5, 0.05, "<"),
    )
    series = (Series.of("stiffness_overflow", "1", t, k_o),
              Series.of("stiffness_inverse", "1", t, k_i),
              Series.of("torque_overflow", "1", t, tau_o),
              Series.of("torque_inverse", "1", t, tau_i))
    return ControlRun(figure="Fig. 3.17", description="response time at alpha = 0",
                      targets={"alpha": 0.0, "tau_des": 0.5, "k_des": 0.8}, final=final,
                      series=series, claims=claims,
                      integrator=Integrator("forward Euler on the controller integrators, "
                                            "algebraic loop by Newton", dt))


@dataclass(frozen=True)
class TorqueStiffnessStudy:
    """Chapter 3's controllers: Figs. 3.2, 3.3, 3.8, 3.9, 3.13 and 3.17."""

    runs: tuple[ControlRun, ...]
    surfaces: StrategySurfaces
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"runs": [r.to_dict() for r in self.runs], "surfaces": self.surfaces.to_dict()}


def torque_stiffness_study(*, surface_angles: int = 13) -> TorqueStiffnessStudy:
    runs = two_muscle_runs() + node_control_runs() + (response_time_comparison(),)
    return TorqueStiffnessStudy(runs=runs, surfaces=strategy_surfaces(n_angles=surface_angles))


__all__ = ["TABLE_3_1", "TABLE_3_3", "TABLE_3_6", "TABLE_3_2", "newton_solve",
           "distribute_pair", "distribute_dedicated", "distribute_overflow", "inverse_model",
           "simulate_clamped", "two_muscle_runs", "node_position", "node_gradient",
           "node_sign", "select_node_muscle", "node_control_runs", "strategy_surfaces",
           "response_time_comparison", "torque_stiffness_study", "optimal_setup",
           "four_muscle_node", "two_muscle_no_node", "two_muscle_node", "ControlRun",
           "StrategySurfaces", "TorqueStiffnessStudy", "PIGainsTS"]
