"""The peers of ``bench/identify.py``: the same gray-box problem solved three other ways.

Every peer minimises the same criterion from the same start within the same bounds on ``ln λ``
of the free parameters, with the final noise weights of the project's fit given to it (an
advantage to the peer: the project finds them itself in a first pass), and reports its
progress as ``(time, λ)`` at every improvement of its own objective, so that the time to reach a
given cost is measured on the peer's own clock (:class:`Trace`). The costs are scored afterwards
with the project's criterion (:meth:`sysid.graybox.GrayboxFit.cost`) outside the peer's clock.

1. :func:`solve_ivp_fd` — ``scipy.integrate.solve_ivp`` (RK45, smoothed Coulomb friction) inside
   ``least_squares`` with a finite-difference Jacobian (the previous baseline).
2. :func:`zoh_fd` — ``least_squares`` around the project's own exact ZOH simulator
   (:class:`sysid.graybox.TwoMassSimulator` with the stick-slip rule) with a 2-point
   finite-difference Jacobian: what the exact sensitivities buy.
3. :func:`casadi_single_shooting` — the discrete-time map written in casadi: the ZOH matrix
   exponential symbolic in λ (scaling and squaring of a degree-12 Taylor series; the wheel's
   casadi has no ``expm`` plugin), one step ``x_{k+1} = Φ x_k + Γ_τ τ_k + Γ_f f_k`` with the
   stick-slip rule as ``if_else``, ``mapaccum`` over the record, residuals, and the exact
   Jacobian by forward-mode algorithmic differentiation; solved by Gauss-Newton
   (``least_squares`` TRF with that Jacobian, the same trust-region Gauss-Newton and stopping
   rule as the project's fit) — single shooting through the same map.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.integrate
import scipy.optimize

from sysid.twomass import _F_VS, drive_with

#: speed scale of the baseline's smoothed Coulomb friction tanh(ω/SMOOTH) (rad/s)
SMOOTH_RAD_S = 0.01
#: relative finite-difference step of the solve_ivp baseline: about the square root of the
#: integrator's relative tolerance (1e-6)
DIFF_STEP_IVP = 1e-3
#: the stopping rule of every Gauss-Newton peer: the project's final pass (sysid/graybox.py)
STOP = {"xtol": 1e-8, "ftol": 1e-7, "gtol": 1e-10}


#: the clock of every contestant: CPU time of this process (BLAS on one thread, so one core;
#: on a shared machine the wall clock measures the other jobs' load, the CPU time does not)
CLOCK = time.process_time


class Cap(Exception):
    """A peer ran out of its time cap."""


@dataclass
class Trace:
    """Improvements of a peer's own objective on its own clock, and the time cap."""

    cap_s: float
    t0: float = field(default_factory=CLOCK)
    points: list = field(default_factory=list)  # (seconds since t0, λ, own cost) per evaluation
    evaluations: int = 0

    def check(self) -> None:
        if CLOCK() - self.t0 > self.cap_s:
            raise Cap

    def offer(self, lam: np.ndarray, cost: float) -> None:
        """Record an evaluated λ (every one: the peer's own objective changes between passes,
        so each is scored with the common criterion afterwards)."""
        self.evaluations += 1
        self.points.append((CLOCK() - self.t0, np.array(lam), float(cost)))

    def time_to(self, score, target: float) -> float | None:
        """First time an evaluated λ scores at most ``target`` with ``score`` (the project's
        criterion; evaluated here, off the peer's clock), None if never."""
        seen: dict = {}
        for t, lam, _c in self.points:
            key = lam.tobytes()
            if key not in seen:
                seen[key] = score(lam)
            if seen[key] <= target:
                return t
        return None


@dataclass(frozen=True)
class Problem:
    """What every peer is given: the prepared record, held drive parts, free parameter indices,
    start, bounds (on ln λ_free), the first pass's weights (1/standard deviation of each
    measured output, as in the project's fit) and the final weights of the project's fit (used
    only with ``given_weights``)."""

    rec: object
    base: object
    free: list
    lam0: np.ndarray
    weights: dict
    relative_bounds: float
    given_weights: bool = False

    @property
    def start_weights(self) -> dict:
        return {o: 1.0 / float(np.std(self.rec.y[o])) for o in ("theta_m", "omega_m")}

    def full(self, z) -> np.ndarray:
        lam = self.lam0.copy()
        lam[self.free] = np.exp(z)
        return lam

    @property
    def z0(self) -> np.ndarray:
        return np.log(self.lam0[self.free])

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        r = self.relative_bounds
        return np.log(self.lam0[self.free] * (1 - r)), np.log(self.lam0[self.free] * (1 + r))

    def residuals(self, th: np.ndarray, weights: dict) -> np.ndarray:
        """Weighted residuals of a simulated motor position (the project's criterion: position
        increments over the windows, speed as the backward difference)."""
        rec = self.rec
        om = np.empty_like(th)
        om[1:] = np.diff(th) / rec.dt
        om[0] = rec.x0[1]
        y = rec.y
        e_th = (y["theta_m"] - y["theta_m"][rec.windows]) - (th - th[rec.windows])
        return np.concatenate([weights["theta_m"] * e_th, weights["omega_m"] * (y["omega_m"] - om)])


@dataclass(frozen=True)
class PeerResult:
    name: str
    settings: str
    time_s: float
    lam: np.ndarray
    converged: bool
    message: str
    trace: Trace
    evaluations: int
    setup_s: float = 0.0
    map_mismatch: float | None = None  # largest weighted-residual difference to the project's map


#: the project's stopping rule per pass (sysid/graybox.py): a loose first pass that only has to
#: find the noise scales, then the reported pass
STOP_PASS_1 = {"xtol": 1e-6, "ftol": 1e-4, "gtol": 1e-10}


def _two_pass(prob: Problem, make, trace: Trace, **kw):
    """The project's estimator with the peer's simulator and derivatives: pass 1 with the
    signal standard deviations as weights, re-weighting by the residual RMS of each output,
    pass 2 (or one pass with the project's final weights when ``prob.given_weights``).
    ``make(weights)`` returns the peer's ``(fun, jac)``. Returns (converged, message, λ)."""
    lb, ub = prob.bounds
    passes = ([(prob.weights, STOP)] if prob.given_weights
              else [(prob.start_weights, STOP_PASS_1), (None, STOP)])
    z, w, msg = prob.z0, None, ""
    n = prob.rec.tau.size
    try:
        for given, stop in passes:
            w = given or w
            fun, jac = make(w)
            sol = scipy.optimize.least_squares(fun, z, jac=jac, bounds=(lb, ub), method="trf",
                                               x_scale="jac", max_nfev=10_000, **stop, **kw)
            if sol.status <= 0:
                return False, sol.message, prob.full(sol.x)
            z, msg = sol.x, sol.message
            r = fun(z)
            w = {o: 1.0 / float(np.sqrt(np.mean((r[k * n:(k + 1) * n] / w[o]) ** 2)))
                 for k, o in enumerate(("theta_m", "omega_m"))}
        return True, msg, prob.full(z)
    except Cap:
        best = trace.points[-1][1] if trace.points else prob.lam0
        return False, f"stopped at the {trace.cap_s:g} s cap", best


def solve_ivp_fd(prob: Problem, cap_s: float) -> PeerResult:
    rec = prob.rec
    tau, dt = rec.tau, rec.dt
    n = tau.size
    t_grid = np.arange(n) * dt
    trace = Trace(cap_s)

    def simulate(lam):
        lin = drive_with(prob.base, lam).linear_plant(model="two_mass")
        A, B = lin.A, lin.B
        iw = lin.states.index("omega_m")
        F_vs = lam[_F_VS]

        def rhs(t, x):
            trace.check()
            k = min(int(t / dt), n - 1)
            return A @ x + B[:, 0] * tau[k] + B[:, 2] * (F_vs * np.tanh(x[iw] / SMOOTH_RAD_S))

        sol = scipy.integrate.solve_ivp(rhs, (0.0, t_grid[-1]), rec.x0, t_eval=t_grid,
                                        max_step=dt, rtol=1e-6, atol=1e-9)
        return sol.y[lin.states.index("theta_m")]

    def make(w):
        def fun(z):
            lam = prob.full(z)
            r = prob.residuals(simulate(lam), w)
            trace.offer(lam, float(np.mean(r ** 2)))
            return r
        return fun, "2-point"

    ok, msg, lam = _two_pass(prob, make, trace, diff_step=DIFF_STEP_IVP)
    return PeerResult("solve_ivp+fd", "solve_ivp RK45 rtol 1e-6 atol 1e-9 max_step dt, "
                      f"F_vs·tanh(ω/{SMOOTH_RAD_S}), least_squares TRF 2-point "
                      f"diff_step {DIFF_STEP_IVP:g}", CLOCK() - trace.t0, lam, ok,
                      msg, trace, trace.evaluations)


def zoh_fd(prob: Problem, fit, cap_s: float) -> PeerResult:
    """least_squares with the project's exact simulator (warm-started stick-slip friction, as
    in the project's fit) and a 2-point finite-difference Jacobian (scipy's default step)."""
    trace = Trace(cap_s)
    guess = {"g": None}

    def make(w):
        def fun(z):
            trace.check()
            lam = prob.full(z)
            sims = fit._evaluate(lam, [prob.rec], prob.base,
                                 None if guess["g"] is None else [guess["g"]])
            guess["g"] = sims[0].f / lam[_F_VS]
            r = prob.residuals(sims[0].y["theta_m"], w)
            trace.offer(lam, float(np.mean(r ** 2)))
            return r
        return fun, "2-point"

    ok, msg, lam = _two_pass(prob, make, trace)
    return PeerResult("zoh+fd", "project's exact ZOH + stick-slip simulator, least_squares TRF "
                      "2-point Jacobian (default step)", CLOCK() - trace.t0, lam,
                      ok, msg, trace, trace.evaluations)


# ---------------------------------------------------------------------------------- casadi
def _expm_taylor(M: ca.MX | ca.SX, norm_bound: float, degree: int = 12):
    """``e^M`` by scaling and squaring of the degree-``degree`` Taylor series, with the number
    of squarings fixed from a bound of ‖M‖ (so that the expression is smooth in M)."""
    s = max(0, int(np.ceil(np.log2(max(norm_bound, 1e-16) / 0.25))))
    A = M / 2 ** s
    n = M.shape[0]
    E = ca.SX.eye(n) if isinstance(M, ca.SX) else ca.MX.eye(n)
    term = E
    for k in range(1, degree + 1):
        term = ca.mtimes(term, A) / k
        E = E + term
    for _ in range(s):
        E = ca.mtimes(E, E)
    return E


def _symbolic_plant(prob: Problem, lam: ca.SX):
    """A(λ), B(λ) (inputs tau_m, tau_f) of the two-mass plant, symbolic: eq. (5.5) divides the
    motor row by J_eff = J_m + J_g/N² (its viscous entry is −F_vd/J_eff) and the load row by
    J_l; the ECM rows hold no λ (:func:`sysid.graybox.augmented_derivatives`). Built from the
    numeric plant at the start and checked against it at a second λ by the caller."""
    m0 = drive_with(prob.base, prob.lam0)
    lin = m0.linear_plant(model="two_mass")
    st = lin.states
    im, il = st.index("omega_m"), st.index("omega_l")
    A0, B0 = np.array(lin.A), np.array(lin.B)[:, [0, 2]]
    N = prob.base.N
    J_eff0, J_l0, F_vd0 = m0.J_eff, prob.lam0[2], prob.lam0[3]
    J_eff = lam[0] + lam[1] / N ** 2
    A = ca.SX(ca.DM(A0))
    B = ca.SX(ca.DM(B0))
    num_m = A0[im] * J_eff0
    num_m[im] += F_vd0
    row = ca.SX(ca.DM(num_m)).T
    row[im] = row[im] - lam[3]
    A[im, :] = (row / J_eff).T.T
    B[im, :] = ca.DM(B0[im] * J_eff0).T / J_eff
    A[il, :] = ca.DM(A0[il] * J_l0).T / lam[2]
    B[il, :] = ca.DM(B0[il] * J_l0).T / lam[2]
    return A, B, st, float(np.linalg.norm(np.hstack([A0, B0]), 1))


def casadi_single_shooting(prob: Problem, fit, cap_s: float, *, jit: bool = False
                           ) -> PeerResult:
    """Peer 3 (module docstring). ``jit``: compile the residual and Jacobian functions to C
    with the system compiler (casadi's ``jit`` through the shell compiler, ``-O2``); the
    compile time counts as set-up."""
    trace = Trace(cap_s)
    rec = prob.rec
    dt, n = rec.dt, rec.tau.size
    z = ca.SX.sym("z", len(prob.free))
    lam = ca.SX(ca.DM(prob.lam0))
    for a, i in enumerate(prob.free):
        lam[i] = ca.exp(z[a])
    A, B, st, norm0 = _symbolic_plant(prob, lam)
    ns = len(st)
    iw, ith = st.index("omega_m"), st.index("theta_m")
    M = ca.SX.zeros(ns + 2, ns + 2)
    M[:ns, :ns] = A
    M[:ns, ns:] = B
    # ‖M dt‖₁ at the start, with margin for the ±20 % bounds
    E = _expm_taylor(M * dt, 2.0 * norm0 * dt)
    Phi, Gam = E[:ns, :ns], E[:ns, ns:]
    disc = ca.Function("disc", [z], [ca.reshape(Phi, ns * ns, 1), ca.reshape(Gam, ns * 2, 1),
                                     lam[_F_VS]])
    # one step of the stick-slip twin (sysid.simulate / TwoMassSimulator._rule_stick)
    x = ca.SX.sym("x", ns)
    tk = ca.SX.sym("tau")
    ph = ca.SX.sym("phi", ns * ns)
    ga = ca.SX.sym("gam", ns * 2)
    fvs = ca.SX.sym("F_vs")
    P = ca.reshape(ph, ns, ns)
    G = ca.reshape(ga, ns, 2)
    free_x = ca.mtimes(P, x) + G[:, 0] * tk
    w0, a, b = x[iw], free_x[iw], G[iw, 1]
    sl = fvs * ca.sign(w0)
    slide = ca.logic_and(w0 != 0, (a + b * sl) * w0 > 0)
    f_stick = -a / b
    f = ca.if_else(slide, sl, ca.if_else(ca.fabs(f_stick) <= fvs, f_stick,
                                         fvs * ca.sign(f_stick)))
    step = ca.Function("step", [x, tk, ph, ga, fvs], [free_x + G[:, 1] * f])
    roll = step.mapaccum("roll", n - 1)
    zm = ca.MX.sym("z", len(prob.free))
    phm, gam, fvm = disc(zm)
    X = roll(ca.DM(rec.x0), ca.DM(rec.tau[:-1]).T, phm, gam, fvm)
    th = ca.horzcat(ca.DM(rec.x0[ith]), X[ith, :]).T
    # residuals as in Problem.residuals, written in casadi
    th_w = th - th[rec.windows.tolist()]
    om = (th[1:] - th[:-1]) / dt
    om = ca.vertcat(ca.DM(rec.x0[1]), om)
    y = rec.y
    wm = ca.MX.sym("w", 2)
    r = ca.vertcat(wm[0] * (ca.DM(y["theta_m"] - y["theta_m"][rec.windows]) - th_w),
                   wm[1] * (ca.DM(y["omega_m"]) - om))
    opts = ({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"],
                                                               "verbose": False}}
            if jit else {})
    res_f = ca.Function("r", [zm, wm], [r], opts)
    jac_f = ca.Function("J", [zm, wm], [ca.jacobian(r, zm)], opts)
    setup_s = CLOCK() - trace.t0

    def make(w):
        wv = [w["theta_m"], w["omega_m"]]

        def fun(zv):
            trace.check()
            rv = np.asarray(res_f(zv, wv)).ravel()
            trace.offer(prob.full(zv), float(np.mean(rv ** 2)))
            return rv

        def jac(zv):
            trace.check()
            return np.asarray(jac_f(zv, wv))
        return fun, jac

    ok, msg, lam_hat = _two_pass(prob, make, trace)
    elapsed = CLOCK() - trace.t0
    # off the clock: the casadi map against the project's simulator at the start (the same
    # discrete-time map; they differ by the Taylor expm's round-off)
    sims = fit._evaluate(prob.lam0, [rec], prob.base)
    w = [prob.weights["theta_m"], prob.weights["omega_m"]]
    mismatch = float(np.max(np.abs(np.asarray(res_f(prob.z0, w)).ravel()
                                   - prob.residuals(sims[0].y["theta_m"], prob.weights))))
    return PeerResult("casadi-ss+gn" + ("-jit" if jit else ""),
                      "casadi single shooting (Taylor-12 scaling-and-squaring "
                      "ZOH, mapaccum of the stick-slip step), exact forward-AD Jacobian, "
                      "Gauss-Newton = least_squares TRF", elapsed, lam_hat, ok, msg, trace,
                      trace.evaluations, setup_s=setup_s, map_mismatch=mismatch)
