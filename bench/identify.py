"""Gray-box fit benchmark: the project's method vs a plain solve_ivp + finite-difference baseline.

Data: one 100 000-sample speed-loop record (100 s at 1 kHz) of the thesis drive from the twin
(seeded; ±20 rad/s square wave + 3 Hz and 0.11 Hz sines, 10 mA current noise). Both methods:

* start from the same values (CAD inertias of Table 5.4, friction of Table 5.6) with the same
  ±20 % bounds (Section 5.2.3), on ``ln λ``;
* fit the same parameters, J_m, F_vd and F_vs (J_g and J_l are held at their start, as the
  project's identifiability step decides: they are not visible through N = 100);
* minimise the same criterion, the thesis' ``V(λ) = (1/n) Σ ε(t, λ)²`` (eq. in Section 5.2.3)
  of the output error of motor position (increments over 1 s windows) and motor speed
  (backward difference of the simulated position), each output divided by its noise scale.
  The project finds the noise scales itself (two passes); the baseline is *given* the
  project's final ones (an advantage to the baseline).

Project: :class:`sysid.graybox.GrayboxFit` (exact ZOH, modal filters, exact forward
sensitivities, stick-slip friction). Baseline: ``scipy.integrate.solve_ivp`` (RK45,
``max_step`` = sample time so that every held torque sample is seen, Coulomb friction
smoothed as ``F_vs·tanh(ω/0.01 rad/s)``: with a plain ``sign(ω)`` neither RK45 nor LSODA
got through 0.5 s of this record in 120 s, because the step size collapses at every stick)
inside ``scipy.optimize.least_squares`` (TRF, 2-point finite-difference Jacobian with a
relative step of 1e-3 ≈ √rtol). The baseline stops at ``--budget`` seconds (default 900 s =
15 min); if it has not converged by then, the budget counts as its time and its best
parameters so far (the start values if no simulation finished) are its result.

Both final parameter sets are scored with the project's criterion (:meth:`GrayboxFit.cost`,
the same weights, windows and exact simulator), so ``cost_ratio`` compares like with like.
BLAS runs on one thread (``OPENBLAS_NUM_THREADS=1`` etc., set before numpy is imported): the
numbers are one-core numbers for both methods. Last line:
``speedup: <baseline time / project time> cost_ratio: <project cost / baseline cost>``.

    python bench/identify.py [--budget SECONDS]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.integrate  # noqa: E402
import scipy.optimize  # noqa: E402

from jointlab.synthetic import truth  # noqa: E402
from sysid.data import Log  # noqa: E402
from sysid.graybox import PARAMS, GrayboxFit, drive_with  # noqa: E402
from sysid.models import DriveModel  # noqa: E402
from sysid.simulate import Sensors, simulate_cascade  # noqa: E402

DEFAULT_BUDGET_S = 900.0
#: speed scale of the baseline's smoothed Coulomb friction tanh(ω/SMOOTH) (rad/s)
SMOOTH_RAD_S = 0.01
#: relative finite-difference step of the baseline: about the square root of the integrator's
#: relative tolerance (1e-6); scipy's default (1.5e-8) differentiates the solver's error and
#: stops at the start on a spurious xtol
DIFF_STEP = 1e-3


class Budget(Exception):
    """The baseline ran out of its time budget."""


def record(seconds: float = 100.0) -> Log:
    """The benchmark record: the twin's speed loop, seeded."""
    rng = np.random.default_rng(5)
    sim = simulate_cascade(truth(), duration=seconds, omega_ref=lambda t: 20 * np.sign(
        np.sin(2 * np.pi * 0.5 * t)) + 5 * np.sin(2 * np.pi * 3.0 * t) + 3 * np.sin(
        2 * np.pi * 0.11 * t), sensors=Sensors(current_noise_std=0.01), rng=rng)
    return Log.from_arrays(t=sim.t, kind="graybox", signals={
        "theta_m": sim.theta_m, "omega_m": sim.omega_m, "tau_m": sim.tau_m})


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--budget", type=float, default=DEFAULT_BUDGET_S,
                    help=f"baseline time budget in seconds (default {DEFAULT_BUDGET_S:.0f})")
    ap.add_argument("--seconds", type=float, default=100.0,
                    help="record length in seconds at 1 kHz (default 100: 100 000 samples)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    log = record(args.seconds)
    print(f"record: {log.n_samples} samples ({time.perf_counter() - t0:.1f} s to generate)")
    cad = DriveModel.cad()
    start = dict(J_m=cad.J_m, J_g=cad.J_g, J_l=cad.J_l, F_vd=1.49e-4, F_vs=3.65e-3)
    lam0 = np.array([start[n] for n in PARAMS])
    print("objective: V = mean of squared weighted output errors, theta_m as 1 s window "
          "increments, omega_m as the backward difference of theta_m; start "
          f"{lam0.tolist()}, bounds ±20 %")

    # ---- project
    t0 = time.perf_counter()
    fit = GrayboxFit(start=start, outputs=["theta_m", "omega_m"]).fit(log)
    t_project = time.perf_counter() - t0
    lam_p = fit.lam_
    free = [i for i, n in enumerate(PARAMS) if n not in fit.held_]
    cost_p = fit.cost(lam_p)
    print(f"project: {t_project:.2f} s, {fit.result_.iterations} simulations, "
          f"{fit.result_.extra['jacobian_evaluations']} Jacobians, cost {cost_p:.6g}, "
          f"free {[PARAMS[i] for i in free]}, lambda {lam_p.tolist()}")

    # ---- baseline (same start, data, free parameters, bounds, weights and criterion)
    rec = fit.records_[0]
    weights = fit.weights_
    base = fit.base_
    dt, tau = rec.dt, rec.tau
    n = tau.size
    t_grid = np.arange(n) * dt
    deadline = time.perf_counter() + args.budget
    best = {"lam": lam0.copy(), "cost": np.inf}
    sims = {"done": 0, "first_s": None}

    def simulate_ivp(lam):
        lin = drive_with(base, lam).linear_plant(model="two_mass")
        A, B = lin.A, lin.B
        iw = lin.states.index("omega_m")
        F_vs = lam[PARAMS.index("F_vs")]

        def rhs(t, x):
            if time.perf_counter() > deadline:
                raise Budget
            k = min(int(t / dt), n - 1)
            return A @ x + B[:, 0] * tau[k] + B[:, 2] * (F_vs * np.tanh(x[iw] / SMOOTH_RAD_S))

        ts = time.perf_counter()
        sol = scipy.integrate.solve_ivp(rhs, (0.0, t_grid[-1]), rec.x0, t_eval=t_grid,
                                        max_step=dt, rtol=1e-6, atol=1e-9)
        sims["done"] += 1
        if sims["first_s"] is None:
            sims["first_s"] = time.perf_counter() - ts
        th = sol.y[lin.states.index("theta_m")]
        om = np.empty_like(th)
        om[1:] = np.diff(th) / dt
        om[0] = rec.x0[1]
        return th, om

    def resid(z):
        lam = lam0.copy()
        lam[free] = np.exp(z)
        th, om = simulate_ivp(lam)
        e_th = (rec.y["theta_m"] - rec.y["theta_m"][rec.windows]) - (th - th[rec.windows])
        e_om = rec.y["omega_m"] - om
        r = np.concatenate([weights["theta_m"] * e_th, weights["omega_m"] * e_om])
        c = float(np.mean(r ** 2))
        if c < best["cost"]:
            best.update(lam=lam.copy(), cost=c)
        return r

    z0 = np.log(lam0[free])
    lb, ub = np.log(lam0[free] * 0.8), np.log(lam0[free] * 1.2)
    t0 = time.perf_counter()
    try:
        sol = scipy.optimize.least_squares(resid, z0, bounds=(lb, ub), method="trf",
                                           x_scale="jac", jac="2-point",
                                           diff_step=DIFF_STEP)
        t_base = time.perf_counter() - t0
        status = f"converged: {sol.message}"
        best["lam"] = lam0.copy()
        best["lam"][free] = np.exp(sol.x)
    except Budget:
        t_base = args.budget
        status = f"not converged, stopped at the {args.budget:.0f} s budget"
    cost_b = fit.cost(best["lam"])  # the project's criterion on the baseline's parameters
    first = ("none finished" if sims["first_s"] is None
             else f"first took {sims['first_s']:.1f} s")
    print(f"baseline: {t_base:.2f} s ({status}; {sims['done']} simulations, {first}), "
          f"cost {cost_b:.6g}, lambda {best['lam'].tolist()}")
    print(f"speedup: {t_base / t_project:.3g} cost_ratio: {cost_p / cost_b:.3g}")


if __name__ == "__main__":
    main()
