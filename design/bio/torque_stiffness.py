"""Concurrent torque/stiffness control with P/PI loops and the node controller on the clamped
joint (thesis Sections 3.2.2, 3.2.3; Figs. 3.2, 3.3, 3.8, 3.9), and the whole Chapter 3 study.

The clamped joint, its algebraic loop and the activation distributions are in
:mod:`design.bio.clamped`; the strategies on the optimal setup (Figs. 3.13, 3.17) in
:mod:`design.bio.strategies`. Node controller (Section 3.2.3; choices in docs/bio_control.md,
"Chapter 3"): ``a_n = (c_p,n |e_k| + c_i,n ∫|e_k|) ε_node,j`` added to the muscle j with the
largest ``|∂α_node,1/∂a_j|`` (eq. 3.3 of eq. 3.1), the second best when j is saturated in the
desired direction; the selection is latched when the node controller starts and changed only on
saturation; at α = α_node (the tie of the ε rule) ε = +1.

May import: numpy, :mod:`design.bio.common`, :mod:`design.bio.clamped`,
:mod:`design.bio.strategies`, :mod:`design.bio.fastmuscle`, :mod:`design.muscle`,
:mod:`sysid.errors`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from design.bio.clamped import (
    TABLE_3_1,
    TABLE_3_3,
    ClampedCase,
    ControlRun,
    TorqueStiffnessGains,
    _clip,
    _columns,
    distribute_dedicated,
    euler_newton,
    four_muscle_node,
    newton_solve,
    run_series,
    simulate_clamped_cases,
    two_muscle_no_node,
    two_muscle_node,
)
from design.bio.common import Claim, Series
from design.bio.fastmuscle import LinearisedJoint
from design.bio.strategies import StrategySurfaces, strategy_studies
from design.muscle.model import MuscleSet
from sysid.errors import SolverError
from sysid.serial import Record

#: Targets of Figs. 3.2 / 3.3 (not printed in the thesis; docs/bio_control.md).
FIG_3_2_TARGETS = {"alpha": 0.05, "tau_des": 0.2, "k_des": 1.5}


def two_muscle_runs(*, dt: float = 5e-3, duration: float = 6.0, reuse_jacobian: bool = True
                    ) -> tuple[ControlRun, ControlRun]:
    """Figs. 3.2 (no node) and 3.3 (node at α = 0.05): P torque control (c_τ = 30) from t = 1,
    P stiffness control (c_k = 5) from t = 3 (Table 3.1). ``reuse_jacobian``: as
    :func:`~design.bio.clamped.simulate_clamped_cases`."""
    g = TorqueStiffnessGains.of(TABLE_3_1["c_tau"], 0.0, TABLE_3_1["c_k"], 0.0)
    tg = FIG_3_2_TARGETS
    runs = []
    figs = (("Fig. 3.2", two_muscle_no_node(), "no node"),
            ("Fig. 3.3", two_muscle_node(), "node at alpha = 0.05"))
    outs = simulate_clamped_cases(
        [ClampedCase(setup, tg["alpha"], tg["tau_des"], tg["k_des"], g, "pair")
         for _, setup, _ in figs], duration=duration, dt=dt, t_torque_on=1.0,
        t_stiffness_on=3.0, record=True, reuse_jacobian=reuse_jacobian)
    for (fig, _, label), out in zip(figs, outs, strict=True):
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
                               targets=dict(tg), final=final, series=run_series(t, tau, k, a),
                               claims=claims,
                               integrator=euler_newton(dt)))
    return tuple(runs)



# --- node controller (Section 3.2.3, Figs. 3.8, 3.9) -------------------------------------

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


def _dot_rows(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``a @ v`` for each row of ``a`` on its own: the terms summed left to right, the order of
    a one-row product (a two-row matmul, or einsum, sums in another order); one ufunc per
    term instead of one product per row."""
    out = a[:, 0] * v[0]
    for j in range(1, a.shape[1]):
        out = out + a[:, j] * v[j]
    return out


#: Targets of Figs. 3.8 / 3.9 (not printed in the thesis; docs/bio_control.md).
FIG_3_8_TARGETS = {"alpha": 0.0, "tau_des": 0.2, "k_des": 0.1}


def node_control_runs(*, dt: float = 5e-3, duration: float = 6.0, reuse_jacobian: bool = True
                      ) -> tuple[ControlRun, ControlRun]:
    """Figs. 3.8 (node controller off) and 3.9 (on): Table 3.2 "Node occurrence", Table 3.3
    gains, α = 0 (the node), torque PI from t = 1, stiffness PI (and node control) from t = 2.
    ``reuse_jacobian``: each step's Newton starts with the previous step's last Jacobian
    (:func:`~design.bio.clamped.newton_solve`'s ``reuse``)."""
    setup = four_muscle_node()
    tg = FIG_3_8_TARGETS
    gp = TABLE_3_3
    lin = LinearisedJoint(setup)
    T, K, tp, kp = lin.static_coefficients(np.array([tg["alpha"]]))
    T, K, tp, kp = T[0], K[0], float(tp[0]), float(kp[0])
    # both figures stepped side by side: row 0 Fig. 3.8 (node controller off), row 1 Fig. 3.9;
    # the algebraic loop is solved per row (newton_solve's groups: each keeps its own iterations)
    figs = (("Fig. 3.8", False), ("Fig. 3.9", True))
    n = int(round(duration / dt))
    z = np.zeros((2, 3))   # per row: ∫e_τ, ∫e_k, ∫|e_k|
    u = np.zeros((2, 3))
    sel: tuple[int, int] | None = None   # the node muscle of row 1
    recs = [([], [], [], [], [], []) for _ in figs]
    a = np.zeros((2, 4))
    worst = np.zeros(2)
    reuse: dict | None = {} if reuse_jacobian else None
    for i in range(n + 1):
        t = i * dt
        on_t = t >= 1.0
        on_k = t >= 2.0
        node_on = on_k   # row 1's node controller
        if node_on:
            alpha_node = node_position(setup, a[1])
            if sel is None or not np.isfinite(alpha_node):
                sel = select_node_muscle(node_gradient(setup, np.maximum(a[1], 1e-12)), a[1],
                                         tg["alpha"], alpha_node)
            else:
                j, _ = sel
                eps = node_sign(float(node_gradient(setup, a[1])[j]), tg["alpha"], alpha_node)
                if (eps > 0 and a[1, j] >= 1.0) or (eps < 0 and a[1, j] <= 0.0):
                    sel = select_node_muscle(node_gradient(setup, a[1]), a[1], tg["alpha"],
                                             alpha_node, exclude=(j,))
                else:
                    sel = (j, eps)
        node_rows = np.array([False, node_on])

        def dist(uu, sel=sel, node_on=node_on):
            out = distribute_dedicated(uu[:, 0], uu[:, 1])
            if node_on and sel is not None:
                j, eps = sel
                r = uu[1::2]   # row 1 (Fig. 3.9) of the batch and of each perturbed copy
                ak = _clip(r[:, 1])
                raw = [ak, ak, np.maximum(-r[:, 0], 0.0), np.maximum(r[:, 0], 0.0)]
                raw[j] = raw[j] + eps * r[:, 2]
                out[1::2] = _clip(_columns(*raw))
            return out

        def controller(uu, dist=dist, on_t=on_t, on_k=on_k, node_rows=node_rows, z=z):
            reps = uu.shape[0] // 2   # the batch, or Newton's three perturbed copies stacked
            z_ = z if reps == 1 else np.tile(z, (reps, 1))
            a_ = dist(uu)
            e_t = tg["tau_des"] - (_dot_rows(a_, T) + tp)
            e_k = tg["k_des"] - (_dot_rows(a_, K) + kp)
            ut = on_t * (gp["c_p_tau"] * e_t + gp["c_i_tau"] * z_[:, 0])
            uk = on_k * (gp["c_p_k"] * e_k + gp["c_i_k"] * z_[:, 1])
            un = np.tile(node_rows, reps) * (gp["c_p_n"] * np.abs(e_k) + gp["c_i_n"] * z_[:, 2])
            return _columns(ut, uk, un)

        u, res = newton_solve(controller, u, groups=np.arange(2), stacked=True, reuse=reuse)
        worst = np.maximum(worst, res)
        a = dist(u)
        z = z.copy()
        tau_rows, k_rows = _dot_rows(a, T) + tp, _dot_rows(a, K) + kp
        for r, (rec_t, rec_tau, rec_k, rec_a, rec_node, rec_an) in enumerate(recs):
            tau = float(tau_rows[r])
            kk = float(k_rows[r])
            z[r] = z[r] + dt * np.array([on_t * (tg["tau_des"] - tau),
                                         on_k * (tg["k_des"] - kk),
                                         node_rows[r] * abs(tg["k_des"] - kk)])
            rec_t.append(t)
            rec_tau.append(tau)
            rec_k.append(kk)
            rec_a.append(a[r].copy())
            rec_node.append(node_position(setup, a[r]) if np.any(a[r] > 0) else math.nan)
            rec_an.append(float(u[r, 2]) * (sel[1] if (node_rows[r] and sel) else 0.0))
    runs = []
    for r, ((fig, with_node), (rec_t, rec_tau, rec_k, rec_a, rec_node, rec_an)) in enumerate(
            zip(figs, recs, strict=True)):
        sel_r = sel if with_node else None
        if worst[r] > 1e-6:
            raise SolverError(f"{fig}: algebraic loop not solved (residual {worst[r]:.3g})")
        t = np.array(rec_t)
        A = np.array(rec_a)
        k_arr, tau_arr = np.array(rec_k), np.array(rec_tau)
        err_k = abs(k_arr[-1] - tg["k_des"]) / tg["k_des"]
        err_t = abs(tau_arr[-1] - tg["tau_des"]) / tg["tau_des"]
        node_final = float(rec_node[-1])
        final = {"torque": float(tau_arr[-1]), "stiffness": float(k_arr[-1]),
                 "activations": tuple(float(v) for v in A[-1]),
                 "stiffness_error_rel": float(err_k), "torque_error_rel": float(err_t),
                 "node_position": node_final,
                 "node_muscle": None if sel_r is None else int(sel_r[0]) + 1}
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
        series = run_series(t, tau_arr, k_arr, A) + (
            Series.of("node_position", "rad", t, np.array(rec_node)),
            Series.of("a_node", "1", t, np.array(rec_an)))
        runs.append(ControlRun(figure=fig, description="four muscles, node at alpha = 0, node "
                               f"controller {'on' if with_node else 'off'}", targets=dict(tg),
                               final=final, series=series, claims=claims,
                               integrator=euler_newton(dt)))
    return tuple(runs)




@dataclass(frozen=True)
class TorqueStiffnessStudy(Record):
    """Chapter 3's controllers: Figs. 3.2, 3.3, 3.8, 3.9, 3.17 (``runs``) and 3.13."""

    runs: tuple[ControlRun, ...]
    surfaces: StrategySurfaces


def torque_stiffness_study(*, surface_angles: int = 13) -> TorqueStiffnessStudy:
    surfaces, rise = strategy_studies(n_angles=surface_angles)   # Figs. 3.13, 3.17
    runs = two_muscle_runs() + node_control_runs() + (rise,)
    return TorqueStiffnessStudy(runs=runs, surfaces=surfaces)




__all__ = ["FIG_3_2_TARGETS", "FIG_3_8_TARGETS", "TorqueStiffnessStudy", "node_control_runs",
           "node_gradient", "node_position", "node_sign", "select_node_muscle",
           "torque_stiffness_study", "two_muscle_runs"]
