"""The four-muscle optimal setup NLP (thesis Section 3.3, Tables 3.4 and 3.5, fig. 3.11).

:func:`solve_optimal_setup` is the casadi/IPOPT NLP over the 12 parameters *and* the max/min
activation patterns of every (angle, torque bin), multi-started, with a grid and an eps
continuation; the objective E and the exact surfaces it is judged by are in
:mod:`design.muscle.surfaces`; see docs/muscles.md for the formulation and smoothing.

May import: casadi, numpy, :mod:`design.muscle.ops`, :mod:`design.muscle.surfaces`,
:mod:`sysid.errors`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from design.muscle.ops import CA, smooth_pos
from design.muscle.surfaces import (
    LOWER,
    SIDES,
    START_TABLE_3_4,
    TABLE_3_5,
    UPPER,
    SetupParams,
    exact_objectives,
    exact_surfaces,
    muscle_tables,
    region_angles,
    torque_edges,
)
from sysid.errors import SolverError, WorkbenchError
from sysid.serial import Record

# --- the NLP -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class StartResult(Record):
    """One IPOPT solve: its origin, smoothing, status, iterations, time and objectives."""

    label: str
    status: str
    success: bool
    iterations: int
    solve_time_s: float
    nlp_objective: float
    exact_objective: float
    params: SetupParams
    smoothing: float = 0.01


@dataclass(frozen=True)
class NLPIterate:
    """A primal-dual point of :class:`OptimalSetupNLP` (what a warm start needs)."""

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    n_act: int

    @property
    def params(self) -> np.ndarray:
        return LOWER + (UPPER - LOWER) * np.clip(self.x[:12], 0.0, 1.0)

    @property
    def activations(self) -> np.ndarray:
        """The max- and min-stiffness patterns (``2 n_act`` values in [0, 1])."""
        return self.x[12:12 + 2 * self.n_act]


@dataclass(frozen=True)
class Screening(Record):
    """The seeded draws of :func:`screen_starts`: how many, the best and median exact E, the
    exact E of each named extra start (Tables 3.4, 3.5) and the time taken."""

    n_screen: int
    n_best: int
    best: float | None
    median: float | None
    exact_objective: dict[str, float]
    time_s: float


@dataclass(frozen=True)
class OptimalSetup(Record):
    """Result of :func:`solve_optimal_setup` (best exact objective over every solve)."""

    params: SetupParams
    objective: float
    nlp_objective: float
    status: str
    iterations: int
    solve_time_s: float
    smoothing: float
    n_angles: int
    n_bins: int
    starts: tuple[StartResult, ...] = field(default_factory=tuple)
    best_start: str = ""
    smoothing_study: tuple[StartResult, ...] = field(default_factory=tuple)
    unreachable_penalty: float = 0.0
    continuation: tuple[StartResult, ...] = field(default_factory=tuple)
    screening: Screening | None = None
    coarse: tuple[StartResult, ...] = field(default_factory=tuple)
    coarse_angles: int = 0
    build_time_s: float = 0.0
    total_time_s: float = 0.0


def _pos_upper(z, eps):
    """Smooth upper bound of max(0, z): (z + sqrt(z^2 + eps^2)) / 2."""
    return 0.5 * (z + ca.sqrt(z * z + eps * eps))


def _step(z, eps):
    """Smooth step 0 -> 1 around z = 0 of width ~eps (derivative of smooth_pos)."""
    return 0.5 * (1.0 + z / ca.sqrt(z * z + eps * eps))


#: IPOPT options of the warm solver (primal and multipliers given, small barrier parameter).
WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4,
                "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
                "ipopt.warm_start_slack_bound_push": 1e-6}
#: Number of lifted per-angle quantities: t (4), k (4), tau_p, K_p, tau_max, tau_min.
N_LIFTED = 12


class OptimalSetupNLP:
    """casadi/IPOPT formulation of Section 3.3 (built once, solved from several starts).

    Smoothing with one parameter ``eps`` (:func:`design.muscle.ops.smooth_pos`):
    the quadratic curve ``max(0, 1 - u^2)``, the passive ``max(0, ΔL)^2``, the clip of S to [0, 1],
    the reachability of each bin and the bin bounds clamped to the reachable torque range.

    *Lifting*: the per-angle muscle quantities of eqs. (3.4)/(3.5) at full activation — torques
    ``t`` and stiffnesses ``k`` of the four muscles, the passive torque and stiffness, and the
    reachable torque range — are 12 auxiliary variables per angle, tied to the parameters by
    equality constraints. Every (angle, bin) cell then depends on its angle's 12 quantities and
    its own 8 activations only, so the Hessian of the Lagrangian is sparse and cheap (about 1 ms
    per evaluation for 7 angles against 7 ms when each cell re-evaluates the model from the
    parameters) and building the solver takes a fraction of a second.

    Tolerances: the reported objective is the *exact* E of the returned parameters (not the
    smoothed NLP objective, which differs from it by about 1 at eps = 0.01), so IPOPT stops when
    its objective changes by less than ``acceptable_obj_change_tol`` (relative; 1e-4 of E ≈ 100
    is 0.01) with the KKT error below ``acceptable_tol``, or at ``tol``.
    """

    def __init__(self, angles, edges, *, eps: float = 0.01, max_iter: int = 400,
                 tol: float = 1e-3, acceptable_tol: float = 0.1, acceptable_iter: int = 5,
                 acceptable_obj_change_tol: float = 1e-4, hessian: str = "exact",
                 mu_strategy: str = "monotone", mu_init: float = 0.1,
                 ipopt_options: dict | None = None):
        t_build = time.perf_counter()
        self.angles = np.asarray(angles, dtype=float)
        self.edges = np.asarray(edges, dtype=float)
        self.eps = float(eps)
        nj, nb = len(self.angles), len(self.edges) - 1
        self.nj, self.nb = nj, nb
        n_cells = nj * nb
        self.n_act = 4 * n_cells

        # decision variables: scaled parameters, patterns per cell, lifted per-angle quantities
        z = ca.SX.sym("z", 12)
        a_hi = ca.SX.sym("a_max", 4, n_cells)         # maximal-stiffness patterns
        a_lo = ca.SX.sym("a_min", 4, n_cells)         # minimal-stiffness patterns
        q_all = ca.SX.sym("q", N_LIFTED, nj)          # lifted muscle quantities per angle
        par = ca.SX.sym("par", 2)                     # eps, unreachable-bin penalty
        eps_s, upen = par[0], par[1]
        sides = ca.DM(SIDES)
        p = ca.DM(LOWER) + ca.DM(UPPER - LOWER) * z   # parameters scaled to [0, 1]
        loff, w, kp = p[0:4], p[4:8], p[8:12]
        lo_row = ca.DM(self.edges[:-1]).T
        hi_row = ca.DM(self.edges[1:]).T

        obj = 0
        g_cells, g_lift, q_model = [], [], []
        for j, alpha in enumerate(self.angles):
            # model of angle j (smoothed quadratic curve, eqs. 3.4, 3.5; passive eq. 2.10)
            dl = sides * float(alpha) + loff
            u = dl / w
            t = -sides * smooth_pos(1.0 - u * u, eps_s, CA)     # full-activation torques
            k = _step(1.0 - u * u, eps_s) * (-2.0 * u / w)       # their stiffness (= -dt/dalpha)
            pos = smooth_pos(dl, eps_s, CA)
            tp = ca.sum1(-sides * kp * pos * pos)
            kpas = ca.sum1(2.0 * kp * pos * _step(dl, eps_s))
            tau_max = tp + ca.sum1(smooth_pos(t, eps_s, CA))   # <= true max torque
            tau_min = tp - ca.sum1(smooth_pos(-t, eps_s, CA))  # >= true min torque
            q_j = ca.vertcat(t, k, tp, kpas, tau_max, tau_min)
            q_model.append(q_j)
            qv = q_all[:, j]
            g_lift.append(qv - q_j)
            t, k, tp, kpas, tau_max, tau_min = qv[0:4], qv[4:8], qv[8], qv[9], qv[10], qv[11]
            # the 40 cells of angle j
            ah = a_hi[:, j * nb:(j + 1) * nb]
            al = a_lo[:, j * nb:(j + 1) * nb]
            # bin bounds clamped to the reachable range (unreachable bins stay feasible)
            lo_c = tau_max - _pos_upper(tau_max - lo_row, eps_s)   # <= min(lo, tau_max)
            hi_c = tau_min + _pos_upper(hi_row - tau_min, eps_s)   # >= max(hi, tau_min)
            reach = _step(tau_max - lo_row, eps_s) * _step(hi_row - tau_min, eps_s)
            tau_h = t.T @ ah + tp
            tau_l = t.T @ al + tp
            s_hi = k.T @ ah + kpas
            s_lo = k.T @ al + kpas
            clip_hi = smooth_pos(s_hi, eps_s, CA) - smooth_pos(s_hi - 1.0, eps_s, CA)
            clip_lo = smooth_pos(s_lo, eps_s, CA) - smooth_pos(s_lo - 1.0, eps_s, CA)
            # objective: E with unreachable bins charged upen
            obj += ca.sum2(reach * ((1.0 - clip_hi) + clip_lo) + (1.0 - reach) * upen)
            # constraints: both patterns' torques inside their (clamped) bin
            g_cells.append(ca.vertcat(tau_h - lo_c, hi_c - tau_h, tau_l - lo_c, hi_c - tau_l))

        xvar = ca.vertcat(z, ca.vec(a_hi), ca.vec(a_lo), ca.vec(q_all))
        g = ca.vertcat(ca.vec(ca.horzcat(*g_cells)), *g_lift)
        n_ineq = 4 * n_cells
        self.lbg = np.zeros(n_ineq + N_LIFTED * nj)
        self.ubg = np.concatenate([np.full(n_ineq, np.inf), np.zeros(N_LIFTED * nj)])
        n_box = 12 + 2 * self.n_act
        self.lbx = np.concatenate([np.zeros(n_box), np.full(N_LIFTED * nj, -np.inf)])
        self.ubx = np.concatenate([np.ones(n_box), np.full(N_LIFTED * nj, np.inf)])
        self._lifted = ca.Function("lifted", [z, eps_s], [ca.horzcat(*q_model)])
        self._nlp = {"x": xvar, "p": par, "f": obj, "g": g}
        self._opts = {"ipopt.print_level": 0, "print_time": False,
                      "ipopt.max_iter": int(max_iter), "ipopt.tol": tol,
                      "ipopt.acceptable_tol": acceptable_tol,
                      "ipopt.acceptable_iter": int(acceptable_iter),
                      "ipopt.acceptable_obj_change_tol": acceptable_obj_change_tol,
                      "ipopt.sb": "yes", "ipopt.mu_strategy": mu_strategy,
                      "ipopt.mu_init": mu_init, "ipopt.hessian_approximation": hessian,
                      **{f"ipopt.{k}": v for k, v in (ipopt_options or {}).items()}}
        self.solver = ca.nlpsol("optimal_setup", "ipopt", self._nlp, self._opts)
        self._warm_solver = None
        self.build_time_s = time.perf_counter() - t_build

    @property
    def warm_solver(self):
        """The same NLP with IPOPT's warm-start options (built on first use)."""
        if self._warm_solver is None:
            t0 = time.perf_counter()
            # the derivatives of the cold solver serve again (building them is most of the cost)
            derivs = {"hess_lag": "nlp_hess_l", "jac_g": "nlp_jac_g", "grad_f": "nlp_grad_f"}
            reuse = {opt: self.solver.get_function(name) for opt, name in derivs.items()}
            self._warm_solver = ca.nlpsol("optimal_setup_warm", "ipopt", self._nlp,
                                          {**self._opts, **WARM_OPTIONS, **reuse})
            self.build_time_s += time.perf_counter() - t0
        return self._warm_solver

    def lifted_quantities(self, x_params, *, eps: float | None = None) -> np.ndarray:
        """The lifted variables of setup ``x_params`` at smoothing ``eps``, (angles x 12): columns
        t (4), k (4), passive torque, passive stiffness, tau_max, tau_min."""
        zp = (np.asarray(x_params, float) - LOWER) / (UPPER - LOWER)
        return np.asarray(self._lifted(zp, self.eps if eps is None else float(eps))).T

    def _with_lifted(self, x_box: np.ndarray, eps: float) -> np.ndarray:
        """Append the lifted quantities consistent with the scaled parameters ``x_box[:12]``."""
        q = np.asarray(self._lifted(x_box[:12], eps)).T.ravel()
        return np.concatenate([x_box[:12 + 2 * self.n_act], q])

    def initial_guess(self, x_params, *, eps: float | None = None) -> np.ndarray:
        """Scaled parameters, the exact LP activation patterns of those parameters and the lifted
        quantities of the smoothed model."""
        zp = (np.asarray(x_params, float) - LOWER) / (UPPER - LOWER)
        s = exact_surfaces(x_params, self.angles, self.edges, patterns=True)
        a_hi = s.a_max.reshape(self.nj * self.nb, 4).T
        a_lo = s.a_min.reshape(self.nj * self.nb, 4).T
        # unreachable bins: the pattern that comes closest (max or min torque corner)
        t, _k, _tp, _kp = muscle_tables(x_params, self.angles)
        for j in range(self.nj):
            for b in range(self.nb):
                if not s.reachable[j, b]:
                    col = j * self.nb + b
                    up = self.edges[b] > 0
                    corner = (t[j] > 0) if up else (t[j] < 0)
                    a_hi[:, col] = a_lo[:, col] = corner.astype(float)
        x_box = np.concatenate([zp, a_hi.T.ravel(), a_lo.T.ravel()])
        return self._with_lifted(x_box, self.eps if eps is None else float(eps))

    def _run(self, solver, *, label, eps, unreachable_penalty, **kw):
        t0 = time.perf_counter()
        try:
            sol = solver(p=[eps, unreachable_penalty], lbx=self.lbx, ubx=self.ubx,
                         lbg=self.lbg, ubg=self.ubg, **kw)
        except RuntimeError as exc:
            raise SolverError(f"IPOPT failed on the Section 3.3 NLP ({label}): {exc}") from None
        elapsed = time.perf_counter() - t0
        stats = solver.stats()
        it = NLPIterate(x=np.asarray(sol["x"]).ravel(), lam_x=np.asarray(sol["lam_x"]).ravel(),
                        lam_g=np.asarray(sol["lam_g"]).ravel(), n_act=self.n_act)
        params = it.params
        exact = exact_surfaces(params, self.angles, self.edges).objective_with(
            unreachable_penalty)
        res = StartResult(label=label, status=str(stats.get("return_status", "")),
                          success=bool(stats.get("success", False)),
                          iterations=int(stats.get("iter_count", -1)),
                          solve_time_s=float(elapsed), nlp_objective=float(sol["f"]),
                          exact_objective=float(exact), params=SetupParams.of(params),
                          smoothing=float(eps))
        return res, it

    def solve(self, x_params, *, label: str = "", eps: float | None = None,
              x0: np.ndarray | None = None, unreachable_penalty: float = 0.0
              ) -> tuple[StartResult, NLPIterate]:
        """Cold solve from parameters ``x_params`` (activations from their exact LP patterns) or
        from a full primal vector ``x0``; ``eps`` overrides the smoothing parameter."""
        eps = self.eps if eps is None else float(eps)
        if x0 is None:
            x0 = self.initial_guess(x_params, eps=eps)
        return self._run(self.solver, label=label, eps=eps,
                         unreachable_penalty=unreachable_penalty, x0=x0)

    def solve_warm(self, start: NLPIterate, *, eps: float, label: str = "",
                   unreachable_penalty: float = 0.0) -> tuple[StartResult, NLPIterate]:
        """Warm solve at smoothing ``eps`` from a previous primal-dual point (IPOPT
        ``warm_start_init_point``, barrier parameter 1e-4); the lifted quantities are
        recomputed for the new ``eps`` so that the start is feasible."""
        x0 = self._with_lifted(start.x, float(eps))
        return self._run(self.warm_solver, label=label, eps=float(eps),
                         unreachable_penalty=unreachable_penalty, x0=x0,
                         lam_x0=start.lam_x, lam_g0=start.lam_g)


ACCEPTABLE = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
#: statuses whose point is used (a run that hit max_iter still holds a feasible setup).
USABLE = ACCEPTABLE | {"Maximum_Iterations_Exceeded"}


def screen_starts(angles, edges, *, n_screen: int, n_best: int, seed: int = 0,
                  unreachable_penalty: float = 0.0, extra=()) -> tuple[list, Screening]:
    """The ``n_best`` lowest-exact-E setups of ``n_screen`` seeded uniform draws inside Table
    3.4's bounds (batched, 0.25 ms each), and each ``(label, params)`` of ``extra`` with its
    exact E (for the report). Returns ``[(label, params, E), ...]`` best first and a summary."""
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    out, best, median = [], None, None
    if n_best > 0:
        cand = LOWER + (UPPER - LOWER) * rng.uniform(size=(max(n_screen, n_best), 12))
        e = exact_objectives(cand, angles, edges, unreachable_penalty=unreachable_penalty)
        order = np.argsort(e, kind="stable")
        out = [(f"screened_{i}", cand[i], float(e[i])) for i in order[:n_best]]
        best, median = float(e[order[0]]), float(np.median(e))
    extra_e = {label: float(exact_surfaces(x, angles, edges).objective_with(unreachable_penalty))
               for label, x in extra}
    return out, Screening(n_screen=int(n_screen) if n_best > 0 else 0, n_best=int(n_best),
                          best=best, median=median, exact_objective=extra_e,
                          time_s=time.perf_counter() - t0)


def solve_optimal_setup(*, n_angles: int = 7, eps: float = 0.01, n_random: int = 2,
                        n_screen: int = 400, seed: int = 0, include_table_3_5_start: bool = True,
                        include_table_3_4_start: bool = False,
                        max_iter: int = 400, coarse_angles: int = 0, refine_best: int = 2,
                        coarse_max_iter: int = 150,
                        continuation=(), smoothing_study=(),
                        unreachable_penalty: float = 0.0, progress=None) -> OptimalSetup:
    """Multi-start NLP of Section 3.3; the best *exact* objective over every solve wins.

    1. *Starts*: the ``n_random`` best of ``n_screen`` seeded uniform draws inside Table 3.4's
       bounds, screened by their exact E (:func:`screen_starts`), Table 3.5 itself
       (``include_table_3_5_start``) and, optionally, Table 3.4's starting values
       (``include_table_3_4_start``; off by default: with every muscle alike it is the worst
       start, exact E 278 on 7 angles against 166 for the best screened draw, and its solve ends
       at max_iter with E ≈ 160-220 — its E is reported in ``screening`` either way).
       With 2 <= ``coarse_angles`` < ``n_angles`` every start is first solved on that many
       angles (cold, at ``eps``; 4 angles are a subset of 7), the coarse answers are ranked by
       their exact E on the ``n_angles`` grid and the ``refine_best`` best are solved cold on the
       full grid (a grid continuation: from the coarse answers the full solves reach better
       optima, 105.5-107.4 over seeds 0-3 against 105.75-111.4 directly, in half the
       iterations). The coarse solves stop earlier (``coarse_max_iter``, tol 1e-2). Without
       it every start is solved on the full grid.
    2. *Continuation*: from the best full-grid solve's primal-dual point, each eps of
       ``continuation`` in turn, warm-started from the previous one (e.g. 0.003, 0.001: the
       smoothed model moves towards the exact one and E drops by 0.3-2).
    3. *Smoothing study*: each eps of ``smoothing_study``, warm from the best full-grid solve, to
       show how the answer depends on eps.
    ``unreachable_penalty`` > 0 charges every unreachable bin (a variant of E that does not
    reward shrinking the torque range).
    """
    t_total = time.perf_counter()
    angles = region_angles(n_angles)
    edges = torque_edges()
    nlp = OptimalSetupNLP(angles, edges, eps=eps, max_iter=max_iter)
    coarse_build = 0.0
    if progress:
        progress(f"muscle NLP: built in {nlp.build_time_s:.2f} s; screening {n_screen} setups")
    screened, screening = screen_starts(angles, edges, n_screen=n_screen, n_best=n_random,
                                        seed=seed, unreachable_penalty=unreachable_penalty,
                                        extra=(("table_3_4_start", START_TABLE_3_4),
                                               ("table_3_5", TABLE_3_5)))
    starts = [("table_3_4_start", START_TABLE_3_4)] if include_table_3_4_start else []
    starts += [(label, x) for label, x, _e in screened]
    if include_table_3_5_start:
        starts.append(("table_3_5", TABLE_3_5))
    if not starts:
        raise WorkbenchError("solve_optimal_setup needs at least one start")
    coarse_results = []
    if not 2 <= coarse_angles < n_angles:
        coarse_angles = 0                  # no coarser grid than the full one: skipped
    if coarse_angles:
        # the coarse answers are only starts: E to 0.1 % (tol 1e-2, objective change 1e-3)
        # and at most coarse_max_iter iterations (a start still wandering by then rarely wins)
        coarse = OptimalSetupNLP(region_angles(coarse_angles), edges, eps=eps,
                                 max_iter=min(max_iter, coarse_max_iter), tol=1e-2,
                                 acceptable_obj_change_tol=1e-3)
        coarse_build = coarse.build_time_s
        for label, x0 in starts:
            if progress:
                progress(f"muscle NLP: start {label} on {coarse_angles} angles")
            res, _ = coarse.solve(x0, label=f"{label} ({coarse_angles} angles)",
                                  unreachable_penalty=unreachable_penalty)
            if res.status not in USABLE:
                continue
            # exact E on the full grid, so that coarse answers compare with the full solves
            fine = exact_surfaces(res.params.vector, angles, edges).objective_with(
                unreachable_penalty)
            coarse_results.append((replace(res, exact_objective=float(fine)), label))
        if not coarse_results:
            raise SolverError("no start of the coarse Section 3.3 NLP converged")
        ranked = sorted(coarse_results, key=lambda r: r[0].exact_objective)[:max(1, refine_best)]
        starts = [(f"{label} via {coarse_angles} angles", r.params.vector)
                  for r, label in ranked]
    results, iterates = [], []
    for label, x0 in starts:
        if progress:
            progress(f"muscle NLP: start {label}")
        res, it = nlp.solve(x0, label=label, unreachable_penalty=unreachable_penalty)
        results.append(res)
        iterates.append(it)
    ok = [i for i, r in enumerate(results) if r.status in USABLE]
    if not ok:
        raise SolverError("no start of the Section 3.3 NLP converged: "
                          + ", ".join(f"{r.label}: {r.status}" for r in results))
    i_best = min(ok, key=lambda i: results[i].exact_objective)
    best, it_best = results[i_best], iterates[i_best]
    # continuation: smaller eps, each warm from the previous
    cont, it_c = [], it_best
    for e in continuation:
        if progress:
            progress(f"muscle NLP: continuation eps = {e:g}")
        res, it = nlp.solve_warm(it_c, eps=e, label=f"continuation eps={float(e)!r}",
                                 unreachable_penalty=unreachable_penalty)
        cont.append(res)
        if res.status in USABLE:
            it_c = it
    study = []
    for e in smoothing_study:
        if progress:
            progress(f"muscle NLP: smoothing eps = {e:g}")
        res, _ = nlp.solve_warm(it_best, eps=e, label=f"eps={float(e)!r}",
                                unreachable_penalty=unreachable_penalty)
        study.append(res)
    # the answer is the best exact objective over every full-grid solve
    final = min([best, *[r for r in (*cont, *study) if r.status in USABLE]],
                key=lambda r: r.exact_objective)
    return OptimalSetup(params=final.params, objective=final.exact_objective,
                        nlp_objective=final.nlp_objective, status=final.status,
                        iterations=final.iterations, solve_time_s=final.solve_time_s,
                        smoothing=final.smoothing, n_angles=n_angles, n_bins=len(edges) - 1,
                        starts=tuple(results), best_start=best.label,
                        smoothing_study=tuple(study), unreachable_penalty=unreachable_penalty,
                        continuation=tuple(cont), screening=screening,
                        coarse=tuple(r for r, _label in coarse_results),
                        coarse_angles=int(coarse_angles),
                        build_time_s=nlp.build_time_s + coarse_build,
                        total_time_s=time.perf_counter() - t_total)
