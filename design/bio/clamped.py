"""The clamped pulley joint of thesis Sections 3.2 and 3.4: its setups, the algebraic loop, the
activation distributions, the inverse model, the batched simulation and the run record.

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

Figures: :mod:`design.bio.torque_stiffness` (Figs. 3.2, 3.3, 3.8, 3.9) and
:mod:`design.bio.strategies` (Figs. 3.13, 3.17) build on this module.

May import: numpy, :mod:`design.bio.common`, :mod:`design.bio.fastmuscle`,
:mod:`design.muscle`, :class:`design.drive.plant.PIGains`, :mod:`sysid.errors`, :mod:`sysid.serial`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from design.bio.common import Claim, Integrator, Series
from design.bio.fastmuscle import LinearisedJoint
from design.drive.plant import PIGains
from design.muscle.model import MuscleSet, four_muscle_setup, two_muscle_setup
from design.muscle.optimal import TABLE_3_5
from sysid.errors import SolverError
from sysid.serial import Record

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

def newton_solve(fun: Callable[..., np.ndarray], u0: np.ndarray, *,
                 tol: float = 1e-10, max_iter: int = 40, h: float = 1e-7,
                 groups: np.ndarray | None = None, stacked: bool = False,
                 subset: bool = False, reuse: dict | None = None
                 ) -> tuple[np.ndarray, float | np.ndarray]:
    """Solve ``u = fun(u)`` for a batch (rows) of m unknowns by Newton's method on
    ``G(u) = u - fun(u)`` with a forward-difference Jacobian; returns (u, max |G|).

    ``groups`` (an index per row, 0..n-1, non-decreasing: each group's rows contiguous, none
    empty): the rows are n independent batches solved side by side (``fun`` acts row by row);
    each group stops when its own max |G| is below ``tol``, so its rows get exactly the
    iterations a call with that group alone would give them (the same numbers). The
    residual is then one per group.

    ``stacked``: ``fun`` also takes the m perturbed copies of the batch stacked (``m·nb`` rows,
    copy j in rows ``j·nb`` to ``(j+1)·nb``), so each Jacobian costs one call instead of m.
    ``subset``: ``fun(uu, rows)`` evaluates only the batch rows ``rows`` (an index array, or
    None for all; stacked copies of those rows); once a group is solved its rows are no longer
    evaluated. Both give the same numbers (``fun`` acts row by row).

    ``reuse``: a dict the caller keeps across the calls of one batch (the same rows, as the
    time steps of a clamped run; stored under ``"jac"``): first one Newton step with the
    Jacobian each row last had in an earlier call, kept by the groups whose max |G| is then
    below ``tol``; the other groups go back to ``u0`` and iterate as without ``reuse`` (the
    same numbers). The loops here are piecewise linear, so the Jacobian is constant on a
    segment and a step's answer is mostly on the previous step's segment. A kept answer is a
    root to ``tol`` like the fresh Jacobian's, and differs from it in the last digits
    (docs/benchmarks.md, "bio4")."""
    u = np.array(u0, dtype=float)
    nb, m = u.shape
    grp = np.zeros(nb, dtype=int) if groups is None else np.asarray(groups)
    starts = np.flatnonzero(np.concatenate(([True], grp[1:] != grp[:-1])))
    ng = starts.size
    res = np.full(ng, np.inf)
    todo = np.ones(ng, dtype=bool)
    g = np.empty_like(u)
    rows = None   # the rows still iterating (None: all)

    def f(uu, rows):
        return fun(uu, rows) if subset else fun(uu)

    def residual() -> np.ndarray:
        """G at the rows iterating (the others keep theirs); the max |G| per group."""
        nonlocal g
        ur = u if rows is None else u[rows]
        if rows is None:
            g = ur - f(ur, rows)
        else:
            g[rows] = ur - f(ur, rows)
        return _group_max(_row_max_abs(g), starts)

    def advance(step: np.ndarray, ur: np.ndarray) -> None:
        """``u -= step`` at the rows iterating (the groups already solved keep their u)."""
        nonlocal u
        if rows is not None:
            u[rows] = ur - step
        elif todo.all():
            u = u - step
        else:
            keep = todo[grp]
            u[keep] = u[keep] - step[keep]

    lagged = None if reuse is None else reuse.get("jac")
    if lagged is not None:   # one step with the previous call's Jacobian, kept where it solves
        res_now = residual()
        res = np.where(todo, res_now, res)
        todo &= ~(res_now < tol)
        if not todo.any():
            return u, _residual(res, groups)
        if subset and not todo.all():
            rows = np.flatnonzero(todo[grp])
        ur, gr = (u, g) if rows is None else (u[rows], g[rows])
        start = u.copy()
        advance(_newton_step(lagged if rows is None else lagged[rows], gr,
                             grp if rows is None else grp[rows], todo), ur)
        res_try = residual()
        ok = todo & (res_try < tol)
        res = np.where(ok, res_try, res)
        todo &= ~ok
        if not todo.any():
            return u, _residual(res, groups)
        # the groups it made worse start again from u0, as without ``reuse``; the others
        # iterate on from where it took them
        back = (todo & ~(res_try < res_now))[grp]
        u[back] = start[back]
        if subset:
            rows = np.flatnonzero(todo[grp])
    for it in range(max_iter):
        res_now = residual()
        res = np.where(todo, res_now, res)
        todo &= ~(res_now < tol)
        if not todo.any():
            return u, _residual(res, groups)
        if subset and not todo.all():   # from now on only the groups still iterating
            rows = np.flatnonzero(todo[grp])
        ur, gr = (u, g) if rows is None else (u[rows], g[rows])
        jac = _difference_jacobian(f, ur, gr, rows, h=h, stacked=stacked)
        if reuse is not None:
            if rows is None:
                reuse["jac"] = jac
            else:   # the rows solved earlier keep the Jacobian they last had; rows without
                # one yet get NaN, so that their group's reused step fails and starts again
                full = reuse.get("jac")
                full = np.full((nb, m, m), np.nan) if full is None else full.copy()
                full[rows] = jac
                reuse["jac"] = full
        step = _newton_step(jac, gr, grp if rows is None else grp[rows], todo)
        if it >= max_iter // 2:
            step = 0.5 * step
        advance(step, ur)
    res = np.where(todo, residual(), res)
    return u, _residual(res, groups)


def _difference_jacobian(f, ur: np.ndarray, gr: np.ndarray, rows, *, h: float,
                         stacked: bool) -> np.ndarray:
    """Forward-difference Jacobian of ``G(u) = u - f(u)`` at the rows ``ur`` (``gr = G(ur)``);
    with ``stacked`` the m perturbed copies in one call of ``f``."""
    nr, m = ur.shape
    eye = np.eye(m)
    jac = np.empty((nr, m, m))
    if stacked:
        du = np.concatenate([ur + h * eye[j] for j in range(m)])
        fd = (du - f(du, rows)).reshape(m, nr, m)
        for j in range(m):
            jac[:, :, j] = (fd[j] - gr) / h
    else:
        for j in range(m):
            du = ur + h * eye[j]
            jac[:, :, j] = ((du - f(du, rows)) - gr) / h
    return jac


def _row_max_abs(g: np.ndarray) -> np.ndarray:
    """``np.max(np.abs(g), axis=1)`` (the same numbers: max is exact), for two columns in one
    ufunc call instead of a reduction."""
    if g.shape[1] == 2:
        return np.maximum(np.abs(g[:, 0]), np.abs(g[:, 1]))
    return np.max(np.abs(g), axis=1)


def _group_max(v: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Max of ``v`` per group of contiguous rows beginning at ``starts``."""
    return np.maximum.reduceat(v, starts) if starts.size > 1 else np.max(v, keepdims=True)


def _residual(res: np.ndarray, groups) -> float | np.ndarray:
    return float(res[0]) if groups is None else res


def _newton_step(jac: np.ndarray, g: np.ndarray, grp: np.ndarray, todo: np.ndarray
                 ) -> np.ndarray:
    """``jac^-1 g`` row by row; a group with a singular Jacobian steps by ``g`` itself."""
    if jac.shape[1] == 2:
        step = _solve_2x2(jac, g)
        if step is not None:
            return step
    try:
        return np.linalg.solve(jac, g[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        step = g.copy()
        for k in np.flatnonzero(todo):
            rows = grp == k
            try:
                step[rows] = np.linalg.solve(jac[rows], g[rows][:, :, None])[:, :, 0]
            except np.linalg.LinAlgError:
                pass
        return step


def _solve_2x2(jac: np.ndarray, g: np.ndarray) -> np.ndarray | None:
    """``jac^-1 g`` for a stack of 2x2 systems by Gaussian elimination with partial pivoting,
    in the operations of LAPACK's getrf/getrs (the multiplier by the pivot's reciprocal, the
    back substitution by division), so the same numbers as ``np.linalg.solve`` to round-off
    (bit for bit with this project's OpenBLAS); a tenth of its time, which is a per-matrix
    call. None when a pivot is zero (singular: the caller's LAPACK path decides)."""
    a00, a01, a10, a11 = jac[:, 0, 0], jac[:, 0, 1], jac[:, 1, 0], jac[:, 1, 1]
    b0, b1 = g[:, 0], g[:, 1]
    swap = np.abs(a10) > np.abs(a00)          # the first of equal magnitudes is the pivot
    p00, p01 = np.where(swap, a10, a00), np.where(swap, a11, a01)
    p10, p11 = np.where(swap, a00, a10), np.where(swap, a01, a11)
    q0, q1 = np.where(swap, b1, b0), np.where(swap, b0, b1)
    with np.errstate(all="ignore"):
        lo = p10 * (1.0 / p00)
        u11 = p11 - lo * p01
        x1 = (q1 - lo * q0) / u11
        x0 = (q0 - p01 * x1) / p00
    if not (np.all(p00 != 0.0) and np.all(u11 != 0.0)):
        return None
    return _columns(x0, x1)


# --- activation distributions ------------------------------------------------------------------

def _clip(a):
    """sat_[0,1]: ``min(max(a, 0), 1)``, what ``np.clip`` computes, in two ufunc calls (its
    Python wrapper was a tenth of the Chapter 3 study's time)."""
    return np.minimum(np.maximum(a, 0.0), 1.0)


def _columns(*cols) -> np.ndarray:
    """``np.stack(cols, axis=-1)`` for 1-D arrays of one length, without its checks."""
    out = np.empty(cols[0].shape + (len(cols),))
    for j, c in enumerate(cols):
        out[..., j] = c
    return out


def distribute_pair(u_tau, u_k):
    """Two muscles (Fig. 3.1): a_i = sat(a_k + reciprocal part), M2 for u_τ > 0."""
    return _clip(_columns(u_k + np.maximum(-u_tau, 0.0), u_k + np.maximum(u_tau, 0.0)))


def distribute_dedicated(u_tau, u_k):
    """Four muscles, dedicated pairs (Fig. 3.6 without node control): M1 = M2 = sat(u_k),
    M3 = sat(-u_τ)_+, M4 = sat(u_τ)_+."""
    return _clip(_columns(u_k, u_k, np.maximum(-u_tau, 0.0), np.maximum(u_tau, 0.0)))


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
    return _clip(_columns(a1, a2, a3, a4))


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
class TorqueStiffnessGains:
    """The two PI loops of the clamped joint, ``C(s) = k + i/s`` each (:class:`PIGains`): the
    torque loop (``c_p,τ``, ``c_i,τ``) and the stiffness loop (``c_p,k``, ``c_i,k``); P-only when
    ``i`` is 0 (Tables 3.1, 3.3, 3.6)."""

    torque: PIGains
    stiffness: PIGains

    @classmethod
    def of(cls, c_p_tau: float, c_i_tau: float, c_p_k: float, c_i_k: float
           ) -> TorqueStiffnessGains:
        """From the thesis's table layout ``(c_p,τ, c_i,τ, c_p,k, c_i,k)``."""
        return cls(torque=PIGains(c_p_tau, c_i_tau), stiffness=PIGains(c_p_k, c_i_k))


@dataclass(frozen=True)
class ClampedCase:
    """One batch of clamped runs of :func:`simulate_clamped_cases`: a setup, the targets
    (broadcast to one run per element), the gains, the distribution ("pair", "dedicated" or
    "overflow") and the feed-forward ("none", "open_loop": inverse model only, no feedback,
    "closed_loop": inverse model + PI). ``dt``, ``duration`` and ``record``: this case's own
    step, length and recording (None: the call's), so that the runs of several figures share
    one time loop (Figs. 3.13 and 3.17)."""

    setup: MuscleSet
    alpha: Any
    tau_des: Any
    k_des: Any
    gains: TorqueStiffnessGains
    distribution: str
    feedforward: str = "none"
    dt: float | None = None
    duration: float | None = None
    record: bool | None = None


def _rows(mask: np.ndarray) -> slice | np.ndarray:
    """The rows of ``mask`` as a slice when they are contiguous (no gather/scatter copies)."""
    idx = np.flatnonzero(mask)
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


_DISTRIBUTIONS = {"pair": distribute_pair, "dedicated": distribute_dedicated,
                  "overflow": distribute_overflow}


def simulate_clamped(setup: MuscleSet, alpha, tau_des, k_des, *, gains: TorqueStiffnessGains,
                     distribution: str, duration: float, dt: float,
                     t_torque_on: float = 0.0, t_stiffness_on: float = 0.0,
                     feedforward: str = "none", record: bool = False,
                     integrator_limit: float = INTEGRATOR_LIMIT, reuse_jacobian: bool = True
                     ) -> dict[str, Any]:
    """Batch of clamped runs (one per element of the broadcast ``alpha``, ``tau_des``,
    ``k_des``); :class:`ClampedCase` for ``distribution`` and ``feedforward``.
    Returns final torque/stiffness/activations and, with ``record``, the time series."""
    case = ClampedCase(setup, alpha, tau_des, k_des, gains, distribution, feedforward)
    return simulate_clamped_cases([case], duration=duration, dt=dt, t_torque_on=t_torque_on,
                                  t_stiffness_on=t_stiffness_on, record=record,
                                  integrator_limit=integrator_limit,
                                  reuse_jacobian=reuse_jacobian)[0]


def simulate_clamped_cases(cases: list[ClampedCase], *, duration: float, dt: float,
                           t_torque_on: float = 0.0, t_stiffness_on: float = 0.0,
                           record: bool = False, integrator_limit: float = INTEGRATOR_LIMIT,
                           reuse_jacobian: bool = True) -> list[dict[str, Any]]:
    """Several :class:`ClampedCase` s (setups with the same number of muscles) stepped as one
    batch: one Python loop over the time steps for all of them, the algebraic loop solved per
    case (:func:`newton_solve` with ``groups``), so that each case's numbers are those of its
    own :func:`simulate_clamped` call. A case with its own ``dt``/``duration`` runs its own
    steps (time ``i·dt`` at step i) and leaves the batch after its last one.
    ``reuse_jacobian``: each step's Newton starts with the Jacobian the previous step ended
    with (:func:`newton_solve`'s ``reuse``; False: a fresh difference at every step, the same
    answers to the solver's tolerance). Returns one result per case, in order."""
    per = []
    for c in cases:
        al, td, kd = (np.atleast_1d(v).astype(float) for v in
                      np.broadcast_arrays(c.alpha, c.tau_des, c.k_des))
        per.append((al, td, kd))
    sizes = [p[0].size for p in per]
    dts = [float(dt if c.dt is None else c.dt) for c in cases]
    steps = [int(round((duration if c.duration is None else c.duration) / d))
             for c, d in zip(cases, dts, strict=True)]
    recording = [record if c.record is None else c.record for c in cases]
    # an open-loop case has no feedback: its commands are the feed-forward (the PI part enters
    # multiplied by 0, i.e. as ±0), so from the first step on its activations, torque,
    # stiffness and residual are those of every later step bit for bit; with both loops on from
    # t = 0 and no series asked, its first step is its result
    if t_torque_on <= 0.0 and t_stiffness_on <= 0.0:
        steps = [0 if c.feedforward == "open_loop" and not r else n
                 for c, r, n in zip(cases, recording, steps, strict=True)]
    one_dt = len(set(dts)) == 1

    def cat(fn):
        return np.concatenate([fn(c, *p) for c, p in zip(cases, per, strict=True)])

    coef = [LinearisedJoint(c.setup).static_coefficients(p[0])
            for c, p in zip(cases, per, strict=True)]

    def ff(c, al, td, kd):
        if c.feedforward != "none":
            return np.stack(inverse_model(c.setup, al, td, kd))
        return np.zeros((2, al.size))

    ak_ff, at_ff = np.concatenate([ff(c, *p) for c, p in zip(cases, per, strict=True)],
                                  axis=1)
    gtk, gti, gkk, gki = (np.repeat([getattr(getattr(c.gains, loop), part) for c in cases],
                                    sizes).astype(float)
                          for loop, part in (("torque", "k"), ("torque", "i"),
                                             ("stiffness", "k"), ("stiffness", "i")))
    with np.errstate(divide="ignore"):
        lim_t, lim_k = integrator_limit / gti, integrator_limit / gki
    T, K, tp, kp = (np.concatenate([cf[j] for cf in coef]) for j in range(4))
    nm = T.shape[1]
    # the per-row arrays of the batch; a case's rows leave it after its last step
    P = {"tau_des": cat(lambda c, al, td, kd: td), "k_des": cat(lambda c, al, td, kd: kd),
         "T": T, "K": K, "tp": tp, "kp": kp, "at_ff": at_ff, "ak_ff": ak_ff,
         "fb": np.repeat([0.0 if c.feedforward == "open_loop" else 1.0 for c in cases], sizes),
         "gtk": gtk, "gti": gti, "gkk": gkk, "gki": gki, "lim_t": lim_t, "lim_k": lim_k,
         "dt": np.repeat(dts, sizes), "z_t": np.zeros(sum(sizes)),
         "z_k": np.zeros(sum(sizes)), "u": np.zeros((sum(sizes), 2))}
    live = list(range(len(cases)))   # the cases in the batch, in order
    worst = np.zeros(len(cases))
    rec = [{"t": [], "tau": [], "k": [], "a": []} if r else None for r in recording]
    outs: list[dict[str, Any] | None] = [None] * len(cases)
    first = 0   # the first step of the batch as it is now
    reuse: dict | None = {} if reuse_jacobian else None   # Newton's last Jacobian per row
    while live:
        n_seg = min(steps[c] for c in live)   # the batch as it is up to this step
        lsz = [sizes[c] for c in live]
        grp = np.repeat(np.arange(len(live)), lsz)
        bounds = np.cumsum([0] + lsz)
        sl = [slice(int(bounds[j]), int(bounds[j + 1])) for j in range(len(live))]
        dists = [_DISTRIBUTIONS[cases[c].distribution] for c in live]
        kinds = sorted(set(dists), key=dists.index)
        is_kind = [np.repeat([d is kind for d in dists], lsz) for kind in kinds]

        def distribution(rows_of, kinds=kinds):
            def of_rows(ut, uk):
                if len(kinds) == 1:
                    return kinds[0](ut, uk)
                a_ = np.empty((ut.size, nm))
                for kind, rows in zip(kinds, rows_of, strict=True):   # each on its own rows
                    a_[rows] = kind(ut[rows], uk[rows])
                return a_
            return of_rows

        dist = distribution([_rows(mk) for mk in is_kind])
        (tau_des, k_des, T, K, tp, kp, at_ff, ak_ff, fb, gtk, gti, gkk, gki, lim_t, lim_k,
         dt_rows, z_t, z_k, u) = P.values()
        step_dt = dts[live[0]] if one_dt else dt_rows
        nb = tau_des.size
        base = (T, K, tp, kp, tau_des, k_des, at_ff, ak_ff, fb, gtk, gkk)
        views: dict[bytes, tuple] = {}   # per set of rows Newton still iterates: their parameters

        def view(rows, base=base, is_kind=is_kind, distribution=distribution, views=views):
            key = b"" if rows is None else rows.tobytes()
            if key not in views:
                one = base if rows is None else tuple(v[rows] for v in base)
                kind_rows = [mk if rows is None else mk[rows] for mk in is_kind]
                views[key] = (one, tuple(np.concatenate([v, v]) for v in one),
                              distribution([_rows(mk) for mk in kind_rows]),
                              distribution([_rows(np.concatenate([mk, mk]))
                                            for mk in kind_rows]))
            return views[key]

        # the controller's last evaluation of every row (not of Newton's perturbed copies):
        # once Newton is done it holds the activations, torque and stiffness of its answer
        u_at, a_at, tau_at, k_at = (np.full((nb, 2), np.nan), np.empty((nb, nm)),
                                    np.empty(nb), np.empty(nb))
        # the previous step's answer with its activations, torque and stiffness: Newton's first
        # evaluation of a step is at that answer (only the integral parts have changed)
        prev = None
        for i in range(first, n_seg + 1):
            ts = [i * dts[c] for c in live]
            on_t = _gate([1.0 if t >= t_torque_on else 0.0 for t in ts], lsz)
            on_k = _gate([1.0 if t >= t_stiffness_on else 0.0 for t in ts], lsz)
            # the integral parts are constant over the step (the same products every evaluation)
            izt, izk = gti * z_t, gki * z_k

            def controller(uu, rows, on_t=on_t, on_k=on_k, izt=izt, izk=izk, view=view,
                           u_at=u_at, a_at=a_at, tau_at=tau_at, k_at=k_at, prev=prev):
                one, two, dist1, dist2 = view(rows)
                it_, ik_ = (izt, izk) if rows is None else (izt[rows], izk[rows])
                gt_, gk_ = (g if isinstance(g, float) or rows is None else g[rows]
                            for g in (on_t, on_k))
                single = uu.shape[0] == one[0].shape[0]
                if not single:   # Newton's two perturbed copies, stacked
                    it_, ik_ = np.concatenate([it_, it_]), np.concatenate([ik_, ik_])
                    gt_, gk_ = (g if isinstance(g, float) else np.concatenate([g, g])
                                for g in (gt_, gk_))
                T_, K_, tp_, kp_, td_, kd_, atf, akf, fb_, gtk_, gkk_ = one if single else two
                if (rows is None and single and prev is not None
                        and np.array_equal(uu, prev[0])):
                    a_, tau_, k_ = prev[1:]   # what the lines below give, bit for bit
                else:
                    a_ = (dist1 if single else dist2)(uu[:, 0], uu[:, 1])
                    tau_ = np.einsum("bi,bi->b", T_, a_) + tp_
                    k_ = np.einsum("bi,bi->b", K_, a_) + kp_
                if single:
                    sel = slice(None) if rows is None else rows
                    u_at[sel], a_at[sel], tau_at[sel], k_at[sel] = uu, a_, tau_, k_
                ut = atf + fb_ * (gtk_ * (td_ - tau_) + it_)
                uk = akf + fb_ * (gkk_ * (kd_ - k_) + ik_)
                return _columns(_gated(gt_, ut), _gated(gk_, uk))

            u, res = newton_solve(controller, u, groups=grp, stacked=True, subset=True,
                                  reuse=reuse)
            worst[live] = np.maximum(worst[live], res)
            if np.array_equal(u_at, u):   # every row's last evaluation was at Newton's answer
                a, tau, kk = a_at.copy(), tau_at.copy(), k_at.copy()
            else:
                a = dist(u[:, 0], u[:, 1])
                tau = np.einsum("bi,bi->b", T, a) + tp
                kk = np.einsum("bi,bi->b", K, a) + kp
            prev = (u, a, tau, kk)
            for j, c in enumerate(live):
                if rec[c] is not None:
                    for key, v in (("t", ts[j]), ("tau", tau[sl[j]]), ("k", kk[sl[j]]),
                                   ("a", a[sl[j]])):
                        rec[c][key].append(v)
            z_t = z_t + _gated(on_t, tau_des - tau) * step_dt
            z_k = z_k + _gated(on_k, k_des - kk) * step_dt
            z_t = np.where(gti > 0, np.clip(z_t, -lim_t, lim_t), z_t)
            z_k = np.where(gki > 0, np.clip(z_k, -lim_k, lim_k), z_k)
        first = n_seg + 1
        P.update(z_t=z_t, z_k=z_k, u=u)
        for j, c in enumerate(live):
            if steps[c] == n_seg:
                outs[c] = {"tau": tau[sl[j]], "k": kk[sl[j]], "a": a[sl[j]]}
        keep = np.repeat([steps[c] > n_seg for c in live], lsz)
        P = {key: v[keep] for key, v in P.items()}
        if reuse and "jac" in reuse:   # the rows of the cases that stay keep theirs
            reuse["jac"] = reuse["jac"][keep]
        live = [c for c in live if steps[c] > n_seg]
    if np.max(worst) > 1e-6:
        raise SolverError(f"algebraic loop not solved (max residual {np.max(worst):.3g}); "
                          "reduce dt or check the gains")
    for c, out in enumerate(outs):
        out["residual"] = float(worst[c])
        if rec[c] is not None:
            out["series"] = {"t": np.array(rec[c]["t"]),
                             **{key: np.array(rec[c][key]) for key in ("tau", "k", "a")}}
    return outs


def _gate(on: list[float], sizes: list[int]) -> float | np.ndarray:
    """A loop's on/off factor per case (1.0: on, 0.0: off) as one number when the cases
    agree, else per row."""
    return on[0] if len(set(on)) == 1 else np.repeat(on, sizes)


def _gated(on: float | np.ndarray, x: np.ndarray) -> np.ndarray:
    """``on * x``; 1.0 * x is x: the multiplication only where a loop is still off."""
    return x if isinstance(on, float) and on == 1.0 else on * x


# --- the run record ---------------------------------------------------------------------------

#: Final values of a run: numbers, a node muscle index (None: none chosen) or activations.
Final = dict[str, int | float | tuple[float, ...] | None]


@dataclass(frozen=True)
class ControlRun(Record):
    """One clamped-joint figure: series, final values and claims."""

    figure: str
    description: str
    targets: dict[str, float]
    final: Final
    series: tuple[Series, ...]
    claims: tuple[Claim, ...]
    integrator: Integrator


def euler_newton(dt: float) -> Integrator:
    """The integrator of every clamped-joint run."""
    return Integrator("forward Euler on the controller integrators, algebraic loop by Newton",
                      dt)


def run_series(t, tau, k, a, names=None):
    out = [Series.of("torque", "1", t, tau), Series.of("stiffness", "1", t, k)]
    for i in range(a.shape[1]):
        out.append(Series.of(names[i] if names else f"a{i + 1}", "1", t, a[:, i]))
    return tuple(out)


